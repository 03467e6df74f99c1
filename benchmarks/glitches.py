"""The glitch filter on test footage: single corrupt frames put into the test videos of benchmarks/quality.py.

    python benchmarks/fetch.py && python benchmarks/dataset.py
    python benchmarks/glitches.py [--json FILE]

The corrupt frames of the benchmark set are all in `Megamind_bugy.avi`, a tuning video, so the glitch
filter (core.boundaries.TransientFilter) was designed and measured where its glitches are.  This makes
held-out ones: each test video of quality.py (quality.TEST) written again with 6 of its frames corrupted in
the four ways `Megamind_bugy.avi` shows (a green line, a white box, sparkles, a garbled frame: one frame
each, none within 10 frames of a true boundary or of the video's ends), into benchmarks/data/edited/
glitch_<video>.mp4.  Each is segmented as `ease segment` does (every level), with the filter and without it
(``transient=0``), beside the clean video in the same run; what is counted is the boundaries within 2
frames of a corrupt frame and the strict F1 of the medium level against the video's truth (cuts.gt.csv /
within.gt.csv), which the corruption leaves as it was.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import dataset  # noqa: E402
import quality  # noqa: E402

from ease_cli.api import segment  # noqa: E402
from ease_cli.core.boundaries import LEVELS  # noqa: E402
from ease_cli.core.pipeline import Perceiver, PerceptionConfig  # noqa: E402

KINDS = ("green line", "white box", "sparkles", "garbled")
PER_VIDEO = 6


def corrupt(frame: np.ndarray, kind: str, rng: np.random.Generator) -> np.ndarray:
    f = frame.copy()
    h, w = f.shape[:2]
    if kind == "green line":  # a band of rows in the decoder's green
        y = int(rng.integers(0, h - 12))
        f[y:y + int(rng.integers(3, 12))] = (0, 255, 0)
    elif kind == "white box":
        bw, bh = int(rng.integers(w // 8, w // 3)), int(rng.integers(h // 8, h // 3))
        x, y = int(rng.integers(0, w - bw)), int(rng.integers(0, h - bh))
        f[y:y + bh, x:x + bw] = 255
    elif kind == "sparkles":
        f[rng.random((h, w)) < 0.03] = 255
    else:  # garbled: the picture's 16 x 16 blocks shuffled
        bh, bw = h // 16 * 16, w // 16 * 16
        blocks = f[:bh, :bw].reshape(bh // 16, 16, bw // 16, 16, 3).swapaxes(1, 2).reshape(-1, 16, 16, 3)
        blocks = blocks[rng.permutation(len(blocks))]
        f[:bh, :bw] = blocks.reshape(bh // 16, bw // 16, 16, 16, 3).swapaxes(1, 2).reshape(bh, bw, 3)
    return f


def make(video: Path, bounds: list[int], seed: int) -> tuple[Path, list[tuple[int, str]]]:
    """glitch_<video>.mp4 and its corrupt frames [(frame, kind)]."""
    rng = np.random.default_rng(seed)
    frames = dataset.read_frames(video)
    far = [t for t in range(10, len(frames) - 10) if all(abs(t - b) > 10 for b in bounds)]
    at = sorted(int(t) for t in rng.choice(far, size=PER_VIDEO, replace=False))
    glitches = [(t, KINDS[k % len(KINDS)]) for k, t in enumerate(at)]
    for t, kind in glitches:
        frames[t] = corrupt(frames[t], kind, rng)
    out = dataset.EDITED / f"glitch_{video.stem}.mp4"
    dataset.write(out, frames)
    return out, glitches


def boundaries(path: Path, perceiver: Perceiver) -> dict[str, list[int]]:
    res = segment(str(path), perceiver=perceiver, keep_signals=False)
    return {lv: sorted(e["frame"] for e in res.events if LEVELS.index(e["level"]) <= LEVELS.index(lv)) for lv in LEVELS}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", type=Path, help="write the figures here")
    args = ap.parse_args()
    t0 = time.time()
    print("CPU:", quality.cpu_info())
    true = dataset.true_frames()
    videos = [p for s in ("cuts", "within") for p in dataset.videos(s) if p.name in quality.TEST]
    if len(videos) < len(quality.TEST) or not all(p.is_file() for p in videos):
        raise SystemExit("benchmark videos missing: run benchmarks/fetch.py and benchmarks/dataset.py first")
    with_filter = Perceiver(PerceptionConfig())
    without = Perceiver(PerceptionConfig(transient=0), encoder=with_filter.encoder)
    rows = []
    for k, video in enumerate(sorted(videos)):
        bounds = true.get(video.name, [])
        glitched, glitches = make(video, bounds, seed=k)
        row = {"video": video.name, "glitches": glitches, "true": bounds, "runs": {}}
        for name, path, per in (("clean, filter on", video, with_filter), ("corrupt, filter on", glitched, with_filter),
                                ("corrupt, filter off", glitched, without)):
            b = boundaries(path, per)
            row["runs"][name] = {"boundaries": b, "at_glitches": {lv: sum(any(abs(f - t) <= 2 for f in b[lv]) for t, _k in glitches)
                                                                  for lv in LEVELS}}
        rows.append(row)
        said = ", ".join(f"{n} {r['at_glitches']}" for n, r in row["runs"].items())
        print(f"  {video.name}: {said}", file=sys.stderr)
    fps_of = {r["video"]: 25.0 for r in rows}
    print(f"\n{len(rows)} test videos, {sum(len(r['glitches']) for r in rows)} corrupt frames, "
          f"{sum(len(r['true']) for r in rows)} true boundaries (cuts, freezes, resumes)")
    summary = {}
    for name in rows[0]["runs"]:
        at = {lv: sum(r["runs"][name]["at_glitches"][lv] for r in rows) for lv in LEVELS}
        f1 = {}
        for s in ("cuts", "within"):
            part = [r for r in rows if r["video"] in {p.name for p in dataset.videos(s)}]
            f1[s] = quality.score({r["video"]: r["runs"][name]["boundaries"]["medium"] for r in part},
                                  dataset.EDITED / f"{s}.gt.csv", fps_of)["strict"]["f1"]
        summary[name] = {"boundaries_at_corrupt_frames": at, "medium_strict_f1": f1}
        print(f"{name:20s} boundaries at a corrupt frame (coarse / medium / fine): {at['coarse']} / {at['medium']} / {at['fine']}; "
              f"medium-level strict F1: cuts {f1['cuts']:.3f}, within {f1['within']:.3f}")
    print(f"({time.time() - t0:.0f} s)")
    if args.json:
        args.json.write_text(json.dumps({"cpu": quality.cpu_info(), "summary": summary, "videos": rows}, indent=1))


if __name__ == "__main__":
    main()
