"""What `ease features` keeps of the pictures beside the features (F.thumbs.npy, F.changes.csv), so that
`ease segment F.npy` tells cuts and fades as `ease segment VIDEO` does."""

import csv

import numpy as np
from click.testing import CliRunner

from ease_cli.cli import cli
from ease_cli.synthetic import make_video

TINY = ["--encoder", "tiny"]


def run(args):
    return CliRunner().invoke(cli, args)


def cuts(csv_text: str) -> list[int]:
    return [int(r["start_frame"]) for r in csv.DictReader(csv_text.splitlines()) if r["kind"] == "cut"]


def segment_both(video, tmp_path, *feature_args):
    """The CSV of `ease segment` on the video and on its stored features (Lite0, the default encoder)."""
    npy = tmp_path / f"{video.stem}.npy"
    assert run(["features", str(video), "-o", str(npy), "--overwrite", *feature_args]).exit_code == 0
    out = []
    for source in (video, npy):
        r = run(["segment", str(source), "-o", str(tmp_path / "s.csv")])
        assert r.exit_code == 0, r.output
        out.append((tmp_path / "s.csv").read_text())
    return out


def test_stored_thumbnails_keep_a_fade_and_no_codec_keyframe_cut(tmp_path):
    # the kind rule reads the colour thumbnails (a fade through black, the jump a cut must make, which a codec
    # keyframe in a panning textured shot does not): with them kept, the features give the video's rows
    fade = tmp_path / "fade.mp4"
    truth = make_video(fade, scenes=(80, 80, 80), size=(320, 240), seed=3, fade=20)
    pan = tmp_path / "pan.mp4"
    make_video(pan, scenes=(100, 100), size=(320, 240), seed=1)
    for video, want in ((fade, truth.boundaries), (pan, [100])):
        from_video, from_features = segment_both(video, tmp_path)
        assert from_features == from_video and cuts(from_video) == want  # the same rows, to the digit
        thumbs = np.load(tmp_path / f"{video.stem}.thumbs.npy")
        assert thumbs.shape == (len(list(csv.DictReader(open(tmp_path / f"{video.stem}.frames.csv")))), 16, 16, 3)
    # without them, what the maps alone give: the fade's cuts off the black's middle, its other rows as they fall
    from_video, alone = segment_both(fade, tmp_path, "--no-thumbnails")
    assert alone != from_video and cuts(alone) != truth.boundaries


def one_line_exit_2(args, words):
    r = run(args)
    assert r.exit_code == 2 and words in r.output and len(r.output.strip().splitlines()) == 1, r.output


def test_thumbnails_or_changes_of_another_run_are_one_line_and_exit_2(clip, tmp_path):
    path, _ = clip
    npy = tmp_path / "f.npy"
    assert run(["features", str(path), "-o", str(npy), *TINY]).exit_code == 0
    thumbs = tmp_path / "f.thumbs.npy"
    one_line_exit_2(["segment", str(thumbs), *TINY], "f.thumbs.npy: the thumbnails `ease features` keeps beside the features, "
                    "not features: give f.npy")
    good = np.load(thumbs)
    np.save(thumbs, good[:-1])
    one_line_exit_2(["segment", str(npy), *TINY], "thumbnails of shape (104, 16, 16, 3) (uint8) for the 105 rows of f.npy")
    np.save(thumbs, good.astype(str))
    one_line_exit_2(["segment", str(npy), *TINY], "(<U3) for the 105 rows of f.npy")
    thumbs.write_text("not an array")
    one_line_exit_2(["segment", str(npy), *TINY], "f.thumbs.npy: not the thumbnails `ease features` keeps beside f.npy")
    changes = tmp_path / "f.changes.csv"
    changes.write_text("frame,time,change\n" + "".join(f"{i},{i / 25},0.0\n" for i in range(105)))
    one_line_exit_2(["segment", str(npy), *TINY], "its frames are not those of f.frames.csv (every frame)")  # not a sampled index
    changes.unlink()
    one_line_exit_2(["features", str(path), "-o", str(tmp_path / "x.thumbs.npy"), *TINY], "a .thumbs.npy name is the thumbnails")
    assert run(["features", str(path), "-o", str(npy), "--fps", "5", "--overwrite", *TINY]).exit_code == 0
    text = changes.read_text()
    lines = text.splitlines(keepends=True)
    for broken in (text.replace("\n10,", "\n12,", 1),  # a stored frame missing
                   "".join(lines[:3] + [lines[4], lines[3]] + lines[5:])):  # two frames of one interval swapped
        changes.write_text(broken)
        one_line_exit_2(["segment", str(npy), *TINY], "its frames are not those of f.frames.csv (sampled)")
    changes.write_text(text.replace(",", ";"))
    one_line_exit_2(["segment", str(npy), *TINY], "not the thumbnail changes `ease features --fps` writes")
    changes.write_text(text)
    assert run(["segment", str(npy), *TINY]).exit_code == 0


