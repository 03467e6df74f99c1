"""Defects found in the round after 2026-12-24's: each test builds the case that showed it."""

import os
import signal
import sys
import time
import types

import pytest


def test_a_stop_while_torch_imports_waits_for_the_import(monkeypatch):
    # a Ctrl-C 0.9 s into `ease segment` landed in torch's C++ start-up (torch._C._c10d_init calls back into
    # Python): the KeyboardInterrupt could not cross the C++ frames and the process aborted, exit 134
    from ease_cli.cli import common

    fake = types.ModuleType("ease_fake_native")
    fake.__spec__ = types.SimpleNamespace(_initializing=True)
    monkeypatch.setitem(sys.modules, "ease_fake_native", fake)
    monkeypatch.setattr(common, "NATIVE_IMPORTS", ("ease_fake_native",))
    monkeypatch.setitem(common._stops, "raised_at", None)
    old = signal.signal(signal.SIGINT, common._stop_signal)
    try:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.3)  # the handler has run (signals reach Python between bytecodes): no stop yet
        fake.__spec__._initializing = False  # the import ends
        started = time.monotonic()
        with pytest.raises(KeyboardInterrupt):
            time.sleep(5)  # the stop is a signal again: it wakes a wait, not only the next bytecode after it
        assert time.monotonic() - started < 2
    finally:
        signal.signal(signal.SIGINT, old)


def test_a_stop_with_no_import_under_way_stops_at_once(monkeypatch):
    from ease_cli.cli import common

    monkeypatch.setattr(common, "NATIVE_IMPORTS", ("ease_fake_native_absent",))
    monkeypatch.setitem(common._stops, "raised_at", None)
    with pytest.raises(KeyboardInterrupt):
        common._stop_signal(signal.SIGINT, None)


def test_train_refused_after_encoding_says_what_it_kept_and_a_run_with_other_settings_reads_it(tmp_path, monkeypatch):
    # `ease train` of a 3-frame clip was refused (inputs shorter than --seq-len) after encoding it, and left
    # its encodings folder behind without a word
    from click.testing import CliRunner

    from ease_cli.cli import cli
    from ease_cli.io import video as video_io
    from ease_cli.synthetic import make_still_video

    video = tmp_path / "short.mp4"
    make_still_video(video, frames=3, size=(64, 64))
    out = tmp_path / "p.pt"
    r = CliRunner().invoke(cli, ["train", str(video), "-o", str(out), "--encoder", "tiny", "--epochs", "1"])
    assert r.exit_code == 2
    encoded = tmp_path / "p.pt.encoded"
    assert f"kept in {encoded}" in r.output and "other settings" in r.output
    assert len(list(encoded.iterdir())) == 1

    opened = []
    real = video_io.VideoSource
    monkeypatch.setattr(video_io, "VideoSource", lambda *a, **k: opened.append(a) or real(*a, **k))
    r = CliRunner().invoke(cli, ["train", str(video), "-o", str(out), "--encoder", "tiny", "--epochs", "1", "--seq-len", "2",
                                 "--batch", "1"])
    assert r.exit_code == 0, r.output
    assert opened == []  # the second run read the kept encodings: it never decoded the video
    assert out.is_file() and not encoded.exists()  # the run completed: its encodings go


@pytest.fixture(scope="module")
def paused(tmp_path_factory):
    """The same 100 frames (cuts at 25, 50, 75; 25 fps) twice: evenly timed, and with a 10 s pause in the recording
    after frame 49 -- whose container then claims 7.16 fps on average."""
    from ease_cli.synthetic import make_video, retime_mp4

    d = tmp_path_factory.mktemp("paused")
    make_video(d / "even.mp4", scenes=(25, 25, 25, 25), size=(96, 72))
    apart = [0.04] * 100
    apart[49] = 10.0
    retime_mp4(d / "even.mp4", d / "gap.mp4", apart)
    return d


def _segment_json(path, *args):
    import json

    from click.testing import CliRunner

    from ease_cli.cli import cli

    r = CliRunner().invoke(cli, ["segment", str(path), "--encoder", "tiny", "--json", *args])
    assert r.exit_code == 0, r.output
    return json.loads(r.stdout[r.stdout.index("{"):]), r


