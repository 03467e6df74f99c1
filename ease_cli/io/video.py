"""Frame sources: stream frames from a video file or a camera, one at a time.

Frame indices are 0-based in decode order and always refer to the original video,
whatever the sampling; times come from the stream's own timestamps, so variable frame
rate works.  Container metadata is only a hint: we decode until the stream ends,
whatever frame count it claims, and skip over frames that fail to decode.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..core.boundaries import colour_thumbnail, frame_change

# A few bad frames in a row are tolerated; this many in a row means the stream has ended.
MAX_CONSECUTIVE_FAILURES = 30


class VideoError(RuntimeError):
    """The input cannot be opened or holds no decodable frame."""


@dataclass
class Frame:
    index: int  # 0-based position in decode order of the original video
    time: float  # seconds, from the stream timestamps
    image: np.ndarray  # BGR uint8 (H, W, 3)
    # sampled runs (--fps): (index, time, change) of every original frame since the previous
    # processed one, this one included; change = core.boundaries.frame_change of its colour thumbnail
    # against the frame before's -- what puts a cut found between samples on its exact frame
    changes: tuple = ()


def _warn(msg: str) -> None:
    logging.getLogger("ease").warning(msg)  # the CLI shows it as "warning: ..." (none with -q)


class VideoSource:
    """Iterate ``Frame`` objects from a file path or a camera index.

    ``fps``: keep about this many frames per second of stream time (None keeps all).
    Only kept frames are converted to images; skipped frames are just demuxed/decoded.
    """

    def __init__(self, path: str | int, fps: float | None = None):
        self.path = path
        self.is_camera = isinstance(path, int) or (isinstance(path, str) and path.isdigit())
        if fps is not None and fps <= 0:
            raise VideoError("--fps must be positive")
        self.sample_fps = fps
        if not self.is_camera:
            p = Path(path)
            if not p.exists() and "://" in str(path):
                raise VideoError(f"{path}: a stream URL; this command reads video files and cameras by index "
                                 "(record the stream to a file first; `ease track --camera` takes streams)")
            if not p.exists():
                raise VideoError(f"{path}: no such file")
            if p.is_dir():
                raise VideoError(f"{path}: is a folder, not a video")
            if p.stat().st_size == 0:
                raise VideoError(f"{path}: file is empty")
            if not os.access(p, os.R_OK):
                raise VideoError(f"{path}: not readable")
        self.cap = cv2.VideoCapture(int(path) if self.is_camera else str(path))
        if not self.cap.isOpened():
            if self.is_camera:
                raise VideoError(f"no camera at index {path} (or it is in use, or this user may not open it)")
            raise VideoError(f"{path}: cannot open as a video (not a video file, or an unsupported codec)")
        fps_meta = self.cap.get(cv2.CAP_PROP_FPS)
        self.fps = float(fps_meta) if fps_meta and np.isfinite(fps_meta) and 0 < fps_meta < 1000 else 25.0
        # the frames processed per second, as `ease segment` runs at it (ease_cli.api.segment)
        self.rate = min(fps, self.fps) if fps else self.fps
        if self.sample_fps is not None and self.sample_fps >= self.fps * 0.999 and not self.is_camera:
            self.sample_fps = None  # every frame is kept: the run is a full-rate one, boundaries and all
        n = self.cap.get(cv2.CAP_PROP_FRAME_COUNT)
        self.claimed_frames = int(n) if n and n > 0 else None
        self.width = int(self.cap.get(cv2.CAP_PROP_FRAME_WIDTH))
        self.height = int(self.cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        self.frames_decoded = 0
        self.frames_failed = 0

    @property
    def name(self) -> str:
        return f"camera{self.path}" if self.is_camera else Path(str(self.path)).name

    def __iter__(self) -> Iterator[Frame]:
        cap = self.cap
        index = -1
        failures = 0
        last_time = -1.0
        next_sample = 0.0
        warned = False
        changes: list = []  # since the last processed frame (sampled runs only)
        held = None  # sampled runs: the newest frame not processed
        thumb_prev = None
        try:
            while True:
                ok = cap.grab()
                if not ok:
                    failures += 1
                    self.frames_failed += 1
                    # Past the claimed length (or without one) a failed grab is the end.
                    if self.claimed_frames is None or index + failures >= self.claimed_frames or failures >= MAX_CONSECUTIVE_FAILURES:
                        break
                    continue
                if failures and not warned:  # frames failed, yet the stream goes on: say so once
                    _warn(f"{self.name}: some frames failed to decode; skipping them")
                    warned = True
                steps = failures + 1  # each failed grab was a frame of the stream: numbers stay the original video's
                index += steps
                failures = 0
                t = self._timestamp(index, last_time, steps)
                last_time = t
                skip = self.sample_fps is not None and t + 1e-6 < next_sample
                ok, image = cap.retrieve()  # sampled runs too: every frame's thumbnail places cuts exactly
                if not ok or image is None:
                    if not warned:
                        _warn(f"{self.name}: some frames failed to decode; skipping them")
                        warned = True
                    self.frames_failed += 1
                    continue
                if self.sample_fps is not None:
                    thumb = colour_thumbnail(image)
                    changes.append((index, t, frame_change(thumb_prev, thumb) if thumb_prev is not None else 0.0))
                    thumb_prev = thumb
                    if skip:
                        held = (index, t, image)  # the last frame after the last sample, should the stream end here
                        continue
                    next_sample = max(next_sample + 1.0 / self.sample_fps, t - 0.5 / self.sample_fps)
                self.frames_decoded += 1
                yield Frame(index, t, image, tuple(changes))
                changes, held = [], None
            if changes and held is not None and not self.is_camera:
                # a sampled run ends on the video's last frame: a cut after the last regular sample is seen too
                self.frames_decoded += 1
                yield Frame(*held, tuple(changes))
        finally:
            self.total_frames = index + 1
        self.frames_failed -= failures  # trailing failures were just the end of the stream
        if self.claimed_frames and not self.is_camera and abs(self.total_frames - self.claimed_frames) > max(2, 0.02 * self.claimed_frames):
            _warn(f"{self.name}: container claims {self.claimed_frames} frames, {self.total_frames} decoded")
        if self.total_frames <= 0:
            raise VideoError(f"{self.path}: no decodable frames")

    def _timestamp(self, index: int, last: float, steps: int = 1) -> float:
        """The stream time of frame ``index``, ``steps`` frames after the last one kept (at ``last``; -1: none yet)."""
        ms = self.cap.get(cv2.CAP_PROP_POS_MSEC)
        t = ms / 1000.0 if ms is not None and np.isfinite(ms) else -1.0
        if last >= 0 and t <= last:  # missing or non-monotonic timestamps: fall back to the nominal rate
            t = last + steps / self.fps
        if last < 0 and t < 0:  # the first frame: 0, or its place after frames lost before it
            t = index / self.fps
        return t

    def close(self):
        self.cap.release()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
