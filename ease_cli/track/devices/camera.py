"""A live camera through OpenCV: the newest frame, never a backlog.

``--camera 0 | /dev/video0 | rtsp://... | http://.../stream.mjpg | FILE``.  A reader thread
keeps only the newest frame, so a loop slower than the camera acts on what is in front of
it now; frames it never saw are counted as dropped, frames that came late (a gap of more
than 2.5x the usual interval) as late, and the first of each is warned about once.  A
stream that breaks is reopened; no frame for ``timeout_s`` raises ``DeviceLost``.  A FILE
plays at its own frame rate, as a camera would, and its end ends the run.

``fps``: a file's own rate, as `ease segment` counts it (io.video.VideoSource: the spacing of its frames where the
container's average says otherwise, 25 when it names none); a live camera's
reported rate, else the rate its first frames come at, else 25 (``fps_from`` says which).
A camera index and a file are opened as `ease segment` opens them (io.video.VideoSource),
so a camera that cannot be opened is named in the same words.
"""

from __future__ import annotations

import math
import os
import socket
import threading
import time
from collections.abc import Callable

import cv2
import numpy as np

from ...errors import DeviceError, DeviceLost

URL_SCHEMES = ("rtsp://", "rtsps://", "http://", "https://", "udp://", "tcp://")
DEFAULT_PORTS = {"rtsp": 554, "rtsps": 322, "http": 80, "https": 443}
FALLBACK_FPS = 25.0  # a source that neither reports nor shows its rate (io.video.VideoSource assumes the same)
# frames dropped before the loop keeps pace (the models' first step is slow) are counted, not warned of: the
# warning comes once drops are both many and a share of what came
DROPS_TO_WARN, DROP_SHARE_TO_WARN = 10, 0.1


