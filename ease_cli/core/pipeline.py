"""The shared perception core: frames -> features -> online predictor -> L_E -> boundaries -> segments.

Streaming throughout: frames are encoded as they are decoded, each segment is handed
out as soon as it closes (``hold`` frames after its end: the slower detector's delay + 1), and nothing
but a handful of pending frames is kept in memory.
"""

from __future__ import annotations

import copy
import math
import numbers
import queue
import signal
import threading
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field

import numpy as np
import torch

from ..errors import DeviceLost
from ..interrupts import interrupts_held
from .boundaries import (
    LEVELS,
    BoundaryStream,
    FadeCuts,
    LevelDetector,
    ThumbnailCuts,
    TransientFilter,
    boundary_kind,
    colour_thumbnail,
    cut_spike,
    either_side,
    exact_frame,
    make_detector,
    picture_change,
    pixel_change,
    pixel_jump,
    spatial_spread,
    step_jump,
)
from .encoder import DEVICES, RUNTIMES, Encoder
from .predictor import EventPredictor, OnlinePredictor, load_default_predictor, load_predictor
from .summary import RunningKeyframes


@dataclass
class PerceptionConfig:
    encoder: str = "lite0"
    weights: str | None = None
    precision: str = "fp32"  # fp32 | bf16 | auto (bf16 where the CPU has it): bf16 is faster and costs action boundaries (benchmarks.md)
    device: str = "auto"  # of the encoder: auto (a GPU when torch sees one) | cpu | cuda | mps
    runtime: str = "auto"  # of the encoder on a CPU: auto (OpenVINO where installed) | torch | openvino
    predictor: str | None = None  # checkpoint path; None: the one shipped in the package
    adapt: bool = True  # learn online while watching
    lr: float = 1e-3
    lam: float = 1.0  # lambda of Eq. 1
    tau: float = 0.1  # tau of Eq. 2
    mode: str = "entropy"  # entropy | gate
    window: int | None = None  # N of Eq. 4 (None: the mode's default)
    threshold: float | None = None
    min_gap: float = 0.3  # seconds between two boundaries
    transient: int = 3  # drop boundaries the picture returns from within this many frames (0: keep all)
    kinds: tuple = ("cut", "drop", "rise")  # which kinds of boundary split segments (boundaries.boundary_kind)
    level: str = "fine"  # coarse (cuts) | medium (+ Eq. 4-5 events: freezes, big changes) | fine (+ actions in a shot)
    # the action detector (boundaries.LevelDetector); chosen on the tuning split of benchmarks/actions.py
    action_window: float = 0.48  # seconds each side of a level change (a whole 12-frame codec GOP at 25 fps)
    action_threshold: float = 0.75
    action_gap: float = 0.24  # seconds between two action boundaries (0.4 until the real tuning clips grew)
    action_warmup: float = 1.0  # seconds at a video's start while the adapting predictor settles: no action boundary, no drop
    fps: float | None = None  # sampling rate; None processes every frame
    min_length: float = 0.0  # the shortest segment a boundary may close (PySceneDetect's --min-scene-len) ...
    min_length_unit: str = "s"  # ... in seconds ("s") or in the video's frames ("frames")
    batch: int = 4  # frames per encoder call
    keyframes: int = 1  # per segment: 1 is Eq. 6; n > 1 also keeps the best frame of each of n equal parts
    seed: int = 0

    def __post_init__(self):
        """Bad values are one clear ValueError here, not a failure deep in a run."""
        from .boundaries import MODES

        def bad(msg):
            raise ValueError(msg)

        numeric = ("min_gap", "min_length", "lr", "lam", "tau", "action_window", "action_gap", "action_warmup",
                   "action_threshold", "threshold", "fps")
        for name in numeric:  # a string or a flag would fail deep in a run, in torch's or NumPy's words
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, numbers.Real)):
                bad(f"{name} {value!r}: must be a number")
        for name in ("window", "transient", "keyframes", "batch", "seed"):  # counts: 2.5 frames per batch is no batch
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, numbers.Integral)):
                bad(f"{name} {value!r}: must be a whole number")
        if not isinstance(self.adapt, bool):
            bad(f"adapt {self.adapt!r}: must be True or False")
        if self.precision not in ("fp32", "bf16", "auto"):
            bad(f"precision {self.precision!r}: choose fp32, bf16 or auto")
        if self.mode not in MODES:
            bad(f"mode {self.mode!r}: choose {', '.join(MODES)}")
        if self.device not in DEVICES:
            bad(f"device {self.device!r}: choose {', '.join(DEVICES)}")
        if self.runtime not in RUNTIMES:
            bad(f"runtime {self.runtime!r}: choose {', '.join(RUNTIMES)}")
        if self.level not in LEVELS:
            bad(f"level {self.level!r}: choose {', '.join(LEVELS)}")
        kinds = ("cut", "drop", "rise")
        if isinstance(self.kinds, str) or not self.kinds or any(k not in kinds for k in self.kinds):
            bad(f"kinds {self.kinds!r}: a non-empty tuple of {', '.join(kinds)}")
        if self.threshold is not None and not (0 < self.threshold < 1 if self.mode == "entropy" else self.threshold > 0):
            bad(f"threshold {self.threshold}: the entropy mode's is a deficit in (0, 1); the gate mode's is positive"
                if self.mode == "entropy" else f"threshold {self.threshold}: must be positive")
        for name in ("min_gap", "min_length", "lr", "lam", "action_window", "action_gap", "action_warmup"):
            if not 0 <= getattr(self, name) < math.inf:
                bad(f"{name} {getattr(self, name)}: must be a finite number, 0 or more")
        if self.lr > 1:
            bad(f"lr {self.lr}: an online learning rate above 1 only makes the predictor diverge")
        for name in ("tau", "fps"):
            value = getattr(self, name)
            if value is not None and not 0 < value < math.inf:
                bad(f"{name} {value}: must be a finite number above 0")
        if self.min_length_unit not in ("s", "frames"):
            bad(f"min_length_unit {self.min_length_unit!r}: choose s or frames")
        for name in ("keyframes", "batch"):
            if getattr(self, name) < 1:
                bad(f"{name} {getattr(self, name)}: must be at least 1")
        if self.window is not None and self.window < 2:
            bad(f"window {self.window}: must be at least 2 frames")
        if self.transient < 0:
            bad(f"transient {self.transient}: must be 0 or more")
        if not 0 <= self.action_threshold < math.inf:
            bad(f"action_threshold {self.action_threshold}: must be a finite number, 0 or more")


