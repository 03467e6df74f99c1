"""The clips of the action-event benchmark, rendered once and encoded once.

    python benchmarks/event_clips.py          # renders, decodes and encodes what is missing

Simulator clips: every layout (Room, City, UrbanCity) at levels L0 and L2, with the
fixed and the follow camera, seeds 0-3: 48 clips of 500 steps (20 s at 25 fps), 224x224.
The split is fixed here and never changes: seed 0 is the **tuning** split (every constant
of the action detector was chosen on it), seeds 1-3 the **test** split (reported,
never looked at while choosing).

Real clips: the sample videos `benchmarks/fetch.py` brings (annotated by eye in
`benchmarks/annotations/real_actions.csv`; the rule is in real_actions.md).

For each clip this stores, under benchmarks/out/event_clips/, NAME.npz with the Lite0
feature maps (fp16, T x 320 x 7 x 7), 32x32 grey thumbnails (for the pixel baseline),
and the frame times.  Everything else (predictors, detectors) runs from these files.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
OUT = HERE / "out" / "event_clips"
RAW = HERE / "data" / "raw"

LAYOUTS = ("Room", "City", "UrbanCity")
LEVELS = (0, 2)
CAMERAS = ("fixed", "follow")
TUNING_SEEDS = (0,)
TEST_SEEDS = (1, 2, 3)
STEPS = 500
# Real single-shot clips of people or hands acting; split by clip (kept fixed).
REAL_TUNING = ("cup.mp4", "carphone_pristine.mp4", "sports2d_demo.mp4", "node_opencv_motion.mov")
REAL_TEST = ("box.mp4", "vtest.avi", "tree.avi")


def sim_clips():
    """(name, env id, camera, seed, split) for every simulator clip."""
    out = []
    for layout in LAYOUTS:
        for level in LEVELS:
            for camera in CAMERAS:
                for seed in TUNING_SEEDS + TEST_SEEDS:
                    split = "tuning" if seed in TUNING_SEEDS else "test"
                    out.append((f"{layout}-L{level}_{camera}_{seed}", f"{layout}-L{level}", camera, seed, split))
    return out


def visible_truth(env: str, camera: str, seed: int) -> dict:
    """The target's action boundaries a viewer of the clip can see, and its labelled segments.

    The simulator's script goes on when the target is out of view (a fixed camera loses it
    as it walks away); frames without it are labelled ``absent``, so leaving and entering
    the view are boundaries and actions nobody can see are not.  Replays the episode
    (deterministic: same seed, same camera actions) to read ``target_in_view``; the rule is
    the package's (``visible_segments``), the one ``ease sim render`` writes its truth with.
    """
    import json

    from ease_cli.track.recording import camera_action, make_env, visible_segments

    path = OUT / f"{env}_{camera}_{seed}.truth.json"
    if path.is_file():
        return json.loads(path.read_text())
    e = make_env(f"ease/{env}-v0", 224)
    _obs, info = e.reset(seed=seed)
    visible = [info["target_in_view"]]
    for t in range(1, STEPS):
        _obs, _r, _term, _trunc, info = e.step(camera_action(camera, t, info, 224))
        visible.append(info["target_in_view"])
    segments = visible_segments(e.target_spans(STEPS), visible)
    e.close()
    truth = {"bounds": [a for a, _b, _label in segments[1:]], "segments": segments,
             "visible": float(np.mean(visible))}
    path.write_text(json.dumps(truth))
    return truth


def thumbnail(image):
    """32x32 grey thumbnail of a BGR frame: what the pixel-differencing baseline compares."""
    import cv2

    return cv2.resize(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), (32, 32), interpolation=cv2.INTER_AREA)


def encode_video(path: Path, dest: Path, encoder) -> None:
    from ease_cli.io.video import VideoSource

    feats, thumbs, times = [], [], []
    batch = []

    def flush():
        if batch:
            feats.append(encoder([f.image for f in batch]).half().numpy())
            batch.clear()

    for f in VideoSource(str(path)):
        thumbs.append(thumbnail(f.image))
        times.append(f.time)
        batch.append(f)
        if len(batch) == 8:
            flush()
    flush()
    tmp = dest.with_suffix(".tmp.npz")
    np.savez(tmp, feats=np.concatenate(feats), thumbs=np.stack(thumbs), times=np.asarray(times))
    tmp.replace(dest)


def main():
    from ease_cli.core.encoder import Encoder
    from ease_cli.track.recording import render_clip

    OUT.mkdir(parents=True, exist_ok=True)
    encoder = None
    todo = [(n, env, cam, seed) for n, env, cam, seed, _s in sim_clips()]
    for i, (name, env, camera, seed) in enumerate(todo):
        clip = OUT / f"{name}.mp4"
        if not clip.with_suffix(".segments.csv").is_file():
            render_clip(f"ease/{env}-v0", seed, STEPS, clip, camera=camera)
        if not clip.with_suffix(".npz").is_file():
            encoder = encoder or Encoder("lite0")
            encode_video(clip, clip.with_suffix(".npz"), encoder)
        print(f"[{i + 1}/{len(todo)}] {name}", flush=True)
    for name in REAL_TUNING + REAL_TEST:
        src = RAW / name
        dest = OUT / f"real_{name}.npz"
        if not src.is_file():
            print(f"missing {src}: run benchmarks/fetch.py", file=sys.stderr)
            continue
        if not dest.is_file():
            encoder = encoder or Encoder("lite0")
            encode_video(src, dest, encoder)
        print(f"real {name}", flush=True)


if __name__ == "__main__":
    main()