def test_a_pause_in_the_recording_counts_frames_at_the_rate_they_come(paused):
    # one 10 s pause: the container's average (7.16 fps) turned --min-gap 1.0 into 8 frames (0.32 s at the frames'
    # 25 fps), and the run gave 20 segments where the evenly timed copy gives 4
    even, _ = _segment_json(paused / "even.mp4", "--min-gap", "1.0")
    gap, r = _segment_json(paused / "gap.mp4", "--min-gap", "1.0")
    assert gap["fps"] == pytest.approx(25.0)
    assert "the container says 7.163 fps, its frames come 40 ms apart: counted at 25 fps" in r.stderr
    assert gap["boundaries"] == even["boundaries"]
    times = {e["frame"]: e["time"] for e in gap["events"]}
    assert times[50] == pytest.approx(11.96, abs=1e-3)  # each frame keeps its own time
    assert len(gap["segments"]) == len(even["segments"])


def test_a_runs_own_boundaries_score_perfect_on_a_paused_recording(paused, tmp_path):
    # truth made from the run's own start frames scored F1 0.28 (frames were put in seconds at the average rate)
    import csv

    from click.testing import CliRunner

    from ease_cli.cli import cli

    run = tmp_path / "run.csv"
    r = CliRunner().invoke(cli, ["segment", str(paused / "gap.mp4"), "--encoder", "tiny", "-o", str(run), "--min-gap", "1.0"])
    assert r.exit_code == 0, r.output
    rows = list(csv.DictReader(run.open()))
    assert len(rows) >= 3
    (tmp_path / "frames.csv").write_text("video,frame\n" + "".join(f"gap.mp4,{x['start_frame']}\n" for x in rows[1:]))
    (tmp_path / "times.csv").write_text("video,time\n" + "".join(f"gap.mp4,{x['start_time']}\n" for x in rows[1:]))
    (tmp_path / "segs.csv").write_text("video,start_time,end_time,label\n" + "".join(
        f"gap.mp4,{x['start_time']},{x['end_time']},{i}\n" for i, x in enumerate(rows)))
    for truth in ("frames", "times", "segs"):
        import json

        r = CliRunner().invoke(cli, ["score", str(run), "--gt", str(tmp_path / f"{truth}.csv"), "--json"])
        assert r.exit_code == 0, r.output
        rep = json.loads(r.stdout[r.stdout.index("{"):])
        assert rep["strict"]["micro"]["f1"] == 1.0 and rep["relaxed"]["micro"]["f1"] == 1.0, truth
        if truth == "segs":
            assert rep["segments"]["mof"] == 1.0 and rep["segments"]["iou"] == 1.0


def test_an_edl_of_a_paused_recording_places_cuts_at_their_times(paused, tmp_path):
    # the EDL counted frames: the cut at frame 50 (11.96 s) was at 00:00:02:00 at 25 fps
    from click.testing import CliRunner

    from ease_cli.cli import cli

    r = CliRunner().invoke(cli, ["segment", str(paused / "gap.mp4"), "--encoder", "tiny", "-o", str(tmp_path / "r.csv"),
                                 "--min-gap", "1.0", "--export", "edl,otio", "--export-dir", str(tmp_path)])
    assert r.exit_code == 0, r.output
    edl = (tmp_path / "gap.edl").read_text()
    assert "00:00:11:24 00:00:12:24" in edl  # frame 50 at 11.96 s: 11 s and 24 frames
    assert "00:00:01:00 00:00:02:00" in edl  # before the pause, frames and times agree
    from ease_cli.io.exports import timeline_frames

    even = {"fps": 25.0, "segments": [{"start_frame": 0, "end_frame": 24, "start_time": 0.0, "end_time": 0.96},
                                      {"start_frame": 25, "end_frame": 49, "start_time": 1.0, "end_time": 1.96}]}
    assert timeline_frames(even) == [(0, 25), (25, 50)]  # an evenly timed file: its frame numbers, as before


def test_plot_truth_in_seconds_lands_on_the_frames_of_those_times(paused, tmp_path, monkeypatch):
    from click.testing import CliRunner

    from ease_cli.cli import cli
    from ease_cli.io import outputs

    drawn = []
    real = outputs.plot_curve
    monkeypatch.setattr(outputs, "plot_curve", lambda *a, **k: drawn.append(k.get("truth")) or real(*a, **k))
    (tmp_path / "gt.csv").write_text("video,time\ngap.mp4,1.0\ngap.mp4,11.96\ngap.mp4,12.96\n")
    r = CliRunner().invoke(cli, ["segment", str(paused / "gap.mp4"), "--encoder", "tiny", "-o", str(tmp_path / "r.csv"),
                                 "--plot", str(tmp_path / "p.png"), "--gt", str(tmp_path / "gt.csv")])
    assert r.exit_code == 0, r.output
    assert drawn == [[25, 50, 75]]
    assert "past the video's end" not in r.output


