"""Sampled runs (--fps) label freezes, resumes and cuts with the kinds the full-rate run gives.

A sampled run's boundary starts inside the interval of a sample whose error still predicts
across frames from before the change (a freeze's first sample sees the motion up to the
freeze), place() may move it back to a sample before the one where the error changed, and
8 samples of "level before" reach back past a short freeze.  Each of these once flipped the
kind: a freeze labelled ``rise`` at 12.5 fps, a resume labelled ``drop`` at 5 fps."""

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from ease_cli import api
from ease_cli.core.boundaries import boundary_kind
from ease_cli.core.pipeline import Perceiver, PerceptionConfig
from ease_cli.synthetic import make_video

EXPECTED = {"cut": "cut", "freeze": "drop", "resume": "rise"}


def test_the_settled_error_tells_a_drop_from_a_rise_and_the_first_sample_tells_a_cut():
    # the freeze's first sample still saw motion (0.27 over a level of 0.13); the next is frozen
    assert boundary_kind(before=0.13, at=0.27, after=0.18, spread=0.93) == "rise"
    assert boundary_kind(before=0.13, at=0.27, after=0.18, spread=0.93, settled=0.0005) == "drop"
    # a resume from a frozen level: whichever sample is read, the error went up
    assert boundary_kind(before=0.001, at=0.0013, after=0.14, spread=0.9, settled=0.14) == "rise"
    # a cut's spike is on the sample it starts in, whatever the settled error says
    assert boundary_kind(before=0.1, at=3.0, after=0.15, spread=0.97, settled=0.15) == "cut"
    assert boundary_kind(before=0.1, at=0.05, after=0.05, spread=0.9, settled=None) == "drop"  # default: ``at``


def _freeze_stream(step, before, after, freeze=(60, 20), n=140, native=25.0, seed=0):
    """(frame, feature map, observe() result) of a run over every ``step``-th frame of a moving picture
    frozen over ``freeze``: L_E ``before`` per sample of motion up to the freeze and ``after`` from the
    resume on (noise 15%), 0.001 while frozen; thumbnail changes 2.4 grey levels a moving frame."""
    rng = np.random.default_rng(seed)
    a, b = freeze[0], freeze[0] + freeze[1]
    state = rng.normal(size=(320, 7, 7)).astype(np.float32)
    out, prev = [], -1
    for j in range(0, n, step):
        frames = range(prev + 1, j + 1)
        moving = [0 < i and not a <= i < b for i in frames]
        changes = tuple((i, i / native, 2.4 + float(rng.normal(0, 0.1)) if m else 0.0) for i, m in zip(frames, moving))
        if any(moving):
            state = state + rng.normal(0, 0.5, state.shape).astype(np.float32)
        level = before if j < b else after
        err = 0.001 + level * float(np.mean(moving)) * float(np.exp(rng.normal(0, 0.15)))
        loc = torch.from_numpy((err * np.exp(rng.normal(0, 0.05, (7, 7)))).astype(np.float32))
        frame = SimpleNamespace(index=j, time=j / native, image=np.zeros((2, 2, 3), np.uint8), changes=changes)
        out.append((frame, torch.from_numpy(state.copy()), (err, loc) if j else None))
        prev = j
    return out


@pytest.mark.parametrize("step", [1, 2, 5])
@pytest.mark.parametrize("before, after", [(0.15, 0.15), (0.3, 0.14), (0.15, 0.3)])
def test_a_freeze_drops_and_its_resume_rises_at_every_rate(step, before, after):
    """At 5 fps 8 samples of "level before" the resume reach back past the 4 frozen ones into the motion
    before the freeze, and the resume's first sample (76-80) is mostly frozen: it read as a drop."""
    p = Perceiver(PerceptionConfig(encoder="tiny", fps=25.0 / step))
    segs = list(p.run_observed(_freeze_stream(step, before, after), "clip", 25.0 / step,
                               source=SimpleNamespace(fps=25.0, total_frames=140)))
    kinds = {s.start_frame: s.kind for s in segs[1:]} | {e["frame"]: e["kind"] for s in segs for e in s.inner}

    def near(frame):
        return [k for b, k in kinds.items() if abs(b - frame) <= step]

    assert near(60) == ["drop"] and near(80) == ["rise"], kinds


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """run(name, fps): the events and segments of one clip, each run once (the tiny encoder, shared)."""
    d = tmp_path_factory.mktemp("kinds")
    clips = {
        # two cuts and a freeze from 60 to 80 (the user's talk.mp4)
        "talk": make_video(d / "talk.mp4", scenes=(40, 40, 40), freeze=(60, 20), size=(160, 120), seed=3),
        # a freeze from 30 to 50, then a cut
        "early": make_video(d / "early.mp4", scenes=(60, 60), freeze=(30, 20), size=(160, 120), seed=3),
    }
    encoder = Perceiver(PerceptionConfig(encoder="tiny")).encoder
    done = {}

    def run(name, fps):
        if (name, fps) not in done:
            # kinds cut,drop: a rise does not split, yet every boundary is still in the events
            cfg = PerceptionConfig(encoder="tiny", fps=fps, kinds=("cut", "drop"))
            done[name, fps] = api.segment(d / f"{name}.mp4", perceiver=Perceiver(cfg, encoder=encoder), keep_signals=False)
        return done[name, fps], clips[name]

    return run


def _kind_at(res, frame, reach=3):
    near = [e for e in res.events if abs(e["frame"] - frame) <= reach]
    assert len(near) == 1, (frame, res.events)
    return near[0]["kind"]


@pytest.mark.parametrize("name, fps", [("talk", 12.5), ("talk", 5.0), ("early", 12.5), ("early", 5.0)])
def test_sampled_kinds_are_the_full_rate_kinds(runs, name, fps):
    (full, truth), (sampled, _) = runs(name, None), runs(name, fps)
    for b, k in zip(truth.boundaries, truth.kinds):
        assert _kind_at(full, b) == EXPECTED[k], (b, k, full.events)
        assert _kind_at(sampled, b) == _kind_at(full, b), (fps, b, k, sampled.events, full.events)


def test_a_sampled_run_asked_for_cuts_and_drops_keeps_the_freeze(runs):
    """--kinds cut,drop --fps 12.5 splits at the freeze, as the full-rate run does (it once lost it: a "rise")."""
    for fps in (None, 12.5):
        res, truth = runs("talk", fps)
        freeze = truth.boundaries[truth.kinds.index("freeze")]
        opened = [s for s in res.segments if abs(s["start_frame"] - freeze) <= 3]
        assert len(opened) == 1 and opened[0]["kind"] == "drop", (fps, res.segments)
