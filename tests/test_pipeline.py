import numpy as np

from ease_cli.core.pipeline import Perceiver, PerceptionConfig
from ease_cli.io.video import VideoSource
from ease_cli.metrics import boundary_counts


def _run(path, **kw):
    p = Perceiver(PerceptionConfig(encoder="tiny", **kw))
    src = VideoSource(str(path), fps=kw.get("fps"))
    sigs = []
    segs = list(p.run(src, "clip.mp4", kw.get("fps") or src.fps, keep_keyframes=True, on_signal=sigs.append))
    return segs, sigs


def test_segments_tile_the_video_and_find_the_events(clip):
    path, truth = clip
    segs, sigs = _run(path)
    assert segs[0].start_frame == 0 and segs[-1].end_frame == truth.frames - 1
    for a, b in zip(segs, segs[1:]):
        assert b.start_frame == a.end_frame + 1
    found = [s.start_frame for s in segs[1:]]
    assert boundary_counts(found, truth.boundaries, 2).f1 == 1.0, (found, truth.boundaries)
    assert len(sigs) == truth.frames and np.isnan(sigs[0].error)


def test_keyframe_is_the_lowest_error_frame_of_each_segment(clip):
    path, _ = clip
    segs, sigs = _run(path)
    err = {s.index: s.error for s in sigs}
    for s in segs:
        inside = [err[i] for i in range(s.start_frame, s.end_frame + 1) if np.isfinite(err[i])]
        assert err[s.keyframe] == min(inside)
        assert s.keyframe_image is not None and s.keyframe_image.shape == (120, 160, 3)


def test_seeded_runs_are_reproducible(clip):
    path, _ = clip
    a = [s.row() for s in _run(path)[0]]
    b = [s.row() for s in _run(path)[0]]
    assert a == b


def test_gate_mode_and_sampling(clip):
    path, truth = clip
    segs, _ = _run(path, mode="gate")
    assert boundary_counts([s.start_frame for s in segs[1:]], truth.boundaries, 2).recall >= 0.75
    segs, sigs = _run(path, fps=12.5)
    assert all(s.index % 2 == 0 for s in sigs)  # indices stay those of the original video
    assert boundary_counts([s.start_frame for s in segs[1:]], truth.boundaries, 3).recall >= 0.75
