import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from ease_cli.core.boundaries import (
    EntropyDetector,
    ErrorGateDetector,
    change_position,
    detect_offline,
    entropy_score,
    make_detector,
    normalized_errors,
    window_entropy,
)


def test_eq5_normalisation():
    p = normalized_errors([1.0, 3.0])
    assert np.allclose(p, [0.25, 0.75])


def test_eq4_entropy_hand_values():
    assert math.isclose(window_entropy([2.0, 2.0]), math.log(2), rel_tol=1e-6)
    expected = -(0.25 * math.log(0.25) + 0.75 * math.log(0.75))
    assert math.isclose(window_entropy([1.0, 3.0]), expected, rel_tol=1e-6)
    assert window_entropy([1.0, 0.0]) < 1e-6
    p = np.array([1, 2, 3]) / 6
    assert math.isclose(window_entropy([1, 2, 3]), float(-(p * np.log(p)).sum()), rel_tol=1e-6)


def test_entropy_score_range():
    assert entropy_score([1.0] * 8) < 1e-9  # evenly spread error: nothing happens
    assert entropy_score([1e-3] * 7 + [10.0]) > 0.9  # one frame carries the mass
    assert entropy_score([1.0]) == 0.0


def test_change_position_cut_freeze_resume():
    normal = [0.1, 0.12, 0.09, 0.11, 0.1, 0.1]
    assert change_position(normal + [5.0, 0.1, 0.1], 1) == 6  # cut: the spike
    assert change_position(normal + [1e-4, 5e-5, 5e-5, 4e-5], 1) == 6  # freeze: first collapsed frame
    assert change_position([1e-4] * 6 + [0.1, 0.1, 0.1], 1) == 6  # resume: first frame back
    assert change_position(normal + [5.0], 3) == 6


def _stream(seed=0, n=120):
    rng = np.random.default_rng(seed)
    e = list(np.exp(rng.normal(np.log(0.1), 0.3, n)))
    e[40] = 5.0  # cut
    for i in range(70, 90):  # freeze, then resume at 90
        e[i] = 1e-5
    return e


def test_entropy_detector_finds_cut_freeze_resume():
    found = detect_offline(_stream(), EntropyDetector(window=8, threshold=0.2))
    assert found == [40, 70, 90]


def test_gate_detector_finds_cut_freeze_resume():
    found = detect_offline(_stream(), ErrorGateDetector(window=8, threshold=4.0))
    assert found == [40, 70, 90]


def test_quiet_stream_has_no_boundaries():
    rng = np.random.default_rng(1)
    e = list(np.exp(rng.normal(np.log(0.1), 0.2, 300)))
    assert detect_offline(e, make_detector("entropy")) == []
    assert detect_offline(e, make_detector("gate")) == []


def test_threshold_controls_sensitivity():
    rng = np.random.default_rng(2)
    e = list(np.exp(rng.normal(0, 0.8, 400)))
    loose = detect_offline(e, EntropyDetector(threshold=0.1))
    tight = detect_offline(e, EntropyDetector(threshold=0.4))
    assert len(tight) < len(loose)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(1e-6, 1e3), min_size=1, max_size=200), st.sampled_from(["entropy", "gate"]), st.integers(2, 16))
def test_reported_within_declared_delay_and_in_order(errors, mode, window):
    det = make_detector(mode, window=window, min_gap=1)
    seen = []
    for t, e in enumerate(errors):
        for b in det.update(e):
            assert 0 <= b <= t and t - b <= det.delay
            seen.append(b)
    seen += det.flush()
    assert seen == sorted(seen) and len(set(seen)) == len(seen)


def test_spatial_spread_hand_values():
    from ease_cli.core.boundaries import spatial_spread

    assert math.isclose(spatial_spread(np.ones((7, 7))), 1.0, rel_tol=1e-9)
    one = np.zeros((7, 7))
    one[3, 3] = 1.0
    assert spatial_spread(one) < 1e-5  # EPS keeps log finite
    half = np.zeros(4)
    half[:2] = 1.0  # two of four locations: entropy log 2 of log 4
    assert math.isclose(spatial_spread(half), 0.5, rel_tol=1e-6)


def test_boundary_kinds():
    from ease_cli.core.boundaries import boundary_kind

    assert boundary_kind(before=0.1, at=5.0, after=0.1, spread=0.97) == "cut"
    assert boundary_kind(before=0.1, at=5.0, after=0.1, spread=0.7) == "rise"  # a local one-frame surprise is no new view
    assert boundary_kind(before=0.1, at=2.0, after=1.9, spread=0.97) == "rise"  # it stays surprising: motion began
    assert boundary_kind(before=0.1, at=0.001, after=0.001, spread=0.9) == "drop"  # freeze
    # the picture after a cut is another; after a codec keyframe's one-frame surprise it is the one before
    assert boundary_kind(before=0.1, at=5.0, after=0.1, spread=0.97, moved=0.8) == "cut"
    assert boundary_kind(before=0.1, at=5.0, after=0.1, spread=0.97, moved=0.02) == "rise"
    assert boundary_kind(before=0.1, at=5.0, after=0.1, spread=0.97, moved=None) == "cut"  # too near an end to tell
