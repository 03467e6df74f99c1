"""Defects found after the round of 2026-12-24: each test builds the case that showed it."""

import subprocess
import sys
import time

import numpy as np
import pytest


@pytest.mark.parametrize("level, expected", [("logging.WARNING", "warning: a worker's warning\n"), ("logging.ERROR", "")])
def test_a_batch_worker_words_its_warnings_as_the_cli_does(level, expected):
    # a spawned worker starts with no handler on the "ease" logger: Python's last-resort handler printed the bare message
    code = ("import logging; from ease_cli import batch; "
            f"batch._init_worker(1, None, {level}); logging.getLogger('ease').warning(\"a worker's warning\")")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stderr == expected


def test_render_counts_every_frame_it_writes(tmp_path):
    # the bar of `ease sim render --steps 100` ended at 99/99 under "100 frames": the first frame was not counted
    from ease_cli.track.recording import render_clip

    seen = []
    render_clip("ease/Room-L0-v0", 0, 6, tmp_path / "r.mp4", size=32, on_step=seen.append)
    assert seen == [0, 1, 2, 3, 4, 5]


@pytest.mark.parametrize("argv, said", [
    (["-q", "segment", "v.mp4"], "-q goes after the command's name: `ease segment -q ...` (see `ease segment --help`)"),
    (["--threads", "2", "track", "--sim", "Room"], "--threads goes after the command's name: `ease track --threads ...` (see `ease track --help`)"),
    (["--bogus", "segment"], "No such option '--bogus'. (see `"),  # any other option: click's words, as before
    (["sim", "-q", "render", "Room"], "-q goes after the command's name: `"),  # a group under the top one too
])
def test_an_every_command_option_before_the_command_says_where_it_goes(argv, said):
    # `ease -q segment v.mp4` said "No such option '-q'", though every command has -q
    from pathlib import Path

    ease = Path(sys.executable).with_name("ease")  # the installed command: its name is what the line says
    done = subprocess.run([str(ease), *argv], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert done.stderr.startswith(f"ease: error: {said}") and done.stderr.count("\n") == 1


def _feats(path, n=40):
    from test_train import _lite0_feats

    return _lite0_feats(path, n=n)


TRAIN_SMALL = ["--seq-len", "8", "--batch", "2", "--hidden", "4", "--lr", "0.01"]


def test_ctrl_c_as_the_training_bar_closes_still_finishes_the_run(tmp_path, monkeypatch):
    # a Ctrl-C after the last epoch, while the bar was closing, left no loss curve and said only "ease: interrupted";
    # --resume then found nothing to train and never drew it
    from contextlib import contextmanager

    from click.testing import CliRunner

    from ease_cli.cli import cli

    train_cli = sys.modules["ease_cli.cli.train"]  # the package's attribute of that name is the command

    real = train_cli.progress

    @contextmanager
    def closing_with_ctrl_c(description, total, enabled, completed=0):
        with real(description, total, enabled, completed) as advance:
            yield advance
        if description == "training":
            raise KeyboardInterrupt

    monkeypatch.setattr(train_cli, "progress", closing_with_ctrl_c)
    out = tmp_path / "p.pt"
    r = CliRunner().invoke(cli, ["train", _feats(tmp_path / "a.npy"), "-o", str(out), "--epochs", "2", *TRAIN_SMALL])
    assert r.exit_code == 130, r.output
    assert "predictor saved to" in r.output and "persistence" in r.output  # the summary and the verdict
    assert r.output.rstrip().endswith("ease: interrupted after training had ended; everything above was written")
    assert (tmp_path / "p.loss.png").is_file() and len((tmp_path / "p.loss.csv").read_text().splitlines()) == 3


def test_a_finished_run_without_its_curve_gets_it_on_resume(tmp_path):
    from test_train import _train

    a, out = _feats(tmp_path / "a.npy"), tmp_path / "p.pt"
    assert _train(a, "-o", out, "--epochs", "2", *TRAIN_SMALL).exit_code == 0
    (tmp_path / "p.loss.png").unlink()
    state = (tmp_path / "p.pt.state").read_bytes()
    r = _train(a, "-o", out, "--epochs", "2", "--resume", *TRAIN_SMALL)
    assert r.exit_code == 0 and "nothing to train" in r.output and "persistence" in r.output, r.output
    assert (tmp_path / "p.loss.png").is_file() and (tmp_path / "p.pt.state").read_bytes() == state


def test_ctrl_c_in_the_last_epoch_does_not_ask_for_a_resume(tmp_path):
    from ease_cli.core.train import TrainConfig, train_predictor

    def stop(epoch, *_):
        if epoch == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt, match=r"interrupted after the last epoch; .*p\.pt holds all 2$"):
        train_predictor([np.load(_feats(tmp_path / "a.npy"))], tmp_path / "p.pt",
                        TrainConfig(epochs=2, seq_len=8, batch=2, hidden=4, lr=0.01), on_epoch=stop, log=lambda m: None)


