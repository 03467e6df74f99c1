"""The device layer: protocol bytes, a head that is never left moving, profiles, the camera and the HIL rig."""

import errno
import json
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import pull_the_plug_after
from hypothesis import given, settings
from hypothesis import strategies as st

from ease_cli.errors import DeviceError
from ease_cli.track.devices import PROTOCOLS, STOP, Mapping, MemoryTransport, Move, PanTiltHead, Profile, ascii, from_action, pelco_d, visca
from ease_cli.track.devices.commands import quantize
from ease_cli.track.devices.profile import NOMINAL, AxisFit
from ease_cli.track.devices.transport import SerialTransport, explain_open_error

H = bytes.fromhex


# ---------------------------------------------------------------- golden bytes, written by hand from the protocol documents
def test_pelco_d_golden_frames():
    assert pelco_d.encode(STOP, 1) == H("FF 01 00 00 00 00 01")
    assert pelco_d.encode(Move(pan=-32 / 63), 1) == H("FF 01 00 04 20 00 25")  # pan left at 0x20
    assert pelco_d.encode(Move(pan=1, tilt=1), 2) == H("FF 02 00 0A 3F 3F 8A")  # right + up, full speed
    assert pelco_d.encode(Move(tilt=-0.5, zoom=1), 1) == H("FF 01 00 30 00 20 51")  # down at 0x20, zoom tele
    assert pelco_d.encode(Move(zoom=-1), 5) == H("FF 05 00 40 00 00 45")  # zoom wide


def test_visca_golden_messages():
    drive_stop, zoom_stop = H("81 01 06 01 01 01 03 03 FF"), H("81 01 04 07 00 FF")
    assert visca.encode(STOP, 1) == drive_stop + zoom_stop  # a stop stops pan, tilt and zoom
    assert visca.encode(Move(pan=1, tilt=1), 1)[:9] == H("81 01 06 01 18 14 02 01 FF")  # right, up, top speeds
    assert visca.encode(Move(pan=-0.5), 2)[:9] == H("82 01 06 01 0C 01 01 03 FF")  # left at 0x0C, tilt held
    assert visca.encode(Move(zoom=1), 1)[9:] == H("81 01 04 07 27 FF")  # tele at p = 7
    assert visca.encode(Move(zoom=-0.25), 1)[9:] == H("81 01 04 07 31 FF")  # wide at p = 1


def test_ascii_lines():
    assert ascii.encode(STOP) == b"S\n"
    assert ascii.encode(Move(1 / 3, -1, 0)) == b"M 33 -100 0\n"
    assert ascii.encode(Move(0.001, 0, 0)) == b"S\n"  # rounds to nothing: a stop, not "M 0 0 0"
    assert ascii.decode(b"M 40 -10 0\n") == (0, Move(0.4, -0.1, 0.0))


def test_actions_map_to_moves():
    assert from_action(0) == STOP
    assert from_action(2) == Move(pan=-1.0)  # pan left fast
    assert from_action(3) == Move(pan=1 / 3)  # pan right slow
    assert from_action(5) == Move(tilt=1 / 3)  # tilt up slow: + is up on the wire, down in the simulator
    assert from_action(8) == Move(tilt=-1.0)
    assert from_action(9) == Move(zoom=1.0) and from_action(10) == Move(zoom=-1.0)


# ---------------------------------------------------------------- decoders reject what a head would
@pytest.mark.parametrize("frame, why", [
    ("FE 01 00 00 00 00 01", "sync"),
    ("FF 01 00 04 20 00 26", "checksum"),
    ("FF 01 00 06 20 00 27", "opposite"),  # left and right at once
    ("FF 01 00 08 00 40 49", "speed"),  # tilt speed 0x40 > 0x3F
    ("FF 01 10 00 00 00 11", "reserved"),
    ("FF 00 00 00 00 00 00", "address"),
])
def test_pelco_d_rejects(frame, why):
    with pytest.raises(pelco_d.FrameError, match=why):
        pelco_d.decode(H(frame))


