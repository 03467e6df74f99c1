"""The benchmark set: real footage, with boundaries we annotated by eye and events made by editing it.

* ``cuts``: bikes.mp4, Megamind.avi and Megamind_bugy.avi (a partly corrupt copy) with
  their real shot cuts (annotations/real_cuts.csv, checked frame by frame), plus
  ``joined_*``: single-shot sample clips cut into pieces and joined end to end.
* ``within``: ``freeze_*``: each single-shot clip with the picture frozen for 1-2 s,
  then resumed, once or twice; boundaries at the first frozen frame and the first
  moving frame after it.  A shot-cut detector has nothing to see here.

Edited clips are written at 640x360, 25 fps, mp4v, into benchmarks/data/edited/, with two truth
files per set: ``cuts.gt.csv`` / ``within.gt.csv`` (the cuts, freezes and resumes the edit made or
the cut annotation lists) and ``cuts.all.gt.csv`` / ``within.all.gt.csv`` (those plus every event
inside a shot, annotated by eye in the source clips -- annotations/real_actions.csv and
real_events.csv -- and mapped through the edit; the finer levels are scored against these).

    python benchmarks/dataset.py                # write the clips and the truth files
    python benchmarks/dataset.py --truth-only   # rewrite the truth files only (after an annotation changes)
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


def write(path: Path, frames, size=SIZE) -> None:
    """An mp4v file at FPS of ``frames`` (BGR, ``size`` = (width, height); float frames clipped to 0-255)."""
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), FPS, size)
    for f in frames:
        w.write(f if f.dtype == np.uint8 else np.clip(f, 0, 255).astype(np.uint8))
    w.release()


def plan(lengths: dict[str, int], seed: int = 2026) -> tuple[dict[str, list[tuple[str, int]]], dict[str, list[dict]]]:
    """The edit that makes every joined and freeze clip, from the source clips' lengths alone.

    Returns ({edited video: [(source clip, source frame) for each frame written]}, truth rows per set).
    """
    rng = np.random.default_rng(seed)
    edits: dict[str, list[tuple[str, int]]] = {}
    truth = {"cuts": [], "within": []}
    with open(HERE / "annotations" / "real_cuts.csv") as fh:
        for r in csv.DictReader(fh):
            truth["cuts"].append({"video": r["video"], "frame": int(r["frame"]), "kind": "cut"})
    # joined: 4 videos of 3-4 pieces from different clips, each piece 2-4 s from a random start
    for k in range(4):
        names = rng.choice(SINGLE_SHOT, size=int(rng.integers(3, 5)), replace=False)
        video, frames = f"joined_{k}.mp4", []
        for i, name in enumerate(names):
            n = int(min(lengths[name] - 1, rng.integers(50, 101)))
            start = int(rng.integers(0, max(1, lengths[name] - n)))
            if i:
                truth["cuts"].append({"video": video, "frame": len(frames), "kind": "cut"})
            frames += [(str(name), j) for j in range(start, min(start + n, lengths[name]))]
        edits[video] = frames
    # freeze: each single-shot clip, one or two freezes of 25-50 frames
    for k, name in enumerate(SINGLE_SHOT):
        n_src = min(400, lengths[name])
        n_freeze = 1 if n_src < 150 else 2
        cuts = sorted(rng.choice(np.arange(20, n_src - 20), size=n_freeze, replace=False))
        if n_freeze == 2 and cuts[1] - cuts[0] < 40:
            cuts[1] = min(n_src - 20, cuts[0] + 40)
        frames, video = [], f"freeze_{k}.mp4"
        prev = 0
        for c in cuts:
            frames += [(name, j) for j in range(prev, c)]
            length = int(rng.integers(25, 51))
            truth["within"].append({"video": video, "frame": len(frames), "kind": "freeze"})
            frames += [(name, int(c) - 1)] * length
            truth["within"].append({"video": video, "frame": len(frames), "kind": "resume"})
            prev = int(c)
        frames += [(name, j) for j in range(prev, n_src)]
        edits[video] = frames
    return edits, truth


def source_events() -> dict[str, list[tuple[int, str]]]:
    """In-shot events of every source clip, annotated by eye (annotations/real_actions.csv, real_events.csv)."""
    out: dict[str, list[tuple[int, str]]] = {}
    for name in ("real_actions.csv", "real_events.csv"):
        with open(HERE / "annotations" / name) as fh:
            for r in csv.DictReader(fh):
                out.setdefault(r["video"], []).append((int(r["frame"]), r["kind"]))
    return out


def all_events(edits, truth) -> dict[str, list[dict]]:
    """Each set's truth plus the in-shot events of its sources, mapped through the edit.

    An event lands on the first written frame of its source frame, unless that frame starts a piece
    (the cut is there) or resumes a freeze (the resume is there): those are boundaries already.
    """
    events = source_events()
    out = {}
    for set_name, rows in truth.items():
        rows = [dict(r) for r in rows]
        taken = {(r["video"], r["frame"]) for r in rows}
        for video in sorted({r["video"] for r in truth[set_name]} | {v for v in edits if set_name == _set_of(v)}):
            if video in edits:
                seen = set()
                for out_frame, (src, j) in enumerate(edits[video]):
                    if (src, j) in seen:
                        continue  # a frozen frame repeats its source frame: only its first showing counts
                    seen.add((src, j))
                    starts_piece = out_frame == 0 or edits[video][out_frame - 1][0] != src
                    kinds = [k for f, k in events.get(src, []) if f == j]
                    if kinds and not starts_piece and (video, out_frame) not in taken:
                        rows.append({"video": video, "frame": out_frame, "kind": kinds[0]})
            else:  # a real cut video: its own in-shot events, as annotated
                rows += [{"video": video, "frame": f, "kind": k} for f, k in events.get(video, [])
                         if (video, f) not in taken]
        out[set_name] = sorted(rows, key=lambda r: (r["video"], r["frame"]))
    return out


def _set_of(video: str) -> str:
    return "within" if video.startswith("freeze_") else "cuts"


def write_truth(path: Path, rows) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["video", "frame", "kind"])
        w.writeheader()
        w.writerows(rows)


def build(seed: int = 2026) -> dict[str, list[dict]]:
    """Write the edited clips and their truth files; return truth rows per set."""
    if EDITED.exists():
        for old in EDITED.iterdir():
            old.unlink()
    EDITED.mkdir(parents=True, exist_ok=True)
    clips = {name: read_frames(RAW / name) for name in SINGLE_SHOT}
    edits, truth = plan({n: len(c) for n, c in clips.items()}, seed)
    for video, frames in edits.items():
        write(EDITED / video, [clips[src][j] for src, j in frames])
    for name, rows in truth.items():
        write_truth(EDITED / f"{name}.gt.csv", rows)
    for name, rows in all_events(edits, truth).items():
        write_truth(EDITED / f"{name}.all.gt.csv", rows)
    return truth


def videos(set_name: str) -> list[Path]:
    if set_name == "cuts":
        return [RAW / n for n in REAL_CUTS] + sorted(EDITED.glob("joined_*.mp4"))
    return sorted(EDITED.glob("freeze_*.mp4"))


def true_frames() -> dict[str, list[int]]:
    """{video: its true boundary frames} of both sets, from cuts.gt.csv and within.gt.csv."""
    from ease_cli.io.annotations import read_events_csv

    out = {}
    for s in ("cuts", "within"):
        for (v, _a), ev in read_events_csv(EDITED / f"{s}.gt.csv").items():
            out[v] = sorted(int(f) for f in ev.frames)
    return out


def count_frames(path: Path) -> int:
    cap, n = cv2.VideoCapture(str(path)), 0
    while cap.grab():
        n += 1
    cap.release()
    return n


def truth_only(seed: int = 2026) -> dict[str, list[dict]]:
    """Rewrite the truth files from the edit plan without writing the clips again."""
    edits, truth = plan({n: count_frames(RAW / n) for n in SINGLE_SHOT}, seed)
    for name, rows in truth.items():
        old = EDITED / f"{name}.gt.csv"
        if old.is_file():
            with open(old) as fh:
                had = [{"video": r["video"], "frame": int(r["frame"]), "kind": r["kind"]} for r in csv.DictReader(fh)]
            if had != rows:
                raise SystemExit(f"{old} does not match the edit plan: run benchmarks/dataset.py to rebuild the clips")
        write_truth(EDITED / f"{name}.gt.csv", rows)
    full = all_events(edits, truth)
    for name, rows in full.items():
        write_truth(EDITED / f"{name}.all.gt.csv", rows)
    return full


if __name__ == "__main__":
    import sys

    full = truth_only() if "--truth-only" in sys.argv[1:] else None
    t = build() if full is None else None
    if full is None:
        full = all_events(*plan({n: count_frames(RAW / n) for n in SINGLE_SHOT}))
    for k, rows in (t or {}).items():
        print(k, len(rows), "boundaries in", len({r["video"] for r in rows}), "videos")
    for k, rows in full.items():
        print(f"{k} with the events inside shots:", len(rows), "boundaries in", len({r["video"] for r in rows}), "videos")
