"""`ease segment` defects from a user trial: a Ctrl-C with only the terminal table asked for printed nothing of what
was found, the "kept" line of a multi-video run named only the last video's share, --export files went unsaid, and a
file name could be read as rich markup in the table's title."""

import json
import shutil

import pytest
from conftest import run_main

TINY = ["--encoder", "tiny"]


@pytest.fixture
def two_videos(clip, tmp_path):
    path, _ = clip
    a, b = tmp_path / "first.mp4", tmp_path / "second.mp4"
    shutil.copy(path, a)
    shutil.copy(path, b)
    return a, b


@pytest.fixture
def stop_in_second_video(monkeypatch):
    """Ctrl-C at the second segment of the second video."""
    import ease_cli.cli.perceive as perceive

    real, calls = perceive.run_video, {"n": 0}

    def run_video(*args, on_segment=None, **kw):
        calls["n"] += 1
        seen = {"n": 0}

        def segment(seg):
            on_segment(seg)
            seen["n"] += 1
            if calls["n"] == 2 and seen["n"] == 2:
                raise KeyboardInterrupt
        return real(*args, on_segment=segment, **kw)

    monkeypatch.setattr(perceive, "run_video", run_video)


def test_ctrl_c_with_only_the_table_asked_for_prints_the_table_of_what_was_found(two_videos, stop_in_second_video,
                                                                               monkeypatch, capsys):
    a, b = two_videos
    code, out, err = run_main(monkeypatch, capsys, "segment", str(a), str(b), *TINY)
    assert code == 130, err
    assert "first.mp4: 5 segments" in out and "second.mp4: 2 segments" in out and "(interrupted)" in out, out
    assert "kept the table above (2 videos, second.mp4 to frame" in err and "before any result" not in err, err


def test_the_kept_line_counts_every_video_of_the_output(two_videos, stop_in_second_video, tmp_path, monkeypatch, capsys):
    a, b = two_videos
    out_csv = tmp_path / "all.csv"
    code, _, err = run_main(monkeypatch, capsys, "segment", str(a), str(b), *TINY, "-o", str(out_csv))
    assert code == 130, err
    rows = out_csv.read_text().splitlines()[1:]
    assert len(rows) == 7 and {r.split(",")[0] for r in rows} == {"first.mp4", "second.mp4"}
    assert f"kept {out_csv} (7 segments of 2 videos; second.mp4 to frame" in err, err


def test_export_files_are_said_with_the_other_outputs(clip, tmp_path, monkeypatch, capsys):
    path, _ = clip
    code, out, err = run_main(monkeypatch, capsys, "segment", str(path), *TINY, "--export", "edl", "--export-dir", str(tmp_path))
    assert code == 0, err
    edl = tmp_path / "clip.edl"
    assert edl.is_file() and f"exports in {edl}" in out.replace("\n", ""), out


def test_a_file_name_in_the_table_title_is_not_read_as_markup(clip, tmp_path, monkeypatch, capsys):
    path, _ = clip
    odd = tmp_path / "[bold]b.mp4"
    shutil.copy(path, odd)
    code, out, err = run_main(monkeypatch, capsys, "segment", str(odd), *TINY)
    assert code == 0, err
    assert "[bold]b.mp4: 5 segments" in out, out


def test_fps_at_or_above_the_videos_own_rate_is_a_full_rate_run(clip, monkeypatch, capsys):
    path, _ = clip
    runs = []
    for extra in ([], ["--fps", "25"], ["--fps", "1000"]):
        code, out, err = run_main(monkeypatch, capsys, "segment", str(path), *TINY, "--json", *extra)
        assert code == 0, err
        runs.append(json.loads(out))
    assert runs[1]["boundaries"] == runs[0]["boundaries"] == runs[2]["boundaries"]
    assert runs[1]["events"] == runs[0]["events"]


def test_a_sampled_run_sees_a_cut_after_its_last_regular_sample(tmp_path, monkeypatch, capsys):
    from ease_cli.io.video import VideoSource
    from ease_cli.synthetic import make_video

    path = tmp_path / "late_cut.mp4"
    make_video(path, scenes=(40, 40, 20), size=(160, 120), seed=4)  # cuts at 40 and 80; 100 frames at 25 fps
    indices = [f.index for f in VideoSource(str(path), fps=1)]
    assert indices == [0, 25, 50, 75, 99]  # one a second, and the last frame: the cut at 80 lies after the sample at 75
    code, out, err = run_main(monkeypatch, capsys, "segment", str(path), *TINY, "--json", "--fps", "1", "--level", "coarse")
    assert code == 0, err
    assert json.loads(out)["boundaries"] == [40, 80]


