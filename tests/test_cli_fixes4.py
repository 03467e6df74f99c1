"""Defects from a fourth user trial of the CLI (perception commands; tiny encoder: fast): two CSV outputs of
`ease score` where one was written, predictions that name no video, a --gt that names other videos, one file
given twice, rates that only make a predictor diverge, --min-length inf and a negative training --seed."""

from conftest import one_error_line, run_main


def test_score_refuses_two_csv_outputs_and_says_when_the_predictions_name_no_video(clip, tmp_path, monkeypatch, capsys):
    gt = clip[0].with_name("clip.gt.csv")
    pred = tmp_path / "p.csv"
    pred.write_text("video,frame\nclip.mp4,30\n")
    code, _, err = run_main(monkeypatch, capsys, "score", str(pred), "--gt", str(gt), "-o", str(tmp_path / "a.csv"),
                            "--csv", str(tmp_path / "b.csv"))
    one_error_line(code, err, "both ask for the per-video rows")
    assert not (tmp_path / "a.csv").exists() and not (tmp_path / "b.csv").exists()
    code, _, _ = run_main(monkeypatch, capsys, "score", str(pred), "--gt", str(gt), "-o", str(tmp_path / "a.json"),
                          "--csv", str(tmp_path / "b.csv"), "-q")
    assert code == 0 and (tmp_path / "a.json").is_file() and (tmp_path / "b.csv").is_file()  # JSON beside CSV: both
    bare = tmp_path / "bare.csv"
    bare.write_text("frame\n30\n")  # no video column (as a summary.csv of before it named its video)
    code, out, err = run_main(monkeypatch, capsys, "score", str(bare), "--gt", str(gt))
    assert code == 0 and f"warning: {bare}: the predictions name no video: scored as clip.mp4" in err, err
    code, _, err = run_main(monkeypatch, capsys, "score", str(pred), "--gt", str(gt))
    assert code == 0 and "name no video" not in err  # a named video is not warned of


def test_a_truth_for_other_videos_is_said_to_draw_nothing(clip, tmp_path, monkeypatch, capsys):
    other = tmp_path / "other.csv"
    other.write_text("video,frame\nother.mp4,40\n")
    code, _, err = run_main(monkeypatch, capsys, "segment", str(clip[0]), "--encoder", "tiny", "--plot", str(tmp_path / "p.png"),
                            "--gt", str(other), "-o", str(tmp_path / "s.csv"))
    assert code == 0 and f"warning: --gt {other}: no truth for clip.mp4 (it names other.mp4): its plot shows none" in err, err
    code, _, err = run_main(monkeypatch, capsys, "segment", str(clip[0]), "--encoder", "tiny", "--plot", str(tmp_path / "p.png"),
                            "--gt", str(clip[0].with_name("clip.gt.csv")), "-o", str(tmp_path / "s.csv"))
    assert code == 0 and "no truth for" not in err, err


def test_one_video_given_twice_is_said_to_be_the_same_file(clip, monkeypatch, capsys):
    monkeypatch.chdir(clip[0].parent)
    code, _, err = run_main(monkeypatch, capsys, "segment", "clip.mp4", "./clip.mp4", "--encoder", "tiny")
    one_error_line(code, err, "./clip.mp4 is given twice")


def test_rates_and_lengths_that_cannot_be_are_refused_by_their_option(clip, tmp_path, monkeypatch, capsys):
    for args, part in ((["--lr", "1e30"], "'--lr': 1e+30 is not in the range 0<=x<=1"),
                       (["--min-length", "infs"], "'--min-length': give a whole number of frames"),
                       (["--min-length", "1e400s"], "'--min-length': give a whole number of frames")):
        code, _, err = run_main(monkeypatch, capsys, "segment", str(clip[0]), "--encoder", "tiny", *args)
        one_error_line(code, err, part)
    for args, part in ((["--lr", "2"], "'--lr': 2.0 is not in the range 0<x<=1"), (["--seed", "-5"], "'--seed': -5 is not in the range")):
        code, _, err = run_main(monkeypatch, capsys, "train", str(clip[0]), "-o", str(tmp_path / "p.pt"), "--encoder", "tiny", *args)
        one_error_line(code, err, part)
    assert not (tmp_path / "p.pt").exists()


