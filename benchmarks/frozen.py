"""Boundaries inside frozen pictures: there should be none, at any level.

    python benchmarks/fetch.py && python benchmarks/dataset.py && python benchmarks/frozen.py

Runs default `ease segment` on the freeze videos of the within-shot set and counts the
boundaries (JSON `events`, every level) strictly inside each frozen stretch, with 2 frames
of slack either side for where a boundary is placed.
"""

import csv
import json
import subprocess
import sys
from pathlib import Path

EDITED = Path(__file__).resolve().parent / "data" / "edited"


def main():
    spans: dict[str, list[int]] = {}
    for r in csv.DictReader(open(EDITED / "within.gt.csv")):
        spans.setdefault(r["video"], []).append(int(r["frame"]))  # freeze, resume, freeze, resume, ...
    inside_total = frozen = 0
    for video, b in sorted(spans.items()):
        out = subprocess.run([sys.executable, "-m", "ease_cli", "segment", str(EDITED / video), "--json"],
                             capture_output=True, text=True, check=True).stdout
        events = json.loads(out)["events"]
        for start, end in zip(b[::2], b[1::2]):
            inside = [(e["frame"], e["level"]) for e in events if start + 2 < e["frame"] < end - 2]
            inside_total += len(inside)
            frozen += end - start
            print(f"{video} frozen {start}-{end - 1}: {len(inside)} inside {inside}")
    print(f"boundaries inside frozen stretches: {inside_total} over {frozen} frozen frames")


if __name__ == "__main__":
    main()
