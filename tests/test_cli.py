import csv
import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import run_main

from ease_cli.cli import cli

TINY = ["--encoder", "tiny"]


def run(args):
    r = CliRunner().invoke(cli, args, catch_exceptions=False)
    return r


def ease_subprocess(args, **kw):
    return subprocess.run([sys.executable, "-m", "ease_cli", *args], capture_output=True, text=True, timeout=300, **kw)


def test_segment_csv_curve_plot(clip, tmp_path):
    path, truth = clip
    out, curve, plot = tmp_path / "seg.csv", tmp_path / "curve.csv", tmp_path / "p.png"
    r = run(["segment", str(path), "-o", str(out), "--curve", str(curve), "--plot", str(plot), *TINY])
    assert r.exit_code == 0, r.output
    assert f"written: segments in {out}, per-frame signals in {curve}, the plot in {plot}" in r.stdout.replace("\n", ""), r.stdout
    rows = list(csv.DictReader(open(out)))
    assert list(rows[0]) == ["video", "segment", "start_frame", "end_frame", "start_time", "end_time", "start_timecode", "end_timecode",
                             "frames", "keyframe", "mean_error", "kind", "level", "strength"]
    assert rows[0]["start_timecode"] == "00:00:00.000" and all(
        int(r["frames"]) == int(r["end_frame"]) - int(r["start_frame"]) + 1 for r in rows)
    assert rows[0]["kind"] == "start" and all(r["kind"] in ("cut", "drop", "rise") for r in rows[1:])
    assert rows[0]["level"] == "" and all(r["level"] in ("coarse", "medium", "fine") and float(r["strength"]) > 0 for r in rows[1:])
    assert rows[0]["video"] == "clip.mp4" and rows[0]["start_frame"] == "0"
    assert int(rows[-1]["end_frame"]) == truth.frames - 1
    assert all(int(r["start_frame"]) <= int(r["keyframe"]) <= int(r["end_frame"]) for r in rows)
    c = list(csv.DictReader(open(curve)))
    assert len(c) == truth.frames
    assert set(c[0]) == {"video", "frame", "time", "error", "entropy", "score", "spread", "is_boundary", "level", "boundary_frame",
                         "boundary_time"}
    # every frame processed: a boundary's exact frame is its own row
    assert all(x["boundary_frame"] == (x["frame"] if x["is_boundary"] == "1" else "") for x in c)
    assert sum(int(x["is_boundary"]) for x in c) == len(rows) - 1
    assert plot.stat().st_size > 10_000 and plot.read_bytes()[:4] == b"\x89PNG"


def test_segment_json_stdout_and_file(clip, long_clip, tmp_path):
    path, truth = clip
    r = run(["segment", str(path), str(long_clip[0]), "--json", "-o", str(tmp_path / "s.json"), *TINY])
    assert r.exit_code == 0, r.output
    lines = [json.loads(x) for x in r.stdout.strip().splitlines()]
    assert len(lines) == 2
    obj = lines[0]
    assert set(obj) == {"video", "fps", "frames", "boundaries", "events", "segments"}
    assert obj["frames"] == truth.frames and obj["fps"] == pytest.approx(25.0)
    assert obj["boundaries"] == [s["start_frame"] for s in obj["segments"][1:]]
    saved = json.loads((tmp_path / "s.json").read_text())
    assert isinstance(saved, list) and saved[0]["boundaries"] == obj["boundaries"] and saved[1]["video"] == "long.mp4"
    r = run(["segment", str(path), str(path), "--json", *TINY])  # one file twice
    assert r.exit_code == 2 and f"{path} is given twice" in r.output
    twin = tmp_path / "twin"
    twin.mkdir()
    (twin / path.name).write_bytes(path.read_bytes())
    r = run(["segment", str(path), str(twin / path.name), "--json", *TINY])  # one name, two files: rows could not be told apart
    assert r.exit_code == 2 and "two videos share a file name" in r.output


def test_summarize_keeps_only_keyframes(clip, tmp_path):
    path, _ = clip
    out = tmp_path / "sum"
    r = run(["summarize", str(path), "--out", str(out), "--blur-faces", *TINY])
    assert r.exit_code == 0, r.output
    rows = list(csv.DictReader(open(out / "summary.csv")))
    assert len(rows) >= 2
    assert set(rows[0]) >= {"segment", "start_frame", "end_frame", "keyframe", "file"}
    files = sorted(p.name for p in (out / "keyframes").iterdir())
    assert len(files) == len(rows)
    assert (out / "contact_sheet.jpg").stat().st_size > 0
    html = (out / "index.html").read_text()
    assert all(r["file"] in html for r in rows)
    # nothing but keyframes is kept
    assert sorted(p.name for p in out.iterdir()) == ["contact_sheet.jpg", "index.html", "keyframes", "summary.csv", "timeline.png"]
    assert 'src="timeline.png"' in html
    # the page is the hierarchy's tree: one section per shot (split at coarse boundaries), events inside
    shots = 1 + sum(r["level"] == "coarse" for r in rows[1:])
    events = 1 + sum(r["level"] in ("coarse", "medium") for r in rows[1:])
    assert shots >= 2 and html.count("<h2>shot ") == shots and html.count("<h3>event ") == events


def test_blur_faces_changes_a_face():
    import importlib.util
    from pathlib import Path

    import cv2

    from ease_cli.io.outputs import FaceBlur

    # a real portrait that a package ships: scikit-image's astronaut (read as a file, skimage is not imported)
    portrait = Path(importlib.util.find_spec("skimage").submodule_search_locations[0]) / "data" / "astronaut.png"
    img = cv2.imread(str(portrait))
    out, n = FaceBlur()(img)
    assert n == 1
    changed = (out != img).any(axis=2)
    ys, xs = np.nonzero(changed)
    # the blurred box covers the face (upper middle of the picture) and nothing else
    assert 1_000 < changed.sum() < 0.25 * changed.size
    assert 150 < xs.mean() < 300 and 50 < ys.mean() < 200
    assert np.array_equal(out[400:], img[400:])
    noise = (np.random.default_rng(0).random((120, 160, 3)) * 255).astype(np.uint8)
    out, n = FaceBlur()(noise)
    assert n == 0 and np.array_equal(out, noise)


def test_features_npy(clip, tmp_path):
    path, truth = clip
    out = tmp_path / "f.npy"
    r = run(["features", str(path), "-o", str(out), "--fps", "5", *TINY])
    assert r.exit_code == 0, r.output
    arr = np.load(out)
    assert arr.shape[1:] == (320, 7, 7) and arr.dtype == np.float32
    idx = list(csv.DictReader(open(tmp_path / "f.frames.csv")))
    assert len(idx) == arr.shape[0] and idx[1]["frame"] == "5"


