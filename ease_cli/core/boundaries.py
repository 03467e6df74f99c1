"""Event boundaries from the prediction-error stream (Eq. 4-5), streaming.

Every detector is fed one L_E value per processed frame (``update``) and answers with
the boundaries it has become sure of.  A boundary is the position (0-based, in the
processed sequence) of the first frame of a new segment.  Each detector declares
``delay``: a boundary at position b is always reported by the time position b + delay
has been fed, so a caller can hold back just ``delay`` frames and stream the rest.

* ``EntropyDetector`` -- Eq. 4-5: p_i = L_E(i) / sum_j L_E(j) over a sliding window of
  N frames, H_t = -sum_i p_i log p_i.  When the error is evenly spread H_t is log N
  (its maximum); when a few frames carry the error mass (a cut: one huge error; a
  freeze: errors collapse) it drops.  So the peaks that mark boundaries are peaks of
  the normalised entropy deficit s_t = 1 - H_t / log N, picked with hysteresis, and the
  boundary is placed where, inside the window that fired, the error level changes.
* ``ErrorGateDetector`` -- the error-gating alternative: a boundary where log L_E leaves
  its running level (median of the previous N frames) by more than ``threshold``
  robust standard deviations, up or down.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

EPS = 1e-8


def normalized_errors(errors) -> np.ndarray:
    """Eq. 5: p_i = L_E(i) / sum_j L_E(j)."""
    e = np.asarray(errors, dtype=np.float64) + EPS
    return e / e.sum()


def window_entropy(errors) -> float:
    """Eq. 4: H = -sum_i p_i log p_i over one window (natural log)."""
    p = normalized_errors(errors)
    return float(-(p * np.log(p)).sum())


def entropy_score(errors) -> float:
    """1 - H / log N: 0 when the error is spread evenly, towards 1 when one frame carries it."""
    n = len(errors)
    if n < 2:
        return 0.0
    return max(0.0, 1.0 - window_entropy(errors) / math.log(n))


def change_position(values, start: int, rise_share: float = 0.8, drop_share: float = 0.3, skip=()) -> int:
    """Index (>= start) of the first frame of the new event inside a window.

    ``values`` is a per-frame change signal (L_E, or how far the features moved).  In
    log units, each frame is compared with the median of the frames before it:

    * a rise counts at once: a cut is one huge value, a resume the first of many;
    * a drop counts only if the next frame stays down: an isolated low value (a
      duplicated frame) is not an event, a freeze is.  Compressed video settles into a
      freeze over a few frames, so a drop is placed at its first frame that has fallen
      ``drop_share`` of the way, a rise at the first that reaches ``rise_share`` of its peak.

    Indices in ``skip`` (known glitches) are never chosen and never serve as reference.
    """
    x = np.log(np.asarray(values, dtype=np.float64) + EPS)
    n = len(x)
    ok = np.array([k not in skip for k in range(n)])
    rise, drop = np.zeros(n), np.zeros(n)
    for k in range(start, n):
        if not ok[k]:
            continue
        before = x[:k][ok[:k]]
        ref = np.median(before) if len(before) else (np.median(x[k + 1:][ok[k + 1:]]) if ok[k + 1:].any() else x[k])
        rise[k] = max(0.0, x[k] - ref)
        nxt = x[k + 1] if k + 1 < n else x[k]
        drop[k] = max(0.0, ref - max(x[k], nxt))
    if rise.max() <= 0 and drop.max() <= 0:
        return n - 1
    if rise.max() >= drop.max():
        return int(np.argmax(rise >= rise_share * rise.max()))
    return int(np.argmax(drop >= drop_share * drop.max()))


class BoundaryDetector:
    """Interface: feed L_E one frame at a time, collect boundaries."""

    delay: int = 0

    def update(self, error: float) -> list[int]:
        """Feed L_E of the next frame; returns the boundaries now certain."""
        raise NotImplementedError

    def flush(self) -> list[int]:
        return []

    def signal(self) -> float:
        """The detector's score at the frame just fed (for curves and plots)."""
        return float("nan")

    def retract(self, b: int) -> None:
        """A later stage rejected boundary ``b`` (a glitch): forget it, and listen again.

        Detectors keep ``fired`` (boundaries reported), ``last`` (the latest one) and ``armed``.
        """
        if b in self.fired:
            self.fired.remove(b)
        self.last = self.fired[-1] if self.fired else -(10**9)
        self.armed = True