def test_pelco_d_stream_resynchronises_after_junk():
    good = pelco_d.encode(Move(pan=0.5), 1)
    out = pelco_d.Decoder().feed(b"\x13\x37" + H("FF 01 00 04 20 00 26") + good + good[:3])
    moves = [r for _, r, e in out if e is None]
    errors = [e for _, r, e in out if e is not None]
    assert moves == [(1, pelco_d.decode(good)[1])]
    assert len(errors) >= 3  # two junk bytes and the bad checksum
    d = pelco_d.Decoder()  # half a frame waits for its rest
    d.feed(good[:3])
    assert d.feed(good[3:]) == [(good, (1, Move(pan=quantize(0.5, 63) / 63)), None)]


@pytest.mark.parametrize("msg", ["81 01 06 01 00 01 02 03 FF", "81 01 06 01 19 01 02 03 FF", "81 01 06 01 01 01 04 03 FF",
                                 "81 01 04 07 45 FF", "81 09 04 47 FF", "90 01 04 07 00 FF"])
def test_visca_rejects(msg):
    with pytest.raises(visca.FrameError):
        visca.decode(H(msg))


@pytest.mark.parametrize("line", [b"M 10 20\n", b"M 101 0 0\n", b"X\n", b"M 1 2 3"])
def test_ascii_rejects(line):
    with pytest.raises(ascii.FrameError):
        ascii.decode(line)


rates = st.floats(-1, 1, allow_nan=False, allow_subnormal=False)  # the predictor flushes denormals process-wide


@settings(max_examples=300, deadline=None)
@given(rates, rates, rates, st.sampled_from(sorted(PROTOCOLS)))
def test_decode_of_encode_is_the_quantized_move(p, t, z, protocol):
    codec = PROTOCOLS[protocol]
    move = Move(p, t, z)
    want = Move(*(quantize(v, codec.TOP[a]) / codec.TOP[a] for v, a in zip(move.rates(), codec.TOP)))
    decoded = [r for _, r, e in codec.Decoder().feed(codec.encode(move, 1 if codec is not ascii else 0))]
    assert all(r is not None for r in decoded)
    assert decoded[-1][1] == want


# ---------------------------------------------------------------- the head is never left moving
def make_head(transport=None, **kw):
    kw.setdefault("watchdog_s", 5.0)
    return PanTiltHead(pelco_d, transport or MemoryTransport(), address=1, **kw)


STOP_BYTES = pelco_d.encode(STOP, 1)


def test_enter_stops_first_and_exception_leaves_a_stop():
    head = make_head()
    with pytest.raises(RuntimeError, match="boom"):
        with head:
            assert head.transport.writes == [STOP_BYTES]  # a known state before anything else
            head.move(Move(pan=1))
            time.sleep(0.1)
            raise RuntimeError("boom")
    writes = head.transport.writes
    assert pelco_d.encode(Move(pan=1), 1) in writes  # it did move ...
    assert writes[-1] == STOP_BYTES and not head.transport.is_open  # ... and the last word was a stop


def test_ctrl_c_inside_move_leaves_a_stop():
    head = make_head()
    with pytest.raises(KeyboardInterrupt):
        with head:
            head.move(Move(tilt=0.5))
            time.sleep(0.1)
            raise KeyboardInterrupt
    assert head.transport.writes[-1] == STOP_BYTES


def test_watchdog_stops_a_stalled_loop():
    head = make_head(watchdog_s=0.15)
    with head:
        head.move(Move(pan=0.5))
        time.sleep(0.5)  # the loop stalls
        assert head.transport.writes[-1] == STOP_BYTES and head.watchdog_stops == 1
        head.move(Move(pan=0.5))  # and it goes on when the loop does
        time.sleep(0.05)
        assert head.transport.writes[-1] == pelco_d.encode(Move(pan=0.5), 1)