def test_the_api_refuses_an_online_rate_above_one():
    import pytest

    from ease_cli.core.pipeline import PerceptionConfig

    with pytest.raises(ValueError, match="lr 5.0: an online learning rate above 1 only makes the predictor diverge"):
        PerceptionConfig(lr=5.0)
    PerceptionConfig(lr=1.0)


def test_a_resume_with_the_video_encoded_otherwise_names_the_option(clip, tmp_path, monkeypatch, capsys):
    base = ["train", str(clip[0]), "-o", str(tmp_path / "p.pt"), "--encoder", "tiny", "--seq-len", "8", "--batch", "2", "--hidden", "4"]
    code, _, err = run_main(monkeypatch, capsys, *base, "--epochs", "1", "-q")
    assert code == 0, err
    code, _, err = run_main(monkeypatch, capsys, *base, "--epochs", "2", "--resume", "--fps", "5")
    one_error_line(code, err, "inputs: clip.mp4 encoded otherwise (--fps none then, 5.0 now)")


def test_messages_say_what_is_wrong_with_the_input(clip, tmp_path, monkeypatch, capsys):
    import json

    import numpy as np

    np.save(tmp_path / "objects.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    code, _, err = run_main(monkeypatch, capsys, "train", str(tmp_path / "objects.npy"), "-o", str(tmp_path / "p.pt"))
    line = one_error_line(code, err, "not a .npy feature file (it holds no plain array of numbers")
    assert "allow_pickle" not in line and "pickle.load" not in line  # no advice to load what may run code
    feats = tmp_path / "cut.npy"
    np.save(feats, np.zeros((4, 320, 7, 7), np.float32))
    feats.write_bytes(feats.read_bytes()[:20000])  # a copy cut off part-way
    code, _, err = run_main(monkeypatch, capsys, "train", str(feats), "-o", str(tmp_path / "p.pt"))
    one_error_line(code, err, "cut.npy: not a .npy feature file (it is shorter than its header says")
    (tmp_path / "notes.npy").write_text("not numbers\n")
    code, _, err = run_main(monkeypatch, capsys, "train", str(tmp_path / "notes.npy"), "-o", str(tmp_path / "p.pt"))
    one_error_line(code, err, "notes.npy: not a .npy feature file (it is not a NumPy .npy file at all")
    (tmp_path / "runs").mkdir()
    code, _, err = run_main(monkeypatch, capsys, "train", str(tmp_path / "runs"), "-o", str(tmp_path / "p.pt"))
    one_error_line(code, err, "runs: is a folder: give the videos or .npy feature files in it")
    half = tmp_path / "half.json"
    half.write_text(json.dumps({"video": "clip.mp4"}))
    code, _, err = run_main(monkeypatch, capsys, "score", str(half), "--gt", str(clip[0].with_name("clip.gt.csv")))
    one_error_line(code, err, "object 1 has no 'boundaries' key")


def test_an_option_without_its_value_points_to_its_own_command_help(clip):
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-m", "ease_cli", "segment", str(clip[0]), "--level"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stderr.strip() == \
        "ease: error: Option '--level' requires an argument. (see `ease segment --help`)", done.stderr


def test_ctrl_c_in_a_demo_step_says_what_the_step_kept():
    import click
    import pytest

    from ease_cli.demo import _invoke

    @click.group()
    def group():
        pass

    @group.command()
    def step():
        raise KeyboardInterrupt("ease: interrupted; kept segments.csv (3 segments, frames 0-79)")

    with pytest.raises(KeyboardInterrupt, match=r"kept segments.csv \(3 segments"):  # click alone would make it a bare Abort
        _invoke(group, ["step"])


def test_a_stream_url_is_not_called_a_missing_file(monkeypatch, capsys):
    code, _, err = run_main(monkeypatch, capsys, "segment", "rtsp://127.0.0.1:1/x", "--encoder", "tiny")
    one_error_line(code, err, "rtsp://127.0.0.1:1/x: a stream URL; this command reads video files")
