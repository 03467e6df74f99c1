"""`ease segment F.npy`: the events of a video that is no longer kept, from the features `ease features` stored."""

import csv
import json

import numpy as np
import pytest
from click.testing import CliRunner

from ease_cli.cli import cli

TINY = ["--encoder", "tiny"]


def run(args):
    return CliRunner().invoke(cli, args)


def store(clip, tmp_path, *extra):
    path, _ = clip
    out = tmp_path / "f.npy"
    r = run(["features", str(path), "-o", str(out), *TINY, *extra])
    assert r.exit_code == 0, r.output
    return out


def one_line_exit_2(args, words):
    r = run(args)
    assert r.exit_code == 2 and words in r.output and len(r.output.strip().splitlines()) == 1, r.output


def test_segmenting_stored_features_gives_what_segmenting_the_video_gives(clip, tmp_path):
    path, _ = clip
    npy = store(clip, tmp_path)
    index = list(csv.DictReader(open(tmp_path / "f.frames.csv")))
    assert {(r["video"], r["fps"], r["rate"], r["encoder"]) for r in index} == {("clip.mp4", "25.0", "25.0", "tiny")}
    from_video, from_features = tmp_path / "v.csv", tmp_path / "f.csv"
    assert run(["segment", str(path), "-o", str(from_video), *TINY]).exit_code == 0
    r = run(["segment", str(npy), "-o", str(from_features), *TINY])
    assert r.exit_code == 0, r.output
    rows = from_features.read_text().splitlines()
    assert rows == from_video.read_text().splitlines()
    assert len(rows) > 2 and all(row.startswith("clip.mp4,") for row in rows[1:])  # named as the video, for `ease score`
    starts = {int(row.split(",")[2]) for row in rows[2:]}
    assert starts & {30, 75}, starts  # a cut of the clip's is found, as from the video
    as_json = [json.loads(run(["segment", str(x), "--json", *TINY]).stdout) for x in (path, npy)]
    assert as_json[0] == as_json[1]  # every time and the rate too, in full


def test_stored_features_keep_the_frames_times_and_rate_of_a_sampled_run(clip, tmp_path):
    import ease_cli as ease

    path, _ = clip
    npy = store(clip, tmp_path, "--fps", "5")
    index = list(csv.DictReader(open(tmp_path / "f.frames.csv")))
    stored = [int(r["frame"]) for r in index]
    assert len(stored) < 30 and stored[-1] == 104 and {r["rate"] for r in index} == {"5.0"}  # every 5th frame, and the last
    changes = list(csv.DictReader(open(tmp_path / "f.changes.csv")))
    assert [int(r["frame"]) for r in changes] == list(range(105))  # every original frame's thumbnail change
    thumbs = np.load(tmp_path / "f.thumbs.npy")  # a sampled run reads every frame's thumbnail: each one's, as uint8
    assert thumbs.shape == (105, 16, 16, 3) and thumbs.dtype == np.uint8 and thumbs.std() > 0
    res = ease.segment(str(npy), encoder="tiny")
    assert res.fps == 25.0 and res.frames == 105  # the video's frames and rate, not the rows'
    video = ease.segment(str(path), encoder="tiny", fps=5)
    # with the changes the run is the video's: boundaries on the frames between samples that the thumbnails show
    assert res.segments == video.segments and len(res.segments) > 1
    assert any(seg["start_frame"] not in stored for seg in res.segments)
    (tmp_path / "f.changes.csv").unlink()  # features alone (--no-thumbnails, or a file from before): on stored frames
    (tmp_path / "f.thumbs.npy").unlink()
    alone = ease.segment(str(npy), encoder="tiny")
    assert alone.segments != video.segments and len(alone.segments) > 1
    for seg in alone.segments:
        assert seg["start_frame"] in stored and abs(seg["start_time"] - seg["start_frame"] / 25.0) < 1e-6, seg


def test_an_index_written_before_it_named_the_video_still_reads(clip, tmp_path):
    npy = store(clip, tmp_path)
    index = tmp_path / "f.frames.csv"
    rows = list(csv.DictReader(open(index)))
    with open(index, "w", newline="") as fh:  # row, frame, time: the index of the first releases
        w = csv.DictWriter(fh, ["row", "frame", "time"])
        w.writeheader()
        w.writerows({k: r[k] for k in ("row", "frame", "time")} for r in rows)
    r = run(["segment", str(npy), "--json", *TINY])
    assert r.exit_code == 0, r.output
    rec = json.loads(r.stdout)
    assert rec["video"] == "f.npy" and rec["fps"] == 25.0 and rec["frames"] == len(rows)