def test_rate_limit_and_no_repeats():
    head = make_head(rate_hz=10, keepalive_s=10)
    with head:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 0.5:
            head.move(Move(pan=float(np.random.uniform(0.2, 1))))  # a new command every few microseconds
        n_moving = len(head.transport.writes) - 1
        head.move(Move(pan=0.3))
        time.sleep(0.15)
        before = len(head.transport.writes)
        for _ in range(50):
            head.move(Move(pan=0.3))  # the same command again and again
        time.sleep(0.3)
        repeats = len(head.transport.writes) - before
    assert 3 <= n_moving <= 7, n_moving  # 10 a second for 0.5 s, not thousands
    assert repeats == 0


def test_keepalive_repeats_for_heads_that_need_refreshing():
    head = make_head(keepalive_s=0.1, watchdog_s=10)
    with head:
        head.move(Move(pan=0.5))
        time.sleep(0.55)
    sent = head.transport.writes.count(pelco_d.encode(Move(pan=0.5), 1))
    assert 4 <= sent <= 7, sent


def test_stop_is_idempotent():
    head = make_head()
    with head:
        head.stop()
        head.stop()
    assert set(head.transport.writes) == {STOP_BYTES}


def test_unplugged_then_back_reconnects():
    t = MemoryTransport()
    head = make_head(t, reconnect_s=2.0, warn=lambda m: None)
    with head:
        t.fail_writes, t.fail_opens = 1, 2  # the adapter drops out; it takes three tries to open it again (~0.5 s)
        for _ in range(20):  # the loop goes on wanting the move while the head reconnects
            head.move(Move(pan=0.7))
            time.sleep(0.05)
    assert t.opened == 2  # opened again, on the third try
    move = pelco_d.encode(Move(pan=0.7), 1)
    # back, the head is stopped first, then gets the move still wanted; the failed write is not sent again
    assert t.writes[:3] == [STOP_BYTES, STOP_BYTES, move] and t.writes[-1] == STOP_BYTES, t.writes


def test_unplugged_for_good_raises_one_clear_error():
    t = MemoryTransport()
    head = make_head(t, reconnect_s=0.3)
    with pytest.raises(DeviceError, match="lost the head"):
        with head:
            t.fail_writes, t.fail_opens = -1, -1
            head.move(Move(pan=0.7))
            time.sleep(0.8)
            head.move(Move(pan=0.7))


def test_a_lost_head_is_not_called_stopped_and_is_not_reconnected_twice():
    t = MemoryTransport()
    warned = []
    head = make_head(t, reconnect_s=0.3, warn=warned.append)
    with pytest.raises(DeviceError, match="lost the head"):
        with head:
            assert head.stopped  # opening sent a stop
            t.fail_writes, t.fail_opens = -1, -1
            head.move(Move(pan=0.7))
            time.sleep(0.8)  # the sender fails, tries for 0.3 s, gives up
            head.move(Move(pan=0.7))
    assert not head.stopped  # what a run may say of it
    assert sum("trying to reconnect" in w for w in warned) == 1, warned  # the stop on the way out does not try again


@pytest.mark.skipif(__import__("os").name != "posix", reason="the advisory lock is POSIX's")
def test_a_port_another_run_holds_is_busy():
    import os
    import pty

    from ease_cli.track.devices.transport import SerialTransport

    master, slave = pty.openpty()
    try:
        first = SerialTransport(os.ttyname(slave), 2400)
        first.open()
        with pytest.raises(DeviceError, match="busy"):
            SerialTransport(os.ttyname(slave), 2400).open()
        first.close()
    finally:
        os.close(master)
        os.close(slave)


def test_the_ascii_protocol_repeats_a_held_move_within_its_sketchs_watchdog():
    from ease_cli.track.devices import open_head

    watchdog_ms = int(next(ln for ln in open(Path(__file__).resolve().parents[1] / "examples" / "pan_tilt_ascii" / "pan_tilt_ascii.ino")
                           if ln.startswith("const unsigned long WATCHDOG_MS")).split("=")[1].strip(" ;\n"))
    head = open_head("/dev/null", "ascii", dry_run=True, say=lambda m: None)
    assert head.keepalive_s < watchdog_ms / 1000 / 2  # twice inside it, so one late line does not stop the head
    assert open_head("/dev/null", "pelco-d", dry_run=True, say=lambda m: None).keepalive_s == 1.0


