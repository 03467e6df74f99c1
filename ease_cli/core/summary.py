"""Eq. 6: the keyframe of a segment is its frame with the lowest prediction error."""

from __future__ import annotations

import math


def keyframe_index(errors, start: int, end: int) -> int:
    """argmin_{t in [start, end]} L_E(t), inclusive bounds, NaN (no prediction yet) ignored.

    Ties go to the earliest frame; a segment with no finite error returns ``start``.
    """
    best, pos = math.inf, start
    for t in range(start, end + 1):
        e = errors[t]
        if e == e and e < best:  # e == e excludes NaN
            best, pos = e, t
    return pos


class RunningKeyframe:
    """Streaming Eq. 6: keeps only the best frame seen so far in the open segment."""

    def __init__(self):
        self.reset()

    def reset(self):
        self.best = math.inf
        self.index = None
        self.payload = None

    def offer(self, index: int, error: float, payload=None):
        if self.index is None or (error == error and error < self.best):
            self.best = error if error == error else math.inf
            self.index = index
            self.payload = payload
