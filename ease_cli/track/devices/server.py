"""The hardware-in-the-loop rig: the simulator posing as a camera on a pan/tilt head.

``ease sim serve ENV --protocol pelco-d`` opens a pseudo-terminal that speaks the protocol
as a head would -- every byte decoded (sync, address, checksum, command bits, speeds), bad
frames rejected and counted (the first ``BAD_KEPT`` listed with why) -- and moves the simulated
camera accordingly; it serves the camera's view as MJPEG over HTTP on 127.0.0.1.  ``ease track --device PTY --camera URL``
then runs exactly as on real hardware.

The simulated head can be made unlike the simulator's own (``SimHead``: a gain on its
speed, a dead band, a delay in steps, a reversed pan), which is what calibration has to find out.  The
world waits for its first command and its first viewer, runs ``steps`` steps in real time
at ``fps``, then holds still; the rig ends when the controller closes the port (or after
``linger_s``, or when no controller came within ``wait_s``, or on SIGTERM / Ctrl-C) and reports what it saw as one
JSON object.
"""

from __future__ import annotations

import errno
import math
import os
import threading
import time
import tty
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import cv2
import gymnasium as gym

from ...errors import DeviceError
from ..env import LOST_LIMIT
from . import codec_for
from .commands import STOP, Move

STREAM_PATH = "/stream.mjpg"
BAD_KEPT = 10  # rejected frames the report lists, each with why (frames_bad counts them all)


@dataclass
class SimHead:
    """How the simulated head answers a command rate r: it moves at gain x (|r| - dead_band) of the
    simulator's top speed (nothing below the dead band), ``delay`` steps after the command arrives;
    ``reversed_pan``: it pans against the command (a head mounted upside down, swapped motor wires)."""

    gain: float = 1.0
    dead_band: float = 0.0
    delay: int = 0
    reversed_pan: bool = False

    def action(self, move: Move) -> list[float]:
        """The simulator's continuous action (pan, tilt down, zoom) the head's motors make of ``move``."""
        pan, tilt, zoom = (math.copysign(self.gain * max(0.0, abs(r) - self.dead_band), r) for r in move.rates())
        return [-pan if self.reversed_pan else pan, -tilt, zoom]


@dataclass
class Report:
    """What the rig saw: the episode's tracking score and every frame on the line."""

    env: str
    protocol: str
    seed: int
    steps: int = 0  # world steps run
    reward: float = 0.0  # AR over those steps
    in_view: int = 0  # steps with the target in view
    lost_at: int | None = None  # the step the simulator's rule (out of view > 10 steps) would have ended it
    frames_ok: int = 0
    frames_bad: int = 0
    frames_other_address: int = 0
    bad: list = field(default_factory=list)  # the first BAD_KEPT rejected frames and why
    last_frame: str = ""  # hex of the last well-formed frame
    last_move: tuple = (0.0, 0.0, 0.0)  # the motion it left the head in (at rest until a frame was understood: no stop heard)
    trailing_bytes: int = 0  # bytes after the last complete frame
    stream_cut_at: int | None = None
    ended_by: str = ""

    def record(self) -> dict:
        n = max(self.steps, 1)
        return {"env": self.env, "protocol": self.protocol, "seed": self.seed, "steps": self.steps, "reward": round(self.reward, 3),
                "in_view": round(self.in_view / n, 4), "success": self.steps > 0 and self.lost_at is None,
                "lost_at": self.lost_at, "frames_ok": self.frames_ok, "frames_bad": self.frames_bad,
                "frames_other_address": self.frames_other_address, "bad": self.bad, "last_frame": self.last_frame,
                "last_move": list(self.last_move), "last_is_stop": self.frames_ok > 0 and Move(*self.last_move) == STOP and self.trailing_bytes == 0,
                "trailing_bytes": self.trailing_bytes, "stream_cut_at": self.stream_cut_at, "ended_by": self.ended_by}


class _Frames:
    """The newest JPEG, for every viewer; ``None`` once the stream is cut."""

    def __init__(self):
        self.cond = threading.Condition()
        self.jpeg, self.seq, self.cut, self.viewers, self.closing = b"", 0, False, 0, False

    def publish(self, jpeg: bytes) -> None:
        with self.cond:
            self.jpeg, self.seq = jpeg, self.seq + 1
            self.cond.notify_all()


