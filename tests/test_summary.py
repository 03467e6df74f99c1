import math
import random

import pytest

from ease_cli.core.summary import BLOCKS, RunningKeyframes, keyframe_index


def test_eq6_argmin_within_inclusive_bounds():
    e = [math.nan, 0.5, 0.2, 0.9, 0.1, 0.3]
    assert keyframe_index(e, 0, 3) == 2
    assert keyframe_index(e, 0, 5) == 4
    assert keyframe_index(e, 4, 4) == 4
    assert keyframe_index([math.nan, math.nan], 0, 1) == 0  # nothing predicted yet: first frame
    assert keyframe_index([0.2, 0.2], 0, 1) == 0  # ties: earliest


def test_running_keyframe_matches_offline():
    e = [math.nan, 0.5, 0.2, 0.9, 0.1, 0.3, 0.1]
    k = RunningKeyframes(1)
    for i, x in enumerate(e):
        k.offer(i, x, payload=f"img{i}")
    assert k.best() == [(4, "img4")] and keyframe_index(e, 0, len(e) - 1) == 4
    nan_only = RunningKeyframes(1)
    for i in range(3):
        nan_only.offer(i, math.nan, i)
    assert nan_only.best() == [(0, 0)]


def test_n_keyframes_are_the_argmin_of_n_nearly_equal_parts_holding_a_bounded_number_of_frames():
    rng = random.Random(0)
    for _ in range(300):
        length, n = rng.randint(1, 1500), rng.randint(1, 6)
        e = [rng.random() for _ in range(length)]
        k = RunningKeyframes(n)
        held = 0
        for i, x in enumerate(e):
            k.offer(i, x, i)
            held = max(held, len(k.blocks))
        best = k.best()
        assert held <= BLOCKS * n and len(best) == min(n, length)
        # each keyframe is the argmin of a contiguous run of the segment, the runs tile it, and each run
        # starts within half a block of where an exact split into len(best) parts starts it
        bounds = [(sum(b[0] for b in k.blocks[:a]), sum(b[0] for b in k.blocks[a:z])) for a, z in k.parts()]
        assert len(bounds) == len(best) and bounds[0][0] == 0
        assert all(a + f == b for (a, f), (b, _) in zip(bounds, bounds[1:])) and sum(f for _, f in bounds) == length
        for p, (a, f) in enumerate(bounds):
            assert f >= 1 and abs(a - p * length / len(best)) <= k.size / 2
        if length <= BLOCKS * n:  # no block merged yet: the split is exact
            assert k.size == 1 and all(abs(a - p * length / len(best)) <= 0.5 for p, (a, _) in enumerate(bounds))
        if length > BLOCKS * n:  # a long segment: every part spans at least three blocks
            assert min(f for _, f in bounds) >= 3 * k.size
        for (a, f), (idx, payload) in zip(bounds, best):
            assert idx == payload == keyframe_index(e, a, a + f - 1)
        assert k.overall() == (keyframe_index(e, 0, length - 1),) * 2  # Eq. 6 over the whole segment
    with pytest.raises(ValueError):
        RunningKeyframes(0)


def test_a_short_segments_parts_are_cut_where_an_exact_split_cuts_them():
    """27 frames, -n 3 (a user trial): one merge makes blocks of two frames.  Counting blocks (5, 4, 5) made the first
    part 0-9, so frame 9, the second third's best, was taken for the first third and the second gave another."""
    e = [1.0] * 27
    e[4], e[9], e[13], e[22] = 0.5, 0.3, 0.6, 0.5  # the best of each exact third (0-8, 9-17, 18-26): 4, 9, 22
    k = RunningKeyframes(3)
    for i, x in enumerate(e):
        k.offer(i, x, i)
    assert k.size == 2
    assert [idx for idx, _ in k.best()] == [4, 9, 22]