def test_soft_limit_holds_an_axis():
    warned = []
    head = make_head(limits={"pan": (-0.05, 0.05)}, warn=warned.append, rate_hz=50, keepalive_s=0.02)
    with head:
        for _ in range(30):
            head.move(Move(pan=1.0))  # 0.9 views/s nominal: the limit is reached in about 60 ms
            time.sleep(0.01)
        assert head.position["pan"] < 0.15
        head.move(Move(pan=-1.0))  # the other way is free
        time.sleep(0.05)
    assert any("soft limit" in w for w in warned)
    assert pelco_d.encode(Move(pan=-1.0), 1) in head.transport.writes


# ---------------------------------------------------------------- profiles and the mapping
def test_profile_maps_to_the_simulator_motion(tmp_path):
    fit = AxisFit(gain=2.0, dead_band=0.1)
    for rate in (0.2, 0.5, 0.9):
        assert fit.motion(fit.rate_for(fit.motion(rate))) == pytest.approx(fit.motion(rate))
    prof = Profile("pelco-d", {"pan": fit, "tilt": AxisFit(gain=0.2, sign=-1)})
    out = prof.apply(Move(1 / 3, 1 / 3, 1.0))
    assert out.pan == pytest.approx(0.1 + NOMINAL["pan"] / 3 / 2.0)  # slow pan: 0.3 view/s on a head twice as fast
    assert out.tilt == pytest.approx(-1.0)  # a reversed, slow head: full speed the other way (clipped)
    assert out.zoom == 1.0  # not calibrated: nominal
    prof.save(tmp_path / "p.json")
    back = Profile.load(tmp_path / "p.json")
    assert back.axes["pan"].gain == 2.0 and back.axes["tilt"].sign == -1
    (tmp_path / "bad.json").write_text(json.dumps({"version": 1, "protocol": "x", "axes": {"pan": {"gain": -1}}}))
    with pytest.raises(DeviceError, match="not a device profile"):
        Profile.load(tmp_path / "bad.json")
    (tmp_path / "nokey.json").write_text(json.dumps({"version": 1, "axes": {}}))
    with pytest.raises(DeviceError, match=r"not a device profile from `ease track calibrate` \(no 'protocol' key\)"):
        Profile.load(tmp_path / "nokey.json")
    assert Mapping(None, 0.5, invert_pan=True)(Move(1, 1, 1)) == Move(-0.5, 0.5, 0.5)


# ---------------------------------------------------------------- serial errors people meet
def test_serial_errors_say_what_to_do(tmp_path):
    with pytest.raises(DeviceError, match="no such serial device"):
        SerialTransport(str(tmp_path / "ttyUSB9"), 2400).open()
    assert "dialout" in explain_open_error("/dev/ttyUSB0", OSError(errno.EACCES, "Permission denied"))
    assert "busy" in explain_open_error("/dev/ttyUSB0", OSError(errno.EBUSY, "Device or resource busy"))


# ---------------------------------------------------------------- the HIL rig, in process, over a real pty and HTTP (conftest.rig)


@pytest.mark.parametrize("protocol", sorted(PROTOCOLS))
def test_rig_decodes_a_real_serial_line(rig, protocol):
    from ease_cli.track.devices import open_head
    from ease_cli.track.devices.camera import Camera

    srv, thread, result = rig(protocol, steps=40)
    with Camera(srv.url, timeout_s=3) as cam, open_head(srv.pty_path, protocol) as head:
        first = cam.read()
        for k in range(30):
            head.move(from_action(4 if k < 15 else 7))  # pan right fast, then tilt down slow
            frame = cam.read()
    thread.join(timeout=10)
    assert first.shape == (84, 84, 3) and frame.shape == (84, 84, 3)
    assert result["frames_bad"] == 0 and result["frames_ok"] >= 3
    assert result["last_is_stop"] and result["ended_by"] == "the controller closed the port"
    assert result["steps"] >= 25  # the world ran while the head moved it


