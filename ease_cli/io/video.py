"""Frame sources: stream frames from a video file or a camera, one at a time.

Frame indices are 0-based in the order frames are shown and always refer to the original
video, whatever the sampling; times come from the stream's own timestamps, so variable frame
rate works (put back in display order where a stream with B-frames reports them in decode order).  Container metadata is only a hint: we decode until the stream ends,
whatever frame count it claims, and skip over frames that fail to decode.
"""

from __future__ import annotations

import heapq
import logging
import os
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..core.boundaries import colour_thumbnail, frame_change

# A few bad frames in a row are tolerated; this many in a row means the stream has ended.
MAX_CONSECUTIVE_FAILURES = 30


REORDER_PROBE = 48  # frames read ahead, once per file, to see whether its timestamps come in decode order
MAX_REORDER = 16  # H.264's deepest reordering; a larger one is not B-frames, and the nominal-rate fallback takes it
REORDER_BYTES = 256 * 2**20  # the most frames held back for it may take (1080p: 41 frames; 4K: 10)


RATE_MISMATCH = 0.05  # the frames' own spacing off the container's average rate by more: the spacing counts


_PROBED: dict[tuple, list[float]] = {}  # per file (path, size, mtime): a command that opens it to check it, then
# to run, reads its first frames once


def probe_stamps(path: str) -> list[float]:
    """The stream times (ms) OpenCV reports after each of the file's first ``REORDER_PROBE`` grabs, in grab
    order, read by a capture of its own ([] when it reports none); once per file and process."""
    try:
        st = os.stat(path)
        key = (os.path.abspath(path), st.st_size, st.st_mtime_ns)
    except OSError:
        key = None
    if key is not None and key in _PROBED:
        return list(_PROBED[key])
    stamps = _read_stamps(path)
    if key is not None:
        _PROBED[key] = stamps
    return list(stamps)


def _read_stamps(path: str) -> list[float]:
    cap = cv2.VideoCapture(path)
    stamps = []
    try:
        while len(stamps) < REORDER_PROBE and cap.grab():
            ms = cap.get(cv2.CAP_PROP_POS_MSEC)
            if ms is None or not np.isfinite(ms):
                return []
            stamps.append(ms)
    finally:
        cap.release()
    return stamps


def reorder_depth(path_or_stamps) -> int:
    """How many grabs later than its own a frame's time may be reported in this file's first frames (0: in
    order): the most any of the times, sorted, lies behind its place."""
    stamps = probe_stamps(path_or_stamps) if isinstance(path_or_stamps, str) else list(path_or_stamps)
    order = sorted(range(len(stamps)), key=stamps.__getitem__)  # the grab at which the k-th smallest time came
    depth = max((pos - k for k, pos in enumerate(order)), default=0)
    return depth if depth <= MAX_REORDER else 0


def stamped_rate(stamps) -> float | None:
    """Frames per second from the regular spacing of the probed times (None with fewer than 8 frames, or none
    apart): what the frames themselves say, where a container's average rate counts a gap in the recording
    as if frames filled it (25 fps with one 10 s pause in 4 s of frames: 7.2 fps)."""
    times = np.sort(np.asarray(stamps, dtype=np.float64))
    gaps = np.diff(times)
    gaps = gaps[gaps > 0]
    if len(gaps) < 7:
        return None
    # the mean of the regular spacings, not their median: times stored to the millisecond (mkv, webm) come 5 and 6 ms
    # apart at 180 fps, whose median says 167
    regular = gaps[gaps <= 1.5 * np.median(gaps)]
    return 1000.0 / float(regular.mean())


def rate_of_steps(frames, times) -> float | None:
    """Frames per second from (frame, time) steps -- rows of a feature index, a table's segments: the upper quartile of
    frames over seconds across each step, since a pause in the recording only ever slows the step it falls in (None
    with no step forward in time)."""
    f, t = np.asarray(frames, dtype=np.float64), np.asarray(times, dtype=np.float64)
    ok = (t > 0) & (f > 0)
    return float(np.percentile(f[ok] / t[ok], 75)) if ok.any() else None