def test_a_run_from_init_takes_the_network_settings_of_the_file_it_starts_from(tmp_path, monkeypatch):
    # the documented `ease track train --policy HYBRID --init EASE` was refused: "trained with other follow" (the shipped
    # ease has the "follow" choice, a new run's default has not)
    import torch
    from click.testing import CliRunner

    from ease_cli.cli import cli

    monkeypatch.chdir(tmp_path)
    base = ["track", "train", "--sim", "Room", "--encoder", "tiny", "--steps", "8", "--set", "num_envs=1",
            "--set", "align_steps=4", "--set", "batch=2", "--set", "seq_len=2", "--set", "burn_in=0"]
    r = CliRunner().invoke(cli, [*base, "-o", "a.pt", "--set", "follow=true", "--set", "hidden=32"])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(cli, [*base, "-o", "b.pt", "--policy", "HYBRID", "--init", "a.pt"])
    assert r.exit_code == 0, r.output
    cfg = torch.load(tmp_path / "b.pt", weights_only=True)["config"]
    assert cfg["follow"] is True and cfg["hidden"] == 32 and cfg["init"] == "a.pt"


def test_eval_of_policies_on_different_encoders_says_they_disagree(tmp_path, monkeypatch):
    # each file's hint sent the user to the other's: "p.pt: ... run it with --encoder tiny", then with it, "the shipped
    # ease policy: ... run it with --encoder lite0"
    from click.testing import CliRunner

    from ease_cli.cli import cli

    monkeypatch.chdir(tmp_path)
    r = CliRunner().invoke(cli, ["track", "train", "--sim", "Room", "--encoder", "tiny", "--steps", "8", "-o", "p.pt",
                                 "--set", "num_envs=1", "--set", "align_steps=4", "--set", "batch=2", "--set", "seq_len=2",
                                 "--set", "burn_in=0", "--set", "hidden=8"])
    assert r.exit_code == 0, r.output
    for extra in ([], ["--encoder", "tiny"], ["--encoder", "lite0"]):
        r = CliRunner().invoke(cli, ["track", "eval", "--policy", "p.pt,ease", "--envs", "Room", "--episodes", "1", "--steps", "2",
                                     "--no-events", *extra])
        assert r.exit_code == 2, (extra, r.output)
        assert "trained on different encoders (" in r.output and "p.pt on tiny" in r.output and "ease on lite0" in r.output


