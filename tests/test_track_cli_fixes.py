"""`ease track` CLI defects from a new-user trial: a resume keeps the saved run's settings, a reused
--out holds only the run that wrote it, and the eval CSV has every column of the JSON (tiny encoder: fast)."""

import csv
import json
import signal

import pytest
import torch
from conftest import run_main

import ease_cli.track.dqn as dqn

# a tiny run: 2 simulators, 32 px views, a small network; TD updates from step 8
TINY = ["--encoder", "tiny", "--set", "num_envs=2", "--set", "size=32", "--set", "hidden=8", "--set", "reduce=2",
        "--set", "buffer_size=64", "--set", "batch=8", "--set", "align_steps=8", "--set", "target_every=8"]


def log_rows(out):
    return [{k: v for k, v in r.items() if k != "steps_per_s"} for r in csv.DictReader(open(out.with_suffix(".log.csv")))]


def ctrl_c_in_step(monkeypatch, n):
    """A Ctrl-C arriving in the n-th lock step (what a user's Ctrl-C runs: the handler the training installed)."""
    real = dqn.BatchPerception.__call__
    calls = {"n": 0}

    def perceive(self, *a, **kw):
        calls["n"] += 1
        if calls["n"] == n + 1:  # the first call reads the episodes' first frames, before any step
            signal.getsignal(signal.SIGINT)(signal.SIGINT, None)
        return real(self, *a, **kw)

    monkeypatch.setattr(dqn.BatchPerception, "__call__", perceive)


# ---------------------------------------------------------------- 1. --resume goes on with the saved run's settings

def test_resume_without_options_goes_on_with_the_saved_runs_steps_and_settings(tmp_path, monkeypatch, capsys, python_ctrl_c):
    whole, parts = tmp_path / "whole.pt", tmp_path / "parts.pt"
    run = ["track", "train", "--sim", "Room-L4", "--steps", "24", "--set", "log_every=4", *TINY, "-q"]
    code, _, err = run_main(monkeypatch, capsys, *run, "-o", str(whole))
    assert code == 0, err
    ctrl_c_in_step(monkeypatch, 5)  # stops after step 5: at 10 of 24 environment steps
    code, _, err = run_main(monkeypatch, capsys, *run, "-o", str(parts))
    assert code == 130 and "interrupted at step 10" in err and "--resume" in err, err
    monkeypatch.undo()
    # the --help example: -o and --resume, nothing else (no --steps, --set, --encoder or --sim)
    code, _, err = run_main(monkeypatch, capsys, "track", "train", "-o", str(parts), "--resume", "-q")
    assert code == 0, err
    ck = torch.load(dqn.checkpoint_path(parts), weights_only=True)
    assert ck["step"] == 24 and ck["config"]["total_steps"] == 24 and ck["config"]["log_every"] == 4
    assert ck["config"]["encoder"] == "tiny" and ck["config"]["num_envs"] == 2
    assert [int(r["step"]) for r in log_rows(parts)] == [4, 8, 12, 16, 20, 24]
    assert log_rows(parts) == log_rows(whole)  # the uninterrupted run, as if never stopped
    a, b = (torch.load(dqn.checkpoint_path(p), weights_only=True)["q_net"] for p in (whole, parts))
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_resume_takes_steps_and_log_every_when_given_and_says_when_the_run_is_done(tmp_path, monkeypatch, capsys):
    out = tmp_path / "p.pt"
    code, _, err = run_main(monkeypatch, capsys, "track", "train", "-o", str(out), "--steps", "8", "--set", "log_every=4", *TINY, "-q")
    assert code == 0, err
    files = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    # a finished run: one line, exit 0, nothing trained or rewritten
    code, stdout, err = run_main(monkeypatch, capsys, "track", "train", "-o", str(out), "--resume")
    assert code == 0 and err == "", err
    assert len(stdout.strip().splitlines()) == 1 and "complete" in stdout and "--steps" in stdout, stdout
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == files
    # --steps and --set log_every on a resume: a longer run, logged at the new interval
    code, _, err = run_main(monkeypatch, capsys, "track", "train", "-o", str(out), "--resume", "--steps", "16",
                            "--set", "log_every=8", "-q")
    assert code == 0, err
    ck = torch.load(dqn.checkpoint_path(out), weights_only=True)
    assert ck["step"] == 16 and ck["config"]["total_steps"] == 16 and ck["config"]["log_every"] == 8
    assert ck["config"]["num_envs"] == 2  # the rest is the saved run's
    assert [int(r["step"]) for r in log_rows(out)] == [4, 8, 16]


