"""A live camera through OpenCV: the newest frame, never a backlog.

``--camera 0 | /dev/video0 | rtsp://... | http://.../stream.mjpg | FILE``.  A reader thread
keeps only the newest frame, so a loop slower than the camera acts on what is in front of
it now; frames it never saw are counted as dropped, frames that came late (a gap of more
than 2.5x the usual interval) as late, and the first of each is warned about once.  A
stream that breaks is reopened; no frame for ``timeout_s`` raises ``DeviceLost``.  A FILE
plays at its own frame rate, as a camera would, and its end ends the run.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable

import cv2
import numpy as np

from ...errors import DeviceError, DeviceLost

URL_SCHEMES = ("rtsp://", "rtsps://", "http://", "https://", "udp://", "tcp://")


class Camera:
    def __init__(self, spec: str, *, timeout_s: float = 5.0, warn: Callable[[str], None] = lambda m: None):
        self.spec, self.timeout_s, self.warn = str(spec), float(timeout_s), warn
        self.is_file = os.path.isfile(self.spec)
        self.live = not self.is_file
        s = self.spec  # a spec that cannot work fails now, before the head is opened
        if s.startswith("/dev/") and not os.path.exists(s):
            raise DeviceError(f"camera {s}: no such device (list cameras with `ls /dev/video*`)")
        if not (s.isdigit() or self.is_file or s.startswith("/dev/") or s.lower().startswith(URL_SCHEMES)):
            raise DeviceError(f"camera {s!r}: not a camera index, /dev/video*, stream URL or existing file")
        self.frames = self.dropped = self.late = 0
        self.fps = 0.0
        self.last_time = 0.0  # time.monotonic() when the frame read() returned last arrived
        self._cap = None
        self._cond = threading.Condition()
        self._latest: tuple[int, float, np.ndarray] | None = None
        self._consumed = 0
        self._ended = False
        self._closing = False
        self._thread = None
        self._gaps: list[float] = []
        self._warned = set()

    # ------------------------------------------------------------------ lifetime
    def _capture(self):
        s = self.spec
        if s.isdigit():
            cap = cv2.VideoCapture(int(s))
        elif self.is_file or s.lower().startswith(URL_SCHEMES):
            ms = int(self.timeout_s * 1000)
            cap = cv2.VideoCapture(s, cv2.CAP_FFMPEG, [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, ms, cv2.CAP_PROP_READ_TIMEOUT_MSEC, ms])
        else:  # /dev/video*
            cap = cv2.VideoCapture(s)
        if not cap.isOpened():
            cap.release()
            return None
        return cap

    def open(self) -> Camera:
        self._cap = self._capture()
        if self._cap is None:
            raise DeviceError(f"camera {self.spec}: cannot open it")
        self.fps = float(self._cap.get(cv2.CAP_PROP_FPS) or 0.0)
        if not (0 < self.fps < 1000):
            self.fps = 25.0
        self._thread = threading.Thread(target=self._reader, name="camera-reader", daemon=True)
        self._thread.start()
        with self._cond:
            if not self._cond.wait_for(lambda: self._latest is not None or self._ended, timeout=self.timeout_s):
                self.close()
                raise DeviceError(f"camera {self.spec}: opened, but no frame came within {self.timeout_s:g} s")
        if self._latest is None:
            self.close()
            raise DeviceError(f"camera {self.spec}: opened, but it gave no frame")
        return self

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
                try:
                    self._cap = self._capture()
                except DeviceError:
                    self._cap = None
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
                    self._once("dropped", "camera: frames come faster than the loop takes them; the newest is used, "
                                          "the rest are counted as dropped")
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
        return {"frames": self.frames, "dropped": self.dropped, "late": self.late}