@dataclass
class EntropyDetector(BoundaryDetector):
    """Eq. 4-5 with hysteresis: fire when s_t = 1 - H_t / log N rises through ``threshold``.

    The boundary is then placed inside the window that fired (``change_position``),
    and the detector re-arms once the score has fallen below ``rearm * threshold``.
    Causal; a boundary is reported at most N - 1 frames after it happens.
    Errors are lifted by a small floor (``floor`` times the median error of the last
    ``context`` frames) before Eq. 5, so that near-zero errors count as "nothing
    happening" rather than as a distribution of their own.
    """

    window: int = 8
    threshold: float = 0.2
    min_gap: int = 4
    rearm: float = 0.5
    floor: float = 0.05  # noise floor, as a share of the typical error
    context: int = 250  # frames over which the typical error is measured

    def __post_init__(self):
        if self.window < 2:
            raise ValueError("window must be at least 2")
        self.delay = self.window - 1
        self.errors: deque = deque(maxlen=2 * self.window)  # the window plus as much context before it
        self.history: deque = deque(maxlen=self.context)
        self.t = -1  # position of the last frame fed
        self.last = -(10**9)
        self.fired: list[int] = []
        self.masked: set[int] = set()
        self.armed = True
        self._score = 0.0
        self.entropy = float("nan")
        self.strengths: dict[int, float] = {}  # boundary -> the score that fired it

    def retract(self, b: int) -> None:
        super().retract(b)
        self.masked.update((b, b + 1))  # the bad frame and the way back from it

    def update(self, error: float) -> list[int]:
        self.t += 1
        self.masked = {m for m in self.masked if m > self.t - 2 * self.window}
        e = float(error) if np.isfinite(error) else 0.0
        self.history.append(e)
        # Errors far below the typical level are noise (compression flicker in a frozen
        # picture): lifting them to a floor keeps that noise from looking like events.
        self.errors.append(e + self.floor * float(np.median(self.history)))
        first = self.t - len(self.errors) + 1
        # frames a later stage called glitches take no part (nor does the way back from them)
        win = [e for i, e in enumerate(self.errors) if first + i not in self.masked][-self.window:]
        self.entropy = window_entropy(win) if len(win) >= 2 else float("nan")
        # Until N frames have been seen the window is what there is (at least 4 frames),
        # so an event in the first second of a video is not lost.
        self._score = entropy_score(win) if len(win) >= min(self.window, 4) else 0.0
        if self._score < self.rearm * self.threshold:
            self.armed = True
        if not (self.armed and self._score >= self.threshold):
            return []
        self.armed = False
        values = list(self.errors)  # already lifted by the floor
        first = self.t - len(values) + 1  # position of values[0]
        lo = max(len(values) - self.window, self.last + 1 - first, 0)
        if lo >= len(values):
            return []
        b = first + change_position(values, lo, skip={m - first for m in self.masked})
        if self.fired and b - self.last < self.min_gap:  # too near the last boundary: none (not one moved to the gap's end)
            return []
        self.last = b
        self.fired.append(b)
        self.strengths[b] = self._score  # the score that fired it
        return [b]

    def signal(self) -> float:
        return self._score