def _decode_order(n):
    """Display frames' numbers in the order a B-frame stream reports them after each grab (box.mp4's pattern:
    0, 3, 2, 4, 1, 7, 6, 8, 5, ...)."""
    out = [0]
    for g in range(0, n, 4):
        out += [g + 3, g + 2, g + 4, g + 1]
    return [k for k in out if k < n][:n]


def test_times_reported_in_decode_order_are_put_in_display_order(clip, monkeypatch):
    # box.mp4 (opencv-doc) reports each grab's time in decode order: frame 1 was timed 0.101 s and every later
    # frame two frames late, the last past the video's end
    import cv2

    from ease_cli.io import video

    path, truth = clip
    real = cv2.VideoCapture

    class DecodeOrder:
        def __init__(self, p):
            self.cap, self.k = real(p), -1
            self.order = _decode_order(truth.frames)

        def grab(self):
            ok = self.cap.grab()
            self.k += ok
            return ok

        def get(self, prop):
            if prop == cv2.CAP_PROP_POS_MSEC:
                return 1000.0 * self.order[self.k] / truth.fps
            return self.cap.get(prop)

        def __getattr__(self, name):
            return getattr(self.cap, name)

    monkeypatch.setattr(video.cv2, "VideoCapture", DecodeOrder)
    monkeypatch.setattr(video, "_PROBED", {})  # a probe made through the real decoder is not this fake one's
    assert video.reorder_depth(str(path)) == 3
    frames = list(video.VideoSource(str(path)))
    assert [f.index for f in frames] == list(range(truth.frames))
    assert [f.time for f in frames] == pytest.approx([k / truth.fps for k in range(truth.frames)], abs=1e-9)
    sampled = list(video.VideoSource(str(path), fps=5))  # sampling reads the times too: every 5th frame, as in order
    assert [f.index for f in sampled][:4] == [0, 5, 10, 15]


def test_times_in_order_are_read_without_delay(clip):
    from ease_cli.io import video

    path, _ = clip
    src = video.VideoSource(str(path))
    assert src.reorder == 0  # no frame is held back for a file whose times come in order


def test_a_sampled_encoding_moves_its_bar_through_every_frame_of_the_video(clip):
    # `ease features --fps 2` and `ease train --fps 2` ended their bars at 9/100: they counted samples, not frames
    from contextlib import contextmanager

    from ease_cli.io.features import load_training_features

    path, truth = clip
    seen = {}

    @contextmanager
    def bar(name, total):
        seen.update(claimed=total, n=0, total=None)

        def advance(n=1, **fields):
            seen["n"] += n
            seen["total"] = fields.get("total", seen["total"])
        yield advance

    (feats,) = load_training_features([str(path)], "tiny", None, 2.0, progress=bar)
    assert len(feats) < truth.frames // 5  # sampled
    assert seen["n"] == truth.frames and seen["total"] == truth.frames


def test_the_bar_ends_at_the_frames_decoded_when_the_container_claimed_more():
    from types import SimpleNamespace

    from ease_cli.io.video import FrameProgress

    calls = []
    bar = FrameProgress(lambda n=1, **fields: calls.append((n, fields)))
    for index in (0, 5, 10, 454):
        bar.to(index)
    bar.done(SimpleNamespace(total_frames=455))  # box.mp4: 456 claimed, 455 decoded
    assert sum(n for n, _ in calls) == 455 and calls[-1] == (0, {"total": 455})