def _handler(frames: _Frames):
    class MJPEG(BaseHTTPRequestHandler):
        def log_message(self, *a):
            pass

        def do_GET(self):
            if self.path.split("?")[0] != STREAM_PATH or frames.cut:
                self.send_error(404)
                return
            self.send_response(200)
            self.send_header("Content-Type", "multipart/x-mixed-replace; boundary=frame")
            self.send_header("Cache-Control", "no-cache")
            self.end_headers()
            seen = 0
            with frames.cond:
                frames.viewers += 1
            try:
                while True:
                    with frames.cond:
                        frames.cond.wait_for(lambda s=seen: frames.seq > s or frames.cut or frames.closing, timeout=1.0)
                        if frames.cut or frames.closing:
                            return
                        if frames.seq == seen:
                            continue
                        jpeg, seen = frames.jpeg, frames.seq
                    self.wfile.write(b"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: %d\r\n\r\n" % len(jpeg) + jpeg + b"\r\n")
            except (BrokenPipeError, ConnectionResetError):
                pass
            finally:
                with frames.cond:
                    frames.viewers -= 1

    return MJPEG


class HilServer:
    def __init__(self, env_id: str, protocol: str = "pelco-d", *, seed: int = 10_000, fps: float = 25.0, size: int = 84,
                 steps: int = 500, head: SimHead | None = None, address: int | None = None, port: int = 0,
                 stream_steps: int | None = None, linger_s: float = 10.0, wait_s: float = 0.0, quality: int = 92):
        self.env_id, self.protocol, self.codec = env_id, protocol, codec_for(protocol)
        self.seed, self.fps, self.size, self.steps = seed, float(fps), int(size), int(steps)
        self.head = head or SimHead()
        self.address = (0 if protocol == "ascii" else 1) if address is None else address
        self.port, self.stream_steps, self.linger_s, self.quality = port, stream_steps, linger_s, quality
        self.wait_s = wait_s  # how long to wait for a controller's first bytes (0: for ever)
        self.report = Report(env_id, protocol, seed)
        self.frames = _Frames()
        self.stopping = threading.Event()
        self.pty_path = self.url = ""
        self.initial_box = None  # the target's box in the first view (x, y, w, h): what a tracker baseline starts from
        self.interrupt: KeyboardInterrupt | None = None  # what stopped run(), when a Ctrl-C or SIGTERM did

    # ------------------------------------------------------------------ set up
    def start(self) -> HilServer:
        self.env = gym.make(self.env_id, size=self.size, continuous=True, disable_env_checker=True).unwrapped
        self.env.rate_limit = max(1.0, self.head.gain)
        self.obs, info = self.env.reset(seed=self.seed)
        x0, y0, x1, y1 = info["target_box"]
        self.initial_box = (round(x0, 1), round(y0, 1), round(x1 - x0, 1), round(y1 - y0, 1))
        self.master, slave = os.openpty()
        tty.setraw(slave)  # bytes pass unchanged, no echo
        self.pty_path = os.ttyname(slave)
        os.close(slave)  # the controller opens it by path; a read then fails with EIO once it closes it again
        os.set_blocking(self.master, False)
        try:
            self.http = ThreadingHTTPServer(("127.0.0.1", self.port), _handler(self.frames))
        except OSError as e:  # a taken --port, most often
            raise DeviceError(f"--port {self.port}: cannot serve the camera there ({e.strerror or e}); "
                              "choose another, or 0 for any free one") from None
        self.http.daemon_threads = True
        self.url = f"http://127.0.0.1:{self.http.server_address[1]}{STREAM_PATH}"
        threading.Thread(target=self.http.serve_forever, name="mjpeg", daemon=True).start()
        self._publish()
        return self

    def _publish(self) -> None:
        ok, buf = cv2.imencode(".jpg", self.obs[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, self.quality])
        self.frames.publish(buf.tobytes())

    # ------------------------------------------------------------------ the line
    def _read_line(self) -> tuple[bytes, bool]:
        """(bytes waiting on the pty, whether the controller has the port open)."""
        data = b""
        while True:
            try:
                chunk = os.read(self.master, 4096)
            except BlockingIOError:
                return data, True
            except OSError as e:
                if e.errno == errno.EIO:  # nobody has the port open
                    return data, False
                raise
            if not chunk:
                return data, False
            data += chunk

    def _decode(self, data: bytes, decoder) -> None:
        r = self.report
        for frame, result, error in decoder.feed(data):
            if error is not None:
                r.frames_bad += 1
                if len(r.bad) < BAD_KEPT:
                    r.bad.append({"bytes": frame.hex(" ").upper(), "why": error})
                continue
            address, move = result
            if self.protocol != "ascii" and address != self.address and not (self.protocol == "visca" and address == 8):
                r.frames_other_address += 1  # another head's frame: ignored, as on a shared RS-485 bus
                continue
            r.frames_ok += 1
            r.last_frame = frame.hex(" ").upper()
            self.move = move
            r.last_move = move.rates()
            if self.protocol == "visca" and self._has_client:
                try:
                    os.write(self.master, self.codec.ack(self.address))
                except OSError:
                    pass
        r.trailing_bytes = len(decoder.buf)

    # ------------------------------------------------------------------ the run
    def run(self) -> dict:
        r, env, head = self.report, self.env, self.head
        decoder = self.codec.Decoder()
        self.move = STOP
        pending = [STOP] * head.delay  # the commands in flight inside the head
        had_client = self._has_client = False
        started, idle_since, lost = False, None, 0
        period = 1.0 / self.fps
        next_tick = waiting_since = time.monotonic()
        try:
            while not self.stopping.is_set():
                data, self._has_client = self._read_line()
                had_client |= self._has_client or bool(data)
                if data:
                    self._decode(data, decoder)
                if had_client and not self._has_client:
                    r.ended_by = "the controller closed the port"
                    break
                if not had_client and self.wait_s and time.monotonic() - waiting_since > self.wait_s:
                    r.ended_by = f"no controller within {self.wait_s:g} s"  # a script's controller failed to start
                    break
                if not started and r.frames_ok and self.frames.viewers:
                    started = True
                if started and r.steps < self.steps:
                    pending.append(self.move)
                    applied = pending.pop(0)
                    self.obs, reward, _, _, info = env.step(head.action(applied))
                    r.steps += 1
                    r.reward += float(reward)
                    r.in_view += bool(info["target_in_view"])
                    lost = 0 if info["target_in_view"] else lost + 1
                    if lost > LOST_LIMIT and r.lost_at is None:
                        r.lost_at = r.steps
                    if self.stream_steps is not None and r.steps >= self.stream_steps and not self.frames.cut:
                        with self.frames.cond:
                            self.frames.cut = True
                            self.frames.cond.notify_all()
                        r.stream_cut_at = r.steps
                elif started:
                    idle_since = idle_since or time.monotonic()
                    if time.monotonic() - idle_since > self.linger_s:
                        r.ended_by = f"no close within {self.linger_s:g} s of the episode's end"
                        break
                if not self.frames.cut:
                    self._publish()
                next_tick += period
                time.sleep(max(0.0, next_tick - time.monotonic()))
                if next_tick < time.monotonic() - 1.0:
                    next_tick = time.monotonic()  # fell far behind: do not race to catch up
            else:
                r.ended_by = r.ended_by or "stopped"
        except KeyboardInterrupt as e:
            r.ended_by = "interrupted"
            self.interrupt = e  # Ctrl-C or SIGTERM: the caller's last line says which
        finally:
            data, _ = self._read_line()  # the very last bytes (the controller's final stop)
            if data:
                self._decode(data, decoder)
            self.close()
        return r.record()

    def close(self) -> None:
        try:  # the port first, as a pulled plug takes it: the stream's shutdown may take half a second more
            os.close(self.master)
        except OSError:
            pass
        with self.frames.cond:
            self.frames.closing = True
            self.frames.cond.notify_all()
        self.http.shutdown()
        self.http.server_close()
        self.env.close()

    def banner(self) -> dict:
        return {"pty": self.pty_path, "camera": self.url, "protocol": self.protocol, "address": self.address,
                "env": self.env_id, "seed": self.seed, "box": list(self.initial_box), "size": self.size, "fps": self.fps}

