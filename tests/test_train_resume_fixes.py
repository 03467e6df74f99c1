"""`ease track train` defects from a user trial: a run that reached its --steps keeps its running episodes for
`--resume --steps N`, the Ctrl-C message says when the first log row comes, and a SIGTERM says "terminated"
wherever it lands (tiny encoder and networks: fast)."""

import csv
import signal
import subprocess
import sys
from dataclasses import replace

import pytest
import torch
from conftest import run_main

import ease_cli.track.dqn as dqn
from ease_cli.cli.common import TERMINATED, stop_message

# 4 simulators (so --steps 42 ends at 44), 32 px views, a small network, TD updates from step 16; epsilon fixed
# (eps_fraction=0) so that a longer total_steps, which stretches its decay, changes nothing else
TINY = ["--encoder", "tiny", "--set", "num_envs=4", "--set", "size=32", "--set", "hidden=8", "--set", "reduce=2",
        "--set", "buffer_size=256", "--set", "batch=8", "--set", "align_steps=16", "--set", "target_every=16",
        "--set", "eps_fraction=0", "--set", "eps_end=0.3", "--set", "log_every=32"]


def log_rows(out):
    return [{k: v for k, v in r.items() if k != "steps_per_s"} for r in csv.DictReader(open(out.with_suffix(".log.csv")))]


def checkpoint(out):
    return torch.load(dqn.checkpoint_path(out), weights_only=True)


# ---------------------------------------------------------------- 1. a run to its --steps, then --resume --steps M

def test_a_finished_run_resumed_to_more_steps_is_one_run_to_those_steps(tmp_path, monkeypatch, capsys, python_ctrl_c):
    whole, parts = tmp_path / "whole.pt", tmp_path / "parts.pt"
    run = ["track", "train", "--sim", "Room-L4", *TINY]
    code, out_whole, err = run_main(monkeypatch, capsys, *run, "--steps", "92", "-o", str(whole))
    assert code == 0, err
    code, _, err = run_main(monkeypatch, capsys, *run, "--steps", "42", "-o", str(parts), "-q")
    assert code == 0, err
    ck = checkpoint(parts)
    assert ck["step"] == 44 and ck["episodes"] == 4  # 4 running episodes, saved with their moves
    assert "streams" in ck and all(len(m) == 11 for m in ck["streams"]["ep_moves"])
    assert [int(r["step"]) for r in log_rows(parts)] == [32, 44]  # the end writes a row
    code, out_parts, err = run_main(monkeypatch, capsys, "track", "train", "-o", str(parts), "--resume", "--steps", "92")
    assert code == 0, err
    a, b = checkpoint(whole), checkpoint(parts)
    assert a["step"] == b["step"] == 92 and a["episodes"] == b["episodes"] and a["updates"] == b["updates"]
    assert all(torch.equal(a["q_net"][k], b["q_net"][k]) for k in a["q_net"])
    ra, rb = (torch.load(dqn.replay_path(p), weights_only=True) for p in (whole, parts))
    assert ra.keys() == rb.keys() and all(torch.equal(ra[k], rb[k]) if torch.is_tensor(ra[k]) else ra[k] == rb[k] for k in ra)
    # the row at 44 went: the longer run has none there, and its row at 64 counts what that one held
    assert [int(r["step"]) for r in log_rows(whole)] == [32, 64, 92] and log_rows(parts) == log_rows(whole)

    def summary(out):  # "P.pt: 92 steps, E episodes started (F finished), ..."
        line = out.strip().splitlines()[-1]
        return line.split(": ", 1)[1].split(", ")[:2]

    assert summary(out_parts) == summary(out_whole), (out_parts, out_whole)


# ---------------------------------------------------------------- 2. 8 simulators step together: say it plainly

def test_steps_said_names_what_was_asked_when_the_lock_step_goes_past_it():
    cfg = dqn.DQNConfig(total_steps=300, encoder="tiny")
    assert dqn.steps_said(304, cfg) == "304 steps (300 asked; 8 simulators step together)"
    assert dqn.steps_said(176, cfg) == "176 steps"
    assert dqn.steps_said(304, dqn.DQNConfig(total_steps=304, encoder="tiny")) == "304 steps"


# ---------------------------------------------------------------- 3. the Ctrl-C message: when the first row comes

@pytest.mark.parametrize("total, log_every, envs, said", [
    (300, 1000, 8, "the first comes when the run ends, at step 304"),
    (2000, 1000, 8, "the first comes at step 1,000"),
    (2000, 1000, 3, "the first comes at step 1,002"),  # the lock step that goes past it
    (1000, 1000, 8, "the first comes when the run ends, at step 1,000"),
])
def test_the_next_log_row_is_said_as_it_will_come(total, log_every, envs, said):
    cfg = dqn.DQNConfig(total_steps=total, log_every=log_every, num_envs=envs, encoder="tiny")
    assert dqn._next_row(cfg, 176) == said


