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


def change_position(errors, start: int, share: float = 0.8) -> int:
    """Index (>= start) of the first frame of the new event inside a window of errors.

    Each frame from ``start`` on is scored by how far its log error lies from the median
    of the frames before it; the boundary is the first frame scoring at least ``share``
    of the best.  A cut (one huge error), a freeze (errors collapse, often in steps as
    the predictor catches up) and a resume (errors return) all land on their first frame.
    """
    x = np.log(np.asarray(errors, dtype=np.float64) + EPS)
    z = np.zeros(len(x))
    for k in range(max(start, 1), len(x)):
        z[k] = abs(x[k] - np.median(x[:k]))
    best = z.max()
    if best <= 0:
        return len(x) - 1
    return int(np.argmax(z >= share * best))


class BoundaryDetector:
    """Interface: feed L_E one frame at a time, collect boundaries."""

    delay: int = 0

    def update(self, error: float) -> list[int]:
        raise NotImplementedError

    def flush(self) -> list[int]:
        return []

    def signal(self) -> float:
        """The detector's score at the frame just fed (for curves and plots)."""
        return float("nan")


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
        self.armed = True
        self._score = 0.0
        self.entropy = float("nan")

    def update(self, error: float) -> list[int]:
        self.t += 1
        e = float(error) if np.isfinite(error) else 0.0
        self.history.append(e)
        # Errors far below the typical level are noise (compression flicker in a frozen
        # picture): lifting them to a floor keeps that noise from looking like events.
        self.errors.append(e + self.floor * float(np.median(self.history)))
        win = list(self.errors)[-self.window:]
        self.entropy = window_entropy(win) if len(win) >= 2 else float("nan")
        self._score = entropy_score(win) if len(win) == self.window else 0.0
        if self._score < self.rearm * self.threshold:
            self.armed = True
        if not (self.armed and self._score >= self.threshold):
            return []
        self.armed = False
        errs = list(self.errors)
        first = self.t - len(errs) + 1  # position of errs[0]
        lo = max(len(errs) - self.window, self.last + self.min_gap - first, 1 - first, 0)
        if lo >= len(errs):
            return []
        b = first + change_position(errs, lo)
        self.last = b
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
        self.armed = True
        self._z = 0.0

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
                if self.armed and self.t - self.last >= self.min_gap and self.t > 0:
                    out.append(self.t)
                    self.last = self.t
                self.armed = False
            elif abs(self._z) < self.threshold / 2:
                self.armed = True
        self.history.append(x)
        return out

    def signal(self) -> float:
        return self._z


MODES = ("entropy", "gate")
DEFAULTS = {"entropy": {"window": 8, "threshold": 0.2}, "gate": {"window": 8, "threshold": 4.0}}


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
