"""Hardware in the loop: `ease track --device PTY --camera URL` against `ease sim serve`, as subprocesses.

The rig decodes every byte on the line and knows the truth, so it reports whether the
target stayed in view, whether every frame was well-formed and whether the last command
was a stop -- also after SIGTERM and after the video stream dies mid-run.
"""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

EASE = [sys.executable, "-m", "ease_cli"]
ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}


class Rig:
    def __init__(self, *args):
        self.proc = subprocess.Popen([*EASE, "sim", "serve", "Room", "--linger", "30", *args], stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, env=ENV)
        line = self.proc.stdout.readline()
        assert line, self.proc.stderr.read()
        self.banner = json.loads(line)
        self.pty, self.camera = self.banner["pty"], self.banner["camera"]

    def report(self, timeout=60) -> dict:
        out, err = self.proc.communicate(timeout=timeout)
        assert self.proc.returncode == 0, err
        return json.loads(out.strip().splitlines()[-1])

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()


@pytest.fixture
def rig():
    made = []

    def start(*args):
        r = Rig(*args)
        made.append(r)
        return r

    yield start
    for r in made:
        r.kill()


def track(r: Rig, *args, timeout=180) -> subprocess.CompletedProcess:
    return subprocess.run([*EASE, "track", "--device", r.pty, "--camera", r.camera, *args], capture_output=True, text=True,
                          timeout=timeout, env=ENV)


def wait_until_open(proc: subprocess.Popen, path: str, timeout: float = 90.0) -> None:
    """Until ``proc`` holds ``path`` open (its serial port): how long it takes to start depends on the machine's load,
    so a fixed sleep before pulling the port could pull it before the run began."""
    real = os.path.realpath(path)
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        assert proc.poll() is None, proc.communicate()[1]
        try:
            if any(os.path.realpath(f"/proc/{proc.pid}/fd/{fd}") == real for fd in os.listdir(f"/proc/{proc.pid}/fd")):
                return
        except OSError:  # an fd closed while listing
            pass
        time.sleep(0.1)
    raise AssertionError(f"the run did not open {path} within {timeout:.0f} s")


def well_formed_and_stopped(report: dict) -> None:
    assert report["frames_bad"] == 0, report["bad"]
    assert report["frames_ok"] > 0
    assert report["last_is_stop"], report["last_frame"]


@pytest.mark.slow
def test_shipped_ease_policy_tracks_through_the_rig(rig):
    r = rig("--seed", "10000")
    done = track(r, "--policy", "ease", "--steps", "300")  # the rig runs in real time: 12 s
    assert done.returncode == 0, done.stderr
    report = r.report()
    well_formed_and_stopped(report)
    assert report["steps"] >= 270 and report["success"] and report["in_view"] > 0.9, report  # as `ease track --sim`
    lines = [json.loads(ln) for ln in done.stdout.splitlines()]
    assert lines and all({"boundary", "time", "kind", "level"} <= set(ln) for ln in lines)  # each boundary as found
    assert [ln["boundary"] for ln in lines] == sorted(ln["boundary"] for ln in lines)


@pytest.mark.slow
def test_tracker_and_pid_baseline_through_the_rig(rig):
    r = rig("--seed", "10000")
    box = ",".join(str(v) for v in r.banner["box"])
    done = track(r, "--policy", "mil", "--box", box, "--steps", "300", "--no-events")
    assert done.returncode == 0, done.stderr
    report = r.report()
    well_formed_and_stopped(report)
    assert report["success"] and report["in_view"] > 0.9, report