def test_rig_rejects_bad_frames_and_other_addresses(rig):
    import os

    srv, thread, result = rig("pelco-d", steps=5)
    fd = os.open(srv.pty_path, os.O_RDWR | os.O_NOCTTY)
    os.write(fd, H("FF 01 00 04 20 00 26") + pelco_d.encode(Move(pan=1), 3) + STOP_BYTES)
    time.sleep(0.3)
    os.close(fd)
    thread.join(timeout=10)
    assert result["frames_bad"] >= 1 and result["frames_other_address"] == 1 and result["frames_ok"] == 1
    assert "checksum" in " ".join(b["why"] for b in result["bad"])


def test_a_rig_that_understood_no_frame_does_not_report_a_stop(rig):
    # a controller on another protocol (or address): the rig decodes nothing, and the head never heard a stop
    import os

    srv, thread, result = rig("pelco-d", steps=5)
    fd = os.open(srv.pty_path, os.O_RDWR | os.O_NOCTTY)
    os.write(fd, b"M 33 0 0\nS\n" + H("FF 02 00 00 00 00 02"))  # ascii lines, then a pelco-d stop for address 2
    time.sleep(0.3)
    os.close(fd)
    thread.join(timeout=10)
    assert result["frames_ok"] == 0 and (result["frames_bad"] or result["frames_other_address"])
    assert result["last_is_stop"] is False


def test_file_camera_plays_and_ends(tmp_path):
    from ease_cli.synthetic import make_video
    from ease_cli.track.devices.camera import Camera

    path = tmp_path / "c.mp4"
    make_video(path, scenes=(6, 6), size=(64, 48))
    with Camera(str(path), timeout_s=2) as cam:
        frames = []
        while (f := cam.read()) is not None:
            frames.append(f)
    assert 10 <= len(frames) <= 12 and frames[0].shape == (48, 64, 3)


def test_a_dead_stream_url_is_one_clear_error():
    from ease_cli.track.devices.camera import Camera

    with pytest.raises(DeviceError, match="camera"):
        Camera("http://127.0.0.1:9/stream.mjpg", timeout_s=1).open()


# ---------------------------------------------------------------- the live environment and the camera's counters
class FrameList:
    def __init__(self, frames):
        self.frames = list(frames)

    def read(self):
        return self.frames.pop(0) if self.frames else None


def test_live_env_views_the_centre_square_and_drives_the_head():
    from ease_cli.track.devices.live import LiveEnv, box_to_view

    frames = [np.full((120, 160, 3), k, np.uint8) for k in range(3)]
    frames[0][:, :20] = 255  # left of the centre square (columns 20..139): cropped away
    head = make_head()
    with head:
        env = LiveEnv(FrameList(frames), head, size=84)
        obs, info = env.reset()
        assert obs.shape == (84, 84, 3) and info == {} and obs.max() == 0
        obs, reward, terminated, truncated, _ = env.step(3)  # pan right slow
        time.sleep(0.1)
        assert head.transport.writes[-1] == pelco_d.encode(Move(pan=1 / 3), 1)
        env.step(np.array([0.0, 0.5, 0.0]))  # continuous: tilt + is down, as in the simulator
        time.sleep(0.1)
        assert head.transport.writes[-1] == pelco_d.encode(Move(tilt=-0.5), 1)
        with pytest.raises(EOFError):  # the source ended: there is no next frame to step to
            env.step(0)
    assert box_to_view((20, 0, 120, 120), (120, 160), 84) == (0.0, 0.0, 84.0, 84.0)


def test_camera_counts_dropped_frames_and_warns_once(tmp_path):
    from ease_cli.synthetic import make_video
    from ease_cli.track.devices.camera import Camera

    path = tmp_path / "fast.mp4"
    make_video(path, scenes=(20, 20), size=(64, 48), fps=50.0)
    warnings = []
    with Camera(str(path), timeout_s=2, warn=warnings.append) as cam:
        seen = 0
        while cam.read() is not None:
            seen += 1
            time.sleep(0.06)  # a loop slower than the camera
    st = cam.stats()
    assert st["frames"] == 40 and st["dropped"] >= 15 and seen + st["dropped"] == st["frames"], (seen, st)
    assert len([w for w in warnings if "dropped" in w]) == 1


