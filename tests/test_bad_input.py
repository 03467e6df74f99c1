"""Every command, each kind of bad path and bad file: one line on stderr and exit 2, never a traceback."""

import sys

import numpy as np
import pytest
import torch

from ease_cli.cli import main
from ease_cli.synthetic import make_video, write_truth_csv

TINY = ["--encoder", "tiny"]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    video = d / "v.mp4"
    truth = make_video(video, scenes=(15, 15), size=(96, 72))
    write_truth_csv(truth, d / "v.gt.csv", "v.mp4")
    (d / "text.mp4").write_text("not a video\n")
    (d / "empty.mp4").write_bytes(b"")
    (d / "pred.csv").write_text("video,frame\nv.mp4,15\n")
    (d / "broken.json").write_text("{not json")
    (d / "garbage.csv").write_bytes(b"\x00\x01\x02 nothing here\n")
    torch.save({"a": 1}, d / "junk.pt")
    torch.save({"model": {}, "optimizer": {}, "config": {}}, d / "train.state")
    (d / "folder").mkdir()
    (d / "vids").mkdir()
    make_video(d / "vids" / "w.mp4", scenes=(8,), size=(64, 48))
    (d / "missing.list").write_text("vids/w.mp4\nvids/gone.mp4\n")
    (d / "binary.list").write_bytes(b"\xff\xfe\x00v\x00i\x00d")
    np.save(d / "nan.npy", np.full((20, 320, 7, 7), np.nan, np.float32))
    np.save(d / "zeros.npy", np.zeros((20, 320, 7, 7), np.float32))
    from ease_cli.core.predictor import EventPredictor, PredictorConfig, save_predictor

    diverged = EventPredictor(PredictorConfig(hidden=8))
    with torch.no_grad():
        next(diverged.parameters()).fill_(float("nan"))
    save_predictor(diverged, d / "nan_predictor.pt")
    return d


