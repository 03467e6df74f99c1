"""The Python API: what `ease segment` computes, in one call.

    import ease_cli as ease

    result = ease.segment("talk.mp4", level="medium", min_length="1s")
    result.boundaries        # [frame, ...]: the segment starts (the level asked for)
    result.segments          # one dict per segment: the columns of `ease segment -o OUT.csv`
    result.events            # every boundary of every level, with kind, level and strength
    result.signals           # one dict per processed frame: the columns of `--curve FILE.csv`
    result.to_json()         # the object `ease segment --json` prints

``source`` is a video file or a camera index, or an iterable of BGR uint8
frames (numpy arrays, ``rate`` frames per second).  Options are the command's, with
underscores (``min_gap``, ``no_adapt`` as ``adapt=False``, ...): any field of
:class:`ease_cli.core.pipeline.PerceptionConfig`.  The CLI runs through this function
too, so the two always agree.  Modelled on PySceneDetect's ``detect()``.

What a caller catches (all importable from here): ``VideoError`` (a source that cannot be read, a frame that is not
H x W x 3 uint8), ``EncoderError`` and ``CheckpointError`` (an encoder or predictor that cannot be built or loaded),
``EaseError`` (the base of the other errors a user can cause, e.g. ``FeatureInputError`` for a bad ``.npy``), and
``ValueError`` / ``TypeError`` for an option that cannot work or does not exist.  A KeyboardInterrupt ends the call
with no Result: what ``on_segment`` was given is what was kept.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np
import torch

from .core.encoder import EncoderError  # noqa: F401  (what a caller catches; see above)
from .core.pipeline import FrameSignal, Perceiver, PerceptionConfig, Segment
from .core.predictor import CheckpointError  # noqa: F401
from .errors import EaseError  # noqa: F401
from .io.features import FeatureInputError, FeatureSource, is_feature_file
from .io.outputs import video_record
from .io.video import Frame, VideoError, VideoSource
from .logs import LOG


@dataclass
class Result:
    video: str
    fps: float
    frames: int  # frames of the video (not only the processed ones)
    segments: list[dict]
    boundaries: list[int]
    events: list[dict]
    signals: list[dict] = field(default_factory=list, repr=False)

    def to_json(self) -> dict:
        """The object `ease segment --json` prints."""
        return {"video": self.video, "fps": self.fps, "frames": self.frames, "boundaries": self.boundaries,
                "events": self.events, "segments": self.segments}


def parse_min_length(value) -> tuple[float, str]:
    """``15`` or ``"15"`` or ``"15f"`` (frames, as `ease score --tolerance 5f`) or ``"0.6s"`` (seconds) -> (n, "frames" | "s")."""
    text = str(value).strip().lower()
    if text.endswith("f"):
        text = text[:-1]
    unit = "s" if text.endswith("s") else "frames"
    try:
        n = float(text[:-1] if unit == "s" else text)
    except ValueError:
        n = -1.0
    if not 0 <= n < math.inf or (unit == "frames" and n != int(n)):
        raise ValueError(f"min_length {value!r}: give a whole number of frames (15) or seconds with an s (0.6s)")
    return n, unit


def config(**options) -> PerceptionConfig:
    """A PerceptionConfig from keyword options; ``min_length`` may be ``15`` or ``"0.6s"``, ``kinds`` a comma list."""
    known = {f.name for f in fields(PerceptionConfig)}
    unknown = sorted(set(options) - known)
    if unknown:
        raise TypeError(f"unknown option {unknown[0]!r}; options: {', '.join(sorted(known))}")
    if "min_length" in options and "min_length_unit" not in options:
        options["min_length"], options["min_length_unit"] = parse_min_length(options["min_length"])
    if isinstance(options.get("kinds"), str):
        options["kinds"] = tuple(k.strip() for k in options["kinds"].split(",") if k.strip())
    return PerceptionConfig(**options)


class ArraySource:
    """Frames given as arrays: what ``Perceiver.run`` reads from a video, from memory."""

    def __init__(self, frames: Iterable[np.ndarray], rate: float = 25.0, name: str = "frames"):
        if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not 0 < rate < math.inf:
            raise ValueError(f"rate {rate!r}: the frames' rate, a finite number of frames per second above 0")
        self.frames, self.fps, self.name = frames, float(rate), name
        self.total_frames = None

    def __iter__(self):
        n = -1
        for n, image in enumerate(self.frames):
            image = np.asarray(image)
            if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8 or 0 in image.shape:
                raise VideoError(f"frame {n}: expected an H x W x 3 uint8 BGR array, got {image.dtype} {image.shape}")
            # a copy: frames wait in batches, read on a thread of their own, while a camera driver may fill the
            # same buffer again for the next one
            yield Frame(n, n / self.fps, image.copy())
        self.total_frames = n + 1

    def close(self) -> None:
        pass


def open_source(source, fps: float | None = None, rate: float = 25.0):
    """A frame source: FeatureSource for a .npy from `ease features`, VideoSource for a path, camera index or
    URL; ArraySource for frames."""
    if isinstance(source, (str, Path)) and is_feature_file(source):
        return FeatureSource(source)
    if isinstance(source, (str, Path, int)):
        return VideoSource(source if isinstance(source, int) else str(source), fps=fps)
    if fps is not None:  # the detectors would be set for fps while every frame is processed: other boundaries, silently
        raise ValueError(f"fps={fps:g} samples a video by its stream time; frames given as arrays are all processed: "
                         "pass the frames to keep and their rate as rate=")
    return ArraySource(source, rate)


FEW_ACTION_FRAMES = 6  # frames a side of the action level's window below which its boundaries come 2-3x too often
_told_of_few_frames = False  # once a process: a batch of a thousand time-lapse clips gets one line a worker


def _warn_of_few_frames(perceiver: Perceiver, src, rate: float) -> None:
    """Footage at a few frames a second (a time-lapse, a surveillance camera) leaves the fine level's level-change
    test a handful of frames a side, and it fires on noise: the simulator's tuning clips of benchmarks/actions.py
    taken at 5-8 fps got 2.7-3.3 fine boundaries for each true one (1.2 at 25 fps; docs/benchmarks.md, "Low frame
    rates").  A sampled run (--fps) scales its threshold for that; footage that comes at that rate is told so, once a
    process (a batch worker's first such video)."""
    global _told_of_few_frames
    frames = perceiver.action_frames(rate)
    native = getattr(src, "fps", None)
    if perceiver.cfg.level != "fine" or frames >= FEW_ACTION_FRAMES or (native and rate < native * 0.999) or _told_of_few_frames \
            or not LOG.isEnabledFor(logging.WARNING):  # -q: nothing said, so nothing to say only once
        return
    _told_of_few_frames = True
    LOG.warning(f"{src.name}: at {rate:.3g} fps the action level reads {frames} frames a side of each change "
                f"({perceiver.cfg.action_window:g} s), and its fine boundaries come often on noise: --level medium "
                "keeps the shot changes, freezes and large changes alone (said of the first such video only)")


def segment(source, *, rate: float = 25.0, perceiver: Perceiver | None = None, keep_keyframes: bool = False,
            keep_signals: bool = True, keep_segments: bool = True, on_signal: Callable[[FrameSignal], None] | None = None,
            on_segment: Callable[[Segment], None] | None = None, **options) -> Result:
    """Segment one video; see the module docstring.  ``perceiver`` reuses a loaded model and
    its config (``options`` with it are a TypeError: they could not apply); ``on_signal`` / ``on_segment`` see each frame's
    signals and each segment as they are final (streaming); ``keep_keyframes`` keeps each
    segment's keyframe image for ``on_segment``.  ``keep_signals=False`` /
    ``keep_segments=False``: the Result leaves them out (empty ``signals``; empty
    ``segments``, ``boundaries`` and ``events``), so memory stays flat on an endless stream
    whose segments go to ``on_segment`` only."""
    if perceiver is not None and not isinstance(perceiver, Perceiver):
        raise TypeError(f"segment(): perceiver= takes an ease_cli.core.pipeline.Perceiver (Perceiver(config(...))), not "
                        f"{type(perceiver).__name__}")
    for name, fn in (("on_signal", on_signal), ("on_segment", on_segment)):
        if fn is not None and not callable(fn):  # else it fails at the first segment, minutes in
            raise TypeError(f"segment(): {name}= takes a function, not {type(fn).__name__}")
    if isinstance(source, (list, tuple)) and source and all(isinstance(x, (str, Path)) for x in source):
        raise TypeError(f"segment() segments one video: call it once per path (got a {type(source).__name__} of "
                        f"{len(source)} paths)")
    if perceiver is not None and options:  # silently ignoring them would give results of other settings
        raise TypeError(f"segment(): options ({', '.join(sorted(options))}) with perceiver=: the perceiver's config "
                        "decides; give them to ease_cli.api.config(...) when building it")
    from_npy = isinstance(source, (str, Path)) and is_feature_file(source)  # features from `ease features`: no encoder
    perceiver = perceiver or Perceiver(config(**options), encodes=not from_npy)
    fps = perceiver.cfg.fps
    src = source if hasattr(source, "__iter__") and hasattr(source, "fps") and hasattr(source, "close") else open_source(source, fps, rate)
    stored = isinstance(src, FeatureSource)  # a .npy path or a FeatureSource given: run at the rate they were stored at
    if stored:
        try:
            src.check_encoder(perceiver.cfg.encoder)
            if fps:
                raise FeatureInputError(f"{src.path}: stored features are segmented at the rate they were stored at "
                                        f"({src.rate:g} a second); leave out fps")
            if keep_keyframes:
                raise FeatureInputError(f"{src.path}: stored features hold no pictures to keep as keyframes")
        except FeatureInputError:
            src.close()
            raise
    run_rate = src.rate if stored else min(fps, src.fps) if fps else src.fps
    _warn_of_few_frames(perceiver, src, run_rate)
    rows, inner, signals = [], [], []
    count, last = 0, None

    def signal(sig):
        if keep_signals:
            signals.append(sig.row())
        if on_signal:
            on_signal(sig)

    try:
        segments = (perceiver.run_encoded(((f, torch.from_numpy(f.features)) for f in src), src.name, run_rate,
                                          on_signal=signal, source=src) if stored else
                    perceiver.run(src, src.name, run_rate, keep_keyframes=keep_keyframes, on_signal=signal))
        for seg in segments:
            count, last = count + 1, seg.row()
            if keep_segments:
                rows.append(last)
                inner.extend(seg.inner)
            if on_segment:
                on_segment(seg)
    finally:
        src.close()
    if not count:
        raise VideoError(f"{getattr(src, 'path', src.name)}: no decodable frames")
    rec = video_record(src.name, src.fps, src.total_frames or last["end_frame"] + 1, rows, inner)
    return Result(rec["video"], rec["fps"], rec["frames"], rows, rec["boundaries"], rec["events"], signals)