def test_device_run_writes_keyframes_and_a_recording(tmp_path):
    from click.testing import CliRunner

    from ease_cli.cli import cli
    from ease_cli.synthetic import make_video

    video = tmp_path / "cam.mp4"
    make_video(video, scenes=(20, 20), size=(128, 96), fps=10.0)  # a camera at 10 fps, not the simulator's 25
    out, rec = tmp_path / "run", tmp_path / "run.mp4"
    res = CliRunner().invoke(cli, ["track", "--device", "/dev/ttyUSB7", "--dry-run", "--camera", str(video), "--policy", "random",
                                   "--encoder", "tiny", "--out", str(out), "--record", str(rec)])
    assert res.exit_code == 0, res.output
    boundaries = [json.loads(ln) for ln in res.stdout.splitlines() if ln.startswith("{")]
    assert all("boundary" in b for b in boundaries)
    assert (out / "index.html").is_file() and list((out / "keyframes").glob("*.jpg"))
    assert rec.is_file() and rec.stat().st_size > 1000
    # segments.csv as `ease segment` writes it, tiling every frame, timed at the camera's own rate
    import csv

    rows = list(csv.DictReader(open(out / "segments.csv")))
    last = int(rows[-1]["end_frame"])
    assert rows and int(rows[0]["start_frame"]) == 0 and last >= 39
    assert all(int(b["start_frame"]) == int(a["end_frame"]) + 1 for a, b in zip(rows, rows[1:]))
    assert float(rows[-1]["end_time"]) == pytest.approx(last / 10.0, abs=1e-3)
    for b in boundaries:
        assert b["time"] == pytest.approx(b["boundary"] / 10.0, abs=1e-3)


def test_a_box_outside_the_policys_square_is_refused_in_camera_pixels(tmp_path, caplog):
    from click.testing import CliRunner

    from ease_cli.cli import cli
    from ease_cli.cli.hardware import check_box
    from ease_cli.errors import EaseError
    from ease_cli.synthetic import make_video

    # a 160x96 frame: the policy sees x 32..128, y 0..96
    assert check_box((40, 10, 30, 40), (96, 160)) == (40, 10, 30, 40)
    with pytest.raises(EaseError, match=r"--box 2,10,20,40 is outside .* x 32..128, y 0..96 of the 160x96 camera frame"):
        check_box((2, 10, 20, 40), (96, 160))
    with caplog.at_level("WARNING", logger="ease"):
        check_box((20, 10, 30, 40), (96, 160))
    assert "partly outside" in caplog.text
    # a 1920x1080 camera: one of the 84 view pixels is 12.9 camera pixels; the overlap must cover one
    with pytest.raises(EaseError, match="is outside what the policy sees"):
        check_box((410, 100, 20, 40), (1080, 1920))  # 10 px inside the square (x 420..1500)
    check_box((400, 100, 40, 40), (1080, 1920))  # 20 px inside
    video = tmp_path / "cam.mp4"
    make_video(video, scenes=(10,), size=(160, 96), fps=10.0)
    res = CliRunner().invoke(cli, ["track", "--device", "/dev/ttyUSB7", "--dry-run", "--camera", str(video), "--policy", "mil",
                                   "--encoder", "tiny", "--box", "2,10,20,40", "--steps", "5"])
    assert res.exit_code == 2 and "--box 2,10,20,40 is outside what the policy sees" in res.output, res.output
    assert "Traceback" not in res.output


def test_an_address_for_the_ascii_protocol_is_ignored_with_a_warning(caplog):
    from ease_cli.track.devices import open_head

    with caplog.at_level("WARNING", logger="ease"):
        head = open_head("/dev/ttyUSB7", "ascii", address=5, dry_run=True, say=lambda m: None)
    assert head.address == 0 and "no address: --address 5 is ignored" in caplog.text
    caplog.clear()
    with caplog.at_level("WARNING", logger="ease"):
        open_head("/dev/ttyUSB7", "pelco-d", address=5, dry_run=True, say=lambda m: None)
    assert caplog.text == ""


