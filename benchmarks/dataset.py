"""The benchmark set: real footage, with boundaries we annotated by eye and events made by editing it.

* ``cuts``: bikes.mp4, Megamind.avi and Megamind_bugy.avi (a partly corrupt copy) with
  their real shot cuts (annotations/real_cuts.csv, checked frame by frame), plus
  ``joined_*``: single-shot sample clips cut into pieces and joined end to end.
* ``within``: ``freeze_*``: each single-shot clip with the picture frozen for 1-2 s,
  then resumed, once or twice; boundaries at the first frozen frame and the first
  moving frame after it.  A shot-cut detector has nothing to see here.

Edited clips are written at 640x360, 25 fps, mp4v, into benchmarks/data/edited/.

    python benchmarks/dataset.py
"""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np

HERE = Path(__file__).resolve().parent
RAW = HERE / "data" / "raw"
EDITED = HERE / "data" / "edited"
SIZE = (640, 360)
FPS = 25.0
# tree.avi is left out of the edited sets: its 68 frames span 29.5 s of irregular
# timestamps, so it jumps in time between frames and has no clean "single shot".
SINGLE_SHOT = ["bigbuckbunny.mp4", "cup.mp4", "box.mp4", "carphone_pristine.mp4", "vtest.avi"]
REAL_CUTS = ["bikes.mp4", "Megamind.avi", "Megamind_bugy.avi"]


def read_frames(path: Path, size=SIZE) -> list[np.ndarray]:
    cap = cv2.VideoCapture(str(path))
    out = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        out.append(cv2.resize(f, size, interpolation=cv2.INTER_AREA))
    cap.release()
    return out


def write(path: Path, frames) -> None:
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), FPS, SIZE)
    for f in frames:
        w.write(f)
    w.release()


def build(seed: int = 2026) -> dict[str, list[dict]]:
    """Write the edited clips; return truth rows per set."""
    if EDITED.exists():
        for old in EDITED.iterdir():
            old.unlink()
    EDITED.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    clips = {name: read_frames(RAW / name) for name in SINGLE_SHOT}
    truth = {"cuts": [], "within": []}
    with open(HERE / "annotations" / "real_cuts.csv") as fh:
        for r in csv.DictReader(fh):
            truth["cuts"].append({"video": r["video"], "frame": int(r["frame"]), "kind": "cut"})
    # joined: 4 videos of 3-4 pieces from different clips, each piece 2-4 s from a random start
    for k in range(4):
        names = rng.choice(SINGLE_SHOT, size=int(rng.integers(3, 5)), replace=False)
        frames = []
        for i, name in enumerate(names):
            src = clips[name]
            n = int(min(len(src) - 1, rng.integers(50, 101)))
            start = int(rng.integers(0, max(1, len(src) - n)))
            if i:
                truth["cuts"].append({"video": f"joined_{k}.mp4", "frame": len(frames), "kind": "cut"})
            frames += src[start:start + n]
        write(EDITED / f"joined_{k}.mp4", frames)
    # freeze: each single-shot clip, one or two freezes of 25-50 frames
    for k, name in enumerate(SINGLE_SHOT):
        src = clips[name][:400]
        n_freeze = 1 if len(src) < 150 else 2
        cuts = sorted(rng.choice(np.arange(20, len(src) - 20), size=n_freeze, replace=False))
        if n_freeze == 2 and cuts[1] - cuts[0] < 40:
            cuts[1] = min(len(src) - 20, cuts[0] + 40)
        frames, video = [], f"freeze_{k}.mp4"
        prev = 0
        for c in cuts:
            frames += src[prev:c]
            length = int(rng.integers(25, 51))
            truth["within"].append({"video": video, "frame": len(frames), "kind": "freeze"})
            frames += [src[c - 1]] * length
            truth["within"].append({"video": video, "frame": len(frames), "kind": "resume"})
            prev = c
        frames += src[prev:]
        write(EDITED / video, frames)
    for name, rows in truth.items():
        with open(EDITED / f"{name}.gt.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=["video", "frame", "kind"])
            w.writeheader()
            w.writerows(rows)
    return truth


def videos(set_name: str) -> list[Path]:
    if set_name == "cuts":
        return [RAW / n for n in REAL_CUTS] + sorted(EDITED.glob("joined_*.mp4"))
    return sorted(EDITED.glob("freeze_*.mp4"))


if __name__ == "__main__":
    t = build()
    for k, rows in t.items():
        print(k, len(rows), "boundaries in", len({r["video"] for r in rows}), "videos")
