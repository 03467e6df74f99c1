"""Event segmentation on simulator clips with exact truth (the analogue of the paper's Table I).

    python benchmarks/sim_events.py [--seeds 3]

Renders clips from each environment at level L0 with the follow camera (500 steps,
224x224), runs default `ease segment` on them and scores the target's action
boundaries with `ease score`'s metrics.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
OUT = HERE / "out" / "sim_events"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--threshold", type=float, default=None, help="detector threshold (default: ease's own)")
    args = ap.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    rows = []
    for env in ("Room-L0", "City-L0", "UrbanCity-L0"):
        for seed in range(args.seeds):
            clip = OUT / f"{env}_{seed}.mp4"
            if not clip.is_file():
                subprocess.run([sys.executable, "-m", "ease_cli", "sim", "render", env, "--seed", str(seed), "--steps", "500",
                                "-o", str(clip)], check=True, capture_output=True)
            seg = clip.with_suffix(".seg.csv")
            extra = ["--threshold", str(args.threshold)] if args.threshold is not None else []
            subprocess.run([sys.executable, "-m", "ease_cli", "segment", str(clip), "-o", str(seg), *extra], check=True, capture_output=True)
            r = subprocess.run([sys.executable, "-m", "ease_cli", "score", str(seg), "--gt", str(clip.with_suffix(".gt.csv")), "--json"],
                               check=True, capture_output=True, text=True)
            rep = json.loads(r.stdout)
            r2 = subprocess.run([sys.executable, "-m", "ease_cli", "score", str(seg), "--gt", str(clip.with_suffix(".segments.csv")), "--json"],
                                check=True, capture_output=True, text=True)
            seg_rep = json.loads(r2.stdout)["segments"]
            v = rep["videos"][0]
            rows.append({"env": env, "seed": seed, "true": v["true"], "predicted": v["predicted"],
                         "strict_f1": rep["strict"]["micro"]["f1"], "relaxed_f1": rep["relaxed"]["micro"]["f1"],
                         "relaxed_precision": rep["relaxed"]["micro"]["precision"], "relaxed_recall": rep["relaxed"]["micro"]["recall"],
                         "mof": seg_rep["mof"], "iou": seg_rep["iou"]})
            print(f"{env:13s} seed {seed}: {v['true']:2d} true, {v['predicted']:2d} predicted, strict F1 {rows[-1]['strict_f1']:.3f}, "
                  f"relaxed F1 {rows[-1]['relaxed_f1']:.3f} (P {rows[-1]['relaxed_precision']:.3f} R {rows[-1]['relaxed_recall']:.3f}), "
                  f"MoF {rows[-1]['mof']:.2f} IoU {rows[-1]['iou']:.2f}")
    n_true = sum(r["true"] for r in rows)
    print(f"mean over {len(rows)} clips: strict F1 {sum(r['strict_f1'] for r in rows) / len(rows):.3f}, "
          f"relaxed F1 {sum(r['relaxed_f1'] for r in rows) / len(rows):.3f}, MoF {sum(r['mof'] for r in rows) / len(rows):.3f}, "
          f"IoU {sum(r['iou'] for r in rows) / len(rows):.3f}; {n_true} true boundaries, "
          f"{sum(r['predicted'] for r in rows)} predicted")
    (OUT / "results.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
