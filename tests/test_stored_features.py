"""`ease segment F.npy`: the events of a video that is no longer kept, from the features `ease features` stored."""

import csv

import numpy as np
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


def test_segmenting_stored_features_gives_what_segmenting_the_video_gives(clip, tmp_path):
    path, _ = clip
    npy = store(clip, tmp_path)
    index = list(csv.DictReader(open(tmp_path / "f.frames.csv")))
    assert {(r["video"], r["fps"], r["encoder"]) for r in index} == {("clip.mp4", "25", "tiny")}
    from_video, from_features = tmp_path / "v.csv", tmp_path / "f.csv"
    assert run(["segment", str(path), "-o", str(from_video), *TINY]).exit_code == 0
    r = run(["segment", str(npy), "-o", str(from_features), *TINY])
    assert r.exit_code == 0, r.output
    rows = from_features.read_text().splitlines()
    assert rows == from_video.read_text().splitlines()
    assert len(rows) > 2 and all(row.startswith("clip.mp4,") for row in rows[1:])  # named as the video, for `ease score`
    starts = {int(row.split(",")[2]) for row in rows[2:]}
    assert starts & {30, 75}, starts  # a cut of the clip's is found, as from the video


def test_stored_features_keep_the_frames_and_times_of_a_sampled_run(clip, tmp_path):
    import ease_cli as ease

    npy = store(clip, tmp_path, "--fps", "5")
    stored = [int(r["frame"]) for r in csv.DictReader(open(tmp_path / "f.frames.csv"))]
    assert len(stored) < 30 and stored[-1] == 104  # every 5th frame, and the last
    res = ease.segment(str(npy), encoder="tiny")
    assert res.fps == 25.0 and res.frames == 105  # the video's frames and rate, not the rows'
    assert len(res.segments) > 1
    for seg in res.segments:
        assert seg["start_frame"] in stored and abs(seg["start_time"] - seg["start_frame"] / 25.0) < 1e-6, seg


def test_what_stored_features_cannot_do_is_one_line_and_exit_2(clip, tmp_path):
    npy = store(clip, tmp_path)
    cases = [
        (["segment", str(npy), "--fps", "5", *TINY], "stored features are segmented at the rate they were stored at"),
        (["segment", str(npy)], "features of encoder tiny, and this run's predictor reads lite0's (--encoder tiny)"),
        (["summarize", str(npy), "-o", str(tmp_path / "k"), *TINY], "this command needs the video's pictures"),
    ]
    index = tmp_path / "f.frames.csv"
    rows = index.read_text().splitlines()
    for args, words in cases:
        r = run(args)
        assert r.exit_code == 2 and words in r.output and len(r.output.strip().splitlines()) == 1, r.output
    index.write_text("\n".join(rows[:-3]) + "\n")  # an index that lost rows
    r = run(["segment", str(npy), *TINY])
    assert r.exit_code == 2 and f"{len(rows) - 4} rows for the {len(rows) - 1} of f.npy" in r.output, r.output
    index.unlink()
    r = run(["segment", str(npy), *TINY])
    assert r.exit_code == 2 and "no f.frames.csv beside it" in r.output, r.output
    np.save(tmp_path / "g.npy", np.zeros((4, 3)))
    r = run(["segment", str(tmp_path / "g.npy"), *TINY])
    assert r.exit_code == 2 and "expected features of shape (T, 320, 7, 7)" in r.output, r.output


def test_the_python_api_refuses_features_of_another_encoder(clip, tmp_path):
    import pytest

    import ease_cli as ease
    from ease_cli.errors import EaseError

    npy = store(clip, tmp_path)
    with pytest.raises(EaseError, match="features of encoder tiny, and this run's predictor reads lite0's"):
        ease.segment(str(npy))