def test_encoders_freed_in_the_order_they_were_made_leave_a_ctrl_c_working():
    # each OpenVINO Core gave the main thread an alternate signal stack and, freed, put back the one it had found: two
    # encoders freed first-made-first left that stack unmapped, and the next Ctrl-C was a segmentation fault (exit 139;
    # the suite's in-process Ctrl-C tests crashed after tests that had built encoders)
    import subprocess

    pytest.importorskip("openvino")
    code = ("import gc, signal, time, numpy as np\n"
            "from ease_cli.core.encoder import Encoder\n"
            "a = Encoder('lite0', None, 'auto'); b = Encoder('lite0', None, 'auto')\n"
            "assert a.runtime == b.runtime == 'openvino', a.runtime\n"
            "a([np.zeros((64, 64, 3), np.uint8)]); b([np.zeros((64, 64, 3), np.uint8)])\n"
            "del a; gc.collect(); del b; gc.collect()\n"
            "got = []\n"
            "signal.signal(signal.SIGINT, lambda s, f: got.append(s))\n"
            "signal.raise_signal(signal.SIGINT); time.sleep(0.1)\n"
            "print('handled' if got else 'not handled')\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, (done.returncode, done.stderr[-2000:])
    assert done.stdout.strip() == "handled"


@pytest.mark.parametrize("spec, said", [("nope.mp4", "camera nope.mp4: no such file"),
                                        ("clips/nope", "camera clips/nope: no such file"),
                                        ("webcam", "camera 'webcam': not a camera index, /dev/video*, stream URL or existing file")])
def test_a_missing_camera_file_is_named_as_ease_segment_names_it(spec, said, tmp_path, monkeypatch):
    from ease_cli.errors import DeviceError
    from ease_cli.track.devices.camera import Camera

    monkeypatch.chdir(tmp_path)
    with pytest.raises(DeviceError) as e:
        Camera(spec)
    assert str(e.value) == said


@pytest.mark.parametrize("argv, said", [
    (["track", "--sim", "City-L2", "train", "-o", "new.pt", "--steps", "8"],
     "--sim goes after the command's name: `ease track train --sim ...` (see `ease track train --help`)"),
    (["track", "-q", "eval", "--policy", "still", "--envs", "Room"],
     "-q goes after the command's name: `ease track eval -q ...` (see `ease track eval --help`)"),
    (["track", "--json", "train", "-o", "zz.pt"],
     "--json is an option of `ease track` itself, not of `ease track train` (see `ease track train --help`)"),
    (["-q", "sim", "list"], "-q goes after the command's name: `ease sim list -q ...` (see `ease sim list --help`)"),
    (["--threads", "1", "sim", "list"], "--threads goes after the command's name: `ease sim list --threads ...`"),
])
def test_options_before_a_subcommand_are_refused_saying_where_they_go(argv, said, tmp_path):
    # `ease track --sim City-L2 train` trained on Room-L4 and `ease track -q eval` printed its table: the group's options
    # were dropped without a word; `ease -q sim list` sent the user to `ease sim -q`, which is refused too
    import subprocess
    from pathlib import Path

    ease = Path(sys.executable).with_name("ease")
    done = subprocess.run([str(ease), *argv], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert done.stderr.startswith(f"ease: error: {said}") and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert not list(tmp_path.iterdir())  # nothing trained, nothing written


def test_quiet_help_names_json_only_where_the_command_has_it():
    from click.testing import CliRunner

    from ease_cli.cli import cli

    def quiet_help(*path):
        out = CliRunner().invoke(cli, [*path, "--help"], terminal_width=200).output
        return " ".join(out.split())

    assert "(output asked for, as --json, still prints)" in quiet_help("segment")
    for path in (("split",), ("train",), ("demo",), ("sim", "list")):
        text = quiet_help(*path)
        assert "--json" not in text and "the files asked for are still written" in text, path


def test_the_decode_thread_leaves_ctrl_c_to_the_main_thread():
    # a SIGTERM the kernel handed to the decode thread could cut a read of the decoder short: `ease segment vtest.avi`
    # said "container claims 795 frames, 358 decoded" before "terminated"
    import signal

    import numpy as np

    from ease_cli.core.pipeline import encode_batches
    from ease_cli.io.video import Frame

    masks = []

    class Enc:
        compiled = None

        def prepare(self, images):
            masks.append(signal.pthread_sigmask(signal.SIG_BLOCK, []))
            return images

        def encode(self, x):
            return [np.zeros(1) for _ in x]

    frames = [Frame(i, i / 25, np.zeros((4, 4, 3), np.uint8)) for i in range(8)]
    assert sum(len(b) for b, _ in encode_batches(Enc(), frames, 4)) == 8
    assert masks and all({signal.SIGINT, signal.SIGTERM} <= m for m in masks)
    assert signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, [])  # the main thread still takes it


def test_the_rate_of_millisecond_timestamps_is_their_mean_spacing():
    # a 180 fps mkv, evenly timed, stores times to the millisecond (5 and 6 ms apart): their median said 167 fps, and the
    # file was warned of and counted at that
    import numpy as np

    from ease_cli.io.video import stamped_rate

    assert stamped_rate(np.round(np.arange(48) * 1000 / 180)) == pytest.approx(180, rel=0.002)
    paused = list(np.arange(30) * 40.0) + list(30 * 40.0 + 10_000 + np.arange(18) * 40.0)
    assert stamped_rate(paused) == pytest.approx(25.0)


@pytest.mark.parametrize("argv, said", [
    (["track", "--out", "runs", "train", "-o", "p.pt"], "--out is an option of `ease track` itself, not of `ease track train`"),
    (["track", "--steps", "300", "train", "-o", "p.pt"],
     "--steps is an option of `ease track` itself, not of `ease track train`, whose own --steps means another thing"),
])
def test_a_group_option_that_means_another_thing_below_is_not_sent_there(argv, said, tmp_path):
    # `ease track --out runs train -o p.pt` said "-o goes after the command's name" (train's -o is the policy file)
    import subprocess
    from pathlib import Path

    ease = Path(sys.executable).with_name("ease")
    done = subprocess.run([str(ease), *argv], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == 2 and done.stderr.startswith(f"ease: error: {said}"), done.stderr


def test_a_camera_file_plays_at_the_rate_ease_segment_counts(paused):
    # `ease track --camera gap.mp4` warned "counted at 25 fps" and played at the container's 7.16
    from ease_cli.track.devices.camera import Camera

    cam = Camera(str(paused / "gap.mp4")).open()
    try:
        assert cam.fps == pytest.approx(25.0) and cam.fps_from == "file"
    finally:
        cam.close()


def test_a_generator_that_refills_one_buffer_segments_as_separate_frames(paused):
    # a camera driver's cap.read(buf) gave [8, 16, 28, 40, 61, 80, 100] for [40, 60, 80, 100]: frames wait in batches,
    # read on a thread of their own, and were not copied
    import cv2

    from ease_cli import api

    def refilled():
        cap, buf = cv2.VideoCapture(str(paused / "even.mp4")), None
        while True:
            ok, buf = cap.read(buf)
            if not ok:
                return
            yield buf

    from ease_cli.io.video import VideoSource

    frames = [f.image.copy() for f in VideoSource(str(paused / "even.mp4"))]
    a = api.segment(refilled(), encoder="tiny").to_json()
    b = api.segment(frames, encoder="tiny").to_json()
    assert a["boundaries"] == b["boundaries"] and a["segments"] == b["segments"]


@pytest.mark.parametrize("kw, said", [
    (dict(fps=5), "fps=5 samples a video by its stream time"),
    (dict(rate=0), "rate 0: the frames' rate"),
    (dict(batch=2.5), "batch 2.5: must be a whole number"),
    (dict(lr="0.1"), "lr '0.1': must be a number"),
    (dict(adapt="no"), "adapt 'no': must be True or False"),
    (dict(precision="fp8"), "precision 'fp8': choose"),
    (dict(action_threshold=-1), "action_threshold -1"),
])
def test_api_options_that_cannot_work_are_one_value_error(kw, said):
    # fps= on frames was ignored yet set the detectors for 5 fps (other boundaries); batch=2.5 turned streaming off;
    # lr="0.1" and adapt="no" failed in torch's words, rate=0 as a ZeroDivisionError
    import numpy as np

    from ease_cli import api

    frames = [np.zeros((32, 32, 3), np.uint8)] * 4
    with pytest.raises(ValueError, match=said.replace("(", r"\(").replace("?", r"\?")):
        api.segment(frames, encoder="tiny", **kw)


def test_a_zero_size_frame_is_named_not_an_opencv_error():
    import numpy as np

    from ease_cli import api
    from ease_cli.io.video import VideoError

    with pytest.raises(VideoError, match=r"frame 0: expected an H x W x 3 uint8 BGR array, got uint8 \(0, 0, 3\)"):
        api.segment([np.zeros((0, 0, 3), np.uint8)] * 3, encoder="tiny")


def test_an_old_feature_index_of_a_paused_recording_reads_the_frames_rate(paused, tmp_path):
    # an index that names no rates (row, frame, time: written before it did) took the average over its span, 7.1 fps
    import csv

    from click.testing import CliRunner

    from ease_cli.cli import cli

    npy = tmp_path / "g.npy"
    r = CliRunner().invoke(cli, ["features", str(paused / "gap.mp4"), "--encoder", "tiny", "-o", str(npy)])
    assert r.exit_code == 0, r.output
    index = tmp_path / "g.frames.csv"
    rows = list(csv.DictReader(index.open()))
    with index.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["row", "frame", "time"])
        w.writeheader()
        w.writerows({k: row[k] for k in ("row", "frame", "time")} for row in rows)
    old, _ = _segment_json(npy, "--min-gap", "1.0")
    even, _ = _segment_json(paused / "even.mp4", "--min-gap", "1.0")
    assert old["fps"] == pytest.approx(25.0) and old["boundaries"] == even["boundaries"]


def test_the_otio_of_a_paused_recording_holds_the_pause_as_the_edl_does(paused, tmp_path):
    # the EDL left the pause as a hole in its record times, the OTIO put its clips back to back: two timelines
    otio = pytest.importorskip("opentimelineio")
    from click.testing import CliRunner

    from ease_cli.cli import cli

    r = CliRunner().invoke(cli, ["segment", str(paused / "gap.mp4"), "--encoder", "tiny", "-o", str(tmp_path / "r.csv"),
                                 "--min-gap", "1.0", "--export", "otio", "--export-dir", str(tmp_path)])
    assert r.exit_code == 0, r.output
    track = otio.adapters.read_from_file(str(tmp_path / "gap.otio")).tracks[0]
    kinds = [type(c).__name__ for c in track]
    assert kinds == ["Clip", "Clip", "Gap", "Clip", "Clip"], kinds
    starts = [track.range_of_child_at_index(i).start_time.value for i in range(len(track))]
    assert starts == [0, 25, 50, 299, 324]  # frame 50 at 11.96 s: 299 frames at 25 fps, as the EDL's 00:00:11:24
