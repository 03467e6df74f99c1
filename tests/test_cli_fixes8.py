"""Defects a user trial found (2026-12-24), each with the real encoder through `ease segment`."""

import json

import numpy as np
import pytest
from conftest import run_main


def write(path, frames, size):
    import cv2

    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 25, size)
    for f in frames:
        w.write(f)
    w.release()
    return path


@pytest.mark.parametrize("picture", ["flat", "texture"])
def test_a_picture_still_from_its_first_frame_has_no_boundary(tmp_path, monkeypatch, capsys, picture):
    """Identical frames from the start: the adapting predictor's error falls as it settles (a `drop` at frame 3) and,
    with no noise to stop it, keeps falling for seconds -- the level detector read that ramp as an action (a `drop`
    at frame 78).  Neither is an event: a drop in the first second is the predictor settling, and a change of L_E
    where no frame of the windows changed is the predictor learning the picture."""
    import cv2

    rng = np.random.default_rng(0)
    image = (np.full((120, 160, 3), (40, 140, 200), np.uint8) if picture == "flat"
             else cv2.GaussianBlur(rng.integers(0, 255, (120, 160, 3)).astype(np.uint8), (0, 0), 2))
    video = write(tmp_path / "still.mp4", [image] * 200, (160, 120))
    code, out, err = run_main(monkeypatch, capsys, "segment", str(video), "--json")
    assert code == 0, err
    record = json.loads(out)
    assert record["events"] == [] and record["boundaries"] == []


def test_an_unchanged_slide_holds_no_boundary(tmp_path, monkeypatch, capsys):
    """Slides on white whose text changes at 60 and 120: the fine level put drops inside unchanged slides (13, 48, 83,
    96, 108, 165) while the predictor learned each picture; only the two changes are boundaries now.  And they are
    cuts (they were `rise`: the error of a text change is local, and its colour thumbnail moves by a few levels):
    a still picture replaced by another in one frame."""
    import cv2

    frames = []
    for text in ("Results", "Method", "Thanks"):
        f = np.full((180, 320, 3), 255, np.uint8)
        cv2.putText(f, text, (40, 100), cv2.FONT_HERSHEY_SIMPLEX, 1.5, (0, 0, 0), 3)
        frames += [f] * 60
    video = write(tmp_path / "deck.mp4", frames, (320, 180))
    code, out, err = run_main(monkeypatch, capsys, "segment", str(video), "--json")
    assert code == 0, err
    assert [(e["frame"], e["kind"], e["level"]) for e in json.loads(out)["events"]] == [(60, "cut", "coarse"), (120, "cut", "coarse")]


def test_a_freeze_inside_motion_keeps_its_boundaries(tmp_path, monkeypatch, capsys):
    """The rule reads whether any frame changed: a picture that freezes after motion, and moves again, still has
    both boundaries (the frames before the freeze and after it change)."""
    import cv2

    frames = []
    for i in range(150):
        f = np.full((120, 160, 3), 200, np.uint8)
        x = 20 + (min(i, 50) + max(0, i - 100)) * 2  # moves 0-49, frozen 50-99, moves again from 100
        cv2.circle(f, (x % 150 + 5, 60), 12, (30, 30, 160), -1)
        frames.append(f)
    video = write(tmp_path / "freeze.mp4", frames, (160, 120))
    code, out, err = run_main(monkeypatch, capsys, "segment", str(video), "--json", "--level", "medium")
    assert code == 0, err
    found = [(e["frame"], e["kind"]) for e in json.loads(out)["events"]]
    assert any(abs(f - 51) <= 2 and k == "drop" for f, k in found), found
    assert any(abs(f - 100) <= 2 and k == "rise" for f, k in found), found