@dataclass
class ErrorGateDetector(BoundaryDetector):
    window: int = 8
    threshold: float = 4.0
    min_gap: int = 4
    floor: float = 0.25  # smallest robust std in log units: keeps near-constant errors from triggering

    def __post_init__(self):
        self.delay = 0
        self.history: deque = deque(maxlen=self.window)
        self.t = -1
        self.last = -(10**9)
        self.fired: list[int] = []
        self.armed = True
        self._z = 0.0
        self.strengths: dict[int, float] = {}

    def update(self, error: float) -> list[int]:
        self.t += 1
        if not np.isfinite(error):
            return []
        x = math.log(error + EPS)
        out = []
        if len(self.history) >= max(2, self.window // 2):
            h = np.asarray(self.history)
            med = float(np.median(h))
            mad = float(np.median(np.abs(h - med))) * 1.4826
            self._z = (x - med) / max(mad, self.floor)
            if abs(self._z) >= self.threshold:
                if self.armed and (not self.fired or self.t - self.last >= self.min_gap):
                    out.append(self.t)
                    self.last = self.t
                    self.fired.append(self.t)
                    self.strengths[self.t] = abs(self._z)
                self.armed = False
            elif abs(self._z) < self.threshold / 2:
                self.armed = True
        self.history.append(x)
        return out

    def signal(self) -> float:
        return self._z


@dataclass
class LevelDetector(BoundaryDetector):
    """Action events inside a shot: where the level of log L_E changes and stays changed.

    An action that starts, stops or changes inside a continuous shot moves the error's
    level (a walk is a steady stream of surprise, a pause a quiet one) without the
    one-frame spike of a cut that Eq. 4-5 catch.  The score at position c is the
    two-sample change of log L_E between the ``window`` frames before c and the
    ``window`` frames from c on, in pooled standard deviations (plus ``spread``, so that
    a near-constant stream does not fire on wiggles).  A boundary is a score of at least
    ``threshold`` that is the largest within ``min_gap`` either side; its ``strength`` is
    that score.  Errors are lifted by ``floor`` times their running median before the log,
    so the codec's small periodic blips in a frozen picture move no level; errors below that lift (a frozen
    picture's) do not enter the running median, so a long freeze does not pull the lift down in its middle.  The first
    ``warmup`` frames are left out: the predictor's error falls over them as its hidden
    state fills, and that settling is not an event.
    Delay: ``window - 1 + min_gap`` frames.  Constants chosen on the tuning split of
    benchmarks/actions.py.
    """

    window: int = 12  # the pipeline's defaults at 25 fps (PerceptionConfig.action_*, in seconds)
    threshold: float = 0.75
    min_gap: int = 6
    floor: float = 0.05
    spread: float = 0.1
    context: int = 250
    warmup: int = 10

    def __post_init__(self):
        if self.window < 2:
            raise ValueError("window must be at least 2")
        self.delay = self.window - 1 + self.min_gap
        self.x: deque = deque(maxlen=2 * self.window)
        self.history: deque = deque(maxlen=self.context)
        self.scores: dict[int, float] = {}
        self.t = -1
        self.last = -(10**9)
        self.fired: list[int] = []
        self.strengths: dict[int, float] = {}
        self.armed = True
        self._score = 0.0

    def update(self, error: float) -> list[int]:
        self.t += 1
        e = float(error) if np.isfinite(error) else 0.0
        w = self.window
        if self.t < self.warmup:
            return []
        # A frozen picture's error (far below the lift) leaves the running median alone: else, some way into a long
        # freeze, the median would fall to the freeze's own error, the lift with it, and the level of log L_E
        # would step down in the middle of the still picture -- a boundary where nothing changed.
        if not self.history or e >= self.floor * float(np.median(self.history)):
            self.history.append(e)
        self.x.append(math.log(e + self.floor * float(np.median(self.history)) + EPS))
        if len(self.x) == 2 * w:
            x = np.asarray(self.x)
            a, b = x[:w], x[w:]
            sd = math.sqrt((a.var() + b.var()) / 2) + self.spread
            self._score = abs(b.mean() - a.mean()) / sd
            self.scores[self.t - w + 1] = self._score
        return self._decide(self.t - w + 1 - self.min_gap)

    def _decide(self, c: int) -> list[int]:
        out = []
        s = self.scores.get(c)
        if s is not None and s >= self.threshold and c - self.last > self.min_gap:
            near = [self.scores.get(k, 0.0) for k in range(c - self.min_gap, c + self.min_gap + 1) if k != c]
            # the largest in its neighbourhood (ties go to the earlier position)
            if all(s > v for v in near[self.min_gap:]) and all(s >= v for v in near[:self.min_gap]):
                out.append(c)
                self.last = c
                self.fired.append(c)
                self.strengths[c] = s
        self.scores.pop(c - self.min_gap - 1, None)
        return out

    def flush(self) -> list[int]:
        out = []
        for c in range(self.t - self.window + 2 - self.min_gap, self.t + 1):
            out += self._decide(c)
        return out

    def signal(self) -> float:
        return self._score


class TransientFilter:
    """Drops boundaries where the picture jumps away and comes back: a glitch, a flash.

    An event boundary is a lasting change.  A corrupt or flashed frame also makes a
    large prediction error, but within ``lookahead`` frames the picture is back where it
    was.  Fed one pooled feature vector (and feature map) per processed frame and the
    detector's candidate positions.
    A candidate is a transient when either

    * its jump away from the previous frame is large (over ``large`` times the median
      frame-to-frame step) and some frame within the lookahead is back within
      ``ratio`` of that jump from the previous frame, or
    * its error is a spike (over ``large`` times the median error) and the next frame's
      error is as high (the way out of a bad frame surprises as much as the way in),
      after which the error falls back below ``ratio / 2`` of the spike, with the picture back (a frame after
      them within ``large`` median steps, or ``ratio`` of the jump, of the frame before).  After a cut
      the predictor is right again from the second frame of the new shot, but on another picture, or
    * nothing lasting changed across it: over the ``settle`` frames either side, the
      mean feature map (cosine distance of the mean maps, so that where things are
      counts as well as what) moved by less than ``still`` and the error's level (its
      median) by less than a factor e^``level``.
      A codec's periodic keyframe in a still picture surprises the predictor for one
      frame (Room-L0 with its fixed camera: an I-frame every 12 frames became a "cut"
      each time); a cut changes the picture, a freeze or a motion that starts changes
      the level.  ``settle`` 0 turns this rule off.  Constants chosen on the tuning
      split of benchmarks/actions.py and benchmarks/quality.py (docs/benchmarks.md).

    Candidates are confirmed ``horizon`` = max(lookahead, settle) frames after them.
    """

    def __init__(self, lookahead: int = 3, ratio: float = 0.5, large: float = 3.0, history: int = 64, on_drop=None,
                 settle: int = 12, still: float = 0.04, level: float = 0.45):
        self.lookahead, self.ratio, self.large = lookahead, ratio, large
        self.settle, self.still, self.level = settle, still, level
        self.horizon = max(lookahead, settle)
        self.on_drop = on_drop
        self.keep = max(history, 2 * settle + 2)
        self.vecs: dict[int, np.ndarray] = {}
        self.maps: dict[int, np.ndarray] = {}  # flattened feature maps, for what lasted (the last 2 * settle + 1)
        self.errs: dict[int, float] = {}
        self.steps: deque = deque(maxlen=history)
        self.levels: deque = deque(maxlen=history)
        self.candidates: list[int] = []
        self.settling: list[int] = []  # past the glitch test, waiting to see what lasted
        self.t = -1
        self.dropped: list[int] = []

    def update(self, vec: np.ndarray, candidates=(), error: float = float("nan"), feature_map=None) -> list[int]:
        """``vec``: the frame's pooled features; ``feature_map``: its whole map (``vec`` when not given)."""
        self.t += 1
        if self.settle > 0:
            self.maps[self.t] = np.asarray(vec if feature_map is None else feature_map, dtype=np.float32).ravel()
            self.maps.pop(self.t - 2 * self.settle - 1, None)
        vec = np.asarray(vec, dtype=np.float64)
        if self.t - 1 in self.vecs:
            self.steps.append(float(np.linalg.norm(vec - self.vecs[self.t - 1])))
        self.vecs[self.t] = vec
        self.vecs.pop(self.t - self.keep, None)
        if np.isfinite(error):
            self.errs[self.t] = float(error)
            self.levels.append(float(error))
        self.errs.pop(self.t - self.keep, None)
        self.candidates += list(candidates)
        return self._decide(final=False)

    def _decide(self, final: bool) -> list[int]:
        # a glitch is told ``lookahead`` frames on (and forgotten by the detector at once, so that
        # a change just after it can still fire); whether anything lasted, ``settle`` frames on
        passed, self.candidates = self._test(self.candidates, self.lookahead, self._transient, final)
        self.settling += passed
        out, self.settling = self._test(self.settling, self.settle, self._unchanged, final)
        return out

    def _test(self, waiting: list[int], horizon: int, rejects, final: bool) -> tuple[list[int], list[int]]:
        """(passed, still waiting) of the candidates ``waiting``: each is tested by ``rejects`` once
        ``horizon`` frames have come after it (at the end of the stream, at once) and dropped if it fails."""
        passed, wait = [], []
        for b in waiting:
            if not final and self.t < b + horizon:
                wait.append(b)
            elif rejects(b):
                self._drop(b)
            else:
                passed.append(b)
        return passed, wait

    def _drop(self, b: int) -> None:
        self.dropped.append(b)
        if self.on_drop:
            self.on_drop(b)

    def _transient(self, b: int) -> bool:
        prev = self.vecs.get(b - 1)
        cur = self.vecs.get(b)
        if prev is None or cur is None or not self.steps:
            return False
        jump = float(np.linalg.norm(cur - prev))
        if jump > self.large * float(np.median(self.steps)):
            later = [self.vecs[k] for k in range(b + 1, b + self.lookahead + 1) if k in self.vecs]
            if any(float(np.linalg.norm(v - prev)) < self.ratio * jump for v in later):
                return True
        e = self.errs.get(b)
        if e is None or not self.levels or e <= self.large * float(np.median(self.levels)):
            return False
        after = [self.errs[k] for k in range(b + 1, b + self.lookahead + 1) if k in self.errs]
        if not (len(after) >= 2 and after[0] >= self.ratio * e and min(after[1:]) < self.ratio / 2 * e):
            return False
        # ... and the picture is back where it was: a cut through one black or flashed frame spikes twice too, and
        # the predictor is right again on the new shot, but the frames after it are another picture
        later = [self.vecs[k] for k in range(b + 2, b + self.lookahead + 1) if k in self.vecs]
        back = max(self.ratio * jump, self.large * float(np.median(self.steps)))
        return any(float(np.linalg.norm(v - prev)) < back for v in later)

    def _unchanged(self, b: int) -> bool:
        if self.settle <= 0:
            return False
        before, after = either_side(self.maps, b, self.settle)
        e_before, e_after = either_side(self.errs, b, self.settle)
        if min(len(before), len(after), len(e_before), len(e_after)) < 2:
            return False  # too near the start or the end to tell
        moved = picture_change(before, after)
        ratio = (float(np.median(e_after)) + EPS) / (float(np.median(e_before)) + EPS)
        return moved < self.still and abs(math.log(ratio)) < self.level

    def flush(self) -> list[int]:
        return self._decide(final=True)


MODES = ("entropy", "gate")
# The hierarchy of boundaries, coarsest first; each level keeps every boundary of the levels above it.
LEVELS = ("coarse", "medium", "fine")
# Chosen by measured boundary F1 on the real-footage benchmark (docs/benchmarks.md).
DEFAULTS = {"entropy": {"window": 6, "threshold": 0.3}, "gate": {"window": 32, "threshold": 5.0}}


class ThumbnailCuts:
    """Cuts between the frames a sampled run processes, from every original frame's thumbnail change.

    A run with ``--fps`` encodes only some frames; a cut between two of them reaches the
    error stream only as one of many large sampled changes (fast motion looks the same),
    so the predictor's detectors can miss it.  Every original frame is still decoded, and
    the change of its colour thumbnail (frame_change; io.video.Frame.changes) is cheap: a
    cut is one frame whose change is at least ``floor`` levels and at least ``ratio`` times
    the median change of the ``context`` frames before it and of those after it.  A change
    that the next frames undo (a one- or two-frame glitch) spikes twice and is not a cut.
    Decisions are ``context`` + 2 frames late.  Constants set from bikes.mp4 on a grey
    thumbnail, kept for the colour one (benchmarks/thumbnail_cuts.py measures both on every
    cut set's tuning and test split; docs/benchmarks.md).
    """

    def __init__(self, floor: float = 20.0, ratio: float = 2.5, context: int = 5):
        self.floor, self.ratio, self.context = floor, ratio, context
        self.buf: list = []  # (index, change) of recent frames; buf[0] is frame number ``self.first`` of the stream
        self.first = 0
        self.next = 0  # the next frame (stream position) to decide

    def _spike(self, pos: int) -> bool:
        k = pos - self.first
        if not 0 <= k < len(self.buf):
            return False
        c = self.buf[k][1]
        before = [x[1] for x in self.buf[max(0, k - self.context):k]]
        after = [x[1] for x in self.buf[k + 1:k + 1 + self.context]]
        base = max(float(np.median(before)) if before else 0.0, float(np.median(after)) if after else 0.0, 1.0)
        return c >= self.floor and c >= self.ratio * base

    def _decide(self, pos: int) -> list[int]:
        if not self._spike(pos) or any(self._spike(p) for p in (pos - 2, pos - 1, pos + 1, pos + 2)):
            return []
        return [self.buf[pos - self.first][0]]

    def update(self, index: int, change: float) -> list[int]:
        """Feed one original frame; returns the cut frames now decided (the change into them)."""
        self.buf.append((index, float(change)))
        out = []
        while self.next + self.context + 2 <= self.first + len(self.buf) - 1:  # context (and the glitch check) seen after it
            out += self._decide(self.next)
            self.next += 1
        drop = max(0, self.next - self.first - self.context - 2)  # keep what is still needed before ``next``
        if drop:
            del self.buf[:drop]
            self.first += drop
        return out

    def flush(self) -> list[int]:
        """The frames still undecided at the end of the video."""
        out = []
        while self.next < self.first + len(self.buf):
            out += self._decide(self.next)
            self.next += 1
        return out


FADE_BLACK, FADE_BRIGHT, FADE_MOVED = 12.0, 36.0, 0.16  # FadeCuts: black, a picture, another picture


class FadeCuts:
    """Shot changes through black: a fade out to black, then one in to another picture.

    A fade has no one-frame surprise for the cut test, and the thumbnail never jumps (pixel_jump), so without this
    a fade between two shots is no `cut` at all.  A cut into black or out of it (a frame at least ``bright`` next to a
    black one) is the kind rule's: the fade test leaves such a run alone, so that a cut to black and one back are
    those two cuts, not three.  Fed each frame's colour thumbnail, a fade is a run of frames
    whose mean level is at most ``black`` (FADE_BLACK, 12 of 255: PySceneDetect's `detect-threshold` default) with
    a frame of at least ``bright`` (FADE_BRIGHT, 36) within ``reach`` frames before the run and another within
    ``reach`` after it, and the picture after it another: the two thumbnails, each divided by its mean level (a
    fade scales the picture), differ by at least ``moved`` (FADE_MOVED, 0.16) on average -- the same picture back
    (a light switched off and on, a frame dropped and shown black) is no shot change.  The cut is in the middle of
    the run (an editor's dip to black is centred on its cut), reported when the picture is back (``bright``), at
    most ``reach`` frames after the run.  A video that starts or ends in black, or a dark picture that never reaches
    ``bright``, has none.  benchmarks/kind_rule.py measures it.
    """

    def __init__(self, reach: int, black: float | None = None, bright: float | None = None, moved: float | None = None):
        self.reach = reach  # in frames
        self.black = FADE_BLACK if black is None else black
        self.bright = FADE_BRIGHT if bright is None else bright
        self.moved = FADE_MOVED if moved is None else moved
        self.last_bright = -(10**9)  # the last frame at least ``bright``
        self.picture = None  # its thumbnail over its mean level
        self.before = None  # the picture before the current black run (if it followed one within reach)
        self.run: tuple[int, int] | None = None  # frame numbers of the first and the last frame of that run
        self.candidate: tuple[int, int] | None = None  # (the first frame after the run, the cut's frame)
        self.level = 0.0  # the last frame's mean level
        self.hard = False  # the run began with a cut to black: the kind rule's cut, no fade

    @property
    def open_from(self) -> int | None:
        """The earliest frame a cut not yet decided may land on (the middle of the black run so far), None with none
        open (or only a run that began with a cut to black, which is the kind rule's): a caller holds its frames from
        there on, so that the cut can still be put on its frame."""
        return (self.run[0] + self.run[1] + 1) // 2 if self.before is not None and self.run and not self.hard else None

    def update(self, index: int, thumb) -> list[int]:
        """Feed one frame (every frame, in order): its number and its colour thumbnail (colour_thumbnail); returns
        the frame numbers of the cuts now decided."""
        level = float(np.mean(thumb))
        out = []
        if level <= self.black:
            if self.before is None and index - self.last_bright <= self.reach:
                self.before, self.run, self.hard = self.picture, (index, index), self.level >= self.bright
            elif self.before is not None:
                self.run = (self.run[0], index)
            self.candidate = None
        else:
            if self.before is not None and self.candidate is None:
                if self.hard or level >= self.bright:  # a cut into or out of black: the kind rule's, not a fade
                    self.before = None
                else:  # the black run ended: the cut in its middle, as an editor's dip to black is centred on its cut
                    self.candidate = (index, (self.run[0] + self.run[1] + 1) // 2)
            if self.candidate is not None and index - self.candidate[0] >= self.reach:
                self.candidate = self.before = None  # the picture did not come back within reach: no fade
        self.level = level
        if level >= self.bright:
            picture = np.asarray(thumb, dtype=np.float32) / level
            if self.candidate is not None and float(np.mean(np.abs(picture - self.before))) >= self.moved:
                out.append(self.candidate[1])
            self.candidate = self.before = None
            self.last_bright, self.picture = index, picture
        return out


STILL_SIDE, STILL_SIDE_JUMP = 0.05, 0.1  # exact_frame: a side whose mean change is this share of the other's is a still picture


def exact_frame(intervals: list[tuple], before: tuple | None = None, min_jump: float = 0.5) -> tuple[int, float, int] | None:
    """Where, between samples, a boundary found at a sampled frame really is.

    A sampled run sees a change at the first processed frame after it, or a sample or two
    later (a freeze lowers the error only once whole intervals are frozen).  ``intervals``
    are io.video.Frame.changes of the marked sample and of the samples just before it,
    oldest first: (index, time, change) of every original frame; ``before``: the frame just
    before them, if known (a change into the first one needs it).  The boundary is the
    frame where the level of the thumbnail change moves most (motion starts or stops, the
    picture freezes or resumes): the split of the frames into a before and an after that
    maximises |mean after - mean before| * sqrt(n_before * n_after / n), the classic
    single change-point statistic, which a codec's alternating small and large changes do
    not fool the way the largest one-frame jump is fooled.  Returns (index, time, which
    interval), or None when the best split moves the mean by less than ``min_jump``
    levels (nothing to place it by: it stays on the sample) -- or, into or out of a still
    picture (one side's mean at most STILL_SIDE of the other's), by less than STILL_SIDE_JUMP."""
    # frame 0's change is a made-up 0 (nothing before it), and it never starts a boundary
    frames = [(c, k) for c, k in ([(before, -1)] if before else []) + [(c, k) for k, ch in enumerate(intervals) for c in ch] if c[0] > 0]
    values = np.array([c[2] for c, _k in frames], dtype=float)
    n = len(values)
    if n < 2:
        return None
    csum = np.cumsum(values)
    best, at, at_jump, at_still = -1.0, None, 0.0, False
    for i in range(1, n):
        mean_before, mean_after = csum[i - 1] / i, (csum[-1] - csum[i - 1]) / (n - i)
        jump = abs(mean_after - mean_before)
        stat = jump * math.sqrt(i * (n - i) / n)
        if stat >= best:  # the later of equal splits: the nearer to the sample the detector chose
            best, at, at_jump = stat, i, jump
            at_still = min(mean_before, mean_after) <= STILL_SIDE * max(mean_before, mean_after)
    # the best split, and only then: is it a change at all?  A small motion that stops dead (or starts from a still
    # picture) moves the mean by less than min_jump -- a ball of 2% of the picture, 0.37 levels -- yet is unmistakable
    if at is None or at_jump < (STILL_SIDE_JUMP if at_still else min_jump):
        return None
    (index, time, _change), k = frames[at]
    return index, time, k


def make_detector(mode: str = "entropy", window: int | None = None, threshold: float | None = None, min_gap: int = 4) -> BoundaryDetector:
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}: choose {', '.join(MODES)}")
    d = DEFAULTS[mode]
    window = d["window"] if window is None else window
    threshold = d["threshold"] if threshold is None else threshold
    cls = EntropyDetector if mode == "entropy" else ErrorGateDetector
    return cls(window=window, threshold=threshold, min_gap=min_gap)


def detect_offline(errors, detector: BoundaryDetector) -> list[int]:
    """Run a detector over a whole error sequence; returns sorted boundary positions."""
    out = []
    for e in errors:
        out += detector.update(e)
    out += detector.flush()
    return sorted(out)


def spatial_spread(loc_err) -> float:
    """How evenly a frame's error is spread over the feature map.

    Normalised entropy of the error shares e_ij / sum e (Eq. 5 read over locations instead of
    frames): 1 when every location is as surprised as every other (a new view), towards 0
    when the surprise sits in one place.  It is not the α of Eq. 2: softmax(e / τ) tends to
    the uniform map as τ → ∞ and to the arg-max as τ → 0, never to e / sum e.
    """
    e = np.asarray(loc_err, dtype=np.float64).ravel()
    return window_entropy(e) / math.log(e.size) if e.size > 1 else 1.0


def either_side(values: dict, at: int, n: int, n_after: int | None = None) -> tuple[list, list]:
    """The values held for the ``n`` positions before ``at`` and for the ``n`` (or ``n_after``) after it (``at``
    itself left out)."""
    return ([values[at - k] for k in range(1, n + 1) if at - k in values],
            [values[at + k] for k in range(1, (n if n_after is None else n_after) + 1) if at + k in values])


def picture_change(before, after, centred: bool = False, channels: int = 320) -> float:
    """How far the picture moved across a boundary: the cosine distance of the mean feature map of the frames
    ``before`` it and of those ``after`` it (flattened maps), so that where things are counts as well as what.

    ``centred``: each channel's mean over the map's locations taken away first.  The encoder's features are
    non-negative and share a large part in every view (light, texture), so two unrelated pictures of one kind
    of world lie near in raw cosine: cuts between two simulator layouts, or between the demo's synthetic scenes,
    measure 0.28-0.30 raw, where a codec keyframe in a still picture measures up to 0.21; centred, 0.63-1.00
    against at most 0.38 (docs/benchmarks.md, "The kind rule").  Centring keeps what tells places apart.  A stream
    that is no such map (the Mode 2 signal of `ease track`, one number a frame) is read raw."""
    m0, m1 = np.mean(before, axis=0), np.mean(after, axis=0)
    if centred and m0.size > channels and m0.size % channels == 0:  # flattened (channels, rows, columns) maps
        m0, m1 = ((c - c.mean(axis=1, keepdims=True)).ravel() for c in (m0.reshape(channels, -1), m1.reshape(channels, -1)))
    return max(0.0, 1.0 - float(m0 @ m1) / (float(np.linalg.norm(m0) * np.linalg.norm(m1)) + EPS))


THUMB_SIDE = 16  # colour thumbnail side, for pixel_change


def colour_thumbnail(image) -> np.ndarray | None:
    """A THUMB_SIDE x THUMB_SIDE colour thumbnail of a frame (float32, 0-255), for pixel_change; None for no image."""
    if image is None:
        return None
    import cv2

    step = max(1, min(image.shape[:2]) // (4 * THUMB_SIDE))  # every step-th pixel first: a 1080p frame's area resize costs ms
    return cv2.resize(image[::step, ::step], (THUMB_SIDE, THUMB_SIDE), interpolation=cv2.INTER_AREA).astype(np.float32)


def pixel_change(before, after) -> float:
    """How far the picture moved across a boundary in pixels: the mean absolute difference, in levels of 0-255,
    of the mean colour thumbnail of the frames ``before`` it and of those ``after`` it.  What the feature maps
    barely see: a cut between two flat or graded pictures (slides, title cards, animation) that share a fixed
    part moves the centred feature map by 0.16-0.47 and the channel means by 0.07-0.33 (a flat colour carries
    few features), and every colour by tens of levels."""
    return float(np.mean(np.abs(np.mean(after, axis=0) - np.mean(before, axis=0))))


def pixel_jump(thumbs: dict, at: int, n_before: int, n_after: int) -> float | None:
    """How far the colour thumbnail moved into the frame at ``at``, over the larger of the medians of the same
    one-frame change between the other frames ``n_before`` before it and ``n_after`` after it (None where no such
    pair is held).  The larger side's: where one side is still (a freeze, black) its changes are 0 and a median over
    both sides would halve.

    A cut moves the thumbnail in one frame far more than motion moves it between neighbours (5-244x at the cuts of
    benchmarks/kind_rule.py's sets, 11.5x and more on its tuning split); a codec's periodic keyframe in a moving,
    textured picture surprises the features as a cut does and leaves the thumbnail's own motion as it was (0.4-1.7x
    at the ten such false cuts of two synthetic panning shots)."""
    steps = {q: frame_change(thumbs[q - 1], thumbs[q]) for q in range(at - n_before + 1, at + n_after + 1)
             if q - 1 in thumbs and q in thumbs}
    return step_jump(steps, at, n_before, n_after)


def step_jump(steps: dict, at: int, n_before: int, n_after: int) -> float | None:
    """pixel_jump from each frame's thumbnail change (``steps``: frame -> frame_change into it): the change into
    ``at`` over the larger of the medians of the changes into the other frames ``n_before`` before it and ``n_after``
    after it.  A sampled run has these for every original frame (io.video.Frame.changes), not the thumbnails."""
    if at not in steps:
        return None

    def median_step(qs) -> float | None:
        held = [steps[q] for q in qs if q in steps]
        return float(np.median(held)) if held else None

    sides = [m for m in (median_step(range(at - n_before + 1, at)), median_step(range(at + 1, at + n_after + 1))) if m is not None]
    if not sides:
        return None
    return steps[at] / (max(sides) + 0.1)  # + 0.1 level: a still picture


def frame_change(before, after) -> float:
    """How far one frame's colour thumbnail moved from the last one's, in levels of 0-255 (ThumbnailCuts reads it for
    every original frame of a sampled run: io.video.Frame.changes).  Colour, not grey: two pictures of one brightness
    and other colours (slides, title cards) are a cut that a grey thumbnail barely sees."""
    return float(np.mean(np.abs(after - before)))


BOUNDARY_KINDS = ("cut", "drop", "rise")
# The cut test of boundary_kind: the spike over the level before, how far the next frame falls back, how evenly
# the spike covers the picture (spatial_spread), and how far the picture moved across it (picture_change, centred);
# or, where the frames are at hand, how far its colour thumbnails moved (pixel_change), with a spread of its own:
# a part of the picture that stays across a cut (a logo, a caption) is not surprised, and the pixels say directly
# what the spread says of the features.  benchmarks/kind_rule.py measures other values on a tuning split.
CUT_JUMP, CUT_BACK, CUT_SPREAD, CUT_MOVED = 3.0, 0.7, 0.9, 0.5
CUT_PIXELS, CUT_PIXELS_SPREAD = 20.0, 0.85
CUT_PIXEL_JUMP = 3.0  # pixel_jump a cut needs, where the frames are at hand: the thumbnail itself jumps


def cut_spike(before: float, at: float, after: float, spread: float) -> bool:
    """The L_E part of the cut test: a one-frame surprise spread widely enough for either branch of boundary_kind."""
    return at >= CUT_JUMP * before and after <= CUT_BACK * at and spread >= min(CUT_SPREAD, CUT_PIXELS_SPREAD)


def boundary_kind(before: float, at: float, after: float, spread: float, settled: float | None = None,
                  moved: float | None = None, pixels: float | None = None, jump: float | None = None) -> str:
    """What kind of change a boundary is, from L_E around it.

    * ``cut``: a one-frame surprise — at least CUT_JUMP (3) x the level before, back below CUT_BACK
      (0.7) of it on the next frame — after which the picture is another: over the whole map (spread
      >= CUT_SPREAD, 0.9) with ``moved`` (picture_change across it, centred; None where too near a
      video's start or end to tell) at least CUT_MOVED (0.5); or, where the frames are at hand, with
      ``pixels`` (pixel_change across it) at least CUT_PIXELS and spread >= CUT_PIXELS_SPREAD.  A
      codec's periodic keyframe in a still or slow picture surprises as a cut does, and leaves the
      picture as it was.  Where the frames are at hand, either way the colour thumbnail must jump at the
      frame: ``jump`` (pixel_jump) at least CUT_PIXEL_JUMP (3) -- a keyframe in a moving, textured picture
      passes the other tests, since the picture moves across it anyway.
    * ``drop``: the picture became easier to predict (motion stopped, a freeze).
    * ``rise``: it became harder to predict (motion started, an action began, a resume).

    ``before``: the level before the boundary; ``at``, ``after``, ``spread``: of the frame it
    starts on and the next.  ``settled`` (default ``at``) is the error that tells a drop from a
    rise: in a sampled run, that of the first sample wholly in the new state.  The sample a
    boundary starts in still predicts across frames from before it (a freeze's first sample
    sees the motion up to the freeze), so its own error can lie on the wrong side of
    ``before``; the cut test still reads it, since a cut's spike is there.
    """
    if cut_spike(before, at, after, spread) and (jump is None or jump >= CUT_PIXEL_JUMP):
        if spread >= CUT_SPREAD and (moved is None or moved >= CUT_MOVED):
            return "cut"
        if pixels is not None and pixels >= CUT_PIXELS and spread >= CUT_PIXELS_SPREAD:
            return "cut"
    level = at if settled is None else settled
    return "drop" if level < before else "rise"


class BoundaryStream:
    """A detector and the glitch filter as one stream over processed frames.

    Positions count processed frames from 0.  The first frame has no error (nothing
    predicted it), so the detector starts at the second: its positions are ours - 1.
    ``update`` takes each frame's L_E and its pooled features; ``delay`` bounds how late a
    boundary is reported.
    """

    def __init__(self, detector: BoundaryDetector, glitches: TransientFilter | None = None):
        self.detector, self.glitches = detector, glitches
        if glitches is not None:
            glitches.on_drop = lambda b: detector.retract(b - 1)  # a rejected glitch is forgotten
        self.delay = detector.delay + (glitches.horizon if glitches is not None else 0)
        self.started = False

    def update(self, error: float, pooled, feature_map=None) -> list[int]:
        bounds = [b + 1 for b in self.detector.update(error)] if self.started else []
        self.started = True
        if self.glitches is not None:
            bounds = self.glitches.update(pooled, bounds, error, feature_map)
        return bounds

    def flush(self) -> list[int]:
        tail = [b + 1 for b in self.detector.flush()]
        if self.glitches is not None:
            self.glitches.candidates += tail
            tail = self.glitches.flush()
        return tail


def replay(errors, pooled, detector: BoundaryDetector, glitches: TransientFilter | None = None, feature_maps=None) -> list[int]:
    """Boundaries (processed positions) the pipeline finds, from per-frame errors, pooled features
    and feature maps (``pooled`` stands in for them when not given).

    The pipeline streams exactly this, so sweeps over detector settings can reuse one
    pass of the encoder and predictor.
    """
    stream = BoundaryStream(detector, glitches)
    out = []
    for e, v, m in zip(errors, pooled, pooled if feature_maps is None else feature_maps):
        out += stream.update(e, v, m)
    return sorted(out + stream.flush())
