"""Fixes from a new-user trial: truth past the end on `ease segment --plot`, an -o that is a folder,
`ease summarize --blur-faces` on tilted faces and the keyframes it found no face in."""

import csv

import numpy as np
import pytest
from click.testing import CliRunner

from ease_cli.cli import cli
from ease_cli.synthetic import make_video

TINY = ["--encoder", "tiny"]


def run(args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    path = tmp_path_factory.mktemp("v") / "v.mp4"
    make_video(path, scenes=(20, 20), size=(96, 72), seed=1)  # 40 frames: 0-39
    return path


@pytest.fixture
def axes(monkeypatch):
    """The frame axis of every figure saved: [(left, right)]."""
    from matplotlib.figure import Figure

    seen = []
    real = Figure.savefig

    def savefig(self, *a, **kw):
        seen.append(self.axes[-1].get_xlim())
        return real(self, *a, **kw)

    monkeypatch.setattr(Figure, "savefig", savefig)
    return seen


# ---------------------------------------------------------------- segment --plot --gt: truth past the end

def test_segment_plot_warns_of_truth_past_the_end_as_score_does_and_keeps_the_axis_to_the_video(video, tmp_path, axes):
    (tmp_path / "past.csv").write_text("video,frame\nv.mp4,20\nv.mp4,500\nv.mp4,1000\n")
    r = run(["segment", video, "--plot", tmp_path / "g.png", "--gt", tmp_path / "past.csv", *TINY])
    assert r.exit_code == 0, r.output
    lines = [ln for ln in r.stderr.splitlines() if "past the video's end" in ln]
    assert lines == ["warning: v.mp4: the truth goes past the video's end: its last frame is 1000, the video ends at frame 39 "
                     "(as decoded); the plot leaves out what lies beyond"], r.stderr
    assert axes and axes[-1][1] == pytest.approx(39)  # not stretched to frame 1000
    # truth within the video: no warning, the same axis
    (tmp_path / "in.csv").write_text("video,frame\nv.mp4,20\n")
    r = run(["segment", video, "--plot", tmp_path / "g.png", "--gt", tmp_path / "in.csv", *TINY])
    assert r.exit_code == 0 and "past the video's end" not in r.stderr and axes[-1][1] == pytest.approx(39)


def test_segment_plot_draws_truth_in_seconds_at_the_videos_rate(video, tmp_path, monkeypatch):
    import ease_cli.io.outputs as outputs

    drawn = []
    real = outputs.plot_curve
    monkeypatch.setattr(outputs, "plot_curve", lambda *a, **kw: (drawn.append(kw["truth"]), real(*a, **kw)))
    (tmp_path / "t.csv").write_text("video,time\nv.mp4,0.8\nv.mp4,30\n")  # 25 fps: frame 20, and far past the end
    r = run(["segment", video, "--plot", tmp_path / "g.png", "--gt", tmp_path / "t.csv", *TINY])
    assert r.exit_code == 0 and drawn == [[20]], (r.output, drawn)  # 750 is past the end: not drawn
    assert "its last time is 30 s, the video ends at 1.600 s (as decoded); the plot leaves out" in r.stderr


def test_the_warning_is_the_one_score_gives():
    import logging

    from ease_cli.io.annotations import VideoEvents
    from ease_cli.scoring import warn_truth_past_end

    got = []
    handler = logging.Handler()
    handler.emit = lambda rec: got.append(rec.getMessage())
    log = logging.getLogger("ease")
    log.addHandler(handler)
    try:
        truth = {"a.mp4": {"": VideoEvents("a.mp4", times=[1.0, 9.0])}}  # seconds: 9 s past a 4 s video
        warn_truth_past_end({"a.mp4": VideoEvents("a.mp4", fps=25.0, length_frames=100)}, truth)
    finally:
        log.removeHandler(handler)
    assert got == ["a.mp4: the truth goes past the video's end: its last time is 9 s, the video ends at 4.000 s "
                   "(as the predictions say; or they stop short there, as an interrupted run's CSV does); the scores count what lies "
                   "beyond as missed"]


# ---------------------------------------------------------------- -o that is a folder

@pytest.mark.parametrize("cmd,expect", [
    (["features", "{v}", "-o", "{d}", *TINY], "e.g. {d}/v.npy"),
    (["segment", "{v}", "-o", "{d}", *TINY], "e.g. {d}/v.csv (or -o {d}/, with the slash, for a batch"),
    (["train", "{v}", "-o", "{d}"], "e.g. {d}/predictor.pt"),
    (["score", "{p}", "--gt", "{p}", "-o", "{d}"], "e.g. {d}/scores.csv"),
])
def test_an_output_file_given_as_a_folder_says_so_and_what_to_give(video, tmp_path, cmd, expect):
    d = tmp_path / "emptydir"
    d.mkdir()
    (tmp_path / "p.csv").write_text("video,frame\nv.mp4,20\n")
    fill = {"v": video, "d": d, "p": tmp_path / "p.csv"}
    r = run([c.format(**fill) for c in cmd])
    assert r.exit_code == 2 and len(r.output.strip().splitlines()) == 1, r.output
    assert f"{d}: is a folder; give a file name, " + expect.format(**fill) in r.output
    assert "unknown output format" not in r.output and list(d.iterdir()) == []


# ---------------------------------------------------------------- --blur-faces: tilted faces, and the keyframes with none

def _astronaut(tilt=0.0):
    """A real portrait that a package ships (scikit-image's astronaut, read as a file), turned by ``tilt`` degrees."""
    import importlib.util
    from pathlib import Path

    import cv2

    img = cv2.imread(str(Path(importlib.util.find_spec("skimage").submodule_search_locations[0]) / "data" / "astronaut.png"))
    h, w = img.shape[:2]
    return cv2.warpAffine(img, cv2.getRotationMatrix2D((w / 2, h / 2), tilt, 1.0), (w, h), borderMode=cv2.BORDER_REPLICATE)


@pytest.mark.parametrize("tilt", [-30, 30])
def test_a_tilted_face_is_blurred(tilt):
    from ease_cli.io.outputs import FaceBlur

    img = _astronaut(tilt)
    upright = FaceBlur()
    upright.TILTS = ()
    assert upright(img)[1] == 0  # the cascade alone misses a head tilted this far (as on carphone)
    out, n = FaceBlur()(img)
    assert n == 1
    ys, xs = np.nonzero((out != img).any(axis=2))
    assert 130 < xs.mean() < 330 and 40 < ys.mean() < 230  # the face: upper middle of the picture
    assert (out != img).any(axis=2).mean() < 0.3


def test_tilted_passes_find_no_face_in_noise_or_flat_pictures():
    from ease_cli.io.outputs import FaceBlur

    rng = np.random.default_rng(0)
    for img in ((rng.random((240, 320, 3)) * 255).astype(np.uint8), np.full((240, 320, 3), 128, np.uint8)):
        out, n = FaceBlur()(img)
        assert n == 0 and np.array_equal(out, img)


def _segment(k, image):
    from types import SimpleNamespace

    return SimpleNamespace(segment=k, start_frame=10 * k, end_frame=10 * k + 9, start_time=0.4 * k, end_time=0.4 * k + 0.36,
                           keyframe=10 * k + 5, keyframe_time=0.4 * k + 0.2, keyframe_image=image, keyframes=None, level="coarse")


def test_blur_faces_names_the_keyframes_it_found_no_face_in(tmp_path, caplog):
    from ease_cli.io.outputs import SummaryWriter

    flat = np.full((512, 512, 3), 90, np.uint8)
    w = SummaryWriter(tmp_path / "s", "talk.mp4", blur_faces=True)
    for k, img in enumerate((_astronaut(30), flat, _astronaut(0), flat)):
        w.add(_segment(k, img))
    with caplog.at_level("WARNING", logger="ease"):
        w.close()
    assert w.faces == 2 and w.faceless == ["keyframes/segment_0001_frame_000015.jpg", "keyframes/segment_0003_frame_000035.jpg"]
    assert [r.getMessage() for r in caplog.records] == [
        "talk.mp4: --blur-faces found no face in 2 of 4 keyframes, saved unblurred: segment_0001_frame_000015.jpg, "
        "segment_0003_frame_000035.jpg; check them before sharing (a face turned to the side, tilted past about 45 degrees, "
        "under 24 pixels, dim or partly hidden is missed)"]
    html = (tmp_path / "s" / "index.html").read_text()
    assert html.count("no face found to blur") == 2


def test_summarize_blur_faces_warns_on_the_command_line(tmp_path):
    path = tmp_path / "v.mp4"
    make_video(path, scenes=(20, 20), size=(96, 72), seed=2)  # shapes, no face
    r = run(["summarize", path, "--out", tmp_path / "s", "--blur-faces", *TINY])
    assert r.exit_code == 0, r.output
    files = [row["file"].split("/")[-1] for row in csv.DictReader(open(tmp_path / "s" / "summary.csv"))]
    warned = [ln for ln in r.stderr.splitlines() if "--blur-faces found no face" in ln]
    assert len(warned) == 1 and warned[0].startswith("warning: v.mp4: ") and all(f in warned[0] for f in files), r.stderr
    r = run(["summarize", path, "--out", tmp_path / "s2", *TINY])  # without --blur-faces: nothing to say
    assert r.exit_code == 0 and "no face" not in r.stderr


def test_an_interrupt_while_index_html_is_written_leaves_the_page_before_it(tmp_path, monkeypatch):
    """index.html is rewritten at every segment; Ctrl-C in the middle of a write used to leave it empty."""
    from pathlib import Path

    from ease_cli.io.outputs import write_whole

    page = tmp_path / "index.html"
    write_whole(page, "<html>three segments</html>")
    real = Path.write_text

    def cut_short(self, text, *a, **kw):
        real(self, text[:3], *a, **kw)  # part of it written, then Ctrl-C
        raise KeyboardInterrupt

    monkeypatch.setattr(Path, "write_text", cut_short)
    with pytest.raises(KeyboardInterrupt):
        write_whole(page, "<html>four segments</html>")
    monkeypatch.setattr(Path, "write_text", real)
    assert page.read_text() == "<html>three segments</html>"