class FrameProgress:
    """A progress callback ``advance(n, **fields)`` moved in a video's own frames: a sampled run moves it by the
    frames between its samples too, and at the end (``done``) it stands at the frames the video held, whatever
    its container claimed (the bar's total becomes that)."""

    def __init__(self, advance):
        self.advance, self.frames = advance, 0

    def to(self, index: int, **fields) -> None:
        """Frames up to ``index`` (an original frame number) are done."""
        n = index + 1 - self.frames
        if n > 0 or fields:
            self.advance(max(n, 0), **fields)
        self.frames = max(self.frames, index + 1)

    def done(self, source) -> None:
        total = getattr(source, "total_frames", None)
        if total:
            self.advance(max(0, total - self.frames), total=total)
            self.frames = max(self.frames, total)


class VideoError(RuntimeError):
    """The input cannot be opened or holds no decodable frame."""


@dataclass
class Frame:
    index: int  # 0-based position of the frame in the original video, as shown
    time: float  # seconds, from the stream timestamps
    image: np.ndarray  # BGR uint8 (H, W, 3)
    # sampled runs (--fps): (index, time, change) of every original frame since the previous
    # processed one, this one included; change = core.boundaries.frame_change of its colour thumbnail
    # against the frame before's -- what puts a cut found between samples on its exact frame
    changes: tuple = ()
    thumbnails: tuple = ()  # sampled runs: the colour thumbnail of each of those frames, in the order of ``changes``


def _warn(msg: str) -> None:
    logging.getLogger("ease").warning(msg)  # the CLI shows it as "warning: ..." (none with -q)


_SAID: set[str] = set()  # what the file says about itself is said once a process, though commands open it twice


def _warn_once(msg: str) -> None:
    if msg not in _SAID:
        _SAID.add(msg)
        _warn(msg)