@dataclass
class FrameSignal:
    index: int
    time: float
    error: float  # L_E of this frame (NaN for the first frame: nothing predicted it)
    entropy: float  # H_t of the window ending here (Eq. 4)
    score: float  # the detector's score
    spread: float = float("nan")  # how evenly the error covers the picture (boundaries.spatial_spread)
    is_boundary: bool = False
    level: str = ""  # of the boundary at this frame: coarse | medium | fine ("" if none)
    strength: float = float("nan")  # the score of the detector that found it
    kind: str = ""  # cut | drop | rise, set when the boundary is finalized
    changes: tuple = field(default=(), repr=False)  # io.video.Frame.changes: the original frames up to this one (sampled runs)
    forced_kind: str = ""  # "cut" when the pictures found a cut at or before this frame (ThumbnailCuts, FadeCuts)
    cut_at: tuple | None = field(default=None, repr=False)  # sampled runs: (index, time) of the frame among ``changes`` they found it on
    start: tuple | None = field(default=None, repr=False)  # sampled runs: (index, time) of the exact frame a boundary here starts on
    found: int | None = field(default=None, repr=False)  # sampled runs: index of the sample a detector marked it on (place() may move it earlier)

    @property
    def first_frame(self) -> int:
        """The first original frame of this sample's interval (its own frame without sampling)."""
        return self.changes[0][0] if self.changes else self.index

    def row(self) -> dict:
        """The columns of `ease segment --curve` (less ``video``) and of the API's ``signals``."""
        return {"frame": self.index, "time": round(self.time, 4), "error": self.error, "entropy": self.entropy,
                "score": self.score, "spread": self.spread, "is_boundary": int(self.is_boundary), "level": self.level}


@dataclass
class Segment:
    video: str
    segment: int
    start_frame: int
    end_frame: int
    start_time: float
    end_time: float
    keyframe: int
    keyframe_time: float
    mean_error: float
    keyframe_image: np.ndarray | None = field(default=None, repr=False)
    partial: bool = False  # closed by an interruption, not by a boundary or the end
    kind: str = "start"  # the boundary that opened it: start (of the video) | cut | drop | rise
    level: str = ""  # of that boundary: coarse | medium | fine ("" for the video's start)
    strength: float = float("nan")
    inner: list = field(default_factory=list)  # finer boundaries inside it that did not split it (dicts)
    # PerceptionConfig.keyframes > 1: (frame, time, image) of the best frame of each of that many parts
    keyframes: list = field(default_factory=list, repr=False)

    def row(self) -> dict:
        return {
            "video": self.video,
            "segment": self.segment,
            "start_frame": self.start_frame,
            "end_frame": self.end_frame,
            "start_time": round(self.start_time, 4),
            "end_time": round(self.end_time, 4),
            "start_timecode": timecode(self.start_time),
            "end_timecode": timecode(self.end_time),
            "frames": self.end_frame - self.start_frame + 1,
            "keyframe": self.keyframe,
            "mean_error": float(f"{self.mean_error:.6g}") if math.isfinite(self.mean_error) else None,
            "kind": self.kind,
            "level": self.level,
            "strength": _rounded(self.strength),
        }


def _rounded(x: float, digits: int = 4):
    return round(float(x), digits) if math.isfinite(x) else None  # a plain float, never numpy's


def timecode(seconds: float) -> str:
    """HH:MM:SS.mmm, as video tools print it."""
    ms = int(round(max(0.0, seconds) * 1000))
    h, ms = divmod(ms, 3_600_000)
    m, ms = divmod(ms, 60_000)
    s, ms = divmod(ms, 1000)
    return f"{h:02d}:{m:02d}:{s:02d}.{ms:03d}"


class _OpenSegment:
    def __init__(self, first: FrameSignal, kind: str = "start", start: tuple[int, float] | None = None, keyframes: int = 1):
        self.first = first
        # (frame, time) the segment starts at: the first signal's, or the exact cut frame between two samples
        self.start = start or (first.index, first.time)
        self.kind = kind
        self.inner: list[dict] = []
        self.last = first
        self.err_sum = 0.0
        self.err_n = 0
        self.key = RunningKeyframes(keyframes)  # Eq. 6's keyframe, and with keyframes > 1 the best of each part
        self.n_parts = keyframes

    def add(self, sig: FrameSignal, image):
        self.last = sig
        if math.isfinite(sig.error):
            self.err_sum += sig.error
            self.err_n += 1
        self.key.offer(sig.index, sig.error, (sig.time, image))

    def close(self, video: str, number: int, partial=False, end: tuple[int, float] | None = None) -> Segment:
        """``end``: (frame, time) of the segment's last frame when that is not its last processed one
        (a sampled run: the frames up to the next segment, or to the video's end, belong to it)."""
        kindex, (ktime, kimage) = self.key.overall()
        parts = [(i, t, img) for i, (t, img) in self.key.best()] if self.n_parts > 1 else []
        last_index, last_time = end if end is not None and end[0] > self.last.index else (self.last.index, self.last.time)
        return Segment(
            video, number, self.start[0], last_index, self.start[1], last_time,
            kindex, ktime, self.err_sum / self.err_n if self.err_n else float("nan"), kimage, partial, self.kind,
            self.first.level, self.first.strength, self.inner, parts,
        )


