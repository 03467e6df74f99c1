"""The Python API (ease_cli.api): the same segments as the CLI, from a path or from frames."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

import ease_cli as ease
from ease_cli.cli import cli
from ease_cli.io.video import VideoError, VideoSource


def test_segment_a_path_gives_what_the_cli_prints(clip):
    path, truth = clip
    result = ease.segment(str(path), encoder="tiny", min_length="0.5s")
    cli_json = json.loads(CliRunner().invoke(cli, ["segment", str(path), "--json", "--encoder", "tiny", "--min-length", "0.5s"]).stdout)
    assert result.to_json() == cli_json
    assert result.boundaries == [30, 45, 61, 75] and result.frames == truth.frames
    assert len(result.signals) == truth.frames and result.signals[30]["is_boundary"] == 1
    assert [s["frame"] for s in result.signals] == list(range(truth.frames))


def test_segment_frames_from_memory_matches_the_file(clip):
    path, _ = clip
    frames = [f.image for f in VideoSource(str(path))]
    from_file = ease.segment(str(path), encoder="tiny")
    from_arrays = ease.segment(iter(frames), rate=25.0, encoder="tiny")
    assert from_arrays.boundaries == from_file.boundaries and from_arrays.frames == len(frames)
    assert [s["end_frame"] for s in from_arrays.segments] == [s["end_frame"] for s in from_file.segments]


def test_options_are_checked():
    with pytest.raises(TypeError, match="unknown option 'levle'"):
        ease.config(levle="fine")
    assert ease.config(min_length="0.6s").min_length == 0.6 and ease.config(min_length=15).min_length_unit == "frames"
    assert ease.config(kinds="cut, drop").kinds == ("cut", "drop")
    with pytest.raises(ValueError, match="whole number of frames"):
        ease.config(min_length="2.5")
    with pytest.raises(ValueError, match="fps -1: must be a finite number above 0"):  # the value named, not tau with it
        ease.config(fps=-1)
    with pytest.raises(ValueError, match="lr inf: must be a finite number"):
        ease.config(lr=float("inf"))
    with pytest.raises(VideoError, match="uint8 BGR"):
        ease.segment([np.zeros((8, 8), np.float32)], encoder="tiny")
    from ease_cli.core.pipeline import Perceiver

    with pytest.raises(TypeError, match=r"options \(level\) with perceiver="):  # they could not apply: never ignored
        ease.segment([np.zeros((8, 8, 3), np.uint8)], perceiver=Perceiver(ease.config(encoder="tiny")), level="fine")


def test_keep_segments_false_streams_them_and_keeps_none(tmp_path):
    import ease_cli as ease
    from ease_cli.synthetic import make_video

    video = tmp_path / "v.mp4"
    make_video(video, scenes=(15, 15, 15), size=(96, 72))
    seen = []
    full = ease.segment(str(video), encoder="tiny")
    lean = ease.segment(str(video), encoder="tiny", keep_segments=False, on_segment=lambda s: seen.append(s.row()))
    assert lean.segments == [] and lean.boundaries == [] and lean.frames == full.frames == 45
    assert seen == full.segments  # every segment still reached the caller, as it closed