def test_sim_serve_interrupted_prints_its_report_and_exits_130(tmp_path, monkeypatch):
    from click.testing import CliRunner

    import ease_cli.track.devices.server as server
    from ease_cli.cli import cli

    class Interrupted:  # the server's own loop catches Ctrl-C and reports it
        def __init__(self, *a, **kw):
            pass

        def start(self):
            pass

        def banner(self):
            return {"pty": "/dev/pts/9"}

        def run(self):
            return {"ended_by": "interrupted", "steps": 12}

    monkeypatch.setattr(server, "HilServer", Interrupted)
    report = tmp_path / "r.json"
    res = CliRunner().invoke(cli, ["sim", "serve", "Room", "--report", str(report)])
    assert res.exit_code == 130, res.output
    assert '"ended_by": "interrupted"' in res.stdout and '"ended_by": "interrupted"' in report.read_text()
    assert "ease: interrupted; the report above and in" in res.output
    from ease_cli.cli.common import TERMINATED

    class Terminated(Interrupted):  # a SIGTERM (common.sigterm_as_interrupt) stopped the server's loop
        interrupt = KeyboardInterrupt(TERMINATED)

    monkeypatch.setattr(server, "HilServer", Terminated)
    res = CliRunner().invoke(cli, ["sim", "serve", "Room"])
    assert res.exit_code == 130 and "ease: terminated; the report above covers the run so far" in res.output, res.output
    assert '"ended_by": "terminated"' in res.stdout  # the report tells a SIGTERM from a Ctrl-C too, as `ease track --device`


def test_sim_serve_on_a_taken_port_names_it(tmp_path):
    import socket

    from click.testing import CliRunner

    from ease_cli.cli import cli

    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen()
    try:
        port = taken.getsockname()[1]
        res = CliRunner().invoke(cli, ["sim", "serve", "Room", "--port", str(port)])
        assert res.exit_code == 2 and f"--port {port}: cannot serve the camera there" in res.output, res.output
    finally:
        taken.close()


# ---------------------------------------------------------------- what a run says at its end
def test_files_that_are_not_serial_ports_say_so(tmp_path):
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    for port, what in (("/dev/null", "a device that takes no serial settings"), (str(text), "a regular file"),
                       (str(tmp_path), "a folder")):
        with pytest.raises(DeviceError) as e:
            SerialTransport(port, 2400).open()
        message = str(e.value)
        assert message.startswith(f"{port}: ") and "not a serial port" in message and what in message, message
        assert "ioctl" not in message and "Errno" not in message and "/dev/ttyUSB0" in message  # in words, with what to check
    assert "not a serial port" in explain_open_error("/dev/x", OSError(errno.ENOTTY, "Inappropriate ioctl for device"))


def test_a_file_camera_runs_one_step_per_frame():
    from ease_cli.track.devices.live import LiveEnv
    from ease_cli.track.loop import run_loop
    from ease_cli.track.policies import make_policy

    frames = [np.full((96, 128, 3), 10 * k, np.uint8) for k in range(5)]
    with make_head() as head:
        steps = list(run_loop(LiveEnv(FrameList(frames), head, size=84), make_policy("random"), None, truth=False))
    assert [s.t for s in steps] == [0, 1, 2, 3, 4]  # five frames, five steps: none repeats the last frame
    assert [int(s.frame.image[0, 0, 0]) for s in steps] == [0, 10, 20, 30, 40]