def cases(d):
    v, gt = str(d / "v.mp4"), str(d / "v.gt.csv")
    nowhere = "/proc/no/such/folder"
    return {
        "segment: missing video": ["segment", str(d / "nope.mp4"), *TINY],
        "segment: a folder as video": ["segment", str(d / "folder"), *TINY],
        "segment: text as video": ["segment", str(d / "text.mp4"), *TINY],
        "segment: empty video": ["segment", str(d / "empty.mp4"), *TINY],
        "segment: output nowhere": ["segment", v, "-o", f"{nowhere}/s.csv", *TINY],
        "segment: output is a folder": ["segment", v, "-o", str(d / "folder"), *TINY],
        "segment: plot nowhere": ["segment", v, "--plot", f"{nowhere}/p.png", *TINY],
        "segment: text as predictor": ["segment", v, "--predictor", str(d / "text.mp4")],
        "segment: junk checkpoint as predictor": ["segment", v, "--predictor", str(d / "junk.pt")],
        "segment: training state as predictor": ["segment", v, "--predictor", str(d / "train.state")],
        "segment: text as encoder weights": ["segment", v, "--encoder", "b0", "--weights", str(d / "text.mp4")],
        "segment: bad level": ["segment", v, "--level", "huge", *TINY],
        "segment: bad min-length": ["segment", v, "--min-length", "2.5", *TINY],
        "segment: unknown export": ["segment", v, "--export", "xml", *TINY],
        "segment: curve not a .csv": ["segment", v, "--curve", str(d / "c.txt"), *TINY],
        "segment: plot in an unknown format": ["segment", v, "--plot", str(d / "p.txt"), *TINY],
        "segment: output in /proc": ["segment", v, "-o", "/proc/x.csv", *TINY],
        "segment: export-dir without export": ["segment", v, "--export-dir", str(d / "e"), *TINY],
        "segment: gt without plot": ["segment", v, "--gt", gt, *TINY],
        "segment: entropy threshold out of range": ["segment", v, "--threshold", "-1", *TINY],
        "segment: unknown device": ["segment", v, "--device", "gpu", *TINY],
        "summarize: unknown device": ["summarize", v, "--out", str(d / "sum_dev"), "--device", "tpu", *TINY],
        "features: unknown device": ["features", v, "-o", str(d / "f_dev.npy"), "--device", "gpu", *TINY],
        "segment: exact with a sampling rate": ["segment", v, "--exact", "--fps", "5", *TINY],
        "segment: exact with bf16": ["segment", v, "--exact", "--precision", "bf16", *TINY],
        "segment: a batch with an unknown device": ["segment", str(d / "vids"), "-r", "-o", str(d / "out_dev"), "--device", "gpu", *TINY],
        "score: a folder as prediction": ["score", str(d / "folder"), "--gt", gt],
        "score: sweep plot in an unknown format": ["score", str(d / "pred.csv"), "--gt", gt, "--sweep-plot", str(d / "s.txt")],
        "score: json output in /proc": ["score", str(d / "pred.csv"), "--gt", gt, "-o", "/proc/x.json"],
        "segment: export folder nowhere": ["segment", v, "--export", "edl", "--export-dir", nowhere, *TINY],
        "split: text as video": ["split", str(d / "text.mp4"), "-o", str(d / "clips"), *TINY],
        "split: out nowhere": ["split", v, "-o", nowhere, *TINY],
        "summarize: text as video": ["summarize", str(d / "text.mp4"), "--out", str(d / "sum"), *TINY],
        "summarize: out nowhere": ["summarize", v, "--out", nowhere, *TINY],
        "features: not an .npy output": ["features", v, "-o", str(d / "f.txt"), *TINY],
        **({} if torch.cuda.is_available() else {"segment: cuda without a GPU": ["segment", v, "--device", "cuda", *TINY],
                                                 "features: cuda without a GPU": ["features", v, "-o", str(d / "f_cuda.npy"), "--device", "cuda", *TINY]}),
        "train: not a .pt output": ["train", v, "-o", str(d / "p.txt"), "--epochs", "1", *TINY],
        "track train: not a .pt output": ["track", "train", "--sim", "Room", "-o", str(d / "p.txt"), "--encoder", "tiny", "--steps", "8"],
        "features: output nowhere": ["features", v, "-o", f"{nowhere}/f.npy", *TINY],
        "train: text as input": ["train", str(d / "text.mp4"), "-o", str(d / "p.pt"), *TINY],
        "score: missing prediction": ["score", str(d / "nope.csv"), "--gt", gt],
        "score: broken JSON prediction": ["score", str(d / "broken.json"), "--gt", gt],
        "score: garbage truth": ["score", str(d / "pred.csv"), "--gt", str(d / "garbage.csv")],
        "score: csv nowhere": ["score", str(d / "pred.csv"), "--gt", gt, "--csv", f"{nowhere}/a.csv"],
        "score: output over the truth": ["score", str(d / "pred.csv"), "--gt", gt, "-o", gt],
        "score: csv over the prediction": ["score", str(d / "pred.csv"), "--gt", gt, "--csv", str(d / "pred.csv")],
        "segment: curve and output one file": ["segment", v, "-o", str(d / "same.csv"), "--curve", str(d / "same.csv"), *TINY],
        "segment: output over the truth": ["segment", v, "-o", gt, "--gt", gt, "--plot", str(d / "p.png"), *TINY],
        "score: sweep plot nowhere": ["score", str(d / "pred.csv"), "--gt", gt, "--sweep-plot", f"{nowhere}/s.png"],
        "score: level on a plain list": ["score", str(d / "pred.csv"), "--gt", gt, "--level", "coarse"],
        "demo: out nowhere": ["demo", "--out", nowhere, "--encoder", "tiny"],
        "sim render: unknown env": ["sim", "render", "Moon", "-o", str(d / "c.mp4"), "--steps", "3"],
        "sim render: not a video extension": ["sim", "render", "City", "-o", str(d / "c.txt"), "--steps", "3"],
        "sim render: text as scene": ["sim", "render", "City", "-o", str(d / "c.mp4"), "--steps", "3", "--scene", str(d / "text.mp4")],
        "sim render: empty scene": ["sim", "render", "City", "-o", str(d / "c.mp4"), "--steps", "3", "--scene", str(d / "empty.mp4")],
        "sim play: not a video extension": ["sim", "play", "City", "-o", str(d / "p.txt"), "--steps", "3"],
        "track: unknown env": ["track", "--sim", "Moon", "--policy", "still", "--episodes", "1", "--steps", "3"],
        "track: text as policy file": ["track", "--sim", "Room", "--policy", str(d / "text.mp4"), "--episodes", "1", "--steps", "3"],
        "track: junk policy file": ["track", "--sim", "Room", "--policy", str(d / "junk.pt"), "--episodes", "1", "--steps", "3"],
        "track: record not a video": ["track", "--sim", "Room", "--policy", "still", "--episodes", "1", "--steps", "3",
                                      "--record", str(d / "r.txt")],
        "track: no such serial device": ["track", "--device", "/dev/ttyNOPE9", "--camera", v, "--policy", "still", "--no-events"],
        "track: no such camera file": ["track", "--device", "/dev/ttyNOPE9", "--dry-run", "--camera", str(d / "nope.mp4"),
                                       "--policy", "still", "--no-events"],
        "track: no such camera device": ["track", "--device", "x", "--dry-run", "--camera", "/dev/video99", "--policy", "still"],
        "track: device without camera": ["track", "--device", "/dev/ttyUSB0", "--policy", "still"],
        "track: truth policy on hardware": ["track", "--device", "x", "--dry-run", "--camera", v, "--policy", "oracle"],
        "track: tracker without a box": ["track", "--device", "x", "--dry-run", "--camera", v, "--policy", "mil"],
        "track: bad box": ["track", "--device", "x", "--dry-run", "--camera", v, "--policy", "mil", "--box", "1,2,3"],
        "track: bad pan range": ["track", "--device", "x", "--dry-run", "--camera", v, "--policy", "still", "--pan-range", "1:2"],
        "track: record over the camera file": ["track", "--device", "x", "--dry-run", "--camera", v, "--policy", "still", "--record", v],
        "track: sim and device": ["track", "--sim", "Room", "--device", "x", "--camera", v, "--policy", "still"],
        "track: device option in the simulator": ["track", "--sim", "Room", "--policy", "still", "--steps", "3", "--profile", "p.json"],
        "track: missing profile": ["track", "--device", "x", "--dry-run", "--camera", v, "--policy", "still", "--profile",
                                   str(d / "nope.json")],
        "track: broken profile": ["track", "--device", "x", "--dry-run", "--camera", v, "--policy", "still", "--profile",
                                  str(d / "broken.json")],
        "track: visca address out of range": ["track", "--device", "x", "--dry-run", "--camera", v, "--protocol", "visca",
                                              "--address", "9", "--policy", "still", "--no-events"],
        "track calibrate: dry run": ["track", "calibrate", "--device", "x", "--dry-run", "--camera", v, "-o", str(d / "p.json")],
        "track calibrate: not a .json output": ["track", "calibrate", "--device", "x", "--camera", v, "-o", str(d / "p.txt")],
        "track calibrate: bad rates": ["track", "calibrate", "--device", "x", "--camera", v, "-o", str(d / "p.json"), "--rates", "0,2"],
        "sim serve: unknown env": ["sim", "serve", "Moon"],
        "sim serve: visca address out of range": ["sim", "serve", "Room", "--protocol", "visca", "--address", "9"],
        "train: NaN features": ["train", str(d / "nan.npy"), "-o", str(d / "nan.pt"), "--epochs", "1"],
        "track train: no simulators": ["track", "train", *TINY, "--steps", "8", "-o", str(d / "p.pt"), "--set", "num_envs=0"],
        "track train: train_every 0": ["track", "train", *TINY, "--steps", "8", "-o", str(d / "p.pt"), "--set", "train_every=0"],
        "track train: gamma above 1": ["track", "train", *TINY, "--steps", "8", "-o", str(d / "p.pt"), "--set", "gamma=5"],
        "track train: batch above the buffer": ["track", "train", *TINY, "--steps", "8", "-o", str(d / "p.pt"), "--set", "batch=64",
                                                "--set", "buffer_size=32"],
        "track train: unknown env in --set": ["track", "train", *TINY, "--steps", "8", "-o", str(d / "p.pt"), "--set", "env=Moon"],
        "segment: infinite min-gap": ["segment", v, "--min-gap", "inf", *TINY],
        "segment: NaN fps": ["segment", v, "--fps", "nan", *TINY],
        "segment: infinite learning rate": ["segment", v, "--lr", "inf", *TINY],
        "features: NaN fps": ["features", v, "-o", str(d / "f.npy"), "--fps", "nan", *TINY],
        "train: infinite learning rate": ["train", str(d / "zeros.npy"), "-o", str(d / "lr.pt"), "--lr", "inf"],
        "score: NaN fps": ["score", str(d / "pred.csv"), "--gt", gt, "--fps", "nan"],
        "segment: a predictor with NaN weights": ["segment", v, "--predictor", str(d / "nan_predictor.pt"), *TINY],
        "track train: negative seed": ["track", "train", *TINY, "--steps", "8", "-o", str(d / "p.pt"), "--seed", "-1"],
        "track train: unknown u_t reading": ["track", "train", *TINY, "--steps", "8", "-o", str(d / "p.pt"), "--set", "location=x"],
        "track train: infinite steps": ["track", "train", *TINY, "-o", str(d / "p.pt"), "--set", "total_steps=inf"],
        "track train: NaN reward weight": ["track", "train", *TINY, "--steps", "8", "-o", str(d / "p.pt"), "--set", "int_coef=nan"],
        "track train: a replay buffer beyond memory": ["track", "train", *TINY, "--steps", "8", "-o", str(d / "p.pt"), "--set",
                                                       "buffer_size=1e9", "--set", "num_envs=1"],
        "track train: init policy missing": ["track", "train", *TINY, "--steps", "8", "-o", str(d / "p.pt"), "--init",
                                             str(d / "nope.pt")],
        "segment batch: an empty folder": ["segment", str(d / "folder"), "-o", str(d / "out"), *TINY],
        "segment batch: a list naming missing files": ["segment", "--from-list", str(d / "missing.list"), "-o", str(d / "out"), *TINY],
        "segment batch: a list that is not text": ["segment", "--from-list", str(d / "binary.list"), "-o", str(d / "out"), *TINY],
        "segment batch: output folder nowhere": ["segment", str(d / "vids"), "-o", f"{nowhere}/out", *TINY],
        "segment batch: output a file": ["segment", str(d / "vids"), "-o", str(d / "one.csv"), *TINY],
        "segment batch: no output": ["segment", str(d / "vids"), *TINY],
        "segment batch: curve": ["segment", str(d / "vids"), "-o", str(d / "out"), "--curve", str(d / "c.csv"), *TINY],
        "segment: no videos at all": ["segment", *TINY],
        "segment batch: a glob matching nothing": ["segment", str(d / "*.mkv"), "-o", str(d / "out"), *TINY],
        "summarize batch: an empty folder": ["summarize", str(d / "folder"), "-o", str(d / "sum"), *TINY],
        "features batch: output a file": ["features", str(d / "vids"), "-o", str(d / "f.npy"), *TINY],
    }


