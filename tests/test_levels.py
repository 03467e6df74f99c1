"""Action events inside a shot, the coarse/medium/fine hierarchy, and what is not an event."""

import json
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from ease_cli.cli import cli
from ease_cli.core.boundaries import LevelDetector, detect_offline
from ease_cli.synthetic import make_action_video, make_still_video

TINY = ["--encoder", "tiny"]


def segment_json(path, *args):
    r = CliRunner().invoke(cli, ["segment", str(path), "--json", *args], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    return json.loads(r.stdout)


# ---------------------------------------------------------------- the detector alone

def test_level_detector_finds_a_lasting_change_of_level_and_reports_its_strength():
    rng = np.random.default_rng(0)
    errors = np.concatenate([np.exp(rng.normal(0, 0.1, 100)), np.exp(rng.normal(1.5, 0.1, 100))])  # x4.5 from 100 on
    d = LevelDetector(window=12, threshold=0.75, min_gap=15, warmup=0)
    found = detect_offline(errors, d)
    assert found == [100]
    assert d.strengths[100] > 3  # a jump of 1.5 in log over a noise of 0.1


def test_level_detector_ignores_periodic_codec_blips_and_the_warmup():
    # a frozen picture: near-zero error with a blip at every 12th frame (the codec's keyframes),
    # after the predictor's warm-up, whose error falls over the first frames
    errors = np.full(300, 1e-3)
    errors[::12] = 5e-2
    errors[:8] = np.geomspace(0.2, 2e-3, 8)
    assert detect_offline(errors, LevelDetector(window=12, warmup=10)) == []


def test_level_detector_streams_within_its_delay():
    errors = np.r_[np.ones(60), 5 * np.ones(60)]
    d = LevelDetector(window=12, min_gap=15, warmup=0)
    for t, e in enumerate(errors):
        for b in d.update(e):
            assert t - b <= d.delay
            assert b == 60


# ---------------------------------------------------------------- end to end on synthetic clips

@pytest.fixture(scope="module")
def action_clip(tmp_path_factory):
    path = tmp_path_factory.mktemp("action") / "action.mp4"
    return path, make_action_video(path)  # moves, stands still, moves, turns back: changes at 40, 80, 120


@pytest.mark.slow
def test_a_small_square_that_stops_starts_and_turns_gives_boundaries_there_and_nowhere_else(action_clip):
    path, truth = action_clip
    assert truth.boundaries == [40, 80, 120]
    found = segment_json(path)["boundaries"]  # the default level (fine), the shipped encoder
    assert all(min(abs(b - t) for t in truth.boundaries) <= 10 for b in found), found
    assert all(any(abs(b - t) <= 10 for b in found) for t in (40, 80)), found  # the stop and the start
    # The turn: the medium level (Eq. 4-5 alone) misses it; the action detector scores it
    # 0.72 in fp32 (the default) and 0.82 in bf16, against the threshold 0.75 chosen on bf16
    # features -- so in fp32 it is found once the threshold is 0.7, and is the one action found near it.
    medium = segment_json(path, "--level", "medium")["boundaries"]
    assert not any(abs(b - 120) <= 10 for b in medium)
    from ease_cli.api import segment
    from ease_cli.core.encoder import bf16_is_fast
    from ease_cli.core.pipeline import Perceiver, PerceptionConfig

    for cfg in [PerceptionConfig(action_threshold=0.7)] + ([PerceptionConfig(precision="bf16")] if bf16_is_fast() else []):
        events = segment(path, perceiver=Perceiver(cfg), keep_signals=False).events
        fine = [e["frame"] for e in events if e["level"] == "fine"]
        assert [b for b in fine if abs(b - 120) <= 10], (cfg.precision, events)


@pytest.mark.parametrize("encoder", ["tiny", "lite0"])
def test_a_compressed_frozen_picture_has_no_boundary_at_any_level(tmp_path, encoder):
    path = tmp_path / "still.mp4"
    make_still_video(path, frames=150)
    rec = segment_json(path, "--encoder", encoder)
    assert rec["events"] == [] and len(rec["segments"]) == 1


def test_a_long_freeze_inside_moving_footage_has_no_boundary_inside_it(tmp_path):
    # moving shapes, then the picture frozen for 60 frames (2.4 s) with the codec's keyframe every 12, then moving again
    from ease_cli.synthetic import make_video

    path = tmp_path / "freeze.mp4"
    truth = make_video(path, scenes=(160,), freeze=(50, 60), size=(160, 120), seed=0)
    assert truth.boundaries == [50, 110]
    events = segment_json(path)["events"]  # every level, the shipped encoder
    assert {e["frame"] for e in events} >= {50, 110}, events  # the freeze and the resume
    assert not [e for e in events if 52 < e["frame"] < 108], events  # nothing inside: before, a fine one at 76


def test_the_level_detectors_lift_does_not_fall_in_the_middle_of_a_freeze():
    # the error stream of that clip, in short: motion, then a frozen picture whose codec keyframes blip every 12
    # frames.  The running median used to fall to the freeze's own error some way in (half the history frozen),
    # the lift with it, and the level of log L_E stepped down inside the still picture
    rng = np.random.default_rng(0)
    moving = list(0.1 * np.exp(rng.normal(0, 0.3, 50)))
    frozen = [0.015 if k % 12 == 10 else 0.00025 * (1 - 0.002 * k) for k in range(120)]
    det = LevelDetector(warmup=25)
    fired = []
    for e in moving + frozen:
        fired += det.update(e)
    fired += det.flush()
    assert fired and abs(fired[0] - 50) <= 2, fired  # the freeze
    assert [b for b in fired if b > 55] == [], fired


def test_levels_nest_and_every_boundary_carries_its_level_and_strength(clip):
    path, _truth = clip
    by_level = {lv: set(segment_json(path, "--level", lv, *TINY)["boundaries"]) for lv in ("coarse", "medium", "fine")}
    assert by_level["coarse"] <= by_level["medium"] <= by_level["fine"]
    assert by_level["coarse"]  # the clip has cuts
    rec = segment_json(path, *TINY)
    assert {e["frame"] for e in rec["events"]} == by_level["fine"]
    for e in rec["events"]:
        assert e["level"] in ("coarse", "medium", "fine") and e["strength"] > 0 and e["kind"] in ("cut", "drop", "rise")
    # a coarse run still lists the finer events, with their levels, so one run serves every granularity
    coarse = segment_json(path, "--level", "coarse", *TINY)
    assert {e["frame"] for e in coarse["events"]} == by_level["fine"]
    assert set(coarse["boundaries"]) == {e["frame"] for e in coarse["events"] if e["level"] == "coarse"}


@pytest.mark.slow
@pytest.mark.parametrize("extra", [[], ["--fps", "10"]], ids=["every-frame", "sampled"])
def test_levels_nest_where_there_are_fine_boundaries_too(tmp_path_factory, extra):
    # the clip of the adaptation test: a fine boundary where the square stops, a medium one where it starts again
    # (the coarse level, which this clip has none of, is checked against medium on the conftest clip above)
    path = tmp_path_factory.getbasetemp() / "nest_stop.mp4"
    if not path.exists():
        make_action_video(path, phases=(("move", 80), ("still", 60), ("move", 60)), speed=0.5)
    by_level = {lv: segment_json(path, "--level", lv, *extra) for lv in ("medium", "fine")}
    medium, fine = (by_level[lv]["boundaries"] for lv in ("medium", "fine"))
    assert medium and set(medium) < set(fine), by_level  # not vacuous: a medium boundary, and a fine-only one
    for lv, rec in by_level.items():  # each level splits at its own boundaries and every coarser one
        keep = ("coarse", "medium", "fine")[:("coarse", "medium", "fine").index(lv) + 1]
        assert sorted(e["frame"] for e in rec["events"] if e["level"] in keep) == rec["boundaries"], (lv, rec["events"])
    assert by_level["medium"]["events"] == by_level["fine"]["events"]  # one run serves every level


def test_action_threshold_sets_how_many_fine_boundaries_there_are(action_clip):
    path, _truth = action_clip
    runs = {th: segment_json(path, *(["--action-threshold", th] if th else []), *TINY)["events"] for th in (None, "0.3", "100")}
    fine = {th: {e["frame"] for e in ev if e["level"] == "fine"} for th, ev in runs.items()}
    coarser = {th: [(e["frame"], e["level"]) for e in ev if e["level"] != "fine"] for th, ev in runs.items()}
    assert fine["0.3"] and fine[None] <= fine["0.3"] and fine["100"] == set()  # lower finds more; a huge bar none
    assert coarser[None] and coarser[None] == coarser["0.3"] == coarser["100"]  # the coarser levels do not depend on it
    r = CliRunner().invoke(cli, ["segment", str(path), "--action-threshold", "0", *TINY])
    assert r.exit_code == 2 and "Traceback" not in r.output


def test_score_level_filters_the_events_of_one_run(clip, tmp_path):
    path, truth = clip
    pred = tmp_path / "pred.json"
    r = CliRunner().invoke(cli, ["segment", str(path), "-o", str(pred), *TINY], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    gt = path.with_suffix(".gt.csv")
    reports = {}
    for lv in ("coarse", "fine"):
        r = CliRunner().invoke(cli, ["score", str(pred), "--gt", str(gt), "--json", "--level", lv], catch_exceptions=False)
        assert r.exit_code == 0, r.output
        reports[lv] = json.loads(r.stdout)
    coarse = [e["frame"] for e in json.loads(pred.read_text())["events"] if e["level"] == "coarse"]
    assert reports["coarse"]["videos"][0]["predicted"] == len(coarse)
    assert reports["fine"]["videos"][0]["predicted"] == len(json.loads(pred.read_text())["events"])


def test_bad_level_is_one_line_and_exit_2(clip):
    path, _ = clip
    r = subprocess.run([sys.executable, "-m", "ease_cli", "segment", str(path), "--level", "huge", *TINY],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "huge" in r.stderr
    r = subprocess.run([sys.executable, "-m", "ease_cli", "score", str(path.with_suffix(".gt.csv")), "--gt",
                        str(path.with_suffix(".gt.csv")), "--level", "coarse"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "--level" in r.stderr


@pytest.mark.slow
def test_adapting_online_is_what_lets_the_shipped_predictor_see_a_learned_motion_stop(tmp_path):
    # the square moves for 80 frames (the predictor learns the scene and the motion), stands for 60, moves again
    from ease_cli.core.predictor import EventPredictor, save_predictor

    path = tmp_path / "stop.mp4"
    truth = make_action_video(path, phases=(("move", 80), ("still", 60), ("move", 60)), speed=0.5)
    assert truth.boundaries == [80, 140]
    adapting = [e["frame"] for e in segment_json(path)["events"]]
    frozen = [e["frame"] for e in segment_json(path, "--no-adapt")["events"]]
    assert any(abs(b - 80) <= 5 for b in adapting) and any(abs(b - 140) <= 5 for b in adapting), adapting
    # without learning, the shipped predictor's error on this unseen scene swamps the square's motion: deaf to both
    assert not any(abs(b - 80) <= 5 or abs(b - 140) <= 5 for b in frozen), frozen
    # the control (docs/benchmarks.md, "Ablations"): persistence f_hat = f_t, which never learns, sees the stop too --
    # adapting takes the shipped predictor's bias away; it is not what makes the stop visible
    persistence = tmp_path / "persistence.pt"
    save_predictor(EventPredictor(), persistence)
    plain = [e["frame"] for e in segment_json(path, "--predictor", str(persistence), "--no-adapt")["events"]]
    assert any(abs(b - 80) <= 5 for b in plain), plain


def test_strength_is_the_score_that_fired_the_boundary(clip, tmp_path):
    path, _ = clip
    curve = tmp_path / "curve.csv"
    r = CliRunner().invoke(cli, ["segment", str(path), "--curve", str(curve), "--json", *TINY], catch_exceptions=False)
    rec = json.loads(r.stdout)
    import csv

    scores = [float(row["score"]) if row["score"] else 0.0 for row in csv.DictReader(open(curve))]
    for e in rec["events"]:
        if e["level"] in ("coarse", "medium") and e["strength"] <= 1:  # found by Eq. 4-5: its entropy deficit when it fired
            assert e["strength"] >= 0.3 - 1e-6  # the default threshold it crossed
            assert any(abs(s - e["strength"]) < 1e-3 for s in scores[e["frame"]:e["frame"] + 8])


def test_an_unknown_level_in_a_prediction_file_is_an_error(tmp_path):
    pred = tmp_path / "p.json"
    pred.write_text(json.dumps({"video": "a.mp4", "fps": 25, "frames": 100, "boundaries": [50],
                                "events": [{"frame": 50, "time": 2.0, "kind": "rise", "level": "huge", "strength": 1.0}],
                                "segments": [{"start_frame": 0, "end_frame": 49, "start_time": 0.0},
                                             {"start_frame": 50, "end_frame": 99, "start_time": 2.0}]}))
    gt = tmp_path / "gt.csv"
    gt.write_text("video,frame\na.mp4,50\n")
    for extra in (["--level", "coarse"], []):  # with or without --level: the file is not what it claims
        r = CliRunner().invoke(cli, ["score", str(pred), "--gt", str(gt), *extra])
        assert r.exit_code == 2 and "unknown level 'huge'" in r.output, r.output
    table = tmp_path / "p.csv"  # the same in an `ease segment` CSV
    table.write_text("video,segment,start_frame,end_frame,level\na.mp4,0,0,49,\na.mp4,1,50,99,superfine\n")
    for extra in (["--level", "fine"], []):
        r = CliRunner().invoke(cli, ["score", str(table), "--gt", str(gt), *extra])
        assert r.exit_code == 2 and "row 3, column 'level': unknown level 'superfine'" in r.output, r.output


def test_min_gap_holds_at_every_level_and_moves_no_boundary(clip):
    # cuts at 30 and 60, a freeze 45-60: by default [30, 45, 61, 75] (tiny encoder, 25 fps).  With --min-gap 1
    # (25 frames) no two boundaries of any level lie closer, and every one left is one the default run has:
    # a boundary the gap suppresses is gone, not moved to the gap's end (it once came back 25 frames on, as a "drop")
    from click.testing import CliRunner

    from ease_cli.cli import cli

    def events(*args):
        r = CliRunner().invoke(cli, ["segment", str(clip[0]), "--encoder", "tiny", "--json", *args])
        assert r.exit_code == 0, r.output
        return sorted(e["frame"] for e in json.loads(r.stdout)["events"])

    every = events()
    assert len(every) >= 4
    for level in ("coarse", "medium", "fine"):
        gapped = events("--min-gap", "1", "--level", level)
        assert gapped and all(b - a >= 25 for a, b in zip(gapped, gapped[1:])), (level, gapped)
        assert set(gapped) <= set(every), (level, gapped, every)
    assert events("--min-gap", "1e9") == [every[0]]  # one boundary: the first, where it was