# ---------------------------------------------------------------- the serial head (a trial on a pseudo-terminal head)
def _head(transport, **kw):
    from ease_cli.track.devices import PanTiltHead, pelco_d

    kw.setdefault("watchdog_s", 5.0)
    return PanTiltHead(pelco_d, transport, address=1, **kw)


def test_a_port_that_opens_again_but_takes_no_write_is_a_lost_head():
    # a line that stalls: the port reopened, "reconnected" was said, the next write timed out and the run ended with
    # exit 2 ("THE HEAD MAY STILL BE MOVING") instead of the lost head's exit 1
    from ease_cli.errors import DeviceLost
    from ease_cli.track.devices import MemoryTransport, Move

    t, warned = MemoryTransport(), []
    head = _head(t, reconnect_s=0.3, warn=warned.append)
    with pytest.raises(DeviceLost, match="lost the head"):
        with head:
            t.fail_writes = -1  # every write fails; opening still works
            head.move(Move(pan=0.7))
            time.sleep(0.8)
            head.move(Move(pan=0.7))
    assert not any("reconnected" in w for w in warned), warned


def test_a_reconnect_stops_the_head_before_it_sends_the_move_again():
    from ease_cli.track.devices import MemoryTransport, Move, pelco_d

    t = MemoryTransport()
    head = _head(t, reconnect_s=2.0, keepalive_s=10.0, warn=lambda m: None)
    with head:
        t.fail_writes = 3  # the move's write fails, and the stops of two reopenings; the third takes its stop
        head.move(Move(pan=0.7))
        time.sleep(1.0)
    move, stop = pelco_d.encode(Move(pan=0.7), 1), pelco_d.encode(Move(), 1)
    assert t.opened == 4 and t.writes == [stop, stop, move, stop]  # opening, reconnected, the move wanted still, exit


def test_a_flush_that_fails_in_termios_is_a_device_error():
    # an adapter that went away: pyserial's flush (tcdrain) raises termios.error, which is no OSError
    termios = pytest.importorskip("termios")
    from ease_cli.errors import DeviceError
    from ease_cli.track.devices.transport import SerialTransport

    class Gone:
        in_waiting = 0

        def write(self, data):
            return len(data)

        def flush(self):
            raise termios.error(5, "Input/output error")

    t = SerialTransport("/dev/ttyUSB0", 2400)
    t.ser = Gone()
    with pytest.raises(DeviceError, match=r"^/dev/ttyUSB0: Input/output error$"):
        t.write(b"\xff")


def test_the_watchdog_stop_does_not_wait_for_the_command_rate():
    # --command-rate 1 --watchdog 0.1: the stop went out ~0.5 s after the loop stalled, held back by the rate limit
    from ease_cli.track.devices import MemoryTransport, Move, pelco_d

    t = MemoryTransport()
    stamps = []
    real_write = t.write
    t.write = lambda data: (real_write(data), stamps.append((time.monotonic(), bytes(data))))
    head = _head(t, rate_hz=1.0, watchdog_s=0.1, keepalive_s=10.0)
    with head:
        time.sleep(1.1)  # past the rate limit of the opening stop
        head.move(Move(pan=0.5))  # sent at once
        time.sleep(0.05)
        head.move(Move(pan=-0.5))  # held back by the rate limit (1 a second) ... then the loop stalls
        stalled = time.monotonic()
        time.sleep(0.6)
        stop = pelco_d.encode(Move(), 1)
        first_stop = next(ts for ts, data in stamps if data == stop and ts > stalled)
    assert first_stop - stalled < 0.3, first_stop - stalled
    assert head.watchdog_stops == 1


@pytest.mark.parametrize("scale", [1.0, 0.5, 0.4, 0.1])
def test_pelco_d_zoom_stays_on_at_any_speed_scale(scale):
    from ease_cli.track.devices import Mapping, Move, pelco_d

    m = Mapping(speed_scale=scale)
    assert pelco_d.encode(m(Move(zoom=1)))[3] == pelco_d.TELE and pelco_d.encode(m(Move(zoom=-1)))[3] == pelco_d.WIDE


@pytest.fixture
def cam_file(tmp_path):
    from ease_cli.synthetic import make_video

    path = tmp_path / "cam.mp4"
    make_video(path, scenes=(12, 12), size=(128, 96), fps=25.0, seed=3)
    return path