@pytest.mark.parametrize("extra, message", [
    (["--steps", "4"], "--steps 4: p.pt's run is at step 8"),
    (["--sim", "City-L2"], "--sim City-L2: p.pt was trained on ease/Room-L4-v0"),
    (["--policy", "hybrid"], "--policy hybrid: p.pt was trained as ease"),
    (["--seed", "3"], "--seed 3: p.pt was trained with seed 0"),
    (["--encoder", "lite0"], "--encoder lite0: p.pt was trained with encoder tiny"),
    (["--set", "lr=0.5"], "--set lr=0.5: p.pt was trained with lr=0.00025"),
])
def test_resume_refuses_what_would_change_the_run_in_one_line(extra, message, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    out = "p.pt"
    code, _, err = run_main(monkeypatch, capsys, "track", "train", "-o", out, "--steps", "8", *TINY, "-q")
    assert code == 0, err
    files = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    code, _, err = run_main(monkeypatch, capsys, "track", "train", "-o", out, "--resume", *extra)
    assert code == 2 and len(err.strip().splitlines()) == 1 and message in err, err
    assert "Traceback" not in err
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == files
    # the saved run's own values are no change: accepted (here the run is complete: nothing to do)
    same = {"--steps": "8", "--sim": "Room-L4", "--policy": "ease", "--seed": "0", "--encoder": "tiny", "--set": "lr=0.00025"}
    code, stdout, err = run_main(monkeypatch, capsys, "track", "train", "-o", out, "--resume", extra[0], same[extra[0]])
    assert code == 0 and "complete" in stdout, err


def test_a_config_files_defaults_do_not_change_a_resumed_run(tmp_path, monkeypatch, capsys):
    out = tmp_path / "p.pt"
    code, _, err = run_main(monkeypatch, capsys, "track", "train", "-o", str(out), "--steps", "8", *TINY, "-q")
    assert code == 0, err
    config = tmp_path / "ease.toml"  # defaults for new runs: none of them is this run's
    config.write_text('encoder = "lite0"\n[track.train]\nsteps = 4\nseed = 5\ninit = "ease"\nset = ["lr=0.5", "log_every=2"]\n')
    code, stdout, err = run_main(monkeypatch, capsys, "--config", str(config), "track", "train", "-o", str(out), "--resume")
    assert code == 0 and "complete (8 of 8 steps)" in stdout, err


# ---------------------------------------------------------------- 2. a reused --out holds only the run that wrote it

def test_a_run_into_a_used_out_folder_replaces_the_earlier_runs_episode_folders(tmp_path, monkeypatch, capsys):
    trk = tmp_path / "trk"
    run = ["track", "--sim", "Room", "--policy", "still", "--encoder", "tiny", "--steps", "40", "--out", str(trk), "-q"]
    code, _, err = run_main(monkeypatch, capsys, *run, "--episodes", "2")
    assert code == 0, err
    # an episode folder of another environment, from a run cut short (not in episodes.jsonl)
    code, _, err = run_main(monkeypatch, capsys, *run[:2], "City", *run[3:-2], str(tmp_path / "other"), "-q", "--seed", "7")
    assert code == 0, err
    (tmp_path / "other" / "City-L0-v0-seed7").rename(trk / "City-L0-v0-seed7")
    assert {p.name for p in trk.iterdir()} == {"Room-L0-v0-seed10000", "Room-L0-v0-seed10001", "City-L0-v0-seed7",
                                               "episodes.jsonl"}
    # what the user keeps there: never touched, even inside an episode folder
    (trk / "notes.txt").write_text("mine")
    (trk / "Room-L0-v0-mine").mkdir()
    (trk / "City-L0-v0-seed7" / "my_notes.txt").write_text("mine too")
    code, _, err = run_main(monkeypatch, capsys, *run, "--episodes", "1")
    assert code == 0, err
    assert {p.name for p in trk.iterdir()} == {"Room-L0-v0-seed10000", "City-L0-v0-seed7", "episodes.jsonl", "notes.txt",
                                               "Room-L0-v0-mine"}
    assert [p.name for p in (trk / "City-L0-v0-seed7").iterdir()] == ["my_notes.txt"]
    assert (trk / "notes.txt").read_text() == "mine"
    listed = [json.loads(line) for line in (trk / "episodes.jsonl").read_text().splitlines()]
    assert [(e["env"], e["seed"]) for e in listed] == [("ease/Room-L0-v0", 10000)]
    # the episode folder that was written again holds this run's keyframes only
    ep = trk / "Room-L0-v0-seed10000"
    summary = [r["file"] for r in csv.DictReader(open(ep / "summary.csv"))]
    assert sorted(f"keyframes/{p.name}" for p in (ep / "keyframes").iterdir()) == sorted(summary)
    # every file usage.md lists for an episode folder (the timeline of L_E too: it was never drawn)
    assert {"segments.csv", "summary.csv", "index.html", "contact_sheet.jpg", "timeline.png"} <= {p.name for p in ep.iterdir()}
    assert 'src="timeline.png"' in (ep / "index.html").read_text()


def test_bad_input_into_a_used_out_folder_removes_nothing(tmp_path, monkeypatch, capsys):
    trk = tmp_path / "trk"
    run = ["track", "--sim", "Room", "--encoder", "tiny", "--steps", "20", "--out", str(trk), "-q"]
    code, _, err = run_main(monkeypatch, capsys, *run, "--policy", "still")
    assert code == 0, err
    before = sorted(str(p.relative_to(trk)) for p in trk.rglob("*"))
    code, _, err = run_main(monkeypatch, capsys, *run, "--policy", "nonsense")
    assert code == 2 and "unknown policy" in err, err
    assert sorted(str(p.relative_to(trk)) for p in trk.rglob("*")) == before


# ---------------------------------------------------------------- 3. the eval CSV has every field of the JSON rows

def test_eval_csv_carries_every_json_field_in_a_stable_order(tmp_path, monkeypatch, capsys):
    from ease_cli.track.evaluate import TABLE_COLUMNS

    policy = tmp_path / "p.pt"
    code, _, err = run_main(monkeypatch, capsys, "track", "train", "-o", str(policy), "--steps", "8", *TINY, "-q")
    assert code == 0, err
    table = tmp_path / "t.csv"
    code, out, err = run_main(monkeypatch, capsys, "track", "eval", "--policy", f"{policy},still", "--envs", "Room",
                              "--episodes", "1", "--steps", "40", "--encoder", "tiny", "--json", "--csv", str(table))
    assert code == 0, err
    rows = [json.loads(line) for line in out.splitlines()]
    assert {"mode2_strict_f1", "mode2_relaxed_f1", "mode1_mof_label", "mode2_iou_label"} <= rows[0].keys()  # a DQN: Mode 2
    with open(table, newline="") as fh:
        reader = csv.DictReader(fh)
        header, written = reader.fieldnames, list(reader)
    assert header == list(TABLE_COLUMNS)  # every run the same columns, in the same order
    for row, line in zip(written, rows):
        assert set(line) <= set(header)
        for k, v in line.items():
            if isinstance(v, float):
                assert float(row[k]) == v or (v != v and row[k] == "nan"), k  # the same value (NaN: no score)
            else:
                assert row[k] == str(v), k
        assert all(row[k] == "" for k in header if k not in line)  # still has no Mode 2: empty cells
    # --no-events: the same header
    code, out, err = run_main(monkeypatch, capsys, "track", "eval", "--policy", "still", "--envs", "Room", "--episodes", "1",
                              "--steps", "10", "--no-events", "-q", "--csv", str(table))
    assert code == 0, err
    assert table.read_text().splitlines()[0].split(",") == list(TABLE_COLUMNS)