def test_a_batch_keeps_the_thumbnails_and_a_rerun_at_another_rate_replaces_them(clip, tmp_path):
    path, _ = clip
    out = tmp_path / "feats"
    r = run(["features", str(path), "-o", str(out) + "/", "-r", *TINY])
    assert r.exit_code == 0, r.output
    names = sorted(p.name for p in out.iterdir() if p.suffix != ".jsonl")  # the batch's manifest aside
    assert names == ["clip.frames.csv", "clip.npy", "clip.thumbs.npy"]  # and no partial file left
    as_video = [run(["segment", str(x), "--json", *TINY]).stdout for x in (path, out / "clip.npy")]
    assert as_video[0] == as_video[1]
    r = run(["features", str(path), "-o", str(out) + "/", "-r", "--fps", "5", "--force", *TINY])
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in out.iterdir() if p.suffix != ".jsonl") == ["clip.changes.csv", "clip.frames.csv", "clip.npy",
                                                                              "clip.thumbs.npy"]
    assert len(np.load(out / "clip.thumbs.npy")) == 105  # every frame's, not one a row: this run's
    as_video = [run(["segment", str(x), "--json", *TINY] + (["--fps", "5"] if x == path else [])).stdout for x in (path, out / "clip.npy")]
    assert as_video[0] == as_video[1]


def test_a_glob_of_feature_files_means_the_features_not_their_thumbnails(clip, tmp_path, monkeypatch):
    from ease_cli.io.features import without_thumbnails

    path, _ = clip
    npy = tmp_path / "f.npy"
    assert run(["features", str(path), "-o", str(npy), *TINY]).exit_code == 0
    glob = sorted(str(p) for p in tmp_path.glob("*.npy"))  # what the shell gives for `ease segment *.npy`
    assert glob == [str(npy), str(tmp_path / "f.thumbs.npy")]
    assert without_thumbnails(glob) == (str(npy),)
    assert without_thumbnails([str(tmp_path / "f.thumbs.npy")]) == (str(tmp_path / "f.thumbs.npy"),)  # alone: said why (above)
    monkeypatch.chdir(tmp_path)  # the two spelt differently: one path absolute, the other relative
    assert without_thumbnails([str(npy), "f.thumbs.npy"]) == (str(npy),)
    r = run(["segment", *glob, "--json", *TINY])
    assert r.exit_code == 0, r.output
    assert r.stdout == run(["segment", str(npy), "--json", *TINY]).stdout


def test_a_sampled_run_finds_a_fade_through_black_on_its_frame(tmp_path, monkeypatch):
    # every frame is decoded for the thumbnail check between samples, so the fade test reads them all: before, a
    # sampled run found no fade (4 of 24 in benchmarks/stored_features.py at --fps 5)
    import ease_cli.core.boundaries as boundaries

    fade = tmp_path / "fade.mp4"
    truth = make_video(fade, scenes=(82, 81, 80), size=(320, 240), seed=3, fade=20)
    from_video, from_features = [], []
    for source, into in ((fade, from_video), (tmp_path / "f.npy", from_features)):
        if source != fade:
            assert run(["features", str(fade), "-o", str(source), "--fps", "5"]).exit_code == 0
        r = run(["segment", str(source), "-o", str(tmp_path / "s.csv")] + (["--fps", "5"] if source == fade else []))
        assert r.exit_code == 0, r.output
        into.append((tmp_path / "s.csv").read_text())
    assert cuts(from_video[0]) == truth.boundaries == [82, 163]  # the black's middle, between samples (every 5th frame)
    assert from_features == from_video
    monkeypatch.setattr(boundaries.FadeCuts, "update", lambda self, index, thumb: [])
    assert run(["segment", str(fade), "--fps", "5", "-o", str(tmp_path / "s.csv")]).exit_code == 0
    assert cuts((tmp_path / "s.csv").read_text()) == []