CASE_NAMES = list(cases(__import__("pathlib").Path("/x")))


@pytest.mark.parametrize("name", CASE_NAMES)
def test_bad_input_is_one_line_and_exit_2(name, files, monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["ease", *cases(files)[name]])
    with pytest.raises(SystemExit) as e:
        main()
    err = capsys.readouterr().err
    assert e.value.code == 2, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("ease: error: ") and "Traceback" not in err, err


def test_an_output_never_overwrites_an_input(files, monkeypatch, capsys):
    gt, pred = files / "v.gt.csv", files / "pred.csv"
    before = gt.read_bytes(), pred.read_bytes()
    for args in (["score", str(pred), "--gt", str(gt), "-o", str(gt)], ["score", str(pred), "--gt", str(gt), "--csv", str(pred)]):
        monkeypatch.setattr(sys, "argv", ["ease", *args])
        with pytest.raises(SystemExit) as e:
            main()
        err = capsys.readouterr().err
        assert e.value.code == 2 and "the same file as the input" in err, err
    assert (gt.read_bytes(), pred.read_bytes()) == before
    # the simulator's commands draw over a --scene video: never over that video itself
    video = files / "v.mp4"
    before = video.read_bytes()
    for args in (["sim", "render", "Room", "--steps", "3", "--scene", str(video), "-o", str(video)],
                 ["sim", "play", "Room", "--steps", "3", "--scene", str(video), "-o", str(video)]):
        monkeypatch.setattr(sys, "argv", ["ease", *args])
        with pytest.raises(SystemExit) as e:
            main()
        err = capsys.readouterr().err
        assert e.value.code == 2 and "the same file as the input --scene" in err, err
    assert video.read_bytes() == before