def test_device_json_is_one_object_for_the_run_and_steps_never_exceed_frames(tmp_path, monkeypatch):
    from click.testing import CliRunner

    from ease_cli.cli import cli
    from ease_cli.synthetic import make_video

    video = tmp_path / "cam.mp4"
    make_video(video, scenes=(10, 10), size=(128, 96), fps=25.0)
    res = CliRunner().invoke(cli, ["track", "--device", "/dev/ttyUSB7", "--dry-run", "--camera", str(video), "--policy", "still",
                                   "--no-events", "--json"])
    assert res.exit_code == 0, res.output
    run = json.loads(res.stdout.strip().splitlines()[-1])
    # a file plays at its own rate, as a camera would, so a loaded machine may drop a frame: each is counted
    assert run["frames"] == 20 and run["steps"] == run["frames"] - run["dropped"] and run["dropped"] <= 2, run
    assert run["boundaries"] is None and run["ended_by"] == "the camera's end"
    assert run["head_stopped"] and not run["head_lost"] and run["dry_run"] and run["policy"] == "still"
    assert (f"ease: {run['steps']} steps (no events looked for); camera: 20 frames, {run['dropped']} dropped" in res.stderr), res.stderr


def test_calibration_stopped_by_ctrl_c_says_the_head_is_stopped_and_no_profile_was_written(rig, tmp_path, monkeypatch,
                                                                                         interrupt_on_call):
    from click.testing import CliRunner

    import ease_cli.track.devices.calibrate as calibration
    from ease_cli.cli import cli

    srv, thread, result = rig("pelco-d", steps=100_000)
    monkeypatch.setattr(calibration, "_read", interrupt_on_call(calibration._read, 14))  # Ctrl-C in the first move
    out = tmp_path / "head.json"
    res = CliRunner().invoke(cli, ["track", "calibrate", "--device", srv.pty_path, "--camera", srv.url, "-o", str(out),
                                   "--axes", "pan", "--rates", "1", "--move-seconds", "1"])
    thread.join(timeout=10)
    assert res.exit_code == 130, res.output
    lines = res.stderr.strip().splitlines()
    assert lines[-1] == (f"ease: interrupted; the head is stopped; no profile written to {out}: a partial calibration is "
                         "not a profile"), res.stderr
    assert not out.exists()
    assert result["last_is_stop"] and abs(result["last_move"][0]) == 0  # it had moved, and the rig saw the stop last


def test_a_rig_that_dies_mid_run_ends_it_with_one_line_naming_the_lost_head_first(rig, monkeypatch):
    from click.testing import CliRunner

    import ease_cli.track.devices as devices
    from ease_cli.cli import cli

    real_open_head = devices.open_head
    monkeypatch.setattr(devices, "open_head", lambda *a, **kw: real_open_head(*a, **kw, reconnect_s=0.5))  # give up soon
    srv, thread, result = rig("pelco-d", steps=100_000)

    pull_the_plug_after(srv, 10)  # once the run is under way, the rig goes away: the port and the stream with it
    res = CliRunner().invoke(cli, ["track", "--device", srv.pty_path, "--camera", srv.url, "--policy", "random", "--no-events",
                                   "--camera-timeout", "1"])
    assert res.exit_code == 1, res.output
    said = [ln for ln in res.stderr.splitlines() if not ln.startswith(("warning: ", "dry run"))]
    assert len(said) == 1, res.stderr  # one last line, not a summary and then an error
    line = said[0]
    assert line.startswith("ease: error: lost the head (") and "THE HEAD MAY STILL BE MOVING" in line, line
    assert " steps (no events looked for); " in line and "camera: " in line  # what the run did, on the same line (--no-events)


def test_the_rig_report_lists_the_first_bad_frames_as_the_docs_say(rig):
    import os
    import re

    from ease_cli.track.devices.server import BAD_KEPT

    srv, thread, result = rig("pelco-d", steps=5)
    fd = os.open(srv.pty_path, os.O_RDWR | os.O_NOCTTY)
    os.write(fd, H("FF 01 00 04 20 00 26") * (BAD_KEPT + 2) + STOP_BYTES)  # bad checksums, then one good frame
    time.sleep(0.3)
    os.close(fd)
    thread.join(timeout=10)
    assert result["frames_bad"] > BAD_KEPT and len(result["bad"]) == BAD_KEPT  # all counted (resyncing adds more), a few listed
    doc = " ".join((Path(__file__).parents[1] / "docs" / "hardware.md").read_text().split())
    assert re.search(rf"`bad` lists the first {BAD_KEPT}\b", doc) and "every rejected frame and why" not in doc