class Camera:
    def __init__(self, spec: str, *, timeout_s: float = 5.0, warn: Callable[[str], None] = lambda m: None):
        self.spec, self.timeout_s, self.warn = str(spec), float(timeout_s), warn
        self.is_file = os.path.isfile(self.spec)
        self.live = not self.is_file
        s = self.spec  # a spec that cannot work fails now, before the head is opened
        if s.startswith("/dev/") and not os.path.exists(s):
            raise DeviceError(f"camera {s}: no such device (list cameras with `ls /dev/video*`)")
        path = os.path.exists(s) and not s.startswith("/dev/")  # a file, or a folder named by mistake
        if not (s.isdigit() or path or s.startswith("/dev/") or s.lower().startswith(URL_SCHEMES)):
            if os.path.splitext(s)[1] or os.sep in s:  # meant as a file: in the words `ease segment` uses
                raise DeviceError(f"camera {s}: no such file")
            raise DeviceError(f"camera {s!r}: not a camera index, /dev/video*, stream URL or existing file")
        self.frames = self.dropped = self.late = 0
        self.fps = 0.0
        self.fps_from = ""  # "file", "reported", "measured" or "assumed"
        self.last_time = 0.0  # time.monotonic() when the frame read() returned last arrived
        self._file_fps: float | None = None  # a file's rate as `ease segment` counts it (set by _capture)
        self._cap = self._capture() if path else None  # a file that is no video fails here, before the head opens
        self._cond = threading.Condition()
        self._latest: tuple[int, float, np.ndarray] | None = None
        self._consumed = 0
        self._ended = False
        self._closing = False
        self._thread = None
        self._gaps: list[float] = []
        self._warned = set()

    # ------------------------------------------------------------------ lifetime
    def _capture(self, explain: bool = True):
        """An opened cv2.VideoCapture; when it cannot be opened, None -- or with ``explain`` a DeviceError saying why."""
        s = self.spec
        if s.isdigit() or not (s.startswith("/dev/") or s.lower().startswith(URL_SCHEMES)):
            from ...io.video import VideoError, VideoSource

            try:  # as `ease segment` opens them: its checks (empty, not a video, no such camera) and its words
                src = VideoSource(int(s) if s.isdigit() else s)
                self._file_fps = src.fps if self.is_file else None  # a file's rate as ease segment counts it
                return src.cap
            except VideoError as e:
                if not explain:
                    return None
                msg = str(e)
                raise DeviceError(f"camera {msg}" if msg.startswith(f"{s}:") else msg) from None
        url = s.lower().startswith(URL_SCHEMES)
        if url:
            ms = int(self.timeout_s * 1000)
            cap = cv2.VideoCapture(s, cv2.CAP_FFMPEG, [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, ms, cv2.CAP_PROP_READ_TIMEOUT_MSEC, ms])
        else:  # /dev/video*
            cap = cv2.VideoCapture(s)
        if cap.isOpened():
            return cap
        cap.release()
        if not explain:
            return None
        raise DeviceError(f"camera {s}: {self._stream_failure() if url else self._device_failure()}")

    def _stream_failure(self) -> str:
        """Why a stream URL gave nothing: no such host, nothing listening, no answer, or no stream at that path."""
        from urllib.parse import urlsplit

        u = urlsplit(self.spec)
        try:
            port = u.port or DEFAULT_PORTS.get(u.scheme.lower())
        except ValueError:
            return "not a valid stream URL (its port is not a number)"
        host = u.hostname
        if not host:
            return "not a valid stream URL (it names no host)"
        if u.scheme.lower() == "udp" or port is None:  # nothing to connect to: the camera sends, or the port is unknown
            return f"no stream came within {self.timeout_s:g} s (check the URL, and that the camera sends to this machine)"
        wait = min(self.timeout_s, 3.0)
        try:
            with socket.create_connection((host, port), timeout=wait):
                pass
        except socket.gaierror:
            return f"cannot find the host {host} (check the URL, or give the camera's IP address)"
        except ConnectionRefusedError:
            return f"{host}:{port} refused the connection (no stream server on that port: check the port and that the camera's stream is on)"
        except TimeoutError:
            return f"no answer from {host}:{port} within {wait:g} s (check the address, the network and that the camera is on)"
        except OSError as e:
            return f"cannot reach {host}:{port} ({e.strerror or e})"
        return f"{host}:{port} answers but sends no video stream (check the stream's path, the user name and password, and the protocol)"

    def _device_failure(self) -> str:
        if not os.access(self.spec, os.R_OK | os.W_OK):
            return "permission denied (join the video group: `sudo usermod -aG video $USER`, then log out and in again)"
        return "cannot open it (in use by another program, or not a capture device: list cameras with `v4l2-ctl --list-devices`)"

    def open(self) -> Camera:
        if self._cap is None:
            self._cap = self._capture()
        reported = self._file_fps or float(self._cap.get(cv2.CAP_PROP_FPS) or 0.0)
        if math.isfinite(reported) and 0 < reported < 1000:
            self.fps, self.fps_from = reported, "file" if self.is_file else "reported"
        else:  # a live camera is measured once its frames come (below)
            self.fps, self.fps_from = FALLBACK_FPS, "assumed"
        self._thread = threading.Thread(target=self._reader, name="camera-reader", daemon=True)
        self._thread.start()
        with self._cond:
            if not self._cond.wait_for(lambda: self._latest is not None or self._ended, timeout=self.timeout_s):
                self.close()
                raise DeviceError(f"camera {self.spec}: opened, but no frame came within {self.timeout_s:g} s")
        if self._latest is None:
            self.close()
            raise DeviceError(f"camera {self.spec}: opened, but it gave no frame")
        if self.live and self.fps_from == "assumed":
            measured = self._measure_rate()
            if measured:
                self.fps, self.fps_from = measured, "measured"
            else:
                self.warn(f"camera {self.spec}: it reports no frame rate and too few frames came to measure one: "
                          f"{FALLBACK_FPS:g} frames/s assumed (frame times, --record)")
        return self

    def _measure_rate(self, seconds: float = 2.0, frames: int = 9) -> float | None:
        """Frames per second of a live camera that does not report its rate, over its first ``frames`` frames (at
        most ``seconds``); None when fewer than two came.  The frames seen meanwhile are not the run's: it starts
        from the newest, and the counters from it (none of them counts as dropped)."""
        seen: list[tuple[int, float]] = []  # (sequence number, arrival time)
        deadline = time.monotonic() + min(seconds, self.timeout_s)
        with self._cond:
            while len(seen) < frames and not self._ended:
                if self._latest is not None and (not seen or self._latest[0] > seen[-1][0]):
                    seen.append(self._latest[:2])
                    self._consumed = self._latest[0]  # taken, so the reader counts none as dropped
                    continue
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._cond.wait(timeout=left)
            if self._latest is not None:
                self.frames, self.dropped, self._consumed = 1, 0, 0
                self._latest = (1, *self._latest[1:])
        if len(seen) < 2 or seen[-1][1] <= seen[0][1]:
            return None
        return round((seen[-1][0] - seen[0][0]) / (seen[-1][1] - seen[0][1]), 2)

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc):
        self.close()
        return False

    def close(self) -> None:
        with self._cond:
            self._closing = True
            self._cond.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=self.timeout_s + 1.0)
        if self._cap is not None and (self._thread is None or not self._thread.is_alive()):
            self._cap.release()
        self._cap = None
        with self._cond:  # the newest frame, if the loop never took it, is one it never saw
            if self._latest is not None and self._latest[0] > self._consumed:
                self.dropped += 1
                self._consumed = self._latest[0]

    # ------------------------------------------------------------------ the reader thread
    def _reader(self) -> None:
        period = 1.0 / self.fps if self.is_file else 0.0
        next_at = time.monotonic()
        last_frame_at = time.monotonic()
        while not self._closing:
            ok, frame = self._cap.read() if self._cap is not None else (False, None)
            now = time.monotonic()
            if not ok:
                if self.is_file or now - last_frame_at > self.timeout_s:
                    with self._cond:
                        self._ended = True
                        self._cond.notify_all()
                    return
                if self._cap is not None:  # a broken stream: open it again, until the timeout
                    self._cap.release()
                time.sleep(0.2)
                self._cap = self._capture(explain=False)
                continue
            if period:  # a file plays at its own rate
                next_at += period
                time.sleep(max(0.0, next_at - time.monotonic()))
                now = time.monotonic()
            gap, last_frame_at = now - last_frame_at, now
            with self._cond:
                self.frames += 1
                if self._latest is not None and self._latest[0] > self._consumed:
                    self.dropped += 1
                    if self.dropped >= DROPS_TO_WARN and self.dropped > DROP_SHARE_TO_WARN * self.frames:  # not the start's few
                        self._once("dropped", f"camera: frames come faster than the loop takes them ({self.dropped} of "
                                              f"{self.frames} so far); the newest is used, the rest are counted as dropped")
                if len(self._gaps) >= 10 and gap > 2.5 * float(np.median(self._gaps)):
                    self.late += 1
                    self._once("late", f"camera: a frame came {gap * 1000:.0f} ms after the one before; late frames are counted")
                self._gaps = (self._gaps + [gap])[-50:]
                self._latest = (self.frames, now, frame)
                self._cond.notify_all()

    def _once(self, key: str, message: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.warn(message)

    # ------------------------------------------------------------------ reading
    def read(self) -> np.ndarray | None:
        """The next frame not seen yet (BGR); None at the end of a FILE; ``DeviceLost`` when a live stream is gone."""
        with self._cond:
            ready = self._cond.wait_for(lambda: (self._latest is not None and self._latest[0] > self._consumed) or self._ended,
                                        timeout=self.timeout_s)
            if ready and self._latest is not None and self._latest[0] > self._consumed:
                self._consumed, self.last_time = self._latest[0], self._latest[1]
                return self._latest[2]
        if self.is_file and self._ended:
            return None
        raise DeviceLost(f"camera {self.spec}: no frame for {self.timeout_s:g} s: stream lost")

    @property
    def shape(self) -> tuple:
        """(h, w, channels) of the camera's frames."""
        return self._latest[2].shape if self._latest is not None else (0, 0, 3)

    def stats(self) -> dict:
        """frames: every frame the camera gave; dropped: those the loop never took (once closed, the newest too, had
        it not been taken: frames = taken + dropped at the end of a run); late: those after a long gap."""
        return {"frames": self.frames, "dropped": self.dropped, "late": self.late}