def test_a_summary_csv_against_a_truth_of_several_videos_says_why_it_cannot_be_scored(tmp_path, monkeypatch, capsys):
    pred, gt = tmp_path / "summary.csv", tmp_path / "truth.csv"
    pred.write_text("segment,start_frame,end_frame\n0,0,29\n1,30,59\n")
    gt.write_text("video,frame\na.mp4,30\nb.mp4,40\n")
    code, _, err = run_main(monkeypatch, capsys, "score", str(pred), "--gt", str(gt))
    from conftest import one_error_line

    one_error_line(code, err, "name no video", "the truth has 2")


def test_features_and_kinds_in_a_users_words(clip, tmp_path, monkeypatch, capsys):
    from conftest import one_error_line

    path, _ = clip
    feats = tmp_path / "f.npy"
    feats.write_bytes(b"")
    code, _, err = run_main(monkeypatch, capsys, "segment", str(feats), *TINY)
    one_error_line(code, err, "f.npy", "not a .npy feature file")  # an empty file: `ease segment` reads feature files too
    code, out, err = run_main(monkeypatch, capsys, "segment", str(path), *TINY, "--json", "--kinds", "CUT")
    assert code == 0, err
    assert {s["kind"] for s in json.loads(out)["segments"][1:]} == {"cut"}  # only cuts split it, as with --kinds cut


def test_train_on_too_short_an_input_names_the_option_and_the_length(tmp_path, monkeypatch, capsys):
    import numpy as np
    from conftest import one_error_line

    feats = tmp_path / "short.npy"
    np.save(feats, np.zeros((5, 320, 7, 7), np.float32))
    code, _, err = run_main(monkeypatch, capsys, "train", str(feats), "-o", str(tmp_path / "p.pt"), "--epochs", "1")
    one_error_line(code, err, "--seq-len", "the longest has")


def test_score_says_when_the_predictions_are_of_an_interrupted_run(tmp_path, monkeypatch, capsys):
    pred, gt = tmp_path / "part.json", tmp_path / "gt.csv"
    pred.write_text(json.dumps({"video": "v.mp4", "fps": 25, "frames": 50, "boundaries": [30], "partial": True, "segments": [
        {"start_frame": 0, "end_frame": 29, "start_time": 0, "end_time": 1.16},
        {"start_frame": 30, "end_frame": 49, "start_time": 1.2, "end_time": 1.96}]}))
    gt.write_text("video,frame\nv.mp4,30\nv.mp4,80\n")
    code, _, err = run_main(monkeypatch, capsys, "score", str(pred), "--gt", str(gt))
    assert code == 0 and "interrupted run (partial: to frame 49)" in err and "the video ends at" not in err, err


def test_min_length_takes_frames_with_an_f_as_score_tolerance_does(clip, monkeypatch, capsys):
    path, _ = clip
    runs = []
    for value in ("20", "20f"):
        code, out, err = run_main(monkeypatch, capsys, "segment", str(path), *TINY, "--json", "--min-length", value)
        assert code == 0, err
        runs.append(json.loads(out)["boundaries"])
    assert runs[0] == runs[1]


def test_a_batch_summary_index_lists_the_videos_it_could_not_summarize(clip, tmp_path, monkeypatch, capsys):
    path, _ = clip
    folder = tmp_path / "in"
    folder.mkdir()
    shutil.copy(path, folder / "good.mp4")
    (folder / "bad.mp4").write_text("not a video")
    code, _, err = run_main(monkeypatch, capsys, "summarize", str(folder), "--out", str(tmp_path / "out"), *TINY, "-q")
    assert code == 1, err  # a batch with a failure
    page = (tmp_path / "out" / "index.html").read_text()
    assert "good" in page and "Not summarized: 1 video" in page and "cannot open as a video" in page
    # and each video's page leads back to it
    assert '<a href="../index.html">&larr; all videos</a>' in (tmp_path / "out" / "good" / "index.html").read_text()
