"""Defects from a fourth user trial of `ease track` and `ease sim` (tiny encoder, a few steps: fast): outputs written
over files named for something else, a Ctrl-C'd render that counted one frame fewer than it wrote, `sim play`'s
names and step cap, the "will not learn" warning, which mistake `track train` names first, seeds past 2^63 - 1."""

import cv2
import pytest
from conftest import ease_ok, one_error_line, run_main

TINY = ["--encoder", "tiny", "--set", "num_envs=2", "--set", "size=32", "--set", "hidden=8", "--set", "reduce=2",
        "--set", "buffer_size=64", "--set", "batch=8", "--set", "target_every=8"]


def frames_in(path) -> int:
    cap, n = cv2.VideoCapture(str(path)), 0
    while cap.grab():
        n += 1
    cap.release()
    return n


@pytest.mark.parametrize("option, name, known", [("--csv", "policy.pt", ".csv"), ("--episodes-out", "episodes.csv", ".jsonl"),
                                                  ("-o", "table.txt", ".csv")])
def test_eval_writes_no_table_into_a_file_named_for_something_else(tmp_path, monkeypatch, capsys, option, name, known):
    target = tmp_path / name
    target.write_bytes(b"a trained policy, say")
    code, _, err = run_main(monkeypatch, capsys, "track", "eval", "--policy", "still", "--envs", "Room", "--episodes", "1",
                            "--steps", "3", "--no-events", option, str(target))
    one_error_line(code, err, str(target), known)
    assert target.read_bytes() == b"a trained policy, say"


def test_score_writes_no_rows_into_a_file_named_for_something_else(tmp_path, monkeypatch, capsys):
    pred, gt = tmp_path / "p.csv", tmp_path / "g.csv"
    pred.write_text("video,frame\nv.mp4,10\n")
    gt.write_text("video,frame\nv.mp4,10\n")
    code, _, err = run_main(monkeypatch, capsys, "score", str(pred), "--gt", str(gt), "--csv", str(tmp_path / "rows.pt"))
    one_error_line(code, err, "--csv", ".csv")
    assert not (tmp_path / "rows.pt").exists()


def test_a_render_stopped_by_ctrl_c_says_as_many_frames_as_its_video_holds(tmp_path, monkeypatch, capsys):
    # a Ctrl-C is raised when the (C) write returns: the frame is in the file by then, and must be in the count
    import ease_cli.track.recording as recording

    real = recording._writer

    def writer_stopped_after(path, size, fps, stop_after=37):
        w = real(path, size, fps)

        class Stopping:
            n = 0

            def write(self, frame):
                w.write(frame)
                Stopping.n += 1
                if Stopping.n == stop_after:
                    raise KeyboardInterrupt

            def release(self):
                w.release()
        return Stopping()

    monkeypatch.setattr(recording, "_writer", writer_stopped_after)
    clip = tmp_path / "c.mp4"
    code, _, err = run_main(monkeypatch, capsys, "sim", "render", "Room", "--steps", "200", "--size", "64", "-o", str(clip))
    assert code == 130 and "kept" in err and "(37 of 200 frames)" in err, err
    assert frames_in(clip) == 37
    segments = (tmp_path / "c.segments.csv").read_text().splitlines()[1:]
    assert int(segments[-1].split(",")[2]) == 36  # the truth ends on the video's last frame


def test_sim_play_follows_the_truth_by_name_in_any_case_and_plays_the_steps_asked(tmp_path, monkeypatch, capsys):
    out = tmp_path / "run.mp4"
    code, said, err = run_main(monkeypatch, capsys, "sim", "play", "Room", "--policy", "Follow", "--steps", "520", "--size", "64",
                               "-o", str(out))
    assert code == 0, err
    assert "520 steps" in said and "(the steps asked)" in said, said  # not cut to the simulator's default 500
    assert frames_in(out) == 520
    code, _, err = run_main(monkeypatch, capsys, "sim", "play", "Room", "--policy", "scripted", "-o", str(out))
    assert code == 2 and "random" in err and "follow" in err, err  # `scripted` is render's sweeping camera, not this