def test_a_long_black_between_two_shots_is_cut_on_its_middle(tmp_path, monkeypatch):
    # the fade test decides when the picture is back, 2 s and more after the black's middle here: the frames are held
    # while the fade is open (FADE_HOLD), else the cut fell on the oldest frame still held, late in the black
    import cv2

    import ease_cli.core.pipeline as pipeline
    from ease_cli.synthetic import _scene_frames, fade_gains

    rng = np.random.default_rng(5)
    shots = [list(_scene_frames(rng, 100, 240, 320)) for _ in range(2)]
    frames = ([(f * g).astype(np.uint8) for f, g in zip(shots[0], fade_gains(100, 15, fade_in=False))]
              + [np.zeros_like(shots[0][0])] * 100 + [(f * g).astype(np.uint8) for f, g in zip(shots[1], fade_gains(100, 15, fade_out=False))])
    path = tmp_path / "dark.mp4"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 25, (320, 240))
    for f in frames:
        w.write(f)
    w.release()
    black = [i for i, f in enumerate(frames) if f.mean() <= 12]
    middle = (black[0] + black[-1] + 1) // 2

    def cut_frames(*args):
        assert run(["segment", str(path), "--kinds", "cut", "-o", str(tmp_path / "s.csv"), *args]).exit_code == 0
        return cuts((tmp_path / "s.csv").read_text())

    assert black[-1] - black[0] > 90 and cut_frames() == [middle] == cut_frames("--fps", "5")
    monkeypatch.setattr(pipeline, "FADE_HOLD", 0.0)
    assert cut_frames()[0] > middle + 25  # as before: a second and more late
    # a sampled run sees the fade's ends as big changes between samples: without the thumbnail jump a cut at each
    monkeypatch.setattr(pipeline, "step_jump", lambda *a: None)
    assert len(cut_frames("--fps", "5")) > 1


def test_a_fades_cut_in_a_long_black_wins_over_a_boundary_decided_in_it(tmp_path):
    # a dim flash inside the black was a `rise`, decided while the black's middle so far passed it; the fade's cut
    # then landed 2 frames later, within --min-gap (and with --min-length 0.5s it did not split at all)
    import cv2

    from ease_cli.synthetic import _scene_frames

    def shot(seed, n):
        return list(_scene_frames(np.random.default_rng(seed), n, 120, 160))

    out, back = shot(1, 60), shot(2, 80)
    black = [np.zeros((120, 160, 3), np.uint8)] * 30
    frames = (out[:48] + [(f * (1 - (i + 1) / 13)).astype(np.uint8) for i, f in enumerate(out[48:])] + black
              + [(f * 0.08).astype(np.uint8) for f in shot(4, 3)] + black
              + [(f * ((i + 1) / 21)).astype(np.uint8) for i, f in enumerate(back[:20])] + back[20:])
    path = tmp_path / "blip.mp4"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 25, (160, 120))
    for f in frames:
        w.write(f)
    w.release()
    for extra in ([], ["--min-length", "0.5s"]):
        r = run(["segment", str(path), "-o", str(tmp_path / "s.csv"), *extra])
        assert r.exit_code == 0, r.output
        rows = list(csv.DictReader((tmp_path / "s.csv").read_text().splitlines()))
        cut = [int(x["start_frame"]) for x in rows if x["kind"] == "cut"]
        assert len(cut) == 1 and 88 <= cut[0] <= 96, rows  # the black runs from 60 to 122: its middle
        assert all(abs(int(x["start_frame"]) - cut[0]) >= 8 for x in rows if x["kind"] != "cut"), rows  # --min-gap 0.3 s
