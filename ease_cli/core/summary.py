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


BLOCKS = 8  # blocks kept per part


class RunningKeyframes:
    """Streaming Eq. 6 over ``n`` equal parts of a segment whose length is not known yet.

    The frames are cut into blocks of ``size`` frames, keeping only each block's best
    frame; when there are more than ``BLOCKS`` * n blocks, neighbours merge pairwise and the
    block size doubles.  At the end the blocks (more than half of ``BLOCKS`` per part, once
    the segment is long) are grouped into n runs, cut at the block boundaries nearest an exact
    split into n, and each run's best frame is kept.  So at most ``BLOCKS`` * n payloads (images)
    are held, whatever the segment's length, and the n keyframes are the argmin of L_E over n
    parts whose ends lie within half a block of an exact split's -- a block is at most a
    quarter of a part, so within an eighth of a part, and exact while the segment is at most
    ``BLOCKS`` * n frames long.  ``n = 1`` is Eq. 6 itself.
    """

    def __init__(self, n: int = 1):
        if n < 1:
            raise ValueError("n must be at least 1")
        self.n = n
        self.size = 1
        self.blocks: list[list] = []  # [count, best error, index, payload], oldest first
        self.seen = 0

    def offer(self, index: int, error: float, payload=None) -> None:
        err = error if error == error else math.inf
        if not self.blocks or self.blocks[-1][0] >= self.size:
            self.blocks.append([0, math.inf, None, None])
        b = self.blocks[-1]
        if b[2] is None or err < b[1]:
            b[1], b[2], b[3] = err, index, payload
        b[0] += 1
        self.seen += 1
        if len(self.blocks) > BLOCKS * self.n:  # merge pairs: the older of two equal errors wins (ties go early)
            merged = []
            for i in range(0, len(self.blocks), 2):
                pair = self.blocks[i:i + 2]
                best = min(pair, key=lambda x: (x[1], x[2]))
                merged.append([sum(x[0] for x in pair), best[1], best[2], best[3]])
            self.blocks = merged
            self.size *= 2

    def overall(self) -> tuple[int, object]:
        """(index, payload) of the segment's best frame: Eq. 6, the best of the blocks (ties go early)."""
        b = min(self.blocks, key=lambda x: (x[1], x[2]))
        return b[2], b[3]

    def parts(self) -> list[tuple[int, int]]:
        """(first block, end block) of each of the n parts: each cut at the block boundary nearest the exact cut
        (p / n of the frames seen), so every part starts within half a block of where an exact split would start it."""
        k = min(self.n, len(self.blocks))
        ends, seen = [], 0
        for b in self.blocks:
            seen += b[0]
            ends.append(seen)  # frames in blocks[:j + 1]
        cuts = [0]
        for p in range(1, k):
            target = p * self.seen / k  # the frames before part p in an exact split
            first = cuts[-1] + 1  # each part holds a block at least, and leaves one for each part after it
            cuts.append(min(range(first, len(self.blocks) - (k - p) + 1), key=lambda j: (abs(ends[j - 1] - target), j)))
        return list(zip(cuts, cuts[1:] + [len(self.blocks)])) if k else []

    def best(self) -> list[tuple[int, object]]:
        """(index, payload) of each part's best frame, in order; fewer than n when fewer frames were seen."""
        out = []
        for start, end in self.parts():
            b = min(self.blocks[start:end], key=lambda x: (x[1], x[2]))
            out.append((b[2], b[3]))
        return out
