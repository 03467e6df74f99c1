"""Defects found in the round of 2026-12-25 (an analyst's trial on long footage): each test builds the case."""

import numpy as np
from conftest import run_main

TINY = ("--encoder", "tiny")


def test_features_never_replace_an_index_unasked(clip, tmp_path, monkeypatch, capsys):
    # `ease features other.mp4 -o long.npy` replaced the features of a video since deleted, exit 0
    path, _ = clip
    out = tmp_path / "f.npy"
    assert run_main(monkeypatch, capsys, "features", str(path), "-o", str(out), *TINY, "-q")[0] == 0
    before, rows = out.read_bytes(), len(np.load(out))
    code, _out, err = run_main(monkeypatch, capsys, "features", str(path), "-o", str(out), *TINY, "--fps", "5")
    assert code == 2 and err.strip().splitlines() == [
        f"ease: error: {out}, {tmp_path / 'f.frames.csv'} and {tmp_path / 'f.thumbs.npy'} exist: --overwrite to replace "
        "them, or choose another -o"]
    assert out.read_bytes() == before
    assert run_main(monkeypatch, capsys, "features", str(path), "-o", str(out), *TINY, "--fps", "5", "--overwrite", "-q")[0] == 0
    assert 0 < len(np.load(out)) < rows  # replaced, by the features at 5 fps
    # and the full-rate run's thumbnails with it: one for every frame now, beside every frame's change
    assert len(np.load(tmp_path / "f.thumbs.npy")) == rows and (tmp_path / "f.changes.csv").is_file()
    assert run_main(monkeypatch, capsys, "features", str(path), "-o", str(out), *TINY, "--no-thumbnails", "--overwrite", "-q")[0] == 0
    assert sorted(p.name for p in tmp_path.glob("f.*")) == ["f.frames.csv", "f.npy"]
    code, _out, err = run_main(monkeypatch, capsys, "features", str(path), str(path), "-o", str(tmp_path / "b"), *TINY, "--overwrite")
    assert code == 2 and "--force redoes them" in err


def test_an_interrupted_run_leaves_a_whole_runs_exports_alone(clip, tmp_path, monkeypatch, capsys):
    # a Ctrl-C part-way wrote its partial EDL over the whole run's EDL of the same video
    from ease_cli.cli import perceive

    path, _ = clip
    args = ("segment", str(path), *TINY, "--export", "edl,otio", "--export-dir", str(tmp_path))
    assert run_main(monkeypatch, capsys, *args, "-q")[0] == 0
    whole = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert sorted(whole) == ["clip.edl", "clip.otio"]
    real = perceive.run_video

    def stopped_after_two(*a, on_segment=None, **kw):
        seen = []

        def count(seg):
            on_segment(seg)
            seen.append(seg)
            if len(seen) == 2:
                raise KeyboardInterrupt

        return real(*a, on_segment=count, **kw)

    monkeypatch.setattr(perceive, "run_video", stopped_after_two)
    code, _out, err = run_main(monkeypatch, capsys, *args)
    assert code == 130
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir() if not p.name.startswith("clip.partial")} == whole
    partial = tmp_path / "clip.partial.edl"
    assert partial.is_file() and str(partial) in err and str(tmp_path / "clip.partial.otio") in err
    def events(p):
        return [ln for ln in p.read_text().splitlines() if ln[:3].isdigit()]

    assert 0 < len(events(partial)) < len(events(tmp_path / "clip.edl"))


def test_edl_of_a_recording_with_a_short_pause_counts_its_times_at_the_timecodes_rate(tmp_path, monkeypatch, capsys):
    # a 5 s pause in 12 minutes at 25 fps: the container's average, 24.83, is within 5% of the frames' 25, so the run
    # keeps it; the EDL counted the segments' times at 24.83 and wrote them as 25 fps timecodes -- 4 s early by the end
    import json

    from ease_cli.io.exports import smpte
    from ease_cli.synthetic import make_video, retime_mp4

    make_video(tmp_path / "even.mp4", scenes=(50,) * 8, size=(96, 72))
    apart = [0.04] * 400
    apart[299] = 0.2  # a 0.16 s pause after 12 s: the container averages 24.75 fps, 1% off, whose timecodes count at 25
    retime_mp4(tmp_path / "even.mp4", tmp_path / "gap.mp4", apart)
    code, _o, err = run_main(monkeypatch, capsys, "segment", str(tmp_path / "gap.mp4"), *TINY, "-o", str(tmp_path / "g.json"),
                             "--export", "edl", "--export-dir", str(tmp_path), "-q")
    assert code == 0, err
    rec = json.loads((tmp_path / "g.json").read_text())
    rec = rec["videos"][0] if "videos" in rec else rec
    assert round(rec["fps"]) == 25 and abs(rec["fps"] - 24.75) < 0.05 and len(rec["segments"]) >= 6
    events = [ln.split() for ln in (tmp_path / "gap.edl").read_text().splitlines() if ln[:3].isdigit()]
    assert [e[-2] for e in events] == [smpte(round(s["start_time"] * 25), 25) for s in rec["segments"]]
    assert events[-1][-1] == smpte(round(rec["segments"][-1]["end_time"] * 25) + 1, 25)