def thumbnail_of(frame) -> np.ndarray | None:
    """A frame's colour thumbnail: the one stored with it (io.features.FeatureFrame), or from its picture."""
    stored = getattr(frame, "thumbnail", None)
    return stored if stored is not None else colour_thumbnail(getattr(frame, "image", None))


class Perceiver:
    """Holds the encoder and the initial predictor; ``run`` processes one video."""

    def __init__(self, cfg: PerceptionConfig | None = None, encoder: Encoder | None = None, encodes: bool = True):
        """``encodes=False``: the encoder is built on first use only -- a run that reads stored features
        (`ease segment F.npy`) needs none, nor its weights.  Otherwise it is built now, so that bad weights or
        a bad device fail before a caller opens any output, a camera or a serial head."""
        self.cfg = cfg or PerceptionConfig()
        self._encoder = encoder
        if encodes:
            _ = self.encoder
        # seeded so that runs repeat, on a forked generator so that the caller's torch RNG is left as it was
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.cfg.seed)
            if self.cfg.predictor:
                self.initial_predictor = load_predictor(self.cfg.predictor, self.cfg.encoder)[0]
            elif self.cfg.encoder == "tiny":
                self.initial_predictor = EventPredictor()  # the shipped predictor was trained on Lite0 features
            else:
                self.initial_predictor = load_default_predictor()

    @property
    def encoder(self) -> Encoder:
        """Seeded apart from the predictor, so that a video's run and its stored features' run start alike."""
        if self._encoder is None:
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(self.cfg.seed)
                self._encoder = Encoder(self.cfg.encoder, self.cfg.weights, self.cfg.precision, self.cfg.device, self.cfg.runtime)
        return self._encoder

    def _detector(self, rate: float):
        return make_detector(self.cfg.mode, self.cfg.window, self.cfg.threshold, min_gap=frames_apart(self.cfg.min_gap, rate))

    def _glitch_filter(self, rate: float) -> TransientFilter | None:
        """The filter of boundaries with nothing lasting behind them; what lasts is read over the
        action window (a whole codec GOP either side at 25 fps)."""
        if self.cfg.transient <= 0:
            return None
        return TransientFilter(lookahead=self.cfg.transient, settle=self.action_frames(rate))

    def action_frames(self, rate: float) -> int:
        """The action window in processed frames: the level detector's window, and the frames either side of a
        boundary over which what lasted is read (the glitch filter, the kind rule's picture test)."""
        return max(2, int(round(self.cfg.action_window * rate)))

    def encode(self, frames: Iterable) -> Iterator[tuple]:
        """(frame, feature map) pairs, encoding ``batch`` frames per call."""
        for batch, feats in encode_batches(self.encoder, frames, self.cfg.batch):
            yield from zip(batch, feats)

    def run(self, frames: Iterable, video: str, rate: float, keep_keyframes: bool = False,
            on_signal: Callable[[FrameSignal], None] | None = None) -> Iterator[Segment]:
        """Yield segments of one video as they close.

        ``frames``: iterable of objects with ``index``, ``time``, ``image`` (see io.video).
        ``rate``: processed frames per second (to turn ``min_gap`` into frames).
        ``on_signal``: called with each frame's final signals, in order.
        When ``frames`` can tell its native frame rate (``fps``) and, once exhausted, its length
        (``total_frames``) — as io.video.VideoSource does — segments tile every frame of the
        original video even when only some frames are processed.
        """
        return self.run_encoded(self.encode(frames), video, rate, keep_keyframes, on_signal, source=frames)

    def run_encoded(self, pairs: Iterable[tuple], video: str, rate: float, keep_keyframes: bool = False,
                    on_signal: Callable[[FrameSignal], None] | None = None, source=None) -> Iterator[Segment]:
        """As ``run``, from (frame, feature map) pairs: lets features be computed once and reused."""
        online = self.online_predictor()

        def observed():
            for f, feat in pairs:
                yield f, feat, online.observe(feat.unsqueeze(0))

        return self.run_observed(observed(), video, rate, keep_keyframes, on_signal, source=source)

    def online_predictor(self, initial: EventPredictor | None = None) -> OnlinePredictor:
        """A fresh online predictor for one stream, from ``initial`` or the configured one (a copy: nothing
        random happens here, so every stream from the same start repeats and torch's RNG is left alone)."""
        model = copy.deepcopy(initial if initial is not None else self.initial_predictor)
        return OnlinePredictor(model, self.cfg.lr, self.cfg.lam, self.cfg.tau, self.cfg.adapt)

    def run_observed(self, triples: Iterable[tuple], video: str, rate: float, keep_keyframes: bool = False,
                     on_signal: Callable[[FrameSignal], None] | None = None, source=None) -> Iterator[Segment]:
        """As ``run``, from (frame, feature map, OnlinePredictor.observe result) triples: the
        closed tracking loop predicts once per frame, for its policy and for the events alike."""
        native_fps = getattr(source, "fps", None)

        def until(index: int, time: float | None) -> tuple[int, float]:
            """(index, time) of the original frame ``index``, timed from the native rate when it was not processed."""
            if time is None:
                time = seg.last.time + (index - seg.last.index) / native_fps if native_fps else seg.last.time
            return index, time

        def final_end():
            total = getattr(source, "total_frames", None)
            return until(total - 1, None) if total else None
        detector = self._detector(rate)
        action_gap = max(1, int(round(self.cfg.action_gap * rate)))
        # a fine boundary keeps the action gap from any other and --min-gap too: it holds at every level
        # boundaries at most this many frames apart are "near": fewer than --min-gap seconds apart (0.3 s at 25 fps:
        # 7 frames; 8, 0.32 s, are not -- rounded, 0.3 s was 8 frames, and two cuts 0.32 s apart lost one)
        medium_gap = frames_apart(self.cfg.min_gap, rate) - 1
        gap = max(action_gap, medium_gap)
        window = self.action_frames(rate)
        stream = BoundaryStream(detector, self._glitch_filter(rate))
        # The fine level: action events inside a shot (a level change of L_E), unless a coarser boundary is near.
        actions = LevelDetector(window=window, threshold=self.cfg.action_threshold * sampled_scale(window, self.cfg.action_window, native_fps),
                                min_gap=action_gap, warmup=max(3, int(round(self.cfg.action_warmup * rate))))
        action_stream = BoundaryStream(actions)
        thumb_cuts = ThumbnailCuts()  # sampled runs only: every original frame's thumbnail change
        split_rank = LEVELS.index(self.cfg.level)
        # a boundary can still be marked this many frames back, and in a sampled run place() may move it PLACE_REACH samples further
        sampled = bool(native_fps) and rate < native_fps * 0.999
        # shot changes through black, from every frame's thumbnail (a sampled run's too: it decodes every frame)
        fades = FadeCuts(reach=max(1, round(FADE_REACH * (native_fps if sampled else rate))))
        extra_fade_hold = round(FADE_HOLD * rate)
        hold = max(stream.delay, action_stream.delay) + 1 + (PLACE_REACH if sampled else 0)
        settle = window  # hold > the level detector's window: every frame after a boundary that moved_across reads is here
        # the cut test marks a frame settle frames back: it must still be pending, and so must a boundary within
        # --min-gap before it, which gives way to the cut (a gap beyond the action window is not waited for)
        hold = max(hold, settle + min(medium_gap, settle) + 2)
        maps: dict[int, np.ndarray] = {}  # position -> flattened feature map, for how far the picture moved across a boundary
        thumbs: dict[int, np.ndarray] = {}  # position -> colour thumbnail (full rate, frames at hand): the same, in pixels
        steps: dict[int, float] = {}  # sampled runs: original frame -> its thumbnail change (frame_change), oldest first
        sample_frames: dict[int, int] = {}  # sampled runs: position -> the sample's frame number
        coarser: deque = deque(maxlen=64)  # positions of recent medium/coarse boundaries
        marked_at: dict[int, float] = {}  # position of a recent medium/coarse boundary -> the time it starts at
        last_fine = -(10**12)  # position of the last fine boundary marked (the gap to it may outlast ``pending``)
        pending: deque = deque()  # (FrameSignal, image): frames whose boundary status may still change
        ready: deque = deque()  # segments closed and not yet handed out
        seg: _OpenSegment | None = None
        number = 0
        position = -1  # processed frames so far - 1
        appended = 0  # frames that entered ``pending`` (an interrupt may come between position += 1 and that)
        # (first frame of its interval, error) of the last finalized frames: the level before a boundary
        recent: deque = deque(maxlen=8)
        last_start = -(10**9)  # the frame the last boundary (of any level, split or not) starts on
        last_changes: tuple = ()  # of the last finalized frame (sampled runs): what place() measures the first jump from
        video_start = 0.0  # the time of the first frame

        def too_short(start: tuple[int, float]) -> bool:
            """Would a boundary at ``start`` close a segment shorter than ``min_length``?  Then it stays an inner event."""
            so_far = start[0] - seg.start[0] if self.cfg.min_length_unit == "frames" else start[1] - seg.start[1]
            return so_far < self.cfg.min_length

        def moved_across(pos: int) -> tuple[float | None, float | None, float | None]:
            """picture_change across the frame at ``pos``, centred, pixel_change and pixel_jump (``settle`` frames either side,
            but not past a frame of larger L_E: the picture beyond a bigger change is that change's, and a codec's
            keyframe 12 frames before a cut read the cut's new picture; None with none on a side; the second frame
            of a video has one before it, and a cut there is one)."""
            at = errs.get(pos, float("nan"))

            def reach(step: int) -> int:  # frames on that side up to the first of larger L_E (full rate: errors at hand)
                if not math.isfinite(at):
                    return settle
                return next((k - 1 for k in range(1, settle + 1) if errs.get(pos + step * k, 0.0) > at), settle)

            before_n, after_n = reach(-1), reach(1)
            before, after = either_side(maps, pos, before_n, after_n)
            t_before, t_after = either_side(thumbs, pos, before_n, after_n)
            return (picture_change(before, after, centred=True) if before and after else None,
                    pixel_change(t_before, t_after) if t_before and t_after else None,
                    sampled_jump(pos) if sampled else pixel_jump(thumbs, pos, before_n, after_n))

        def sampled_jump(pos: int) -> float | None:
            """pixel_jump of a sampled run at the sample ``pos``: into the frame of its interval that changed most, from
            every original frame's thumbnail change over the ``settle`` samples either side (None at the first sample)."""
            lo, hi = sample_frames.get(pos - 1), sample_frames.get(pos)
            if lo is None or hi is None:
                return None
            k = max(range(lo + 1, hi + 1), key=lambda q: steps.get(q, -1.0))
            first = next(sample_frames[q] for q in range(pos - settle, pos) if q in sample_frames)
            last = max(sample_frames[q] for q in range(pos, pos + settle + 1) if q in sample_frames)
            return step_jump(steps, k, k - first, last - k)

        # Full rate: a frame that passes the cut test on its own is a cut, whether or not Eq. 4-5 fired on it.  Their
        # entropy window misses a cut whose spike is only 5-12x the level before when the new shot's first frames
        # stay surprising (between two simulator layouts: 6 of 24 such cuts had no boundary at all).  Sampled runs
        # have ThumbnailCuts for cuts.
        reach = min(gap, settle)  # the cut test's frame has the largest L_E this far either side
        errs: dict[int, float] = {}  # position -> L_E, for the cut test (the last settle + reach + 9 positions)
        spreads: dict[int, float] = {}
        proposed: deque = deque(maxlen=16)  # positions of the cuts the test alone found

        def cut_test(c: int, last: int) -> bool:
            """Whether the frame at position ``c`` is a cut by boundary_kind's test, with positions up to ``last``
            seen: L_E there the largest within the gap either side, ``settle`` frames after it (fewer at the end)."""
            at = errs.get(c, float("nan"))
            level = [e for e in (errs.get(c - k) for k in range(1, 9)) if e is not None and math.isfinite(e)]
            if c + 1 > last or not math.isfinite(at) or len(level) < 2:
                return False
            near = [errs[q] for q in range(c - reach, min(c + reach, last) + 1) if q in errs and math.isfinite(errs[q])]
            if at < max(near):
                return False
            before = float(np.median(level))
            if not cut_spike(before, at, errs[c + 1], spreads[c]):  # the L_E tests first: no map is read
                return False
            moved, pixels, jump = moved_across(c)  # without the picture's evidence (too near the end) a spike alone is no cut
            return moved is not None and boundary_kind(before, at, errs[c + 1], spreads[c], None, moved, pixels, jump) == "cut"

        def propose_cuts(positions, last: int):
            first_pos = position - len(pending) + 1
            for c in positions:
                k = c - first_pos
                if k < 0 or c in coarser or not cut_test(c, last):
                    continue  # a boundary marked near it that is no cut gives way to it (mark, yield_to)
                sig = pending[k][0]
                sig.forced_kind = "cut"
                mark([c], "medium", exact=False)
                if sig.is_boundary and sig.level != "fine":  # marked (a fine boundary there stays fine if not)
                    proposed.append(c)
                else:  # kept out by a boundary within --min-gap that could not give way: no cut here
                    sig.forced_kind = ""

        def finalize(sig: FrameSignal, image, pos: int):
            """Decide one pending frame (at processed position ``pos``); a segment it closes goes to ``ready`` at
            once, so that an interrupt later in this call (in ``on_signal``, say) cannot lose it."""
            nonlocal seg, number, last_changes, last_start, video_start
            if seg is None:
                sig.is_boundary, sig.level = False, ""
                seg = _OpenSegment(sig, keyframes=self.cfg.keyframes)
                video_start = sig.time
            elif sig.is_boundary:
                start = sig.start or (sig.index, sig.time)
                later = [p[0].error for p in list(pending)[:8] if math.isfinite(p[0].error)]
                # the level before the boundary: the last 8 frames; in a sampled run only those since the last
                # boundary, when there are 2 or more (8 samples reach far back, past a short freeze, say; fewer
                # would be the last boundary's own spike); right at a video's start, the level after it
                since = [e for first, e in recent if first >= last_start] if sig.changes else []
                level = since if len(since) >= 2 else [e for _first, e in recent]
                before = float(np.median(level)) if level else (float(np.median(later)) if later else sig.error)
                after = later[0] if later else sig.error
                # a cut is the peak of L_E near it: a boundary a few frames before a cut would otherwise read the
                # cut's new picture across it (moved 0: no new picture, so no cut)
                near = [e for _first, e in list(recent)[-reach:]] + later[:reach]
                peak = not near or sig.error >= max(near)
                sig.kind = sig.forced_kind or boundary_kind(before, sig.error, after, sig.spread, settled_error(sig, start[0]),
                                                            *(moved_across(pos) if peak else (0.0, None, None)))
                steps = picture_steps(pos) if sig.kind != "cut" else None
                if sig.kind == "drop" and start[1] - video_start < self.cfg.action_warmup or unchanged(steps):
                    # the predictor's own learning, not an event: its error falls as it settles on a new video, and
                    # keeps falling on a picture that never changes (no noise to stop it) -- not even an inner event
                    sig.is_boundary, sig.level, sig.start, sig.found = False, "", None, None
                elif start[0] == sig.index and one_frame_change(steps, pos):
                    sig.kind = "cut"  # a still picture replaced by another in one frame (a slide's text rewritten)
            if sig.is_boundary:
                start = sig.start or (sig.index, sig.time)
                if sig.kind == "cut":
                    sig.level = "coarse"
                    if len(sig.changes) > 1:  # a sampled run: the cut is on the frame that changed most since the last sample
                        start = sig.cut_at or max(sig.changes, key=lambda c: c[2])[:2]  # or where the pictures found it
                sig.start = start  # where the segment it opens starts (outputs.boundary_start reads it)
                last_start = start[0]  # whether it splits the segment or stays an inner event
                if sig.kind in self.cfg.kinds and LEVELS.index(sig.level) <= split_rank and not too_short(start):
                    # the frames between the last processed one and this boundary belong to the closing segment
                    ready.append(seg.close(video, number, end=until(start[0] - 1, start[1] - 1 / native_fps if native_fps else None)))
                    number += 1
                    seg = _OpenSegment(sig, sig.kind, start, self.cfg.keyframes)
                else:  # finer than asked, a kind the user did not ask for, or too soon: the segment goes on
                    seg.inner.append({"frame": start[0], "time": round(start[1], 4), "kind": sig.kind, "level": sig.level,
                                      "strength": _rounded(sig.strength)})
                    sig.is_boundary = False
            if math.isfinite(sig.error):
                recent.append((sig.first_frame, sig.error))
            last_changes = () if sig.is_boundary else sig.changes
            seg.add(sig, image if keep_keyframes else None)
            if on_signal:
                on_signal(sig)

        def picture_steps(pos: int) -> dict[int, float] | None:
            """How far each processed frame the level detector's windows either side of ``pos`` hold moved from the one
            before it: the mean absolute change of its feature map, over the map's mean size.  None where the maps are
            zeros, no picture (ease track's Mode 2 stream): they say nothing."""
            steps = {}
            for q in range(pos - settle + 1, pos + settle):
                if q - 1 in maps and q in maps:
                    size = float(np.abs(maps[q - 1]).mean())
                    if size <= 0:
                        return None
                    steps[q] = float(np.abs(maps[q] - maps[q - 1]).mean()) / size
            return steps or None

        def unchanged(steps: dict[int, float] | None) -> bool:
            """Whether no frame of those windows (``picture_steps``) differs from the one before it beyond rounding
            (STILL): a still picture -- slides, a screen, a synthetic clip -- where any change of L_E is the predictor
            learning the picture.  A codec's refreshed keyframe in a frozen stretch is a change."""
            return steps is not None and max(steps.values()) <= STILL

        def one_frame_change(steps: dict[int, float] | None, pos: int) -> bool:
            """Whether the picture changed at ``pos`` by at least STILL_CUT of its size and every other frame of those
            windows by at most STILL_NEAR: a still picture replaced by another (a slide whose text is rewritten),
            whatever the error's spread -- the codec settling the new picture over a few frames included.  Camera
            footage never holds still so long: its frames move by 5-60% of the map's size (the benchmarks' real clips:
            0.047 or more at the 1st percentile)."""
            if steps is None or pos not in steps or len(steps) < 2:
                return False
            return steps[pos] >= STILL_CUT and max(v for q, v in steps.items() if q != pos) <= STILL_NEAR

        def settled_error(sig: FrameSignal, start: int) -> float:
            """The error that tells a drop from a rise at a boundary on ``sig`` starting on frame ``start``:
            that of the first sample from the one a detector marked on (where the error showed the change)
            whose whole interval lies from ``start`` on.  Without sampling: ``sig``'s own.  In a sampled run
            the sample ``start`` falls in still predicts from a frame before it: a freeze's first sample sees
            the motion up to the freeze, and place() may have moved the boundary back to a sample before the
            one where the error changed."""
            found = sig.index if sig.found is None else sig.found
            if sig.index >= found and sig.first_frame >= start:
                return sig.error
            for other, _img in pending:
                if other.is_boundary:  # the next boundary's error is not this one's level
                    break
                if other.index >= found and other.first_frame >= start and math.isfinite(other.error):
                    return other.error
            return sig.error  # the video ended first: the frame it starts on is all there is

        def place(k: int, level: str) -> int:
            """Sampled runs: move a boundary marked on pending[k] to the sample whose interval holds
            its exact frame (boundaries.exact_frame), and pin that frame as the segment's start."""
            def taken(sig) -> bool:  # a sample that opens a segment already; a fine one yields to a coarser boundary
                return sig.is_boundary and not (level != "fine" and sig.level == "fine")

            if not pending[k][0].changes or not PLACE_BETWEEN_SAMPLES or taken(pending[k][0]):
                return k  # not a sampled run, or the sample opens a segment already (a cut ThumbnailCuts placed)
            first = k
            while first > 0 and k - first < PLACE_REACH and not taken(pending[first - 1][0]):
                first -= 1  # back over samples that open no segment already
            for j in range(first, k + 1):  # a fine boundary there yields to this coarser one, and keeps nothing
                other = pending[j][0]
                if level != "fine" and other.is_boundary and other.level == "fine" and abs(j - k) <= gap:
                    other.is_boundary, other.level, other.start, other.found = False, "", None, None
            # the frame before them, unless it is a boundary's (a cut's spike falling back is no new boundary)
            before = (() if taken(pending[first - 1][0]) else pending[first - 1][0].changes) if first > 0 else last_changes
            hit = exact_frame([pending[j][0].changes for j in range(first, k + 1)], before[-1] if before else None)
            if hit is None:
                return k
            index, time, which = hit
            k = first + which
            pending[k][0].start = (index, time)
            return k

        def mark(positions, level, exact=True):
            nonlocal last_fine
            first_pos = position - len(pending) + 1
            for p in positions:
                k = p - first_pos
                if not 0 <= k < len(pending):
                    continue
                sig = pending[k][0]
                if level == "fine":
                    if sig.is_boundary or p - last_fine <= gap or any(abs(p - q) <= gap for q in coarser):
                        continue
                    strength = actions.strengths.get(p - 1, float("nan"))
                else:
                    strength = detector.strengths.get(p - 1, float("nan"))  # the score that fired it
                marked = sig.index  # where the detector saw the error change (boundary_kind reads the kind from there on)
                if exact:
                    k = place(k, level)
                    p, sig = first_pos + k, pending[k][0]
                    if level == "fine" and any(abs(p - q) <= gap for q in [*coarser, *(first_pos + j for j, (o, _i) in enumerate(pending)
                                                                                     if o.is_boundary and o.level == "fine")]):
                        sig.start = sig.found = None  # moved too near another boundary: the fine one is dropped, as the detector's gap asks
                        continue
                if level != "fine":
                    # --min-gap between boundaries of different sources too (Eq. 4-5, the cut test, ThumbnailCuts):
                    # a cut wins over another kind still pending near it, else the first marked stays; within the
                    # boundary gap of a cut the cut test marked, the change is that cut's
                    if any(0 < abs(p - q) <= gap for q in proposed) or not yield_to(p, sig):
                        continue
                    coarser.append(p)
                    marked_at[p] = start_time(sig)
                    if len(marked_at) > 2 * coarser.maxlen:
                        for q in [q for q in marked_at if q not in coarser]:
                            del marked_at[q]
                    for j, (other, _img) in enumerate(pending):  # a coarser boundary wins over a fine one near it
                        if other.level == "fine" and abs(first_pos + j - p) <= gap:
                            other.is_boundary, other.level, other.start, other.found = False, "", None, None
                sig.found = marked if not sig.is_boundary or sig.found is None else max(sig.found, marked)
                sig.strength = strength
                sig.is_boundary, sig.level = True, level
                if level == "fine":
                    last_fine = p

        def start_time(sig: FrameSignal) -> float:
            """The time a boundary marked on ``sig`` starts at: its placed frame, a sampled cut's frame that changed
            most (as finalize puts it), else the sample's own."""
            if sig.start:
                return sig.start[1]
            if sig.forced_kind == "cut" and len(sig.changes) > 1:
                return (sig.cut_at or max(sig.changes, key=lambda c: c[2]))[1]
            return sig.time

        def yield_to(p: int, sig: FrameSignal) -> bool:
            """Whether a medium or coarse boundary may be marked at position ``p``, --min-gap from the others:
            those near it that are still pending and no cut give way to a cut; any other near one keeps it out."""
            first_pos = position - len(pending) + 1
            # in a sampled run two boundaries on neighbouring samples may lie seconds apart: their frames decide
            near = [q for q in coarser if 0 < abs(p - q) <= medium_gap
                    and not (sampled and abs(start_time(sig) - marked_at.get(q, -1e9)) >= self.cfg.min_gap)]
            if not near:
                return True
            held = [pending[q - first_pos][0] for q in near if 0 <= q - first_pos < len(pending)]
            if sig.forced_kind != "cut" or len(held) < len(near) or any(o.forced_kind == "cut" or not o.is_boundary for o in held):
                return False
            for o, q in zip(held, near):
                o.is_boundary, o.level, o.start, o.found = False, "", None, None
                coarser.remove(q)
            return True

        def mark_cuts(frames):
            """Cuts found by the pictures (ThumbnailCuts between samples, FadeCuts): a coarse boundary at the processed
            frame of each, or the first after it -- the oldest still held, for a fade decided after its frame was."""
            first_pos = position - len(pending) + 1
            hits = []
            for k in frames:
                j = next((j for j, (sig, _img) in enumerate(pending) if sig.index >= k), None)
                if j is not None and first_pos + j > 0:  # the video's first frame starts a segment anyway
                    sig = pending[j][0]
                    sig.forced_kind = "cut"
                    sig.cut_at = next((c[:2] for c in sig.changes if c[0] == k), None)  # sampled: on its frame
                    hits.append(first_pos + j)
            mark(hits, "medium", exact=False)  # a sampled cut starts on the frame found, or that changed most (finalize)
            for p in hits:  # kept out by a boundary near it (mark's gap): no cut there, nor later on that frame
                if not (sig := pending[p - first_pos][0]).is_boundary or sig.level == "fine":
                    sig.forced_kind, sig.cut_at = "", None

        def release(keep: int):
            """Finalize pending frames until ``keep`` remain; yield the segments that close."""
            while len(pending) > keep:
                pos = appended - len(pending)
                with interrupts_held():  # a frame taken off ``pending`` is decided and handed on whole (its --curve row)
                    finalize(*pending.popleft(), pos)
                maps.pop(pos - settle, None)  # what moved_across reads no more
                thumbs.pop(pos - settle, None)
                if (gone := sample_frames.pop(pos - settle, None)) is not None:
                    while steps and next(iter(steps)) <= gone:
                        del steps[next(iter(steps))]
                while ready:
                    yield ready.popleft()

        def fade_hold() -> int:
            """Frames to hold while a fade through black is open, so that its cut lands on the black's middle: those
            from the middle so far on, and the boundary gap before it (a boundary there gives way to the cut, as one
            still held does), up to FADE_HOLD seconds more than ``hold`` (longer, on the oldest held)."""
            first = fades.open_from
            if first is None:
                return 0
            return min(sum(1 for sig, _img in pending if sig.index >= first) + gap, hold + extra_fade_hold)

        def decide_the_rest():
            """The boundaries the detectors still hold, decided from the frames seen (the end of a video)."""
            if not sampled:
                propose_cuts(range(max(1, position - settle + 1), position + 1), position)
            mark(stream.flush(), "medium")
            mark_cuts(thumb_cuts.flush())
            mark(action_stream.flush(), "fine")

        in_step = False  # True while one frame goes through the detectors: an interrupt there leaves them mid-frame
        try:
            for f, feat, res in triples:
                in_step = True
                position += 1
                error = res[0] if res is not None else float("nan")
                feat32 = feat.float()
                fmap = feat32.numpy()
                maps[position] = fmap.ravel()
                fade_cuts = []
                if sampled:  # every original frame since the last sample: its thumbnail change, and its thumbnail
                    sample_frames[position] = f.index
                    steps.update((c[0], c[2]) for c in getattr(f, "changes", ()))
                    for c, thumb in zip(getattr(f, "changes", ()), getattr(f, "thumbnails", ())):
                        fade_cuts += fades.update(c[0], thumb)
                elif (thumb := thumbnail_of(f)) is not None:
                    thumbs[position] = thumb
                    fade_cuts = fades.update(f.index, thumb)
                bounds = stream.update(error, feat32.mean(dim=(1, 2)).numpy(), fmap)
                fine = action_stream.update(error, None)
                ent = getattr(detector, "entropy", float("nan")) if res is not None else float("nan")
                sig = FrameSignal(f.index, f.time, error, ent, detector.signal() if res is not None else float("nan"),
                                  spatial_spread(res[1].numpy()) if res is not None else float("nan"),
                                  changes=getattr(f, "changes", ()))
                pending.append((sig, f.image.copy() if keep_keyframes else None))
                appended += 1  # frames ever pending: the position of the oldest pending is appended - len(pending)
                mark(bounds, "medium")
                mark_cuts(fade_cuts)
                if not sampled:
                    errs[position], spreads[position] = error, sig.spread
                    errs.pop(position - settle - 9 - reach, None)
                    spreads.pop(position - settle - 9 - reach, None)
                    propose_cuts([position - settle], position)
                if sig.changes:  # a sampled run: cuts between the processed frames (every original frame fed)
                    mark_cuts([k for c in sig.changes for k in thumb_cuts.update(c[0], c[2])])
                mark(fine, "fine")
                in_step = False
                yield from release(max(hold, fade_hold()))
            decide_the_rest()
            yield from release(0)
            if seg is not None:
                yield seg.close(video, number, end=final_end())
        except (KeyboardInterrupt, DeviceLost):
            # Keep what was computed (Ctrl-C, or a camera lost mid-run).  Between frames -- nearly always,
            # since the encoder and the predictor take most of the time -- the detectors decide what they
            # still hold, as at the end of a video that stopped here, so that no kept segment hides a
            # boundary not yet confirmed.  Inside a frame's detector step their state is half-updated:
            # then only what was already decided is kept.
            while ready:  # closed by a frame the interrupt came in the middle of
                yield ready.popleft()
            if not in_step:
                decide_the_rest()
            yield from release(0)
            if seg is not None:
                yield seg.close(video, number, partial=True)
            raise