def test_the_no_learning_warning_only_when_no_td_update_runs(tmp_path, monkeypatch, capsys):
    # TD updates start at align_steps: a run of exactly align_steps steps makes some
    code, said, err = run_main(monkeypatch, capsys, "track", "train", "--sim", "Room-L4", "-o", str(tmp_path / "p.pt"), *TINY,
                               "--steps", "8", "--set", "align_steps=8")
    assert code == 0 and "will not learn" not in err, err
    assert "1 TD update in" in said, said  # num_envs 2, a TD update every 4 steps: one, at step 8
    code, _, err = run_main(monkeypatch, capsys, "track", "train", "--sim", "Room-L4", "-o", str(tmp_path / "q.pt"), *TINY,
                            "--steps", "8", "--set", "align_steps=16")
    assert code == 0 and "--steps 8 is below align_steps (16): the Q-network will not learn" in err, err


def test_train_names_a_bad_setting_before_the_run_saved_at_its_output(tmp_path, monkeypatch, capsys):
    out = tmp_path / "p.pt"
    ease_ok("track", "train", "--sim", "Room-L4", "-o", str(out), *TINY, "--steps", "8", "--set", "align_steps=8", "-q")
    for extra, said in ((["--sim", "Kitchen"], "unknown environment"), (["--set", "foo=1"], "foo"),
                        (["--set", "gamma=5"], "gamma")):
        args = ["track", "train", "-o", str(out), *TINY, "--steps", "16", *extra]
        if "--sim" not in extra:
            args[2:2] = ["--sim", "Room-L4"]
        code, _, err = run_main(monkeypatch, capsys, *args)
        line = one_error_line(code, err, said)
        assert "a training run is saved there" not in line
    code, _, err = run_main(monkeypatch, capsys, "track", "train", "--sim", "Room-L4", "-o", str(out), *TINY, "--steps", "16")
    one_error_line(code, err, "a training run is saved there")  # the settings are good: now the saved run is the matter


@pytest.mark.parametrize("command", [["track", "--sim", "Room", "--policy", "still"],
                                     ["track", "eval", "--policy", "still", "--envs", "Room", "--no-events"]])
def test_no_episode_seed_past_the_last_seed(monkeypatch, capsys, command):
    top = 2**63 - 1
    code, _, err = run_main(monkeypatch, capsys, *command, "--seed", str(top), "--episodes", "2", "--steps", "2")
    one_error_line(code, err, f"--seed {top} with --episodes 2", f"--seed {top - 1} or lower")
    code, _, err = run_main(monkeypatch, capsys, *command, "--seed", str(top - 1), "--episodes", "2", "--steps", "2", "-q")
    assert code == 0, err


def test_a_ctrl_c_while_a_frame_is_drawn_leaves_the_length_and_the_recording_agreeing(tmp_path, monkeypatch, capsys):
    # Ctrl-C while the recorder draws step 12's frame (raised where the signal's handler would raise it: no real
    # signal, so the test does not depend on how the process was started)
    import json

    import ease_cli.track.overlay as overlay

    real, calls = overlay.agent_view, {"n": 0}

    def drawing(*args, **kw):
        calls["n"] += 1
        if calls["n"] == 13:  # frames 0 .. 12: the reset view, then one per step
            raise KeyboardInterrupt
        return real(*args, **kw)

    monkeypatch.setattr(overlay, "agent_view", drawing)
    run = tmp_path / "run.mp4"
    code, out, err = run_main(monkeypatch, capsys, "track", "--sim", "Room", "--policy", "greedy", "--encoder", "tiny",
                              "--steps", "40", "--json", "--record", str(run))
    assert code == 130, err
    line = json.loads(out.strip().splitlines()[-1])
    assert line["partial"] and line["length"] == 11 and frames_in(run) == 12, (line, frames_in(run))  # frames 0 .. 11
