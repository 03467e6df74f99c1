"""`ease track --device` (dry run, a video file as the camera): what an interrupt keeps, the recording's rate,
the camera's errors, -q and the run's JSON object."""

import csv
import json
import signal
import time

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from ease_cli.cli import cli
from ease_cli.synthetic import make_video

DEVICE = ["track", "--device", "/dev/ttyUSB7", "--dry-run"]


@pytest.fixture(scope="module")
def camera_file(tmp_path_factory):
    """Four shots of 12 frames at 25 fps: the tiny encoder finds the three cuts (12, 24, 36)."""
    path = tmp_path_factory.mktemp("cam") / "cam.mp4"
    make_video(path, scenes=(12, 12, 12, 12), size=(128, 96), fps=25.0, seed=3)
    return path


def run_device(out, camera, *extra):
    res = CliRunner().invoke(cli, [*DEVICE, "--camera", str(camera), "--policy", "still", "--encoder", "tiny", "--out", str(out),
                                   "--json", *extra])
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("{")]
    run = json.loads(lines[-1]) if lines and "policy" in lines[-1] else None
    rows = list(csv.DictReader(open(out / "segments.csv"))) if (out / "segments.csv").is_file() else []
    return res, run, rows


def assert_everything_kept(out, run, rows):
    """As `ease segment` interrupted: N boundaries, N + 1 segments tiling every step seen, every keyframe, a whole index.html."""
    assert run is not None and run["steps"] > 0
    assert len(rows) == len(run["boundaries"]) + 1, (rows, run["boundaries"])
    assert [int(r["start_frame"]) for r in rows[1:]] == run["boundaries"]
    assert int(rows[0]["start_frame"]) == 0 and int(rows[-1]["end_frame"]) == run["steps"] - 1
    assert all(int(b["start_frame"]) == int(a["end_frame"]) + 1 for a, b in zip(rows, rows[1:]))
    assert len(list((out / "keyframes").glob("*.jpg"))) == len(rows)
    page = (out / "index.html").read_text()
    assert page.rstrip().endswith("</html>") and all(f"segment {r['segment']}:" in page for r in rows)


def test_sigterm_while_a_segment_is_written_keeps_every_segment_and_a_whole_index(camera_file, tmp_path, monkeypatch,
                                                                                   sigterm_guard, signals_called_not_raised):
    from ease_cli.io.outputs import SummaryWriter

    add = SummaryWriter.add
    calls = {"n": 0}

    def add_while_signalled(self, seg):
        calls["n"] += 1
        signal.raise_signal(signal.SIGTERM)  # arrives while this segment's row, keyframe and index.html are written ...
        if calls["n"] == 1:
            signal.raise_signal(signal.SIGTERM)  # ... twice, as `timeout` (the child, then its group) sends it
        add(self, seg)

    monkeypatch.setattr(SummaryWriter, "add", add_while_signalled)
    out = tmp_path / "run"
    res, run, rows = run_device(out, camera_file)
    assert res.exit_code == 130, res.output
    assert run["ended_by"] == "terminated" and run["steps"] < 48 and run["head_stopped"], run  # stopped part-way
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith("ease: terminated; ") and f"kept the segments so far ({len(rows)})" in last, res.stderr
    assert_everything_kept(out, run, rows)


def test_sigterm_while_a_boundary_is_printed_keeps_the_segment_it_closes(camera_file, tmp_path, monkeypatch, sigterm_guard,
                                                                         signals_called_not_raised):
    # signal.raise_signal calls the installed handler here (conftest): a real signal in the pytest process has crashed it
    import ease_cli.cli.hardware as hardware

    class SignallingJson:  # hardware's json, whose boundary line is printed as SIGTERM comes
        @staticmethod
        def dumps(obj, **kw):
            if "boundary" in obj:
                signal.raise_signal(signal.SIGTERM)
            return json.dumps(obj, **kw)

    monkeypatch.setattr(hardware, "json", SignallingJson)
    out = tmp_path / "run"
    res, run, rows = run_device(out, camera_file)
    assert res.exit_code == 130 and run["ended_by"] == "terminated", res.output
    assert_everything_kept(out, run, rows)


def test_a_run_to_the_cameras_end_still_keeps_everything(camera_file, tmp_path):
    out = tmp_path / "run"
    res, run, rows = run_device(out, camera_file, "-q")
    assert res.exit_code == 0 and run["ended_by"] == "the camera's end" and run["steps"] == 48, res.output
    assert_everything_kept(out, run, rows)


@pytest.mark.parametrize("fps", [10.0, 29.97])
def test_the_recording_plays_at_the_cameras_rate(tmp_path, fps):
    video = tmp_path / "cam.mp4"
    make_video(video, scenes=(6,), size=(128, 96), fps=fps)
    rec = tmp_path / "rec.mp4"
    res = CliRunner().invoke(cli, [*DEVICE, "--camera", str(video), "--policy", "still", "--no-events", "--record", str(rec), "-q"])
    assert res.exit_code == 0, res.output
    cap = cv2.VideoCapture(str(rec))
    assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(fps, abs=0.01) and cap.get(cv2.CAP_PROP_FRAME_COUNT) == 6
    cap.release()


