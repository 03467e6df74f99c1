"""Defects found in the round of 2026-12-25 (later): each test builds the case."""

import numpy as np

import ease_cli.core.boundaries as boundaries
from ease_cli.core.boundaries import pixel_jump
from ease_cli.core.pipeline import Perceiver, PerceptionConfig
from ease_cli.io.video import VideoSource
from ease_cli.synthetic import make_video


def _cuts(path, fps=None) -> list[int]:
    src = VideoSource(str(path), fps=fps)
    out = []
    for seg in Perceiver(PerceptionConfig(fps=fps)).run(src, path.name, fps or src.fps):
        out += [seg.start_frame] if seg.kind == "cut" else []
        out += [e["frame"] for e in seg.inner if e["kind"] == "cut"]
    return sorted(out)


def test_a_codec_keyframe_in_a_panning_textured_shot_is_no_cut(tmp_path, monkeypatch):
    # the encoder's keyframe every 12 frames refreshes the texture's detail: the features are surprised over the
    # whole map as at a cut, and the picture moves across it since the camera pans -- 6 cuts for 1 on this clip
    path = tmp_path / "pan.mp4"
    make_video(path, scenes=(100, 100), size=(320, 240), seed=1)
    assert _cuts(path) == [100]
    monkeypatch.setattr(boundaries, "CUT_PIXEL_JUMP", 0.0)  # the thumbnail need not jump: as before
    before = _cuts(path)
    assert 100 in before and len(before) >= 4 and all(c % 12 == 0 for c in before if c != 100)


def test_pixel_jump_is_the_frames_thumbnail_change_over_its_neighbours():
    rng = np.random.default_rng(0)
    base = rng.uniform(0, 255, (16, 16, 3)).astype(np.float32)
    thumbs = {t: base + 2.0 * t for t in range(20)}  # every frame moves by 2 levels
    thumbs.update({t: thumbs[t] + 30.0 for t in range(10, 20)})  # and at frame 10 by 32
    assert abs(pixel_jump(thumbs, 10, 5, 5) - 32.0 / 2.1) < 1e-4
    assert abs(pixel_jump(thumbs, 15, 3, 3) - 2.0 / 2.1) < 1e-4  # the jump at 10 is out of reach
    assert pixel_jump(thumbs, 0, 3, 3) is None  # no frame before it
    assert pixel_jump({0: base, 1: base}, 1, 3, 3) is None  # no other pair to compare with
    still = {t: base for t in range(10)} | {t: base + 5.0 for t in range(10, 20)}
    assert pixel_jump(still, 10, 4, 4) == 5.0 / 0.1  # a still picture replaced: far above CUT_PIXEL_JUMP
    # one side still (a freeze, black): the moving side's steps, not a median halved by the still side's zeros
    half = {t: base + 2.0 * min(t, 10) for t in range(20)}
    half[10] = half[10] + 6.0
    half.update({t: half[10] for t in range(11, 20)})
    assert abs(pixel_jump(half, 10, 5, 5) - 8.0 / 2.1) < 1e-4


def test_a_fade_through_black_between_two_shots_is_one_cut(tmp_path, monkeypatch):
    # a fade has no one-frame surprise and no thumbnail jump: it was no cut at all (or, before the thumbnail had to
    # jump, a cut at each codec keyframe inside it)
    path = tmp_path / "fade.mp4"
    truth = make_video(path, scenes=(80, 80, 80), size=(320, 240), seed=3, fade=20)
    cuts = _cuts(path)
    assert cuts == truth.boundaries  # the middle of the black: an editor's dip to black is centred on its cut
    monkeypatch.setattr(boundaries.FadeCuts, "update", lambda self, index, thumb: [])
    assert _cuts(path) == []


def _write(path, frames):
    import cv2

    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 25, (320, 240))
    for f in frames:
        w.write(np.clip(f, 0, 255).astype(np.uint8))
    w.release()


def _frames(path):
    return [f.image.astype(np.float32) for f in VideoSource(str(path))]


def test_a_cut_to_black_and_one_back_stay_two_cuts_and_a_long_fade_keeps_its_cut_inside(tmp_path):
    # with the fade test a third cut came between a cut to black and one back
    from ease_cli.synthetic import fade_gains

    a, b = tmp_path / "a.mp4", tmp_path / "b.mp4"
    make_video(a, scenes=(80,), size=(320, 240), seed=4)
    make_video(b, scenes=(80,), size=(320, 240), seed=5)
    black = [np.zeros((240, 320, 3), np.float32)] * 40
    path = tmp_path / "slug.mp4"
    _write(path, _frames(a) + black + _frames(b))
    assert _cuts(path) == [80, 120]  # a black segment between the two shots
    # a fade out, a black run and a fade in longer than the frames the pipeline holds: the cut is decided when the
    # picture is back, 30 frames after the middle of the black, and lands inside the transition
    out = [f * g for f, g in zip(_frames(a), fade_gains(80, 20, fade_in=False))]
    into = [f * g for f, g in zip(_frames(b), fade_gains(80, 40, fade_out=False))]
    path = tmp_path / "long.mp4"
    _write(path, out + black + into)
    (cut,) = _cuts(path)
    assert 100 <= cut <= 125, cut


def _thumb(level, seed):
    rng = np.random.default_rng(seed)
    t = rng.uniform(0.2, 1.8, (16, 16, 3)).astype(np.float32)
    return t / t.mean() * level


def _fades(levels_and_pictures, reach=10):
    d = boundaries.FadeCuts(reach=reach)
    return [c for i, (level, seed) in enumerate(levels_and_pictures) for c in d.update(1000 + i, _thumb(level, seed))]


def test_fade_cuts_need_a_picture_black_and_another_picture():
    fade_out = [(100 - 10 * k, 1) for k in range(10)] + [(0.5, 1)] * 3  # picture 1 darkens to black (frames 0-12)
    fade_in = [(10 * k, 2) for k in range(1, 11)]  # picture 2 from frame 13: level 10 (black still), then 20, ...
    assert _fades(fade_out + fade_in) == [1011]  # the frame number of the middle of the black run, frames 9-13
    assert _fades(fade_out + [(lv, 1) for lv, _ in fade_in]) == []  # the same picture back: a light switched off and on
    assert _fades([(0.5, 1)] * 5 + fade_in) == []  # a video that starts in black
    assert _fades([(100, 1)] * 5 + fade_out) == []  # or ends in it
    assert _fades([(8 + 8 * (k % 2), k) for k in range(40)]) == []  # a dark picture about the black level, never bright
    slow = [(100, 1)] + [(30, 1)] * 12 + [(5, 1)] * 3 + fade_in  # 12 frames between the last bright one and black
    assert _fades(slow, reach=10) == [] and _fades(slow, reach=14) == [1015]
    assert _fades(fade_out + [(20, 2)] * 12 + [(60, 2)]) == []  # the picture not back within reach of the run's end
