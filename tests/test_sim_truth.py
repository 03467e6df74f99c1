"""`ease sim render` writes the truth the camera can see: the benchmark's (benchmarks/event_clips.py)."""

import csv
import importlib.util
from pathlib import Path

from click.testing import CliRunner

from ease_cli.cli import cli
from ease_cli.track.env import PanCropEnv
from ease_cli.track.recording import ABSENT, make_env, visible_segments
from ease_cli.track.world import ActionSpan

ROOT = Path(__file__).resolve().parent.parent
# Room-L0, seed 0, fixed camera: the target walks out of view at frame 178; its script goes on (wave at 233)
ENV, SEED, STEPS, SIZE = "ease/Room-L0-v0", 0, 260, 48


def replay_fixed(steps, size=SIZE):
    """in_view per frame and the env (for its script), the camera never moving."""
    env = make_env(ENV, size)
    _obs, info = env.reset(seed=SEED)
    in_view = [info["target_in_view"]]
    for _ in range(1, steps):
        *_, info = env.step(0)
        in_view.append(info["target_in_view"])
    env.close()
    return in_view, env


def read_truth(clip):
    bounds = [(int(r["frame"]), r["kind"]) for r in csv.DictReader(open(clip.with_suffix(".gt.csv")))]
    segs = [(int(r["start_frame"]), int(r["end_frame"]), r["label"]) for r in csv.DictReader(open(clip.with_suffix(".segments.csv")))]
    return bounds, segs


def test_visible_segments_labels_frames_out_of_view_absent():
    spans = [ActionSpan("walk", 0, 5), ActionSpan("wave", 5, 10), ActionSpan("stop", 10, 14)]
    seen = [1, 1, 1, 0, 0, 0, 0, 1, 1, 1, 1, 1]  # 12 frames; the walk -> wave change at 5 is out of view
    assert visible_segments(spans, seen) == [(0, 2, "walk"), (3, 6, ABSENT), (7, 9, "wave"), (10, 11, "stop")]
    assert visible_segments(spans, [0, 0, 1, 1, 1, 1]) == [(0, 1, ABSENT), (2, 4, "walk"), (5, 5, "wave")]
    assert visible_segments(spans, [True] * 12) == [(0, 4, "walk"), (5, 9, "wave"), (10, 11, "stop")]  # the script
    assert visible_segments(spans, []) == []


def test_fixed_camera_losing_the_target_writes_absent_and_no_boundary_inside_it(tmp_path):
    clip = tmp_path / "fixed.mp4"
    r = CliRunner().invoke(cli, ["sim", "render", "Room-L0", "--seed", str(SEED), "--camera", "fixed",
                                 "--steps", str(STEPS), "--size", str(SIZE), "-o", str(clip)])
    assert r.exit_code == 0, r.output
    bounds, segs = read_truth(clip)
    in_view, env = replay_fixed(STEPS)
    assert not all(in_view) and in_view[0]  # the target is there at first, and walks out of view
    # the written truth is the package's rule on this clip's frames
    assert segs == visible_segments(env.target_spans(STEPS), in_view)
    assert bounds == [(a, label) for a, _b, label in segs[1:]]  # gt.csv: the segments' starts, of their labels
    assert segs[0][0] == 0 and segs[-1][1] == STEPS - 1 and all(e + 1 == s for (_, e, _), (s, _, _) in zip(segs, segs[1:]))
    absent = [(a, b) for a, b, label in segs if label == ABSENT]
    assert absent and absent[-1][1] == STEPS - 1  # gone for good, here
    assert all((label == ABSENT) == (not any(in_view[a:b + 1])) for a, b, label in segs)
    assert all(in_view[a:b + 1] == [True] * (b + 1 - a) for a, b, label in segs if label != ABSENT)
    assert not [f for f, _ in bounds if any(a < f <= b for a, b in absent)]  # no boundary inside an absent stretch
    left = absent[0][0]
    assert (left, ABSENT) in bounds  # leaving the view is a boundary
    # the script went on after the target left (the actions nobody saw): none of them is in the truth
    hidden = [f for f, _ in env.target_boundaries(STEPS) if f > left]
    assert hidden and not set(hidden) & {f for f, _ in bounds}


def test_interrupted_render_cuts_the_visible_truth_to_the_frames_written(tmp_path, monkeypatch, interrupt_on_call):
    clip = tmp_path / "intr.mp4"
    in_view, env = replay_fixed(200)
    monkeypatch.setattr(PanCropEnv, "step", interrupt_on_call(PanCropEnv.step, 200))  # Ctrl-C in the 200th step
    r = CliRunner().invoke(cli, ["sim", "render", "Room-L0", "--seed", str(SEED), "--camera", "fixed",
                                 "--steps", "400", "--size", str(SIZE), "-o", str(clip)])
    assert r.exit_code == 130, r.output
    assert f"kept {clip} (200 of 400 frames) and its truth cut to those frames" in r.output, r.output
    bounds, segs = read_truth(clip)
    assert segs == visible_segments(env.target_spans(200), in_view) and segs[-1] == (178, 199, ABSENT)
    assert bounds == [(a, label) for a, _b, label in segs[1:]]


def test_the_benchmark_truth_is_the_one_render_writes(tmp_path, monkeypatch):
    spec = importlib.util.spec_from_file_location("event_clips_under_test", ROOT / "benchmarks" / "event_clips.py")
    event_clips = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(event_clips)
    monkeypatch.setattr(event_clips, "OUT", tmp_path)  # its own cache, not the benchmark's
    monkeypatch.setattr(event_clips, "STEPS", STEPS)
    truth = event_clips.visible_truth("Room-L0", "fixed", SEED)
    assert (tmp_path / f"Room-L0_fixed_{SEED}.truth.json").is_file()
    clip = tmp_path / "bench.mp4"  # the benchmark's clips are 224 x 224
    r = CliRunner().invoke(cli, ["sim", "render", "Room-L0", "--seed", str(SEED), "--camera", "fixed",
                                 "--steps", str(STEPS), "-o", str(clip)])
    assert r.exit_code == 0, r.output
    bounds, segs = read_truth(clip)
    assert [tuple(s) for s in truth["segments"]] == segs and truth["bounds"] == [f for f, _ in bounds]