IMAGE_EXTENSIONS = frozenset({".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp", ".ppm", ".pgm"})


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
            if p.suffix.lower() in IMAGE_EXTENSIONS:  # OpenCV opens one as a video of one frame
                raise VideoError(f"{path}: a still image, not a video (make a video of an image sequence first, "
                                 "e.g. ffmpeg -i %04d.jpg frames.mp4)")
        self.cap = cv2.VideoCapture(int(path) if self.is_camera else str(path))
        if not self.cap.isOpened():
            if self.is_camera:
                raise VideoError(f"no camera at index {path} (or it is in use, or this user may not open it)")
            raise VideoError(f"{path}: cannot open as a video (not a video file, or an unsupported codec)")
        fps_meta = self.cap.get(cv2.CAP_PROP_FPS)
        claimed = bool(fps_meta and np.isfinite(fps_meta) and 0 < fps_meta < 1000)
        self.fps = float(fps_meta) if claimed else 25.0
        self._stamps = None if self.is_camera else probe_stamps(str(path))  # cameras: in order, at their own rate
        spaced = stamped_rate(self._stamps) if self._stamps else None
        if spaced is not None and 0 < spaced < 1000 and abs(spaced / self.fps - 1) > RATE_MISMATCH \
                and abs(1000 / spaced - 1000 / self.fps) > 1.0:  # more than the times' own resolution (1 ms) apart
            # gaps, seconds and timecodes are counted in frames at the rate the frames come at, not the average
            said = f"the container says {self.fps:.4g} fps" if claimed else "the container gives no frame rate"
            _warn_once(f"{self.name}: {said}, its frames come {1000 / spaced:.4g} ms apart: counted at {spaced:.4g} fps "
                       "(each frame keeps its own time)")
            self.fps = spaced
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
        self._reorder: int | None = None

    @property
    def name(self) -> str:
        return f"camera{self.path}" if self.is_camera else Path(str(self.path)).name

    def _decoded(self) -> Iterator[tuple]:
        """(index, steps, ms, image or None) per frame grabbed, in the order the decoder gives them: ``steps``
        frames after the one before (failed grabs count), ``ms`` the stream time OpenCV reports after the grab,
        ``image`` None where the frame would not convert (it is dropped, its number and time are kept).
        Sets ``self._trailing_failures`` as it goes."""
        cap = self.cap
        index, failures, warned = -1, 0, False

        def warn_once():
            nonlocal warned
            if not warned:
                _warn(f"{self.name}: some frames failed to decode; skipping them")
                warned = True

        while True:
            ok = cap.grab()
            if not ok:
                failures += 1
                self.frames_failed += 1
                self._trailing_failures = failures
                # Past the claimed length (or without one) a failed grab is the end.
                if self.claimed_frames is None or index + failures >= self.claimed_frames or failures >= MAX_CONSECUTIVE_FAILURES:
                    return
                continue
            if failures:  # frames failed, yet the stream goes on: say so once
                warn_once()
            steps = failures + 1  # each failed grab was a frame of the stream: numbers stay the original video's
            index += steps
            failures = self._trailing_failures = 0
            ms = cap.get(cv2.CAP_PROP_POS_MSEC)
            ok, image = cap.retrieve()  # sampled runs too: every frame's thumbnail places cuts exactly
            if not ok or image is None:
                warn_once()
                self.frames_failed += 1
                image = None
            yield index, steps, ms, image

    def _in_display_order(self, decoded: Iterator[tuple]) -> Iterator[tuple]:
        """The frames with the stream times in display order.  A stream with B-frames may report each grab's
        time in decode order (0, 101, 67, 134, 34 ms ... at 30 fps, as one of the benchmark's phone clips does):
        each frame then takes the smallest time not yet given out, once ``reorder`` more frames are in."""
        depth = self.reorder
        if depth <= 0:
            yield from decoded
            return
        pending: deque = deque()
        times: list[float] = []
        for item in decoded:
            pending.append(item)
            if item[2] is not None and np.isfinite(item[2]):
                heapq.heappush(times, item[2])
            while len(pending) > depth:
                yield self._retimed(pending.popleft(), times)
        while pending:
            yield self._retimed(pending.popleft(), times)

    @staticmethod
    def _retimed(item: tuple, times: list[float]) -> tuple:
        index, steps, ms, image = item
        if ms is not None and np.isfinite(ms) and times:
            ms = heapq.heappop(times)
        return index, steps, ms, image

    @property
    def reorder(self) -> int:
        """Frames a grab's reported time may come after its own (0: in order), read once from the file's first
        ``REORDER_PROBE`` frames by a capture of its own; cameras are taken as in order."""
        if self._reorder is None:
            depth = 0 if self.is_camera else reorder_depth(self._stamps or [])
            frame_bytes = max(1, self.width * self.height * 3)
            if depth and (depth + 1) * frame_bytes > REORDER_BYTES:  # held back frames cost memory: 4K at depth 16, 400 MB
                _warn(f"{self.name}: its times come in decode order, {depth} frames deep; too many frames of this size to hold "
                      "back, so they are timed at the nominal rate where they go back")
                depth = 0
            self._reorder = depth
        return self._reorder

    def __iter__(self) -> Iterator[Frame]:
        last_time = -1.0
        last_index = -1
        next_sample = 0.0
        changes: list = []  # since the last processed frame (sampled runs only)
        thumbs: list = []  # their thumbnails
        held = None  # sampled runs: the newest frame not processed
        thumb_prev = None
        self._trailing_failures = 0
        try:
            for index, steps, ms, image in self._in_display_order(self._decoded()):
                last_index = index
                t = self._timestamp(ms, index, last_time, steps)
                last_time = t
                if image is None:
                    continue
                skip = self.sample_fps is not None and t + 1e-6 < next_sample
                if self.sample_fps is not None:
                    thumb = colour_thumbnail(image)
                    changes.append((index, t, frame_change(thumb_prev, thumb) if thumb_prev is not None else 0.0))
                    thumbs.append(thumb)
                    thumb_prev = thumb
                    if skip:
                        held = (index, t, image)  # the last frame after the last sample, should the stream end here
                        continue
                    next_sample = max(next_sample + 1.0 / self.sample_fps, t - 0.5 / self.sample_fps)
                self.frames_decoded += 1
                yield Frame(index, t, image, tuple(changes), tuple(thumbs))
                changes, thumbs, held = [], [], None
            if changes and held is not None and not self.is_camera:
                # a sampled run ends on the video's last frame: a cut after the last regular sample is seen too
                self.frames_decoded += 1
                yield Frame(*held, tuple(changes), tuple(thumbs))
        finally:
            self.total_frames = last_index + 1
        self.frames_failed -= self._trailing_failures  # trailing failures were just the end of the stream
        if self.claimed_frames and not self.is_camera and abs(self.total_frames - self.claimed_frames) > max(2, 0.02 * self.claimed_frames):
            _warn(f"{self.name}: container claims {self.claimed_frames} frames, {self.total_frames} decoded")
        if self.total_frames <= 0:
            raise VideoError(f"{self.path}: no decodable frames")

    def _timestamp(self, ms: float | None, index: int, last: float, steps: int = 1) -> float:
        """The stream time of frame ``index`` (``ms`` as reported), ``steps`` frames after the last one kept (at
        ``last``; -1: none yet)."""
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