STILL = 1e-4  # a processed frame whose feature map moved by less than this share of its size is the same picture
# a still picture replaced by another in one frame: the map moves by STILL_CUT of its size or more, every frame near it
# by STILL_NEAR or less (set from a user trial's slide decks: 0.29-0.57 at a slide change, the codec's refresh of the
# new picture 0.002-0.033; a codec keyframe in a frozen stretch 0.02-0.03; camera footage 0.047 and more)
STILL_CUT, STILL_NEAR = 0.1, 0.04

SCALE_SAMPLED_THRESHOLD = True  # benchmarks/fast_path.py compares


def frames_apart(seconds: float, rate: float) -> int:
    """The fewest whole frames at ``rate`` that span at least ``seconds`` (at least 1): two boundaries closer than that
    are within ``seconds`` of each other (--min-gap)."""
    return max(1, math.ceil(min(seconds * rate, 1e9) - 1e-9))


def sampled_scale(window: int, seconds: float, native_fps: float | None) -> float:
    """A sampled run's action threshold, relative to the full-rate one: the level-change score
    is a difference of two window means in standard deviations, whose spread under noise
    grows as 1/sqrt(window); fewer samples per window would fire more often on the same
    footage.  Scaling by sqrt(full-rate window / sampled window) keeps the full-rate false-alarm rate."""
    if not SCALE_SAMPLED_THRESHOLD or not native_fps:
        return 1.0
    full = max(2, int(round(seconds * native_fps)))
    return math.sqrt(full / window) if full > window else 1.0


