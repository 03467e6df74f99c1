"""Defects from a sixth user trial: what an output path's missing folder really is, placeholders in messages,
folders given as --csv / -o of `ease sim render`, a render that would overwrite another clip's truth, and
--resume with nothing saved in `ease track train`."""

import shutil

from conftest import run_main

TINY = ["--encoder", "tiny"]


def test_an_output_below_a_file_says_the_file_is_not_a_folder(clip, tmp_path, monkeypatch, capsys):
    path, _ = clip
    (tmp_path / "afile").write_text("")
    for option in ("-o", "--curve", "--plot"):
        target = tmp_path / "afile" / ("x.png" if option == "--plot" else "x.csv")
        code, _, err = run_main(monkeypatch, capsys, "segment", str(path), option, str(target), *TINY)
        assert code == 2 and f"{tmp_path / 'afile'} is a file, not a folder" in err, err
    code, _, err = run_main(monkeypatch, capsys, "segment", str(path), "-o", str(tmp_path / "nowhere" / "x.csv"), *TINY)
    assert code == 2 and f"folder {tmp_path / 'nowhere'} does not exist" in err, err


def test_resume_with_overwrite_names_the_run_and_several_plots_are_named(clip, tmp_path, monkeypatch, capsys):
    code, _, err = run_main(monkeypatch, capsys, "track", "train", "-o", str(tmp_path / "p.pt"), "--resume", "--overwrite")
    assert code == 2 and f"--resume goes on with the run saved at {tmp_path / 'p.pt'}" in err and "OUTPUT" not in err, err
    path, _ = clip
    a, b = tmp_path / "a.mp4", tmp_path / "b.mp4"
    shutil.copy(path, a)
    shutil.copy(path, b)
    plot = tmp_path / "pl.png"
    code, out, err = run_main(monkeypatch, capsys, "segment", str(a), str(b), "--plot", str(plot), *TINY)
    assert code == 0, err
    written = out.replace("\n", "")
    assert f"the plots in {tmp_path / 'pl_a.png'}, {tmp_path / 'pl_b.png'}" in written and "<video>" not in written, out
    assert (tmp_path / "pl_a.png").is_file() and (tmp_path / "pl_b.png").is_file()


def test_folders_given_as_files_are_said_to_be_folders(clip, tmp_path, monkeypatch, capsys):
    path, truth = clip
    pred = tmp_path / "pred.csv"
    code, _, err = run_main(monkeypatch, capsys, "segment", str(path), "-o", str(pred), *TINY)
    assert code == 0, err
    code, _, err = run_main(monkeypatch, capsys, "score", str(pred), "--gt", str(path.with_suffix(".gt.csv")), "--csv",
                            str(tmp_path))
    assert code == 2 and f"{tmp_path}: is a folder; give a file name, e.g. {tmp_path / 'scores.csv'}" in err, err
    code, _, err = run_main(monkeypatch, capsys, "sim", "render", "Room", "--steps", "3", "-o", str(tmp_path))
    assert code == 2 and f"{tmp_path}: is a folder; give a file name, e.g. {tmp_path / 'clip.mp4'}" in err, err


def test_a_render_does_not_overwrite_the_truth_of_another_container(tmp_path, monkeypatch, capsys):
    code, _, err = run_main(monkeypatch, capsys, "sim", "render", "Room", "--steps", "5", "-o", str(tmp_path / "r.mp4"), "-q")
    assert code == 0, err
    truth = (tmp_path / "r.gt.csv").read_text()
    code, _, err = run_main(monkeypatch, capsys, "sim", "render", "Room", "--steps", "5", "-o", str(tmp_path / "r.avi"))
    assert code == 2 and "holds the truth of r.mp4; give -o another name" in err, err
    assert (tmp_path / "r.gt.csv").read_text() == truth and not (tmp_path / "r.avi").exists()
    code, _, err = run_main(monkeypatch, capsys, "sim", "render", "Room", "--steps", "5", "-o", str(tmp_path / "r.mp4"), "-q")
    assert code == 0, err  # the same clip again: its own truth is rewritten