def test_a_sampled_run_keeps_cuts_that_fall_in_neighbouring_sample_intervals(tmp_path):
    """3-second slides at --fps 0.5: each 2-second interval holds at most one cut, yet the second of two cuts on
    neighbouring samples (75 and 150, on the samples at 100 and 150) was dropped as within --min-gap of the first:
    the gap was counted in samples.  Their frames are 3 s apart."""
    from ease_cli.core.pipeline import Perceiver, PerceptionConfig
    from ease_cli.io.video import VideoSource

    colours = [(200, 40, 40), (40, 200, 40), (40, 40, 200), (200, 200, 40), (40, 200, 200), (200, 40, 200)]
    video = write(tmp_path / "slides.mp4", [np.full((90, 120, 3), c, np.uint8) for c in colours for _ in range(75)], (120, 90))
    for fps in (0.5, 0.6, 2.0):
        cfg = PerceptionConfig(encoder="tiny", fps=fps, level="coarse")
        segs = list(Perceiver(cfg).run(VideoSource(str(video), fps=fps), "slides.mp4", fps))
        assert [(s.start_frame, s.kind) for s in segs[1:]] == [(75, "cut"), (150, "cut"), (225, "cut"), (300, "cut"), (375, "cut")], fps


def test_a_sampled_run_puts_a_small_motion_that_stops_and_starts_on_its_frame(tmp_path, monkeypatch, capsys):
    """A ball of 2% of the picture moves, stands and moves again (stills 60-119 and from 180): its thumbnail change,
    0.37 levels a frame, is under the half level exact_frame asked of any change, so at --fps 5 every boundary stayed
    on the sample after it (65, 125, 185).  Into or out of a still picture a smaller change places it."""
    import cv2

    rng = np.random.default_rng(0)
    back = cv2.GaussianBlur(rng.integers(0, 255, (240, 320, 3), dtype=np.uint8), (7, 7), 0)
    frames, x = [], 40.0
    for i in range(240):
        if (i // 60) % 2 == 0:
            x += 3 if i < 120 else -3
        f = back.copy()
        cv2.circle(f, (int(x), 120), 20, (0, 0, 255), -1)
        frames.append(f)
    video = write(tmp_path / "stopstart.mp4", frames, (320, 240))
    code, out, err = run_main(monkeypatch, capsys, "segment", str(video), "--json", "--level", "medium", "--fps", "5")
    assert code == 0, err
    found = [(e["frame"], e["kind"]) for e in json.loads(out)["events"] if e["level"] == "medium"]
    assert [k for _f, k in found] == ["drop", "rise", "drop"], found
    assert all(abs(f - t) <= 1 for (f, _k), t in zip(found, (60, 120, 180))), found


def test_a_codec_keyframe_shortly_before_a_cut_is_no_cut(tmp_path, monkeypatch, capsys):
    """A portrait clip (240 x 426, 30 fps) with one cut at 60: the codec's keyframe at 48 spiked 5x with a spread of
    0.95, and the picture test's 14 frames after it held the cut's new picture, so it was called a cut too.  The
    picture either side of a spike is read only up to a bigger one."""
    import cv2

    def scene(seed):
        rng = np.random.default_rng(seed)
        y, x = np.mgrid[:426, :240]
        base = np.stack([x * 255 // 240, y * 255 // 426, np.full_like(x, rng.integers(0, 255))], -1).astype(np.uint8)
        if seed % 2:
            base = base[::-1, ::-1].copy()
        for _ in range(8):
            c, p = tuple(int(v) for v in rng.integers(0, 255, 3)), (int(rng.integers(0, 240)), int(rng.integers(0, 426)))
            if rng.random() < 0.5:
                cv2.circle(base, p, int(rng.integers(10, 48)), c, -1)
            else:
                cv2.rectangle(base, p, (p[0] + int(rng.integers(10, 80)), p[1] + int(rng.integers(10, 142))), c, -1)
        return base

    frames = []
    for i in range(120):
        f = scene(int(i >= 60)).copy()
        cv2.circle(f, (int(48 + min(i, 120 - i) * 2.4), 213), 12, (255, 255, 255), -1)
        frames.append(f)
    w = cv2.VideoWriter(str(tmp_path / "portrait.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 30, (240, 426))
    for f in frames:
        w.write(f)
    w.release()
    code, out, err = run_main(monkeypatch, capsys, "segment", str(tmp_path / "portrait.mp4"), "--json", "--level", "coarse")
    assert code == 0, err
    assert [(e["frame"], e["kind"]) for e in json.loads(out)["events"] if e["level"] == "coarse"] == [(60, "cut")]