def test_what_stored_features_cannot_do_is_one_line_and_exit_2(clip, tmp_path):
    npy = store(clip, tmp_path)
    index = tmp_path / "f.frames.csv"
    one_line_exit_2(["segment", str(npy), "--fps", "5", *TINY], "stored features are segmented at the rate they were stored at")
    one_line_exit_2(["segment", str(npy)], "made by encoder tiny, and this run's predictor reads the features of lite0: run with --encoder tiny")
    one_line_exit_2(["summarize", str(npy), "-o", str(tmp_path / "k"), *TINY], "this command needs the video's pictures")
    one_line_exit_2(["segment", str(npy), "-o", str(tmp_path / "out") + "/", *TINY], "a feature file; a batch reads videos")
    one_line_exit_2(["segment", str(npy), "-o", str(index), *TINY], str(index))  # the index is an input: not written over
    text = index.read_text()
    lines = text.splitlines()
    for broken, words in [("\n".join(lines[:-3]) + "\n", f"{len(lines) - 4} rows for the {len(lines) - 1} of f.npy"),
                          (text.replace(",25.0,", ",abc,"), "not the index `ease features` writes"),
                          (text.replace(",25.0,", ",0,"), "not the index `ease features` writes"),
                          (text.replace("\n1,1,0.04,", "\n1,1,-1.0,"), "its times are not finite and going up")]:
        index.write_text(broken)
        one_line_exit_2(["segment", str(npy), *TINY], words)
    index.unlink()
    one_line_exit_2(["segment", str(npy), *TINY], "no f.frames.csv beside it")
    np.save(tmp_path / "g.npy", np.zeros((4, 3)))
    one_line_exit_2(["segment", str(tmp_path / "g.npy"), *TINY], "expected features of shape (T, 320, 7, 7)")


def test_truth_curve_and_exports_of_stored_features_are_the_videos(clip, tmp_path):
    path, _ = clip
    npy = store(clip, tmp_path)
    curve, plot = tmp_path / "c.csv", tmp_path / "p.png"
    r = run(["segment", str(npy), *TINY, "--curve", str(curve), "--plot", str(plot),
             "--gt", str(path.with_name("clip.gt.csv")), "--export", "edl", "--export-dir", str(tmp_path / "x")])
    assert r.exit_code == 0, r.output
    assert "no truth for" not in r.output  # the truth names clip.mp4, which the features are
    assert {row["video"] for row in csv.DictReader(open(curve))} == {"clip.mp4"}
    assert plot.is_file() and (tmp_path / "x" / "clip.edl").is_file()


def test_the_python_api_refuses_features_of_another_encoder_and_keyframes(clip, tmp_path):
    import ease_cli as ease
    from ease_cli.errors import EaseError

    npy = store(clip, tmp_path)
    with pytest.raises(EaseError, match="made by encoder tiny, and this run's predictor reads the features of lite0"):
        ease.segment(str(npy))
    with pytest.raises(EaseError, match="hold no pictures to keep as keyframes"):
        ease.segment(str(npy), encoder="tiny", keep_keyframes=True)


def test_a_batch_of_feature_files_is_refused_in_words_that_say_so(clip, tmp_path):
    npy = store(clip, tmp_path)
    listed = tmp_path / "list.txt"
    listed.write_text("f.npy\n")
    words = "a batch reads videos (segment stored features in one run: ease segment a.npy b.npy)"
    for args in (["segment", str(tmp_path)], ["segment", str(tmp_path), "-o", str(tmp_path / "out")],
                 ["segment", str(tmp_path / "*.npy"), "-o", str(tmp_path / "out")],
                 ["segment", "--from-list", str(listed), "-o", str(tmp_path / "out")]):
        one_line_exit_2(args, words)
    assert npy.is_file() and not (tmp_path / "out").exists()


def test_features_stopped_before_any_frame_leave_no_empty_file(clip, tmp_path, monkeypatch):
    import ease_cli.core.pipeline as pipeline

    def ctrl_c_at_once(*a, **kw):
        raise KeyboardInterrupt
        yield

    monkeypatch.setattr(pipeline, "encode_batches", ctrl_c_at_once)
    path, _ = clip
    r = run(["features", str(path), "-o", str(tmp_path / "f.npy"), *TINY])
    assert r.exit_code == 130 and "interrupted before any frame was encoded; nothing kept" in r.output, r.output
    assert not list(tmp_path.iterdir())


def test_float16_features_are_half_the_file_and_give_the_same_segments(clip, tmp_path):
    full = store(clip, tmp_path)
    half = tmp_path / "h.npy"
    path, _ = clip
    assert run(["features", str(path), "-o", str(half), "--dtype", "float16", *TINY]).exit_code == 0
    assert np.load(half).dtype == np.float16 and np.load(half).shape == np.load(full).shape
    assert half.stat().st_size < 0.51 * full.stat().st_size
    runs = [json.loads(run(["segment", str(x), "--json", *TINY]).stdout) for x in (full, half)]
    where = [[(s["start_frame"], s["end_frame"], s["keyframe"], s["kind"], s["level"]) for s in r["segments"]] for r in runs]
    assert len(where[0]) > 2 and where[0] == where[1]