def test_resume_with_nothing_saved_says_how_to_start(tmp_path, monkeypatch, capsys):
    code, _, err = run_main(monkeypatch, capsys, "track", "train", "-o", str(tmp_path / "p.pt"), "--resume", *TINY)
    assert code == 2 and "nothing to resume: no training checkpoint" in err and "drop --resume to start a run" in err, err
    assert list(tmp_path.iterdir()) == []


def _events(monkeypatch, capsys, *args):
    import json

    code, out, err = run_main(monkeypatch, capsys, "segment", *args, "--json")
    assert code == 0, err
    return json.loads(out)["events"]


def test_the_bundled_clips_cuts_are_cuts_and_min_gap_holds_between_a_cut_and_a_drop(monkeypatch, capsys):
    from pathlib import Path

    example = str(Path(__file__).resolve().parents[1] / "ease_cli" / "data" / "example.mp4")
    full = _events(monkeypatch, capsys, example)  # the Lite0 encoder, as `ease demo` runs it
    assert [(e["frame"], e["level"]) for e in full if e["kind"] == "cut"] == [(50, "coarse"), (135, "coarse")], full
    sampled = _events(monkeypatch, capsys, example, "--fps", "5")
    assert [e["frame"] for e in sampled if e["kind"] == "cut"] == [50, 135], sampled
    times = sorted(e["time"] for e in sampled)
    assert all(b - a >= 0.3 - 1e-6 for a, b in zip(times, times[1:])), times  # --min-gap 0.3 s, at every level


def test_a_ctrl_c_while_train_encodes_keeps_the_videos_encoded_and_the_rerun_goes_on(clip, tmp_path, monkeypatch, capsys):
    import torch

    import ease_cli.core.pipeline as pipeline

    path, _ = clip
    a, b = tmp_path / "a.mp4", tmp_path / "b.mp4"
    shutil.copy(path, a)
    shutil.copy(path, b)
    real, encoded = pipeline.encode_batches, []

    def encode_batches(encoder, src, n, stop_at=None):
        encoded.append(src.name)
        if len(encoded) == stop_at:
            raise KeyboardInterrupt
        yield from real(encoder, src, n)

    args = ("train", str(a), str(b), "--epochs", "1", "--seed", "0", *TINY)
    monkeypatch.setattr(pipeline, "encode_batches", lambda e, s, n: encode_batches(e, s, n, stop_at=2))
    code, _, err = run_main(monkeypatch, capsys, *args, "-o", str(tmp_path / "p.pt"))
    assert code == 130 and "the 1 video encoded so far is kept in" in err and "p.pt.encoded" in err, err
    assert len(list((tmp_path / "p.pt.encoded").glob("*.npy"))) == 1
    encoded.clear()
    monkeypatch.setattr(pipeline, "encode_batches", lambda e, s, n: encode_batches(e, s, n))
    code, _, err = run_main(monkeypatch, capsys, *args, "-o", str(tmp_path / "p.pt"))
    assert code == 0, err
    assert encoded == ["b.mp4"]  # a.mp4 was read back, not encoded again
    assert not (tmp_path / "p.pt.encoded").exists()  # the run is complete
    code, _, err = run_main(monkeypatch, capsys, *args, "-o", str(tmp_path / "fresh.pt"))  # no interruption at all
    assert code == 0, err
    ours = torch.load(tmp_path / "p.pt", weights_only=True)["state_dict"]
    fresh = torch.load(tmp_path / "fresh.pt", weights_only=True)["state_dict"]
    assert ours and ours.keys() == fresh.keys()
    assert all(torch.equal(ours[k], fresh[k]) for k in ours)  # the same predictor as a run never interrupted