def test_ctrl_c_in_a_resumed_short_run_says_when_its_row_comes_and_leaves_no_stale_log(tmp_path, python_ctrl_c):
    from ease_cli.core.pipeline import Perceiver, PerceptionConfig

    tiny = Perceiver(PerceptionConfig(encoder="tiny"))
    cfg = dqn.DQNConfig(total_steps=12, num_envs=4, align_steps=8, buffer_size=64, batch=8, encoder="tiny", hidden=8,
                        reduce=2, size=32, target_every=8, checkpoint_every=10**9, eps_fraction=0.0)
    out = tmp_path / "p.pt"
    dqn.train_dqn(cfg, out, perceiver=tiny, log=lambda m: None)
    assert [int(r["step"]) for r in log_rows(out)] == [12]  # shorter than log_every: its one row at its end
    longer = replace(cfg, total_steps=40)

    def ctrl_c_at_24(step, row):
        if step == 24:
            signal.getsignal(signal.SIGINT)(signal.SIGINT, None)

    with pytest.raises(KeyboardInterrupt, match=r"no log row yet: the first comes when the run ends, at step 40\)$"):
        dqn.train_dqn(longer, out, resume=True, perceiver=tiny, on_step=ctrl_c_at_24, log=lambda m: None)
    assert not out.with_suffix(".log.csv").exists()  # the row at 12 went with the resume: no file says otherwise
    dqn.train_dqn(longer, out, resume=True, perceiver=tiny, log=lambda m: None)
    whole = tmp_path / "whole.pt"
    dqn.train_dqn(longer, whole, perceiver=tiny, log=lambda m: None)
    assert log_rows(out) == log_rows(whole) and [int(r["step"]) for r in log_rows(out)] == [40]
    assert checkpoint(out)["episodes"] == checkpoint(whole)["episodes"]


# ---------------------------------------------------------------- 5. SIGTERM says "terminated", Ctrl-C "interrupted"

def test_the_last_line_names_the_signal_where_the_command_has_nothing_more_to_say():
    def raised(inner, outer):  # ``outer`` raised while handling ``inner`` (what a command's except does)
        try:
            try:
                raise inner
            except KeyboardInterrupt:
                raise outer from None
        except KeyboardInterrupt as e:
            return e

    assert stop_message(raised(KeyboardInterrupt(TERMINATED), KeyboardInterrupt("ease: interrupted"))) == TERMINATED
    assert stop_message(raised(KeyboardInterrupt(), KeyboardInterrupt("ease: interrupted"))) == "ease: interrupted"
    assert stop_message(KeyboardInterrupt()) == "ease: interrupted"
    kept = "ease: interrupted; kept x.csv (3 segments)"  # a command's own line, said with the signal's word
    assert stop_message(raised(KeyboardInterrupt(TERMINATED), KeyboardInterrupt(kept))) == "ease: terminated; kept x.csv (3 segments)"
    assert stop_message(KeyboardInterrupt(kept)) == kept


# a real signal, raised in a fresh process where the user's would land: while click parses the options (an
# option's callback imports torch), or in the loop of `ease track --sim` (which says only "interrupted")
SIGNAL_AT = """
import signal, sys
import ease_cli.api as api, ease_cli.track.evaluate as evaluate
where, name = sys.argv[1], sys.argv[2]
module, attr = (api, "parse_min_length") if where == "parse" else (evaluate, "run_episode")
real = getattr(module, attr)
def then(*a, **kw):
    signal.raise_signal(getattr(signal, name))
    return real(*a, **kw)
setattr(module, attr, then)
from ease_cli.cli import main
sys.argv = ["ease", *sys.argv[3:]]
main()
"""


def _default_signals():  # the child gets Python's own Ctrl-C handler whatever pytest started with
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize("where, name, said", [
    ("parse", "SIGTERM", "ease: terminated"),
    ("loop", "SIGTERM", "ease: terminated"),
    ("loop", "SIGINT", "ease: interrupted"),
])
def test_a_signal_says_terminated_or_interrupted_wherever_it_lands(where, name, said, clip, tmp_path):
    args = (["segment", str(clip[0]), "-o", str(tmp_path / "x.csv"), "--encoder", "tiny"] if where == "parse" else
            ["track", "--sim", "Room", "--policy", "still", "--encoder", "tiny", "--steps", "50"])
    p = subprocess.run([sys.executable, "-c", SIGNAL_AT, where, name, *args], capture_output=True, text=True, timeout=120,
                       preexec_fn=_default_signals)
    assert p.returncode == 130 and "Traceback" not in p.stderr, p.stderr
    assert p.stderr.strip().splitlines()[-1] == said, p.stderr