def test_two_opencv_wheels_are_named_in_one_warning(monkeypatch, tmp_path):
    from ease_cli.cli.common import opencv_clash

    site = tmp_path / "site-packages"  # what pip leaves: one NAME-VERSION.dist-info folder per wheel
    (site / "opencv_python_headless-4.14.0.94.dist-info").mkdir(parents=True)
    (site / "numpy-2.4.6.dist-info").mkdir()
    monkeypatch.setattr(sys, "path", [str(site), str(tmp_path / "missing")])
    assert opencv_clash() is None
    (site / "opencv_python-5.1.0.95.dist-info").mkdir()
    line = opencv_clash()
    assert "opencv-python 5.1.0.95" in line and "opencv-python-headless 4.14.0.94" in line
    assert "pip uninstall opencv-python &&" in line and "\n" not in line
    # one wheel in each of two folders (a user site and a venv): they do not overwrite each other
    other = tmp_path / "user-site"
    (other / "opencv_python-5.1.0.95.dist-info").mkdir(parents=True)
    (site / "opencv_python-5.1.0.95.dist-info").rmdir()
    monkeypatch.setattr(sys, "path", [str(site), str(other)])
    assert opencv_clash() is None


def test_the_cli_warns_of_two_opencv_wheels_and_still_runs(monkeypatch, capsys):
    import ease_cli.cli as cli_module

    monkeypatch.setattr(cli_module, "opencv_clash", lambda: "2 OpenCV wheels share one cv2 module here (a, b)")
    monkeypatch.setattr(sys, "argv", ["ease", "--version"])
    main()  # --version returns: exit status 0
    out = capsys.readouterr()
    assert out.out.startswith("ease, version")
    assert out.err.strip() == "warning: 2 OpenCV wheels share one cv2 module here (a, b)"


def test_blur_faces_without_a_haar_cascade_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys):
    import cv2

    from ease_cli.synthetic import make_action_video

    path = tmp_path / "v.mp4"
    make_action_video(path, phases=(("move", 10),))
    monkeypatch.delattr(cv2, "CascadeClassifier")  # as in OpenCV 5, which dropped the Haar cascades
    monkeypatch.setattr(sys, "argv", ["ease", "summarize", str(path), "--out", str(tmp_path / "s"), "--blur-faces", *TINY])
    with pytest.raises(SystemExit) as e:
        main()
    err = capsys.readouterr().err
    assert e.value.code == 2 and "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Haar face cascade" in lines[0] and "opencv-python-headless>=4.8,<5" in lines[0], err


def test_a_bad_ease_threads_is_named_as_the_variable(files, monkeypatch, capsys):
    monkeypatch.setenv("EASE_THREADS", "abc")
    monkeypatch.setattr(sys, "argv", ["ease", "segment", str(files / "v.mp4"), *TINY])
    with pytest.raises(SystemExit) as e:
        main()
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.startswith("ease: error: $EASE_THREADS='abc'") and len(err.strip().splitlines()) == 1, err
