"""SIGTERM (what `timeout`, systemd and Slurm send) is Ctrl-C for every command: the same partial outputs,
checkpoints and the head's stop, exit 130; a repeat of it (timeout sends it to the child, then to its group)
does not cut the saving short; batch workers still die at once when the parent stops them."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from conftest import run_main

from ease_cli.cli.common import sigterm_as_interrupt
from ease_cli.interrupts import deliver, interrupts_held

EASE = [sys.executable, "-m", "ease_cli"]


@pytest.fixture(autouse=True)
def _signals_called(signals_called_not_raised):
    """Every test here: a held signal reaches its handler by a call, not a real signal (conftest)."""


def sigterm_now():
    """What a SIGTERM runs in this process: the handler installed for it, called rather than signalled.
    A real signal to the pytest process can land in a native thread an earlier test left running, and has
    crashed the whole run (exit 139) there; the subprocess tests below send real signals."""
    handler = signal.getsignal(signal.SIGTERM)
    if not callable(handler):
        raise RuntimeError(f"no SIGTERM handler installed ({handler!r})")
    handler(signal.SIGTERM, None)


# ---------------------------------------------------------------- the handler (ease_cli.cli.common)
def test_sigterm_raises_the_keyboard_interrupt_of_ctrl_c_and_a_repeat_is_dropped(sigterm_guard, python_ctrl_c, monkeypatch):
    import ease_cli.cli.common as common

    with sigterm_as_interrupt():
        with pytest.raises(KeyboardInterrupt, match="^ease: terminated$"):
            sigterm_now()
        sigterm_now()  # the same request again, at once: dropped
        signal.getsignal(signal.SIGINT)(signal.SIGINT, None)  # a Ctrl-C just after it: the same request too
        monkeypatch.setattr(common, "REPEAT_S", 0.0)
        with pytest.raises(KeyboardInterrupt):  # a later one stops again
            sigterm_now()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # put back as they were


def test_sigterm_goes_to_a_commands_own_ctrl_c_handler(sigterm_guard, python_ctrl_c):
    seen = []
    with sigterm_as_interrupt():
        old = signal.signal(signal.SIGINT, lambda signum, frame: seen.append(signum))  # as `ease track train` installs
        try:
            sigterm_now()  # e.g. "stop after this step"
        finally:
            signal.signal(signal.SIGINT, old)
    assert seen == [signal.SIGTERM]  # with the signal's number, so that it can say "terminated"


def test_sigterm_stops_a_job_whose_ctrl_c_is_ignored_but_not_a_save_that_ignores_it(sigterm_guard, monkeypatch):
    import ease_cli.cli.common as common

    old = signal.signal(signal.SIGINT, signal.SIG_IGN)  # a job started with & from a script
    try:
        with sigterm_as_interrupt():
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN  # Ctrl-C stays ignored ...
            with pytest.raises(KeyboardInterrupt, match="terminated"):  # ... SIGTERM still stops it
                sigterm_now()
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with sigterm_as_interrupt():
            monkeypatch.setattr(common, "REPEAT_S", 0.0)
            signal.signal(signal.SIGINT, signal.SIG_IGN)  # a save that must not be cut short (track train) ignores Ctrl-C
            sigterm_now()  # and so this: nothing raised
    finally:
        signal.signal(signal.SIGINT, old)


def test_an_interrupt_held_over_a_write_acts_at_its_end_or_where_it_is_delivered(sigterm_guard, python_ctrl_c):
    with sigterm_as_interrupt():
        with pytest.raises(KeyboardInterrupt, match="terminated"):
            with interrupts_held():
                sigterm_now()
                written = True  # the block goes on to its end
        assert written
        later: list = []
        with interrupts_held(later):
            sigterm_now()
        assert later == [signal.SIGTERM]  # kept for a point where it loses nothing
        time.sleep(1.1)  # not a repeat of the one above
        with pytest.raises(KeyboardInterrupt, match="terminated"):
            deliver(later)


# ---------------------------------------------------------------- every command: the Ctrl-C paths run on SIGTERM
def test_segment_on_sigterm_keeps_the_closed_segments_as_ctrl_c_does(clip, tmp_path, monkeypatch, capsys, sigterm_guard):
    import ease_cli.core.pipeline as pipeline

    encode = pipeline.Perceiver.encode

    def encode_then_sigterm(self, frames):
        for n, pair in enumerate(encode(self, frames)):
            if n == 70:  # past the cuts at 30 and 60 (and the freeze at 45)
                sigterm_now()
            yield pair

    monkeypatch.setattr(pipeline.Perceiver, "encode", encode_then_sigterm)
    path, _ = clip
    out = tmp_path / "termj.json"
    code, _, err = run_main(monkeypatch, capsys, "segment", str(path), "-o", str(out), "--encoder", "tiny")
    assert code == 130 and "Traceback" not in err, err
    rec = json.loads(out.read_text())  # not the [] a killed run leaves
    assert rec["partial"] is True and rec["boundaries"][0] == 30 and rec["segments"][-1]["end_frame"] == 69, rec  # to the last frame seen
    assert err.strip().splitlines()[-1].startswith("ease: terminated; kept ") and str(out) in err, err


def test_track_train_on_sigterm_stops_after_the_step_and_saves_a_checkpoint(tmp_path, monkeypatch, capsys, sigterm_guard,
                                                                           python_ctrl_c):
    import torch

    import ease_cli.track.dqn as dqn

    td_loss, calls = dqn.td_loss, {"n": 0}

    def td_loss_then_sigterm(*a, **kw):
        calls["n"] += 1
        if calls["n"] == 3:
            sigterm_now()
        return td_loss(*a, **kw)

    monkeypatch.setattr(dqn, "td_loss", td_loss_then_sigterm)
    out = tmp_path / "p.pt"
    code, _, err = run_main(monkeypatch, capsys, "track", "train", "--sim", "Room-L4", "--policy", "ease", "-o", str(out), "-q",
                            "--encoder", "tiny", "--steps", "400", "--set", "align_steps=64", "--set", "batch=8",
                            "--set", "log_every=100000", "--set", "size=64")
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 130 and len(lines) == 1 and lines[0].startswith("ease: terminated at step ") and "--resume" in lines[0], err
    ck = torch.load(str(dqn.checkpoint_path(out)), weights_only=True)
    assert "streams" in ck  # saved between two steps, as the first Ctrl-C does: --resume goes on exactly


def test_a_batch_worker_dies_of_sigterm_as_it_did_before_the_cli_handled_it(monkeypatch):
    import logging

    import cv2
    import torch

    import ease_cli.batch as batch

    saved = (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM), torch.get_num_threads(), cv2.getNumThreads(),
             logging.getLogger("ease").level)
    monkeypatch.setattr(batch, "_queue", None)
    signal.signal(signal.SIGTERM, lambda signum, frame: None)  # what a worker forked from the CLI would inherit
    try:
        batch._init_worker(saved[2], None, saved[4])
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # terminate() ends it at once, with no traceback
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, saved[0])
        signal.signal(signal.SIGTERM, saved[1])
        torch.set_num_threads(saved[2])
        cv2.setNumThreads(saved[3])
        logging.getLogger("ease").setLevel(saved[4])


# ---------------------------------------------------------------- as people meet it: a real process, signalled from outside
def _default_signals():  # the child gets Python's own Ctrl-C handler whatever pytest started with
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def wait_for(pred, timeout=120):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if pred():
            return True
        time.sleep(0.1)
    return False


@pytest.mark.slow
def test_segment_killed_by_timeout_keeps_its_json(long_clip, tmp_path):
    path, _ = long_clip
    out, curve = tmp_path / "termj.json", tmp_path / "c.csv"
    p = subprocess.Popen([*EASE, "segment", str(path), "-o", str(out), "--curve", str(curve), "--encoder", "tiny", "--fps", "5"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=_default_signals)
    assert wait_for(lambda: curve.exists() and len(curve.read_text().splitlines()) > 30)  # past the first cuts
    p.send_signal(signal.SIGTERM)
    p.send_signal(signal.SIGTERM)  # as `timeout` sends it: to the child, then to its group
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130 and "Traceback" not in err, err
    rec = json.loads(out.read_text())
    assert rec["partial"] is True and rec["segments"], rec


@pytest.mark.slow
def test_device_run_killed_by_timeout_keeps_every_segment(tmp_path):
    from ease_cli.synthetic import make_video

    video = tmp_path / "cam.mp4"
    make_video(video, scenes=(12,) * 12, size=(128, 96), fps=25.0, seed=3)
    out = tmp_path / "run"
    p = subprocess.Popen([*EASE, "track", "--device", "/dev/ttyUSB7", "--dry-run", "--camera", str(video), "--policy", "still",
                          "--encoder", "tiny", "--out", str(out), "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=_default_signals, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    for _ in range(2):  # two boundaries printed: the run is past two cuts
        assert json.loads(p.stdout.readline())["boundary"]
    p.send_signal(signal.SIGTERM)
    p.send_signal(signal.SIGTERM)
    rest, err = p.communicate(timeout=60)
    assert p.returncode == 130 and "Traceback" not in err, err
    run = json.loads(rest.strip().splitlines()[-1])
    rows = (out / "segments.csv").read_text().strip().splitlines()[1:]
    assert run["ended_by"] == "terminated" and run["steps"] < 144 and len(rows) == len(run["boundaries"]) + 1, (run, rows)
    assert int(rows[-1].split(",")[3]) == run["steps"] - 1 and (out / "index.html").read_text().rstrip().endswith("</html>")
    assert err.strip().splitlines()[-1].startswith("ease: terminated; ") and "the head is stopped" in err


@pytest.mark.slow
def test_a_batch_stopped_by_sigterm_to_its_group_stops_its_workers_quietly(tmp_path):
    import psutil

    from ease_cli.synthetic import make_video

    folder = tmp_path / "videos"
    folder.mkdir()
    for k in range(4):
        make_video(folder / f"v{k}.mp4", scenes=(60,) * 10, size=(160, 120), seed=k)
    out = tmp_path / "out"
    p = subprocess.Popen([*EASE, "segment", str(folder), "-o", str(out), "--encoder", "tiny", "--workers", "2"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=_default_signals,
                         start_new_session=True)
    parent = psutil.Process(p.pid)
    assert wait_for(lambda: len([c for c in parent.children() if "spawn_main" in " ".join(c.cmdline())]) >= 2)
    workers = [c for c in parent.children() if "spawn_main" in " ".join(c.cmdline())]
    time.sleep(2.0)  # at work
    os.killpg(p.pid, signal.SIGTERM)  # as `timeout`, systemd or Slurm stop a job: every process of it
    _, err = p.communicate(timeout=30)
    assert p.returncode == 130 and "Traceback" not in err, err
    assert err.strip().splitlines()[-1].startswith("ease: terminated"), err
    gone, alive = psutil.wait_procs(workers, timeout=5)
    assert not alive
    assert '"status": "partial"' in (out / "manifest.jsonl").read_text()  # the videos in flight, for a re-run
