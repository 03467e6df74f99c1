"""The cut check sampled runs use (core.boundaries.ThumbnailCuts), on every benchmark video.

    python benchmarks/fetch.py && python benchmarks/dataset.py   # once, if the data is not there
    python benchmarks/thumbnail_cuts.py

Runs the detector over every original frame's thumbnail change (io.video.Frame.changes) of
each clip in benchmarks/data/raw and benchmarks/data/edited and prints the cuts it finds
beside the truth: edited/cuts.gt.csv for the joined and Megamind sets, the five cuts of
bikes.mp4 (30, 76, 137, 187, 242: checked frame by frame), none for the single-shot clips.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from ease_cli.core.boundaries import ThumbnailCuts  # noqa: E402
from ease_cli.io.video import VideoSource  # noqa: E402

KNOWN = {"bikes.mp4": [30, 76, 137, 187, 242]}
SINGLE_SHOT = ("bigbuckbunny.mp4", "box.mp4", "carphone_distorted.mp4", "carphone_pristine.mp4", "cup.mp4", "tree.avi", "vtest.avi")


def main():
    truth: dict[str, set] = {}
    gt = HERE / "data" / "edited" / "cuts.gt.csv"
    if gt.is_file():
        for row in csv.DictReader(open(gt)):
            truth.setdefault(row["video"], set()).add(int(row["frame"]))
    for name, cuts in KNOWN.items():
        truth.setdefault(name, set(cuts))
    found_all = true_all = hit_all = 0
    for path in sorted((HERE / "data" / "raw").glob("*")) + sorted((HERE / "data" / "edited").glob("*.mp4")):
        d, cuts = ThumbnailCuts(), []
        for frame in VideoSource(str(path), fps=1e6):  # sampling on: every frame carries its change
            for index, _time, change in frame.changes:
                cuts += d.update(index, change)
        cuts += d.flush()
        expected = sorted(truth.get(path.name, [])) if path.name in truth or path.name in SINGLE_SHOT or path.name.startswith("freeze") else None
        hits = len(set(cuts) & set(expected or []))
        if expected is not None:
            found_all, true_all, hit_all = found_all + len(cuts), true_all + len(expected), hit_all + hits
        print(f"{path.name:24s} found {cuts}  truth {expected if expected is not None else '(not annotated)'}")
    print(f"exact-frame hits {hit_all} of {true_all} true cuts; {found_all - hit_all} false")


if __name__ == "__main__":
    main()