FADE_REACH = 2.0  # seconds from a picture into black and from black back to one that FadeCuts reads as a fade
# seconds of frames held beyond the usual while a fade through black is open, so that its cut lands on the black's
# middle (a black run and fade-in longer than about twice this land it on the oldest frame held).  A bound on memory
# and latency: `ease summarize` holds each pending frame's picture (2 s of 1080p at 25 fps: 300 MB more while it lasts)
FADE_HOLD = 2.0
PLACE_REACH = 2  # samples back from the marked one that place() searches
PLACE_BETWEEN_SAMPLES = True  # sampled runs: boundaries on their exact frame (benchmarks/fast_path.py compares)
PREFETCH = True  # decode and resize on their own thread (benchmarks/flag.py compares)
OVERLAP = True  # the compiled encoder works on the next batch while the predictor learns (benchmarks/flag.py compares)


def encode_batches(encoder, frames: Iterable, n: int) -> Iterator[tuple]:
    """(frames, features) for every ``n`` frames: one encoder call per batch.

    Decoding and resizing (``encoder.prepare``) run on a thread of their own, one batch ahead,
    while this thread runs the encoder and whatever consumes the features (the online
    predictor): OpenCV and torch release the GIL, so the two overlap on two cores."""
    if not hasattr(encoder, "prepare") or not PREFETCH:  # an encoder that is only a callable on frames, or asked not to
        for batch in _batched(frames, n):
            yield batch, encoder([f.image for f in batch])
        return
    ahead: queue.Queue = queue.Queue(maxsize=2)
    stop = threading.Event()
    done = object()

    def produce():
        # Ctrl-C and SIGTERM go to the main thread, which acts on them: one that the kernel handed to this thread
        # could cut a read of the decoder short (EINTR), end the stream there and have it warned of as a short file
        if hasattr(signal, "pthread_sigmask"):
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        try:
            for batch in _batched(frames, n):
                item = (batch, encoder.prepare([f.image for f in batch]))
                while not stop.is_set():
                    try:
                        ahead.put(item, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            ahead.put(done)
        except BaseException as e:  # noqa: BLE001  a decoding error reaches the consumer, as if raised here
            ahead.put(e)

    worker = threading.Thread(target=produce, name="decode", daemon=True)
    worker.start()
    # only an encoder that works asynchronously (the compiled one) gains from running a batch ahead;
    # it hands each batch's features out one batch later, so segments close up to ``n`` frames later too
    overlap = OVERLAP and getattr(encoder, "compiled", None) is not None
    in_flight = None  # (frames, features to come) of the batch the encoder is working on
    try:
        while True:
            item = ahead.get()
            if item is done:
                break
            if isinstance(item, BaseException):
                raise item
            batch, x = item
            if not overlap:
                yield batch, encoder.encode(x)
                continue
            started = (batch, encoder.compiled.submit(x))  # the next batch encodes while the consumer learns from this one
            if in_flight is not None:
                yield in_flight[0], in_flight[1]()
            in_flight = started
        if in_flight is not None:
            yield in_flight[0], in_flight[1]()
    finally:
        stop.set()
        worker.join(timeout=5.0)  # it ends within one frame's decode: the source is safe to close after this


def _batched(it: Iterable, n: int):
    batch = []
    for x in it:
        batch.append(x)
        if len(batch) == n:
            yield batch
            batch = []
    if batch:
        yield batch
