import math

from ease_cli.core.summary import RunningKeyframe, keyframe_index


def test_eq6_argmin_within_inclusive_bounds():
    e = [math.nan, 0.5, 0.2, 0.9, 0.1, 0.3]
    assert keyframe_index(e, 0, 3) == 2
    assert keyframe_index(e, 0, 5) == 4
    assert keyframe_index(e, 4, 4) == 4
    assert keyframe_index([math.nan, math.nan], 0, 1) == 0  # nothing predicted yet: first frame
    assert keyframe_index([0.2, 0.2], 0, 1) == 0  # ties: earliest


def test_running_keyframe_matches_offline():
    e = [math.nan, 0.5, 0.2, 0.9, 0.1, 0.3, 0.1]
    k = RunningKeyframe()
    for i, x in enumerate(e):
        k.offer(i, x, payload=f"img{i}")
    assert k.index == keyframe_index(e, 0, len(e) - 1) == 4
    assert k.payload == "img4"