DRY = ["track", "--device", "/dev/ttyUSB7", "--dry-run", "--no-events", "--encoder", "tiny", "--json"]


def test_an_address_the_protocol_cannot_carry_is_refused_with_no_run_object(cam_file):
    from click.testing import CliRunner

    from ease_cli.cli import cli

    res = CliRunner().invoke(cli, [*DRY, "--camera", str(cam_file), "--policy", "still", "--protocol", "visca", "--address", "9"])
    assert res.exit_code == 2 and res.stdout == "", res.output
    assert res.stderr.strip().splitlines() == ["ease: error: visca addresses are 1..7, not 9"], res.stderr


def test_ctrl_c_while_the_policy_loads_still_prints_the_run_object(cam_file, monkeypatch):
    import json

    from click.testing import CliRunner

    from ease_cli.cli import cli

    def slow_load(*a, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(sys.modules["ease_cli.cli.track"], "build_policy", slow_load)
    res = CliRunner().invoke(cli, [*DRY, "--camera", str(cam_file), "--policy", "still"])
    assert res.exit_code == 130, res.output
    run = json.loads(res.stdout.strip().splitlines()[-1])
    assert run["ended_by"] == "interrupted" and run["policy"] == "still" and run["steps"] == 0 and run["commands"] == 0


def test_ctrl_c_between_encoding_and_training_names_the_encodings_kept(cam_file, tmp_path, monkeypatch):
    # a Ctrl-C once both inputs were encoded, before training began, said only "ease: interrupted"
    from click.testing import CliRunner

    import ease_cli.core.train as core_train
    from ease_cli.cli import cli

    def not_yet(*a, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(core_train, "train_predictor", not_yet)
    out = tmp_path / "p.pt"
    res = CliRunner().invoke(cli, ["train", str(cam_file), "-o", str(out), "--encoder", "tiny", *TRAIN_SMALL])
    assert res.exit_code == 130, res.output
    assert res.stderr.strip().splitlines()[-1] == (f"ease: interrupted before training began; the 1 video encoded so far is kept in "
                                                   f"{out}.encoded, and the same command goes on from there"), res.stderr


def test_ctrl_c_while_encoding_says_what_was_kept(cam_file, tmp_path, monkeypatch):
    from click.testing import CliRunner

    import ease_cli.io.features as features
    from ease_cli.cli import cli

    def interrupted(*a, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(features, "load_training_features", interrupted)
    res = CliRunner().invoke(cli, ["train", str(cam_file), "-o", str(tmp_path / "p.pt"), "--encoder", "tiny", *TRAIN_SMALL])
    assert res.exit_code == 130
    assert res.stderr.strip().splitlines()[-1] == "ease: interrupted while encoding the inputs, before training began; nothing was kept"


def test_ffmpeg_cut_times_lie_between_the_frames_at_29_97_fps():
    # at 30000/1001 fps the start time 23.7905 (frame 713's 23.790457, rounded for the CSV) was written 23.791: past the
    # frame, so ffmpeg's segment muxer (first frame at or after the time) would start the part one frame late
    from ease_cli.io.exports import ffmpeg_cuts

    fps = 30000 / 1001
    cuts = (520, 637, 713)
    bounds = [0, *cuts, 887]
    segs = [{"start_frame": a, "end_frame": b - 1, "start_time": round(a / fps, 4), "end_time": round((b - 1) / fps, 4)}
            for a, b in zip(bounds, bounds[1:])]
    times = [float(t) for t in ffmpeg_cuts({"segments": segs}, "ntsc.mp4").split(",")]
    assert all((k - 1) / fps < t < k / fps for t, k in zip(times, cuts)), times


def test_training_features_load_without_a_progress_callback(clip):
    from ease_cli.io.features import load_training_features

    path, truth = clip
    (feats,) = load_training_features([str(path)], "tiny")  # the default: no bar (it raised TypeError on total=)
    assert len(feats) == truth.frames


def test_ctrl_c_in_the_last_epochs_report_still_finishes_the_run(tmp_path, monkeypatch):
    from contextlib import contextmanager

    from click.testing import CliRunner

    from ease_cli.cli import cli

    train_cli = sys.modules["ease_cli.cli.train"]
    real = train_cli.progress

    @contextmanager
    def ctrl_c_at_epoch_2(description, total, enabled, completed=0):
        with real(description, total, enabled, completed) as advance:
            def stop_at_2(n=1, **fields):
                if "epoch 2:" in fields.get("rate", ""):
                    raise KeyboardInterrupt
                advance(n, **fields)
            yield stop_at_2

    monkeypatch.setattr(train_cli, "progress", ctrl_c_at_epoch_2)
    out = tmp_path / "p.pt"
    r = CliRunner().invoke(cli, ["train", _feats(tmp_path / "a.npy"), "-o", str(out), "--epochs", "2", *TRAIN_SMALL])
    assert r.exit_code == 130, r.output
    assert "predictor saved to" in r.output and "persistence" in r.output
    assert r.output.rstrip().endswith("ease: interrupted after training had ended; everything above was written")
    assert (tmp_path / "p.loss.png").is_file() and not (tmp_path / "p.pt.encoded").exists()


def test_ctrl_c_while_the_exit_stop_waits_for_a_reconnect_still_leaves_a_stop():
    # the sender reconnects holding the write lock; a Ctrl-C while __exit__'s stop waited for it cut the stop out, and
    # the reconnect then sent the old move again: the head was left moving
    import os
    import signal
    import threading

    from ease_cli.track.devices import MemoryTransport, Move, pelco_d

    t = MemoryTransport()
    head = _head(t, reconnect_s=3.0, keepalive_s=10.0, warn=lambda m: None)
    timer = threading.Timer(0.35, lambda: os.kill(os.getpid(), signal.SIGINT))
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)  # Ctrl-C as a plain Python process takes it
    try:
        with pytest.raises(KeyboardInterrupt):
            with head:
                t.fail_writes, t.fail_opens = 1, 3  # the move's write fails; the port opens again on the 4th try (~0.75 s)
                head.move(Move(pan=0.7))
                time.sleep(0.1)
                timer.start()  # comes while the stop on the way out waits for the reconnect
            time.sleep(1.0)  # should the stop not wait, the signal still lands in here
    finally:
        timer.join()
        signal.signal(signal.SIGINT, previous)
    stop = pelco_d.encode(Move(), 1)
    assert t.writes[-1] == stop and pelco_d.encode(Move(pan=0.7), 1) not in t.writes[1:], t.writes


def test_the_options_every_command_has_are_the_ones_named_there():
    from ease_cli.cli import cli
    from ease_cli.cli.common import EVERY_COMMAND_OPTIONS

    for cmd in (cli.commands["segment"], cli.commands["sim"].commands["render"], cli.commands["track"]):
        names = {o for p in cmd.params for o in p.opts}
        assert set(EVERY_COMMAND_OPTIONS) <= names, cmd.name


def test_two_cuts_just_over_min_gap_apart_both_stand(tmp_path):
    # at 25 fps the default --min-gap 0.3 s was rounded to 8 frames and judged "8 or fewer apart": of two cuts 8 frames
    # (0.32 s) apart one was lost; 7 frames (0.28 s) apart are within it
    import json

    from click.testing import CliRunner

    from ease_cli.cli import cli
    from ease_cli.synthetic import make_video

    found = {}
    for shot in (8, 7):
        path = tmp_path / f"short{shot}.mp4"
        make_video(path, scenes=(40, shot, 40), size=(160, 120), fps=25.0, seed=5)
        res = CliRunner().invoke(cli, ["segment", str(path), "--level", "coarse", "--json", "--encoder", "tiny", "-q"])
        assert res.exit_code == 0, res.output
        found[shot] = [e["frame"] for e in json.loads(res.stdout)["events"] if e["kind"] == "cut"]
    assert found[8] == [40, 48]
    assert len(found[7]) == 1 and found[7][0] in (40, 47)


def test_frames_apart_is_the_fewest_frames_that_span_the_gap():
    from ease_cli.core.pipeline import frames_apart

    assert [frames_apart(0.3, r) for r in (25.0, 30.0, 30000 / 1001, 10.0, 5.0)] == [8, 9, 9, 3, 2]
    assert frames_apart(0.0, 25.0) == 1 and frames_apart(float("inf"), 25.0) == 10**9