@pytest.mark.slow
def test_sigterm_mid_run_leaves_the_head_stopped(rig):
    r = rig("--protocol", "visca")
    proc = subprocess.Popen([*EASE, "track", "--device", r.pty, "--camera", r.camera, "--protocol", "visca", "--policy", "random",
                             "--no-events"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    wait_until_open(proc, r.pty)
    time.sleep(5.0)  # moving by now (random actions), also on a loaded machine
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("ease: terminated; ") and last.endswith("the head is stopped") and "Traceback" not in err, err
    report = r.report()
    well_formed_and_stopped(report)
    assert report["steps"] > 10


@pytest.mark.slow
def test_stream_lost_mid_run_stops_the_head_and_exits_1(rig):
    r = rig("--stream-steps", "40")
    done = track(r, "--policy", "random", "--no-events", "--camera-timeout", "1")
    assert done.returncode == 1, done.stderr
    assert "stream lost" in done.stderr and "Traceback" not in done.stderr
    report = r.report()
    well_formed_and_stopped(report)
    assert report["stream_cut_at"] == 40


@pytest.mark.slow
def test_calibration_finds_the_head_and_its_profile_beats_none(rig, tmp_path):
    # a head unlike the simulator's: 4 x its speed, a dead band, late, and mounted so that it pans the other way
    head = ["--head-gain", "4", "--head-dead-band", "0.2", "--head-delay", "2", "--head-reversed-pan"]
    r = rig(*head, "--steps", "100000")
    prof_path = tmp_path / "head.json"
    done = subprocess.run([*EASE, "track", "calibrate", "--device", r.pty, "--camera", r.camera, "-o", str(prof_path),
                           "--axes", "pan,tilt"], capture_output=True, text=True, timeout=120, env=ENV)
    assert done.returncode == 0, done.stderr
    r.report()
    axes = json.loads(prof_path.read_text())["axes"]
    # truth: 4 x the simulator's 0.9 views/s, dead band 0.2, 2 steps + inertia late.  Measured idle and with both
    # cores busy (the rig's 25 steps/s slip on a loaded machine): gain 3.30-3.60, dead band 0.15-0.21
    for axis, sign in (("pan", -1), ("tilt", 1)):
        assert axes[axis]["gain"] == pytest.approx(3.6, rel=0.15), axes[axis]
        assert axes[axis]["dead_band"] == pytest.approx(0.2, abs=0.08), axes[axis]
        assert 0.04 <= axes[axis]["latency_s"] <= 0.4 and axes[axis]["sign"] == sign, axes[axis]
    reports = {}
    for name, extra in (("without", []), ("with", ["--profile", str(prof_path)])):
        r = rig(*head, "--seed", "10000", "--steps", "120")
        done = track(r, "--policy", "greedy", "--no-events", "--steps", "120", *extra)
        assert done.returncode == 0, done.stderr
        reports[name] = r.report()
    # without it every pan correction pushes the target further out: measured lost at step 29-30, AR -193 to -206
    # against 178-183 and in view throughout with it
    assert not reports["without"]["success"] and reports["with"]["success"], reports
    assert reports["with"]["reward"] > reports["without"]["reward"], reports
    assert reports["with"]["in_view"] >= 0.9, reports["with"]


def test_dry_run_logs_the_bytes_and_ends_on_a_stop(tmp_path):
    from ease_cli.synthetic import make_video

    video = tmp_path / "cam.mp4"
    make_video(video, scenes=(10, 10), size=(128, 96))
    done = subprocess.run([*EASE, "track", "--device", "/dev/ttyUSB7", "--dry-run", "--camera", str(video), "--policy", "random",
                           "--no-events"], capture_output=True, text=True, timeout=120, env=ENV)
    assert done.returncode == 0, done.stderr
    sent = [ln.split(": ", 1)[1] for ln in done.stderr.splitlines() if ln.startswith("dry run -> /dev/ttyUSB7")]
    assert sent[0] == "FF 01 00 00 00 00 01" and sent[-1] == "FF 01 00 00 00 00 01" and len(set(sent)) > 2, sent
    assert "camera: 20 frames" in done.stderr, done.stderr  # every frame of the file, at its own rate
    assert "ease: 20 steps (no events looked for); " in done.stderr, done.stderr  # one step per frame: none repeats the file's last one
    done = subprocess.run([*EASE, "track", "--device", "/dev/ttyUSB7", "--dry-run", "--camera", str(video), "--policy", "random",
                           "--no-events", "--protocol", "ascii"], capture_output=True, text=True, timeout=120, env=ENV)
    sent = [ln.split(": ", 1)[1] for ln in done.stderr.splitlines() if ln.startswith("dry run -> /dev/ttyUSB7")]
    assert done.returncode == 0 and sent[-1] == "S" and any(s.startswith("M ") for s in sent), sent  # a line protocol's text


@pytest.mark.slow
def test_head_unplugged_mid_run_is_one_clear_line_and_exit_1(rig):
    r = rig()
    proc = subprocess.Popen([*EASE, "track", "--device", r.pty, "--camera", r.camera, "--policy", "random", "--no-events",
                             "--camera-timeout", "3"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    wait_until_open(proc, r.pty)
    time.sleep(3.0)  # moving by now
    r.proc.kill()  # the port (and the stream) vanish, as when the USB adapter is pulled
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 1, err
    said = [ln for ln in err.splitlines() if not ln.startswith("warning: ")]
    assert len(said) == 1 and "Traceback" not in err, err  # one line: not a summary, then an error
    assert said[0].startswith("ease: error: lost the head") and "THE HEAD MAY STILL BE MOVING" in said[0], err