class SteadyCapture:
    """A live camera that gives a frame every ``1 / rate`` s and reports ``reported`` frames/s (0: none)."""

    def __init__(self, rate, reported=0.0):
        self.period, self.reported, self.open = 1.0 / rate, reported, True

    def isOpened(self):
        return self.open

    def get(self, prop):
        return self.reported if prop == cv2.CAP_PROP_FPS else 0.0

    def read(self):
        time.sleep(self.period)
        return True, np.zeros((48, 64, 3), np.uint8)

    def release(self):
        self.open = False


def test_a_live_camera_that_reports_no_rate_is_measured(monkeypatch):
    from ease_cli.track.devices.camera import Camera

    monkeypatch.setattr(Camera, "_capture", lambda self, explain=True: SteadyCapture(rate=8.0))
    with Camera("rtsp://cam.local/live", timeout_s=3) as cam:
        assert cam.fps_from == "measured" and cam.fps == pytest.approx(8.0, rel=0.25), cam.fps
        assert cam.stats()["frames"] == 1 and cam.stats()["dropped"] == 0  # the frames it was measured on are not the run's
        assert cam.read() is not None
    monkeypatch.setattr(Camera, "_capture", lambda self, explain=True: SteadyCapture(rate=50.0, reported=30.0))
    with Camera("rtsp://cam.local/live", timeout_s=3) as cam:
        assert (cam.fps, cam.fps_from) == (30.0, "reported")


def _video_error(path) -> str:
    from ease_cli.io.video import VideoError, VideoSource

    with pytest.raises(VideoError) as e:
        VideoSource(path)
    return str(e.value)


@pytest.mark.parametrize("case", ["empty", "text", "folder"])
def test_a_camera_file_that_is_no_video_is_named_as_ease_segment_names_it(tmp_path, case):
    camera = tmp_path / {"empty": "empty.mp4", "text": "fake.mp4", "folder": "clips"}[case]
    if case == "folder":
        camera.mkdir()
    else:
        camera.write_bytes(b"" if case == "empty" else b"not a video\n")
    res = CliRunner().invoke(cli, [*DEVICE, "--camera", str(camera), "--steps", "50", "--json"])
    assert res.exit_code == 2 and "Traceback" not in res.output, res.output
    said = _video_error(str(camera))  # `ease segment`'s words: "file is empty", "not a video file", "is a folder"
    assert res.stderr.strip().splitlines() == [f"ease: error: camera {said}"], res.stderr  # before the head: no dry-run line
    run = json.loads(res.stdout.strip().splitlines()[-1])  # --json: the run's object, also when it could not start
    assert run["ended_by"] == "error" and run["error"] == f"camera {said}" and run["steps"] == 0 and run["commands"] == 0


def test_a_camera_index_with_no_camera_is_named_as_ease_segment_names_it():
    index = "63"  # no machine has 64 cameras
    res = CliRunner().invoke(cli, [*DEVICE, "--camera", index, "--steps", "50", "--json"])
    assert res.exit_code == 2, res.output
    said = _video_error(index)
    assert "no camera at index 63" in said and f"ease: error: {said}" in res.stderr.splitlines(), res.stderr
    run = json.loads(res.stdout.strip().splitlines()[-1])
    assert run["ended_by"] == "error" and run["error"] == said and run["head_stopped"]  # the head had its stop


def test_a_stream_nobody_serves_says_so_and_the_json_object_still_comes():
    res = CliRunner().invoke(cli, [*DEVICE, "--camera", "rtsp://127.0.0.1:9/live", "--camera-timeout", "1", "--json"])
    assert res.exit_code == 2, res.output
    assert "ease: error: camera rtsp://127.0.0.1:9/live: 127.0.0.1:9 refused the connection" in res.stderr, res.stderr
    run = json.loads(res.stdout.strip().splitlines()[-1])
    assert run["ended_by"] == "error" and "refused the connection" in run["error"]


def test_a_head_that_cannot_be_opened_still_gives_the_json_object(camera_file):
    res = CliRunner().invoke(cli, ["track", "--device", "/dev/ttyNOSUCH9", "--camera", str(camera_file), "--policy", "still",
                                   "--no-events", "--json"])
    assert res.exit_code == 2 and "no such serial device" in res.stderr, res.output
    run = json.loads(res.stdout.strip().splitlines()[-1])
    assert run["ended_by"] == "error" and "no such serial device" in run["error"] and run["commands"] == 0


def test_quiet_leaves_out_the_dry_run_status_line_but_not_the_bytes(camera_file):
    args = [*DEVICE, "--camera", str(camera_file), "--policy", "still", "--no-events", "--steps", "3"]
    loud, quiet = CliRunner().invoke(cli, args), CliRunner().invoke(cli, [*args, "-q"])
    assert loud.exit_code == quiet.exit_code == 0, (loud.output, quiet.output)
    status = "dry run: /dev/ttyUSB7 is not opened; the bytes it would get follow"
    assert status in loud.stderr and status not in quiet.stderr, quiet.stderr
    stop = "dry run -> /dev/ttyUSB7: FF 01 00 00 00 00 01"  # the bytes are the dry run's output: kept
    assert quiet.stderr.splitlines() and all(ln == stop for ln in quiet.stderr.splitlines()), quiet.stderr