def test_truth_in_clock_times_and_spreadsheet_headers_scores_as_seconds(tmp_path):
    # `--gt` with 00:00:47.200 (ease segment's own start_timecode) was "not a number", a header Video,Frame "unknown"
    import json

    from click.testing import CliRunner

    from ease_cli.cli import cli

    pred = tmp_path / "pred.csv"
    pred.write_text("video,segment,start_frame,end_frame,start_time,end_time\n"
                    "a.mp4,0,0,29,0.0,1.16\na.mp4,1,30,1599,1.2,63.96\na.mp4,2,1600,1799,64.0,71.96\n")

    def scored(text, *args):
        (tmp_path / "gt.csv").write_text(text)
        return CliRunner().invoke(cli, ["score", str(pred), "--gt", str(tmp_path / "gt.csv"), "--json", *args])

    def f1s(r):
        assert r.exit_code == 0, r.output
        rep = json.loads(r.stdout)
        return [rep[b]["micro"]["f1"] for b in ("strict", "relaxed")] + [rep["relaxed"]["micro"]["recall"]]

    seconds = f1s(scored("video,time\na.mp4,1.2\na.mp4,64.4\n"))
    assert seconds[-1] == 1.0 and seconds[0] < 1.0  # 64.4 is 0.4 s late: found at the relaxed tolerances only
    assert f1s(scored("video,time\na.mp4,00:00:01.200\na.mp4,00:01:04.400\n")) == seconds
    assert f1s(scored("video,time\na.mp4,0:01.2\na.mp4,1:04.4\n")) == seconds
    assert f1s(scored("Video,Time\na.mp4,1.2\na.mp4,64.4\n")) == seconds
    assert f1s(scored("video,start_time,end_time\na.mp4,0,00:00:01.16\na.mp4,00:00:01.2,1:04.36\na.mp4,1:04.4,1:11.96\n"))[-1] == 1.0
    for bad, why in (("00:01:04:10", "a timecode with frames (HH:MM:SS:FF)"), ("1:75.0", "neither seconds nor a time"),
                     ("1:2:3:4:5", "neither seconds nor a time"), ("a:04", "neither seconds nor a time")):
        r = scored(f"video,time\na.mp4,{bad}\n")
        assert r.exit_code == 2 and why in r.output and len(r.output.strip().splitlines()) == 1, r.output


# ---------------------------------------------------------------- a tracking researcher's trial (the same round)

TRACK_TINY = ["--set", "num_envs=2", "--set", "size=32", "--set", "hidden=8", "--set", "reduce=2", "--set", "buffer_size=64",
              "--set", "batch=8", "--set", "align_steps=8", "--set", "target_every=8"]


def test_a_tiny_policy_beside_a_baseline_says_the_baseline_runs_on_tiny_and_init_adopts_its_encoder(tmp_path, monkeypatch, capsys):
    # `ease track eval --policy q.pt,greedy` (q.pt on tiny) ran greedy on tiny too and said so only under -v; and
    # `ease track train --init q.pt` was refused "trained on the tiny encoder, not lite0" though no --encoder was typed
    import torch

    q = tmp_path / "q.pt"
    code, _o, err = run_main(monkeypatch, capsys, "track", "train", "--sim", "Room-L4", "--steps", "8", "--encoder", "tiny",
                             *TRACK_TINY, "-q", "-o", str(q))
    assert code == 0, err
    code, _o, err = run_main(monkeypatch, capsys, "track", "eval", "--policy", f"{q},greedy", "--envs", "Room", "--episodes", "1",
                             "--steps", "3", "--no-events")
    assert code == 0, err
    assert f"greedy runs on encoder tiny too (the one {q} was trained on), not lite0" in err
    code, _o, err = run_main(monkeypatch, capsys, "track", "eval", "--policy", str(q), "--envs", "Room", "--episodes", "1",
                             "--steps", "3", "--no-events")
    assert code == 0 and "runs on encoder" not in err  # the file alone: nothing else changed its figures
    y = tmp_path / "y.pt"
    code, _o, err = run_main(monkeypatch, capsys, "track", "train", "--sim", "Room-L4", "--steps", "8", "--init", str(q), "-q",
                             "-o", str(y))
    assert code == 0, err
    assert torch.load(y, weights_only=True)["config"]["encoder"] == "tiny"
    code, _o, err = run_main(monkeypatch, capsys, "track", "train", "--sim", "Room-L4", "--steps", "8", "--init", str(q),
                             "--encoder", "lite0", "-o", str(tmp_path / "z.pt"))
    assert code == 2 and "run it with --encoder tiny" in err  # a typed --encoder that differs is still refused


def test_a_learning_curve_draws_a_log_row_between_rows_with_no_episode(tmp_path):
    # a row whose neighbours are NaN (no episode ended there) was a line of one point: not drawn, and a one-row log
    # gave empty axes
    import cv2
    import numpy as np

    from ease_cli.io.outputs import plot_learning_curve

    nan = float("nan")
    rows = [{"step": s, "extrinsic_return": r, "intrinsic_per_step": i, "length": n}
            for s, r, i, n in ((400, nan, nan, nan), (800, 40.0, -0.3, 120.0), (1200, nan, nan, nan))]
    plot_learning_curve(rows, tmp_path / "c.png")
    img = cv2.imread(str(tmp_path / "c.png")).astype(int)
    for bgr in ((14, 127, 255), (180, 119, 31), (44, 160, 44)):  # tab:orange, tab:blue, tab:green
        assert (np.abs(img - np.array(bgr)).sum(axis=2) < 40).sum() > 5, bgr