def test_features_interrupted_between_a_batch_and_its_index_rows_stay_one_files_two_halves(clip, tmp_path, monkeypatch):
    from ease_cli.io.features import FeatureSource
    from ease_cli.io.outputs import StreamingCSV

    real_write, calls = StreamingCSV.write, {"n": 0}

    def ctrl_c_inside_the_second_batch(self, row):  # batches of 8: the features of rows 8-15 are in the .npy by now
        calls["n"] += 1
        if calls["n"] == 11:
            raise KeyboardInterrupt
        real_write(self, row)

    monkeypatch.setattr(StreamingCSV, "write", ctrl_c_inside_the_second_batch)
    path, _ = clip
    npy = tmp_path / "f.npy"
    r = run(["features", str(path), "-o", str(npy), *TINY])
    assert r.exit_code == 130 and "kept" in r.output and "(10 frames" in r.output, r.output
    monkeypatch.setattr(StreamingCSV, "write", real_write)
    src = FeatureSource(npy, encoder="tiny")  # before the fix: "11 rows for the 16 of f.npy"
    assert len(src.array) == len(src.frames) == 10 and src.frames == list(range(10))
    assert run(["segment", str(npy), *TINY]).exit_code == 0


def test_stored_features_of_an_encoder_that_needs_weights_segment_without_them(clip, tmp_path):
    npy = store(clip, tmp_path)
    index = tmp_path / "f.frames.csv"
    index.write_text(index.read_text().replace(",tiny,", ",b0,"))  # as `ease features --encoder b0 --weights W` labels them
    r = run(["segment", str(npy), "--encoder", "b0"])
    assert r.exit_code == 0 and "segments" in r.output, r.output  # nothing is encoded, so no --weights
    path, _ = clip
    one_line_exit_2(["segment", str(path), "--encoder", "b0"], "needs --weights")  # a video still does, before any output


def test_features_onto_a_link_to_the_video_are_refused_and_the_video_is_kept(clip, tmp_path):
    path, _ = clip
    video = tmp_path / "v.mp4"
    video.write_bytes(path.read_bytes())
    (tmp_path / "h.npy").hardlink_to(video)
    (tmp_path / "w.frames.csv").symlink_to(video)
    before = video.read_bytes()
    one_line_exit_2(["features", str(video), "-o", str(tmp_path / "h.npy"), *TINY], "the same file as the input video")
    one_line_exit_2(["features", str(video), "-o", str(tmp_path / "w.npy"), *TINY], "the index of -o")
    assert video.read_bytes() == before


def test_nan_features_are_refused_as_train_refuses_them(clip, tmp_path):
    npy = store(clip, tmp_path)
    arr = np.load(npy)
    arr[7, 3] = np.nan
    np.save(npy, arr)
    one_line_exit_2(["segment", str(npy), *TINY], "NaN or infinite values, the first in row 7")


def test_train_refuses_features_of_another_encoder_and_of_two(clip, tmp_path):
    path, _ = clip
    npy = store(clip, tmp_path)  # tiny's features
    out = str(tmp_path / "p.pt")
    one_line_exit_2(["train", str(npy), "-o", out, "--encoder", "lite0"], "f.npy: made by encoder tiny, and --encoder says lite0")
    one_line_exit_2(["train", str(npy), str(path), "-o", out], "holds features of encoder")  # the video: lite0, the default
    (tmp_path / "b").mkdir()  # two files of one name, of two encoders
    other = tmp_path / "b" / "f.npy"
    other.write_bytes(npy.read_bytes())
    (tmp_path / "b" / "f.frames.csv").write_text((tmp_path / "f.frames.csv").read_text().replace(",tiny,", ",lite0,"))
    one_line_exit_2(["train", str(npy), str(other), "-o", out], "f.npy holds features of encoder lite0 and f.npy of tiny")
    assert not (tmp_path / "p.pt").exists()
    r = run(["train", str(npy), "-o", out, "--epochs", "1", "--seq-len", "8", "--batch", "2", "--hidden", "8"])
    assert r.exit_code == 0 and "over 1 epoch;" in r.output, r.output  # no --encoder: the index's is learned
    import torch

    assert torch.load(out, weights_only=True)["extra"]["encoder"] == "tiny"


def test_summarize_with_weights_it_cannot_load_fails_before_it_touches_an_earlier_summary(clip, tmp_path):
    path, _ = clip
    out = tmp_path / "s"
    (out / "keyframes").mkdir(parents=True)
    kept = out / "keyframes" / "segment_0000_frame_000001.jpg"
    kept.write_bytes(b"an earlier run's keyframe")
    (out / "summary.csv").write_text("segment,keyframe,eq6,file\n0,1,1,keyframes/segment_0000_frame_000001.jpg\n")
    one_line_exit_2(["summarize", str(path), "-o", str(out), "--encoder", "b0"], "needs --weights")
    assert kept.is_file()  # the encoder fails first: the earlier summary is as it was
