"""The cut check sampled runs use (core.boundaries.ThumbnailCuts), on every cut set of the benchmarks.

    python benchmarks/fetch.py && python benchmarks/dataset.py   # once, if the data is not there
    python benchmarks/thumbnail_cuts.py [--verbose]

A run with ``--fps`` finds the cuts between its samples from every original frame's thumbnail change alone
(io.video.Frame.changes).  This runs the detector over those changes, computed here from every decoded frame
exactly as a sampled run computes them (core.boundaries.colour_thumbnail and frame_change), beside the grey
32x18 thumbnail the check read before, in the same run, and counts the cuts found on their exact frame:

* ``cut set``   -- the real and joined videos of quality.py (truth: data/edited/cuts.gt.csv; the five cuts of
                   bikes.mp4, checked frame by frame); its freeze videos and single-shot clips have no cut;
* ``sim cuts``  -- simulator shots of random layouts joined (kind_rule.sim_cut_videos: look-alike pictures);
* ``slides``    -- flat pictures that share a fixed part (kind_rule.slide_cut_videos);
* ``actions``   -- the single-shot action clips of event_clips.py (simulator, fixed and moving cameras, and the
                   real clips), where every cut found is a false one.

Splits are the ones quality.py and kind_rule.py fixed: the constants are chosen on ``tuning``, reported on ``test``.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import cv2
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))
from event_clips import OUT, RAW, REAL_TEST, REAL_TUNING, sim_clips  # noqa: E402
from kind_rule import sim_cut_videos, slide_cut_videos  # noqa: E402
from quality import TEST, TUNING  # noqa: E402

from ease_cli.core.boundaries import ThumbnailCuts, colour_thumbnail, frame_change  # noqa: E402
from ease_cli.io.video import VideoSource  # noqa: E402

KNOWN = {"bikes.mp4": [30, 76, 137, 187, 242]}
SINGLE_SHOT = ("bigbuckbunny.mp4", "box.mp4", "carphone_distorted.mp4", "carphone_pristine.mp4", "cup.mp4", "tree.avi", "vtest.avi")


def grey_thumbnail(image) -> np.ndarray:
    """The thumbnail the check read before (for comparison in the same run)."""
    return cv2.resize(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), (32, 18), interpolation=cv2.INTER_AREA).astype(np.float32)


THUMBNAILS = {"colour 16x16 (now)": colour_thumbnail, "grey 32x18 (before)": grey_thumbnail}


def videos() -> list[tuple[str, Path, str, list[int]]]:
    """(set, path, split, true cut frames) of every video with a known truth."""
    truth: dict[str, set] = {k: set(v) for k, v in KNOWN.items()}
    gt = HERE / "data" / "edited" / "cuts.gt.csv"
    if gt.is_file():
        for row in csv.DictReader(open(gt)):
            truth.setdefault(row["video"], set()).add(int(row["frame"]))
    out = []
    for path in sorted(RAW.glob("*")) + sorted((HERE / "data" / "edited").glob("*.mp4")):
        name = path.name
        if name in truth or name in SINGLE_SHOT or name.startswith("freeze"):
            split = "tuning" if name in TUNING else "test" if name in TEST else "single shots"
            out.append(("cut set", path, split, sorted(truth.get(name, ()))))
        elif name in REAL_TUNING or name in REAL_TEST:
            out.append(("actions", path, "tuning" if name in REAL_TUNING else "test", []))
    out += [("sim cuts", p, split, cuts) for p, split, cuts in sim_cut_videos()]
    out += [("slides", p, split, cuts) for p, split, cuts in slide_cut_videos()]
    out += [("actions", OUT / f"{name}.mp4", split, []) for name, _env, _camera, _seed, split in sim_clips()
            if (OUT / f"{name}.mp4").is_file()]
    return out


def found_cuts(path: Path) -> dict[str, list[int]]:
    """The cuts ThumbnailCuts finds from each thumbnail's frame-to-frame changes."""
    detectors = {k: ThumbnailCuts() for k in THUMBNAILS}
    prev: dict = {}
    cuts: dict[str, list[int]] = {k: [] for k in THUMBNAILS}
    for frame in VideoSource(str(path)):
        for k, thumbnail in THUMBNAILS.items():
            thumb = thumbnail(frame.image)
            cuts[k] += detectors[k].update(frame.index, frame_change(prev[k], thumb) if k in prev else 0.0)
            prev[k] = thumb
    return {k: cuts[k] + detectors[k].flush() for k in THUMBNAILS}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--verbose", action="store_true", help="every video's cuts")
    args = ap.parse_args()
    totals: dict = {}
    for kind, path, split, truth in videos():
        found = found_cuts(path)
        for k, cuts in found.items():
            t = totals.setdefault((kind, split, k), [0, 0, 0, 0])  # videos, hits, true, found
            t[0] += 1
            t[1] += len(set(cuts) & set(truth))
            t[2] += len(truth)
            t[3] += len(cuts)
        if args.verbose or any(sorted(c) != truth for c in found.values()):
            print(f"{path.name:32s} truth {truth}  " + "  ".join(f"{k.split()[0]} {c}" for k, c in found.items()))
    print(f"\n{'set':10s} {'split':13s} {'videos':>6s} {'thumbnail':22s} {'cuts found on their frame':>26s} {'false':>6s}")
    for (kind, split, k), (n, hits, true, found) in sorted(totals.items()):
        print(f"{kind:10s} {split:13s} {n:6d} {k:22s} {f'{hits} of {true}':>26s} {found - hits:6d}")


if __name__ == "__main__":
    main()