def test_train_then_resume_then_use(clip, tmp_path):
    path, _ = clip
    feats = tmp_path / "f.npy"
    assert run(["features", str(path), "-o", str(feats), *TINY]).exit_code == 0
    ckpt = tmp_path / "p.pt"
    r = run(["train", str(feats), "-o", str(ckpt), "--epochs", "2", "--seq-len", "8", "--batch", "2", "--hidden", "16"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "p.loss.png").is_file() and (tmp_path / "p.loss.csv").is_file()
    r = run(["train", str(feats), "-o", str(ckpt), "--epochs", "3", "--seq-len", "8", "--batch", "2", "--hidden", "16", "--resume"])
    assert r.exit_code == 0, r.output
    assert "resuming after epoch 2" in r.output
    losses = list(csv.DictReader(open(tmp_path / "p.loss.csv")))
    assert len(losses) == 3
    r = run(["segment", str(path), "--predictor", str(ckpt), "--json", *TINY])
    assert r.exit_code == 0, r.output


def test_score_round_trip(clip, tmp_path):
    path, truth = clip
    gt = path.parent / "clip.gt.csv"
    r = run(["score", str(gt), "--gt", str(gt), "--json"])
    assert r.exit_code == 0, r.output
    rep = json.loads(r.stdout)
    assert rep["strict"]["micro"]["f1"] == 1.0 and rep["relaxed"]["macro"]["f1"] == 1.0


def test_demo_runs(tmp_path):
    r = run(["demo", "--out", str(tmp_path / "demo"), "--encoder", "tiny"])
    assert r.exit_code == 0, r.output
    assert "Where to look" in r.output
    assert (tmp_path / "demo" / "summary" / "index.html").is_file()
    # the commands it prints run as shown, in that folder: the clip and its truth are there
    assert "ease score segments.csv --gt example.gt.csv" in r.output
    assert (tmp_path / "demo" / "example.mp4").is_file() and (tmp_path / "demo" / "example.gt.csv").is_file()
    # -q reaches the commands it runs: nothing but errors
    r = run(["demo", "-q", "--out", str(tmp_path / "quiet"), "--encoder", "tiny"])
    assert r.exit_code == 0 and r.output == "" and (tmp_path / "quiet" / "segments.csv").is_file(), r.output


@pytest.mark.parametrize("case", ["missing", "empty", "text", "bad-option", "unwritable", "bad-weights"])
def test_bad_input_is_one_line_and_exit_2(tmp_path, clip, case, monkeypatch, capfd):
    # in this process as the console script runs it; capfd also catches what C code (FFmpeg) writes to fd 2
    path, _ = clip
    if case == "missing":
        args = ["segment", str(tmp_path / "nope.mp4")]
    elif case == "empty":
        (tmp_path / "e.mp4").write_bytes(b"")
        args = ["segment", str(tmp_path / "e.mp4")]
    elif case == "text":
        (tmp_path / "t.mp4").write_text("not a video\n" * 50)
        args = ["segment", str(tmp_path / "t.mp4")]
    elif case == "bad-option":
        args = ["segment", str(path), "--window", "zero"]
    elif case == "unwritable":
        args = ["segment", str(path), "-o", str(tmp_path / "no" / "such" / "dir" / "x.csv")]
    else:
        (tmp_path / "w.pt").write_text("junk")
        args = ["segment", str(path), "--encoder", "b0", "--weights", str(tmp_path / "w.pt")]
    code, _, err = run_main(monkeypatch, capfd, *args)
    assert code == 2, err
    lines = [x for x in err.strip().splitlines() if not x.startswith("warning")]
    assert len(lines) == 1 and lines[0].startswith("ease: error:"), err
    assert "Traceback" not in err


def test_bad_input_in_a_fresh_process_is_one_line_and_exit_2(tmp_path):
    # the same through `python -m ease_cli`: nothing a first import or a decoder prints gets through
    (tmp_path / "t.mp4").write_text("not a video\n" * 50)
    r = ease_subprocess(["segment", str(tmp_path / "t.mp4")])
    assert r.returncode == 2 and r.stderr.startswith("ease: error:") and len(r.stderr.strip().splitlines()) == 1, r.stderr


def _sigint_default():
    # A shell that starts the suite in the background ignores SIGINT, and children inherit
    # that; Python then raises no KeyboardInterrupt.  Give the child the default handler.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.slow
def test_ctrl_c_keeps_finished_segments(tmp_path):
    # long enough (60 s of video) that the run cannot end between two polls on a busy machine
    from ease_cli.synthetic import make_video

    path = tmp_path / "very_long.mp4"
    truth = make_video(path, scenes=(60,) * 25, size=(160, 120), seed=5)
    out, plot = tmp_path / "s.csv", tmp_path / "p.png"
    p = subprocess.Popen([sys.executable, "-m", "ease_cli", "segment", str(path), "-o", str(out), "--plot", str(plot), "--fps", "25"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=_sigint_default)
    deadline = time.time() + 240
    while time.time() < deadline:
        if out.exists() and len(out.read_text().splitlines()) >= 3:  # header + two closed segments
            break
        time.sleep(0.2)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    rows = list(csv.DictReader(open(out)))
    assert len(rows) >= 2
    assert int(rows[-1]["end_frame"]) < truth.frames - 1  # really stopped part-way
    # the requested plot is drawn from what was computed, and one line says where everything is
    assert plot.read_bytes()[:4] == b"\x89PNG"
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("ease: interrupted; kept ") and str(out) in lines[0] and str(plot) in lines[0]


@pytest.mark.slow
def test_ctrl_c_in_train_keeps_the_checkpoint_and_the_curves_and_says_so_once(clip, tmp_path):
    path, _ = clip
    feats = tmp_path / "f.npy"
    assert run(["features", str(path), "-o", str(feats), *TINY]).exit_code == 0
    ckpt = tmp_path / "p.pt"
    p = subprocess.Popen([sys.executable, "-m", "ease_cli", "train", str(feats), "-o", str(ckpt), "--epochs", "1000000",
                          "--seq-len", "8", "--batch", "2", "--hidden", "8"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=_sigint_default)
    state = tmp_path / "p.pt.state"
    deadline = time.time() + 120
    while time.time() < deadline and not state.exists():
        time.sleep(0.2)
    time.sleep(1.0)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "checkpoint after epoch" in lines[0] and "loss curve in" in lines[0], err
    epochs = int(lines[0].split("checkpoint after epoch ")[1].split()[0])
    rows = list(csv.DictReader(open(tmp_path / "p.loss.csv")))
    assert epochs >= 1 and len(rows) == epochs  # the curve holds exactly the epochs the checkpoint holds
    r = run(["train", str(feats), "-o", str(ckpt), "--epochs", str(epochs + 1), "--seq-len", "8", "--batch", "2", "--hidden", "8",
             "--resume"])
    assert r.exit_code == 0 and f"resuming after epoch {epochs}" in r.output
    assert len(list(csv.DictReader(open(tmp_path / "p.loss.csv")))) == epochs + 1


def test_help_lists_commands():
    r = ease_subprocess(["--help"])
    assert r.returncode == 0
    for c in ("segment", "summarize", "score", "train", "features", "demo"):
        assert c in r.stdout


def test_feature_file_is_valid_after_every_write(tmp_path):
    from ease_cli.io.outputs import FeatureFile

    ff = FeatureFile(tmp_path / "f.npy", (320, 7, 7))
    ff.write(np.ones((3, 320, 7, 7), np.float32))
    ff.close()  # what an interrupted run's `finally` does
    arr = np.load(tmp_path / "f.npy")
    assert arr.shape == (3, 320, 7, 7) and float(arr.sum()) == 3 * 320 * 49


def test_segment_plot_with_truth_overlay(clip, tmp_path, monkeypatch):
    path, _ = clip
    r = run(["segment", str(path), "--plot", str(tmp_path / "p.png"), "--gt", str(path.parent / "clip.gt.csv"), *TINY])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"
    # truth that names the video without its extension is still drawn, as `ease score` matches it
    import ease_cli.io.outputs as outputs

    drawn = []
    monkeypatch.setattr(outputs, "plot_curve", lambda signals, target, title, truth: drawn.append(truth))
    gt = tmp_path / "noext.csv"
    gt.write_text((path.parent / "clip.gt.csv").read_text().replace("clip.mp4", "clip"))
    assert run(["segment", str(path), "--plot", str(tmp_path / "q.png"), "--gt", str(gt), *TINY]).exit_code == 0
    assert drawn and drawn[0] == sorted(int(ln.split(",")[1]) for ln in gt.read_text().splitlines()[1:] if int(ln.split(",")[1]) > 0)


@pytest.mark.slow
def test_ctrl_c_keeps_closed_segments_in_json_output(long_clip, tmp_path):
    path, truth = long_clip
    out, curve = tmp_path / "s.json", tmp_path / "c.csv"
    p = subprocess.Popen([sys.executable, "-m", "ease_cli", "segment", str(path), "-o", str(out), "--curve", str(curve), "--json"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=_sigint_default)
    deadline = time.time() + 240
    while time.time() < deadline:
        if curve.exists() and len(curve.read_text().splitlines()) > 200:  # past two cuts (every 60 frames)
            break
        time.sleep(0.2)
    p.send_signal(signal.SIGINT)
    stdout, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    rec = json.loads(out.read_text())
    assert rec["partial"] is True and len(rec["segments"]) >= 2
    printed = json.loads(stdout.strip().splitlines()[-1])  # --json on stdout keeps the same segments, marked partial
    assert printed["partial"] is True and printed["segments"] == rec["segments"] and "the JSON on stdout" in err
    assert rec["boundaries"] == [s["start_frame"] for s in rec["segments"][1:]]
    assert rec["segments"][-1]["end_frame"] < truth.frames - 1


def test_train_from_video_and_b0_weights_from_cli(clip, tmp_path):
    import torch

    from ease_cli.core.encoder import B0, EfficientNetFeatures, _b0_key_map

    path, _ = clip
    r = run(["train", str(path), "-o", str(tmp_path / "p.pt"), "--encoder", "tiny", "--epochs", "1", "--seq-len", "8", "--batch", "2"])
    assert r.exit_code == 0, r.output
    assert "predictor saved" in r.stdout
    src = EfficientNetFeatures(B0)
    torch.save({theirs: src.state_dict()[mine] for mine, theirs in _b0_key_map(src).items()}, tmp_path / "b0.pth")
    r = run(["features", str(path), "-o", str(tmp_path / "f.npy"), "--fps", "5", "--encoder", "b0", "--weights", str(tmp_path / "b0.pth")])
    assert r.exit_code == 0, r.output
    assert np.load(tmp_path / "f.npy").shape[1:] == (320, 7, 7)
    # the predictor file says which encoder's features it learned: another encoder is refused, before any frame
    assert torch.load(tmp_path / "p.pt", weights_only=True)["extra"]["encoder"] == "tiny"
    r = run(["segment", str(path), "--encoder", "b0", "--weights", str(tmp_path / "b0.pth"), "--predictor", str(tmp_path / "p.pt")])
    assert r.exit_code == 2 and r.output.strip().splitlines() == [
        f"ease: error: {tmp_path / 'p.pt'}: a predictor of the tiny encoder's features; this run encodes with b0 "
        "(give --encoder tiny, or a predictor trained with --encoder b0)"], r.output
    assert run(["segment", str(path), "--predictor", str(tmp_path / "p.pt"), "-q", *TINY]).exit_code == 0
    # a .npy from `ease features` is named by its F.frames.csv, which says which encoder made it
    assert {row["encoder"] for row in csv.DictReader(open(tmp_path / "f.frames.csv"))} == {"b0"}
    r = run(["train", str(tmp_path / "f.npy"), "-o", str(tmp_path / "q.pt"), "--epochs", "1", "--seq-len", "4", "--batch", "2"])
    assert r.exit_code == 0, r.output
    assert torch.load(tmp_path / "q.pt", weights_only=True)["extra"]["encoder"] == "b0"
    assert run(["segment", str(path), "--predictor", str(tmp_path / "q.pt"), "-q", *TINY]).exit_code == 2
    # a .npy with no index beside it does not say: nothing is recorded and nothing refused
    (tmp_path / "bare").mkdir()
    (tmp_path / "bare" / "f.npy").write_bytes((tmp_path / "f.npy").read_bytes())
    r = run(["train", str(tmp_path / "bare" / "f.npy"), "-o", str(tmp_path / "r.pt"), "--epochs", "1", "--seq-len", "4", "--batch", "2"])
    assert r.exit_code == 0, r.output
    assert "encoder" not in torch.load(tmp_path / "r.pt", weights_only=True)["extra"]
    assert run(["segment", str(path), "--predictor", str(tmp_path / "r.pt"), "-q", *TINY]).exit_code == 0


def test_kinds_cut_makes_a_shot_detector(clip, tmp_path):
    path, truth = clip
    r = run(["segment", str(path), "--json", "--kinds", "cut", *TINY])
    assert r.exit_code == 0, r.output
    obj = json.loads(r.stdout)
    cuts = [b for b, k in zip(truth.boundaries, truth.kinds) if k == "cut"]
    assert obj["boundaries"] == cuts and {s["kind"] for s in obj["segments"][1:]} == {"cut"}
    r = run(["segment", str(path), "--kinds", "scene", *TINY])
    assert r.exit_code == 2 and "choose from cut, drop, rise" in r.output


def test_min_length_keeps_boundaries_that_come_too_soon_as_inner_events(clip):
    path, truth = clip  # cuts at 30 and 60 frames (25 fps), a freeze from 45 to 60
    r = run(["segment", str(path), "--json", *TINY])
    every = json.loads(r.stdout)
    assert every["boundaries"] == [30, 45, 61, 75]
    for length in ("20", "1s"):  # 20 frames; 1 s = 25 frames
        r = run(["segment", str(path), "--json", "--min-length", length, *TINY])
        assert r.exit_code == 0, r.output
        obj = json.loads(r.stdout)
        # 45 is 15 frames after 30, 75 is 14 after 61: both too soon, and still listed as events
        assert obj["boundaries"] == [30, 61]
        assert [(s["start_frame"], s["end_frame"]) for s in obj["segments"]] == [(0, 29), (30, 60), (61, 104)]
        assert [e["frame"] for e in obj["events"]] == [e["frame"] for e in every["events"]]
    r = run(["segment", str(path), "--json", "--min-length", "0.5s", *TINY])  # 12.5 frames: nothing is too soon
    assert json.loads(r.stdout)["boundaries"] == every["boundaries"]


def test_exports_edl_otio_and_ffmpeg_cuts_tile_the_video(clip, tmp_path):
    otio = pytest.importorskip("opentimelineio")
    path, truth = clip
    r = run(["segment", str(path), "--json", "--export", "edl,otio", "--export", "ffmpeg-cuts", "--export-dir", str(tmp_path / "x"), *TINY])
    assert r.exit_code == 0, r.output
    rec = json.loads(r.stdout)
    segs = [(s["start_frame"], s["end_frame"]) for s in rec["segments"]]  # [(0, 29), (30, 44), (45, 60), (61, 74), (75, 104)]
    # OpenTimelineIO reads the file back: one clip per segment, frames at the video's rate, the source file referenced
    tl = otio.adapters.read_from_file(str(tmp_path / "x" / "clip.otio"))
    clips = list(tl.tracks[0].find_clips())
    assert [(c.source_range.start_time.to_frames(), c.source_range.end_time_inclusive().to_frames()) for c in clips] == segs
    assert clips[0].media_reference.target_url == path.resolve().as_uri() and tl.duration().to_frames() == 105
    # EDL: one event per segment, out points exclusive, 25 fps timecodes (frame 75 = 00:00:03:00)
    events = [ln.split() for ln in (tmp_path / "x" / "clip.edl").read_text().splitlines() if ln[:3].isdigit()]
    assert [e[0] for e in events] == ["001", "002", "003", "004", "005"]
    assert events[4][4:] == ["00:00:03:00", "00:00:04:05", "00:00:03:00", "00:00:04:05"]
    assert events[0][4:6] == ["00:00:00:00", "00:00:01:05"]
    # ffmpeg -segment_times: each cut halfway between the frames either side (frames 29 and 30 at 1.16 and 1.20 s ...)
    assert (tmp_path / "x" / "clip.cuts.txt").read_text() == "1.1800,1.7800,2.4200,2.9800\n"
    r = run(["segment", str(path), "--export", "xml", *TINY])
    assert r.exit_code == 2 and "choose from edl, otio, ffmpeg-cuts" in r.output


def test_progress_goes_to_stderr_so_piped_json_stays_clean(clip, monkeypatch):
    import sys

    from ease_cli.cli import common, perceive

    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    monkeypatch.setattr(sys.stdout, "isatty", lambda: False, raising=False)
    assert common.interactive()  # stdout piped (`--json | jq`), stderr a terminal: progress is shown
    monkeypatch.setattr(perceive, "interactive", lambda: True)
    path, truth = clip
    r = CliRunner().invoke(cli, ["segment", str(path), "--json", *TINY], catch_exceptions=False)
    assert r.exit_code == 0
    assert json.loads(r.stdout)["frames"] == truth.frames  # stdout holds the JSON and nothing else
    assert "clip.mp4" in r.stderr and f"{truth.frames}/{truth.frames}" in r.stderr  # the finished bar, on stderr


def test_a_missing_camera_is_one_plain_line_without_opencv_chatter():
    r = ease_subprocess(["segment", "9"])  # no camera at /dev/video9 on a test machine
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == ["ease: error: no camera at index 9 (or it is in use, or this user may not open it)"]


def test_an_early_failure_leaves_no_header_only_csv(tmp_path):
    bad = tmp_path / "trunc.mp4"
    bad.write_bytes(b"\x00\x00\x00\x18ftypmp42" + b"\x00" * 200)  # a truncated mp4: opens, decodes nothing
    out, curve = tmp_path / "x.csv", tmp_path / "c.csv"
    r = ease_subprocess(["segment", str(bad), "-o", str(out), "--curve", str(curve), "--encoder", "tiny"])
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not out.exists() and not curve.exists()


@pytest.mark.parametrize("command", [[], ["segment"], ["summarize"], ["split"], ["features"], ["train"], ["score"], ["demo"], ["sim"],
                                     ["sim", "list"], ["sim", "render"],
                                     ["sim", "play"], ["track"], ["track", "train"], ["track", "eval"]])
def test_every_command_has_an_example_in_its_help(command):
    r = CliRunner().invoke(cli, [*command, "--help"])
    assert r.exit_code == 0 and "Example" in r.output and f"ease {' '.join(command)}".strip() in r.output


def test_config_file_sets_defaults_and_the_command_line_wins(clip, tmp_path, monkeypatch):
    path, _ = clip
    monkeypatch.chdir(tmp_path)
    (tmp_path / "ease.toml").write_text('encoder = "tiny"\n\n[segment]\nmin-length = "20"\njson = true\n\n[track.eval]\nepisodes = 3\n')
    r = run(["segment", str(path)])  # ./ease.toml is read: tiny encoder, JSON, 20-frame minimum
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["boundaries"] == [30, 61]
    r = run(["segment", str(path), "--min-length", "0"])
    assert json.loads(r.stdout)["boundaries"] == [30, 45, 61, 75]
    from ease_cli.cli import cli as group
    from ease_cli.cli.config import load_config

    defaults = load_config(tmp_path / "ease.toml", group)
    assert defaults["track"]["eval"]["episodes"] == 3 and defaults["track"]["eval"]["encoder"] == "tiny"
    assert defaults["features"]["encoder"] == "tiny" and "min_length" not in defaults["features"]
    other = tmp_path / "other.toml"
    other.write_text('[segment]\nlevel = "coarse"\nencoder = "tiny"\njson = true\n')
    r = run(["--config", str(other), "segment", str(path)])
    assert json.loads(r.stdout)["boundaries"] == [30, 75]


@pytest.mark.parametrize("text, message", [
    ('[segment]\nlevl = "fine"\n', "[segment] has no option --levl"),
    ('colour = 1\n', "no command has an option --colour"),
    ('[segmnet]\nlevel = "fine"\n', "[segmnet]: no such command"),
    ('[segment\n', "not valid TOML"),
    ('[segment]\nlevel = "huge"\n', "[segment] level = 'huge': Invalid value for '--level'"),
    ('threads = 1.5\n', "threads = 1.5: a whole number"),
    ('[track.evl]\nepisodes = 3\n', "[track.evl]: no such command"),
    ('[segment]\nmin-length = "2.5"\n', "give a whole number of frames"),
    ('[segment]\nexact = 1\n', "[segment] exact = 1: true or false"),
    ('[segment]\nthreshold = [0.3]\n', "[segment] threshold = [0.3]: one value, not a list"),
    ('[segment]\npredictor = 5\n', "[segment] predictor = 5: a path, as a string"),
    ('[segment]\nkinds = ["cut", "flood"]\n', "[segment] kinds = ['cut', 'flood']:"),  # a list, as --kinds cut,flood
    ('threads = "two"\n', "(top level) threads = 'two'"),
])
def test_a_bad_config_file_is_one_line_and_exit_2(tmp_path, text, message, monkeypatch, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    code, _, err = run_main(monkeypatch, capsys, "--config", str(bad), "segment", "x.mp4")
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err


def test_every_option_of_every_command_has_a_help_line():
    import click

    def walk(cmd, path):
        if isinstance(cmd, click.Group):
            for name, sub in cmd.commands.items():
                yield from walk(sub, [*path, name])
        yield path, cmd

    bare = [(" ".join(path), p.opts[-1]) for path, cmd in walk(cli, ["ease"]) for p in cmd.params
            if isinstance(p, click.Option) and p.name not in ("help", "version") and not (p.help or "").strip()]
    assert bare == []


def test_output_formats_come_from_the_extension(clip, tmp_path):
    path, truth = clip
    r = run(["segment", str(path), "-o", str(tmp_path / "s.txt"), *TINY])
    assert r.exit_code == 2 and "unknown output format .txt; use .csv or .json" in r.output
    pred = tmp_path / "p.json"
    assert run(["segment", str(path), "-o", str(pred), *TINY]).exit_code == 0
    gt = path.with_name("clip.gt.csv")
    r = run(["score", str(pred), "--gt", str(gt), "-o", str(tmp_path / "r.json")])
    assert r.exit_code == 0, r.output
    report = json.loads((tmp_path / "r.json").read_text())
    r = run(["score", str(pred), "--gt", str(gt), "-o", str(tmp_path / "r.csv")])
    rows = list(csv.DictReader(open(tmp_path / "r.csv")))
    assert [row["video"] for row in rows] == [v["video"] for v in report["videos"]] == ["clip.mp4"]
    assert run(["score", str(pred), "--gt", str(gt), "-o", str(tmp_path / "r.xlsx")]).exit_code == 2
    r = run(["summarize", str(path), "-o", str(tmp_path / "keys"), *TINY])  # -o is --out's other name
    assert r.exit_code == 0 and (tmp_path / "keys" / "index.html").is_file()


def test_split_writes_one_clip_per_segment_covering_every_frame(clip, tmp_path):
    import cv2

    path, truth = clip
    r = run(["split", str(path), "-o", str(tmp_path / "clips") + "/", *TINY])
    assert r.exit_code == 0, r.output
    # ffmpeg writes beside the clips, under other names: its keyframe cuts are not the clips segments.csv lists
    assert "clips//" not in r.output and f"{tmp_path / 'clips' / 'clip-keyframe-cut-%03d.mp4'}" in r.output
    assert "clip-%03d" not in r.output and "only on keyframes" in r.output
    rows = list(csv.DictReader(open(tmp_path / "clips" / "segments.csv")))
    assert [row["clip"] for row in rows] == [f"clip-{i:03d}.mp4" for i in range(1, len(rows) + 1)] and len(rows) == 5
    counts = [int(cv2.VideoCapture(str(tmp_path / "clips" / row["clip"])).get(cv2.CAP_PROP_FRAME_COUNT)) for row in rows]
    assert counts == [int(row["frames"]) for row in rows] and sum(counts) == truth.frames
    assert "-segment_times 1.1800,1.7800,2.4200,2.9800" in r.output  # the ffmpeg command for lossless cuts
    last = r.output.strip().splitlines()[-1]
    assert last.startswith("ffmpeg -i ") and last.endswith("clip-keyframe-cut-%03d.mp4")  # alone: copied as it is


def test_split_interrupted_keeps_the_segments_and_the_finished_clips(clip, tmp_path, monkeypatch, interrupt_on_call):
    import ease_cli.io.clips as clips

    path, _ = clip
    monkeypatch.setattr(clips, "clip_name", interrupt_on_call(clips.clip_name, 3))  # Ctrl-C as the third clip starts
    r = run(["split", str(path), "-o", str(tmp_path / "c"), *TINY])
    assert r.exit_code == 130 and "5 segments) and 2 of their clips" in r.output, r.output
    rows = list(csv.DictReader(open(tmp_path / "c" / "segments.csv")))
    assert [row["clip"] for row in rows] == ["clip-001.mp4", "clip-002.mp4", "", "", ""]
    assert sorted(p.name for p in (tmp_path / "c").iterdir()) == ["clip-001.mp4", "clip-002.mp4", "segments.csv"]
    # Ctrl-C while segmenting: the segments closed so far, and no clip
    import ease_cli.core.pipeline as pipeline

    monkeypatch.setattr(pipeline.Perceiver, "run_observed", _interrupted_after_two_segments(pipeline.Perceiver.run_observed))
    r = run(["split", str(path), "-o", str(tmp_path / "d"), *TINY])
    assert r.exit_code == 130 and "(2 segments, frames 0-" in r.output and "no clips cut yet" in r.output, r.output
    rows = list(csv.DictReader(open(tmp_path / "d" / "segments.csv")))
    assert len(rows) == 2 and [row["clip"] for row in rows] == ["", ""]
    assert sorted(p.name for p in (tmp_path / "d").iterdir()) == ["segments.csv"]
    # Ctrl-C in the middle of a clip: that clip is removed, the finished ones stay
    monkeypatch.undo()
    real = clips.write_clips
    monkeypatch.setattr(clips, "write_clips", lambda *a, on_frame=None, **kw: real(*a, on_frame=interrupt_on_call(lambda: None, 45),
                                                                                    **kw))
    r = run(["split", str(path), "-o", str(tmp_path / "e"), *TINY])
    assert r.exit_code == 130, r.output
    rows = list(csv.DictReader(open(tmp_path / "e" / "segments.csv")))
    written = sorted(p.name for p in (tmp_path / "e").iterdir() if p.suffix == ".mp4")
    assert written == [row["clip"] for row in rows if row["clip"]] and 0 < len(written) < len(rows)
    assert int(rows[len(written) - 1]["end_frame"]) < 44 <= int(rows[len(written)]["end_frame"])  # frame 44's clip: removed


def _interrupted_after_two_segments(run_observed):
    def wrapped(self, *a, **kw):
        for n, seg in enumerate(run_observed(self, *a, **kw)):
            if n == 2:
                raise KeyboardInterrupt
            yield seg
    return wrapped


def test_summarize_interrupted_says_what_it_kept(clip, tmp_path, monkeypatch):
    import ease_cli.core.pipeline as pipeline

    path, _ = clip
    monkeypatch.setattr(pipeline.Perceiver, "run_observed", _interrupted_after_two_segments(pipeline.Perceiver.run_observed))
    r = run(["summarize", str(path), "-o", str(tmp_path / "s"), *TINY])
    assert r.exit_code == 130 and "kept 2 keyframes of the segments closed so far" in r.output, r.output
    assert "index.html, summary.csv" in r.output and len(list((tmp_path / "s" / "keyframes").iterdir())) == 2


def test_summarize_n_keeps_the_best_frame_of_each_part_and_marks_eq6(clip, tmp_path):
    path, _ = clip
    assert run(["summarize", str(path), "-o", str(tmp_path / "one"), *TINY]).exit_code == 0
    r = run(["summarize", str(path), "-o", str(tmp_path / "three"), "-n", "3", *TINY])
    assert r.exit_code == 0, r.output
    one = list(csv.DictReader(open(tmp_path / "one" / "summary.csv")))
    three = list(csv.DictReader(open(tmp_path / "three" / "summary.csv")))
    assert len(three) == 3 * len(one) == 15 and len(list((tmp_path / "three" / "keyframes").iterdir())) == 15
    for seg in one:
        rows = [r for r in three if r["segment"] == seg["segment"]]
        assert [r["part"] for r in rows] == ["1", "2", "3"]
        assert all(int(seg["start_frame"]) <= int(r["keyframe"]) <= int(seg["end_frame"]) for r in rows)
        assert [r["keyframe"] for r in rows if r["eq6"] == "1"] == [seg["keyframe"]]  # Eq. 6's own keyframe is among them
    assert "up to 3 keyframes each" in (tmp_path / "three" / "index.html").read_text()


@pytest.mark.slow
def test_quiet_says_nothing_but_errors_and_verbose_says_what_runs(clip, tmp_path):
    path, _ = clip
    gt = path.with_name("clip.gt.csv")
    pred = tmp_path / "p.csv"
    pred.write_text("video,frame\nclip.mp4,30\nother.mp4,10\n")  # other.mp4 is not in the truth: a warning
    loud = ease_subprocess(["score", str(pred), "--gt", str(gt)])
    assert loud.returncode == 0 and "warning: other.mp4: in predictions but not in the truth" in loud.stderr and loud.stdout
    hushed = ease_subprocess(["score", str(pred), "--gt", str(gt), "-q", "-o", str(tmp_path / "r.json")])
    assert hushed.returncode == 0 and hushed.stdout == "" and hushed.stderr == "" and (tmp_path / "r.json").is_file()
    r = ease_subprocess(["segment", str(path), "-q", *TINY])
    assert r.returncode == 0 and r.stdout == "" and r.stderr == ""
    r = ease_subprocess(["segment", str(path), "-q", "--json", *TINY])  # output asked for still comes
    assert json.loads(r.stdout)["boundaries"] == [30, 45, 61, 75]
    r = ease_subprocess(["segment", str(path), "-v", "-o", str(tmp_path / "s.csv"), *TINY])
    lines = r.stderr.strip().splitlines()
    assert lines[0].startswith("ease: encoder tiny") and "105 frames, 105 processed in" in lines[1] and "5 segments" in lines[1]
    r = ease_subprocess(["segment", str(path), "-q", "-v", *TINY])  # a contradiction: said, not settled silently
    assert r.returncode == 2 and r.stderr.startswith("ease: error: -q and -v contradict") and len(r.stderr.splitlines()) == 1
    r = ease_subprocess(["segment", str(path), "-q", "-o", str(tmp_path / "nowhere" / "x" / "s.csv"), *TINY])
    assert r.returncode == 2 and r.stderr.startswith("ease: error:")  # errors are never silenced


def test_every_command_takes_quiet_and_verbose():
    import click

    def leaves(cmd):  # every command that runs something, `ease track` (a group that runs episodes) included
        if isinstance(cmd, click.Group):
            for sub in cmd.commands.values():
                yield from leaves(sub)
        if not isinstance(cmd, click.Group) or cmd.invoke_without_command:
            yield cmd

    missing = [c.name for c in leaves(cli) if not {"-q", "-v"} <= {o for p in c.params for o in p.opts}]
    assert missing == []


@pytest.mark.slow
def test_summarize_several_videos_into_one_index(clip, long_clip, tmp_path):
    (a, _), (b, _) = clip, long_clip
    r = run(["summarize", str(a), str(b), "-o", str(tmp_path / "all"), *TINY])
    assert r.exit_code == 0, r.output
    for stem in ("clip", "long"):
        sub = tmp_path / "all" / stem
        assert (sub / "index.html").is_file() and (sub / "summary.csv").is_file()
    page = (tmp_path / "all" / "index.html").read_text()
    assert '<a href="clip/index.html">clip.mp4</a>' in page and '<a href="long/index.html">long.mp4</a>' in page
    n_clip = len(list(csv.DictReader(open(tmp_path / "all" / "clip" / "summary.csv"))))
    assert f"{n_clip} segments, {n_clip} keyframes" in page
    twin = tmp_path / "twin"
    twin.mkdir()
    (twin / "clip.mp4").write_bytes(a.read_bytes())
    r = run(["summarize", str(a), str(twin / "clip.mp4"), "-o", str(tmp_path / "x"), *TINY])
    assert r.exit_code == 2 and "two videos share a name" in r.output


def test_threads_sets_torch_and_opencv_threads(clip):
    import cv2
    import torch

    before, before_cv = torch.get_num_threads(), cv2.getNumThreads()
    try:
        r = run(["segment", str(clip[0]), "--threads", "1", "-q", *TINY])
        assert r.exit_code == 0 and torch.get_num_threads() == 1 and cv2.getNumThreads() == 1
        assert run(["segment", str(clip[0]), "--threads", "0", *TINY]).exit_code == 2
    finally:
        torch.set_num_threads(before)
        cv2.setNumThreads(before_cv)


def test_the_cli_starts_without_numpy_or_torch():
    # `ease --help`, `ease sim list` and every usage error answer before the heavy libraries load
    code = "import sys, ease_cli.cli; print(sorted(m for m in ('numpy', 'torch', 'cv2') if m in sys.modules))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and done.stdout.strip() == "[]", done.stdout + done.stderr


def test_summary_pages_link_files_whose_names_bend_urls(tmp_path):
    from urllib.parse import unquote

    from ease_cli.synthetic import make_video

    odd, plain = tmp_path / "café #1.mp4", tmp_path / "plain.mp4"
    make_video(odd, scenes=(20, 20), size=(64, 48))
    make_video(plain, scenes=(20,), size=(64, 48))
    out = tmp_path / "sum"
    r = run(["summarize", str(odd), str(plain), "--out", str(out), *TINY])
    assert r.exit_code == 0, r.output
    import re

    links = re.findall(r'(?:href|src)="([^"]+)"', (out / "index.html").read_text())
    assert any("%23" in link for link in links), links  # '#' is escaped: not read as a fragment
    for link in links:
        assert "#" not in link and " " not in link and (out / unquote(link)).is_file(), link
    inner = re.findall(r'(?:href|src)="([^"]+)"', (out / "café #1" / "index.html").read_text())
    assert inner and all((out / "café #1" / unquote(link)).is_file() for link in inner), inner


def test_the_segment_table_says_which_rows_it_leaves_out(capsys):
    from ease_cli.cli.perceive import _print_segments

    segs = [{"segment": i, "start_timecode": "00:00:00.000", "end_timecode": "00:00:01.000", "start_frame": 10 * i,
             "end_frame": 10 * i + 9, "frames": 10, "keyframe": 10 * i, "kind": "cut", "level": "coarse"} for i in range(61)]
    _print_segments([{"video": "v.mp4", "segments": segs[:20] + segs[-20:], "count": 61, "frames": 610, "fps": 25.0}], "out.csv")
    text = capsys.readouterr().out
    assert "segments 20-40 are left out here; every one is in out.csv" in text
    numbers = [line.split()[0] for line in text.splitlines() if line.strip()[:1].isdigit() or line.strip().startswith("…")]
    assert numbers == [str(i) for i in range(20)] + ["…"] + [str(i) for i in range(41, 61)]


def test_a_second_summary_in_the_same_folder_replaces_the_first(clip, tmp_path):
    path, _ = clip
    out = tmp_path / "sum"
    (out / "keyframes").mkdir(parents=True)
    (out / "keyframes" / "mine.jpg").write_bytes(b"not ease's")  # a file ease did not write stays
    assert run(["summarize", str(path), "--out", str(out), "-n", "3", *TINY]).exit_code == 0
    many = len(list((out / "keyframes").iterdir()))
    assert run(["summarize", str(path), "--out", str(out), *TINY]).exit_code == 0
    rows = list(csv.DictReader(open(out / "summary.csv")))
    kept = sorted(p.name for p in (out / "keyframes").iterdir())
    assert kept == sorted(["mine.jpg"] + [r["file"].split("/")[-1] for r in rows]) and len(kept) < many


def test_a_summary_csv_ease_did_not_write_removes_nothing(clip, tmp_path):
    path, _ = clip
    out = tmp_path / "sum"
    (out / "keyframes").mkdir(parents=True)
    (out / "keyframes" / "photo.jpg").write_bytes(b"theirs")
    (out / "summary.csv").write_text("file,comment\nkeyframes/photo.jpg,a list of someone else's\n")
    assert run(["summarize", str(path), "--out", str(out), *TINY]).exit_code == 0
    assert (out / "keyframes" / "photo.jpg").read_bytes() == b"theirs"


def test_a_second_split_with_fewer_segments_removes_the_earlier_clips_of_that_video(clip, tmp_path):
    import cv2

    path, truth = clip
    folder = tmp_path / "clips"
    assert run(["split", str(path), "-o", str(folder), *TINY]).exit_code == 0
    assert len(list(folder.glob("clip-*.mp4"))) == 5
    (folder / "clip-099.mp4").write_bytes(b"not listed by ease")  # named like a clip, but no earlier table lists it
    (folder / "other-001.mp4").write_bytes(b"another video's clip")
    (folder / "notes.txt").write_text("mine")
    r = run(["split", str(path), "-o", str(folder), "--level", "coarse", *TINY])
    assert r.exit_code == 0, r.output
    rows = list(csv.DictReader(open(folder / "segments.csv")))
    assert 1 < len(rows) < 5
    clips = sorted(p.name for p in folder.glob("clip-0[0-8]*.mp4"))
    assert clips == [row["clip"] for row in rows]  # no clip of the earlier run left behind
    frames = sum(int(cv2.VideoCapture(str(folder / c)).get(cv2.CAP_PROP_FRAME_COUNT)) for c in clips)
    assert frames == truth.frames  # every frame in exactly one clip
    assert {"clip-099.mp4", "other-001.mp4", "notes.txt"} <= {p.name for p in folder.iterdir()}  # nothing else touched


def test_a_rerun_of_split_that_stops_early_leaves_the_earlier_split_whole(clip, tmp_path, monkeypatch):
    """Ctrl-C while re-segmenting keeps the earlier clips and table; a failure while cutting leaves a
    table that lists only the clips that exist."""
    import ease_cli.core.pipeline as pipeline
    import ease_cli.io.clips as clips

    path, _ = clip
    folder = tmp_path / "clips"
    assert run(["split", str(path), "-o", str(folder), *TINY]).exit_code == 0
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    with monkeypatch.context() as m:
        m.setattr(pipeline.Perceiver, "run_observed", _interrupted_after_two_segments(pipeline.Perceiver.run_observed))
        r = run(["split", str(path), "-o", str(folder), *TINY])
    assert r.exit_code == 130 and "segments.partial.csv" in r.output and "earlier split" in r.output, r.output
    after = {p.name: p.read_bytes() for p in folder.iterdir()}
    assert {k: v for k, v in after.items() if k != "segments.partial.csv"} == before
    assert len(list(csv.DictReader(open(folder / "segments.partial.csv")))) == 2
    # a full disk while cutting: the clips written so far, and a table that names only those
    real = clips.write_clips

    def disk_full_after_two(*a, written, **kw):
        def on_frame():
            if len(written) == 2:
                raise OSError(28, "No space left on device")
        return real(*a, written=written, **(kw | {"on_frame": on_frame}))

    monkeypatch.setattr(clips, "write_clips", disk_full_after_two)
    r = run(["split", str(path), "-o", str(folder), *TINY])
    assert r.exit_code != 0
    rows = list(csv.DictReader(open(folder / "segments.csv")))
    listed = [row["clip"] for row in rows if row["clip"]]
    assert listed and all((folder / c).is_file() for c in listed)
    assert sorted(p.name for p in folder.glob("clip-*.mp4")) == sorted(listed)


def test_features_interrupted_says_what_it_kept(clip, tmp_path, monkeypatch):
    import ease_cli.core.pipeline as pipeline

    real = pipeline.encode_batches

    def two_batches_then_ctrl_c(*a, **kw):
        for n, batch in enumerate(real(*a, **kw)):
            if n == 2:
                raise KeyboardInterrupt
            yield batch

    monkeypatch.setattr(pipeline, "encode_batches", two_batches_then_ctrl_c)
    path, _ = clip
    out = tmp_path / "f.npy"
    r = run(["features", str(path), "-o", str(out), *TINY])
    assert r.exit_code == 130, r.output
    kept = np.load(out)
    index = list(csv.DictReader(open(tmp_path / "f.frames.csv")))
    assert kept.shape == (16, 320, 7, 7) and len(index) == 16  # two batches of 8
    line = r.output.strip()
    assert line.startswith("ease: interrupted; kept ") and f"{out} (16 frames" in line and "up to frame 15" in line
    assert str(tmp_path / "f.frames.csv") in line and len(r.output.strip().splitlines()) == 1


def test_with_fps_the_curve_gives_each_boundarys_exact_frame(tmp_path):
    from ease_cli.synthetic import make_video

    video = tmp_path / "cuts.mp4"
    make_video(video, scenes=(33, 29, 31), size=(160, 120), seed=4)  # cuts at 33 and 62: between samples at 5 fps
    out, curve = tmp_path / "s.csv", tmp_path / "c.csv"
    r = run(["segment", str(video), "--fps", "5", "-o", str(out), "--curve", str(curve), *TINY])
    assert r.exit_code == 0, r.output
    starts = [(row["start_frame"], row["start_time"]) for row in csv.DictReader(open(out))][1:]
    marked = [row for row in csv.DictReader(open(curve)) if row["is_boundary"] == "1"]
    assert [(row["boundary_frame"], row["boundary_time"]) for row in marked] == starts  # the CSV's boundaries, exactly
    assert all(int(row["boundary_frame"]) <= int(row["frame"]) for row in marked)  # marked on a processed frame at or after it
    assert any(row["boundary_frame"] != row["frame"] for row in marked)  # not a processed frame: the curve says where


def _commands(group, path=()):
    import click

    for name, sub in group.commands.items():
        yield (*path, name)
        if isinstance(sub, click.Group):
            yield from _commands(sub, (*path, name))


def test_no_help_shows_a_range_without_bounds():
    import re

    for command in _commands(cli):
        r = CliRunner().invoke(cli, [*command, "--help"], terminal_width=200)
        assert r.exit_code == 0, (command, r.output)
        assert not re.search(r"\[[^\]]*None[^\]]*\]|object at 0x", r.output), (command, r.output)


def test_level_help_mentions_json_only_where_there_is_json():
    for command in ("summarize", "split"):
        r = CliRunner().invoke(cli, [command, "--help"], terminal_width=200)
        assert "Finer ones" not in r.output and "JSON" not in r.output, r.output
    r = CliRunner().invoke(cli, ["segment", "--help"])
    assert "Finer ones are still listed in the JSON events" in " ".join(r.output.split())  # help text is wrapped


def test_the_shared_options_of_the_usage_guide_are_options_of_each_command():
    import re
    from pathlib import Path

    text = (Path(__file__).parents[1] / "docs" / "usage.md").read_text()
    section = text.split("## Shared options (segment, summarize, split)", 1)[1].split("\n## ", 1)[0]
    documented = {o for line in section.splitlines() if line.startswith("| `")
                  for o in re.findall(r"`(--[a-z][a-z-]*)", line.split("|")[1])}
    assert {"--level", "--fps", "--lam", "--lr"} <= documented
    for command in ("segment", "summarize", "split"):
        opts = {o for p in cli.commands[command].params for o in getattr(p, "opts", [])}
        assert documented <= opts, (command, documented - opts)


def test_a_config_value_a_batch_refuses_is_named_as_set_in_the_file(clip, tmp_path, monkeypatch):
    path, _ = clip
    archive = tmp_path / "arch"
    archive.mkdir()
    (archive / "clip.mp4").write_bytes(path.read_bytes())
    monkeypatch.chdir(tmp_path)
    (tmp_path / "ease.toml").write_text('[segment]\nexport = ["edl", "otio"]\n')
    r = subprocess.run([sys.executable, "-m", "ease_cli", "segment", "arch/", "-o", "res/", "--encoder", "tiny"],
                       capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "--export (set in ease.toml [segment] export)" in r.stderr and "only for one video" not in r.stderr, r.stderr
    r = run(["segment", "arch/", "-o", "res/", "--export", "", "--workers", "1", "--encoder", "tiny"])  # the command line wins
    assert r.exit_code == 0 and (tmp_path / "res" / "clip.csv").is_file(), r.output
    r = run(["segment", "arch/", "-o", "res2/", "--export", "edl", "--encoder", "tiny"])  # typed: no file is named
    assert r.exit_code == 2 and "--export: not written by a batch" in r.output and "set in" not in r.output, r.output
    (tmp_path / "top.toml").write_text('export = "edl"\n')
    r = run(["--config", "top.toml", "segment", "arch/", "-o", "res3/", "--encoder", "tiny"])
    assert r.exit_code == 2 and "--export (set in top.toml (top level) export)" in r.output, r.output


def test_config_origins_name_the_table_a_subcommands_value_came_from(tmp_path):
    from ease_cli.cli import cli
    from ease_cli.cli.config import load_config

    path = tmp_path / "ease.toml"
    path.write_text('encoder = "tiny"\n[track.eval]\nencoder = "lite0"\n')
    origins = {}
    defaults = load_config(path, cli, origins)
    assert defaults["track"]["eval"]["encoder"] == "lite0"
    assert origins[("track.eval", "encoder")] == "[track.eval] encoder"
