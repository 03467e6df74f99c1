"""Which error stream finds which action change: the level detector alone, fed each stream.

    python benchmarks/event_clips.py      # once (cached features of the action clips)
    python benchmarks/error_signals.py [--split tuning|test]

Streams, all from the cached clips of benchmarks/event_clips.py (simulator clips only):

* ``ease``          -- the shipped predictor learning online (L_E, as `ease segment`);
* ``persistence``   -- f_hat_{t+1} = f_t;
* ``pixel``         -- 32x32 grey thumbnail differences;
* ``... under alpha`` -- the per-location error weighted by alpha (Eq. 2, tau 0.1) of the
  ease predictor's own error map: the error read where the predictor is uncertain.

Table 1: strict / relaxed F1 of each stream through core.boundaries.LevelDetector alone
(the fine level's detector, without the coarser levels), at the pipeline's threshold 0.75
and at the best of a small sweep on the same split (so: exploratory, an upper bound).
Table 2: per kind of true change (the label before -> after), the share found within the
detector's window (0.48 s) at threshold 0.75.
"""

from __future__ import annotations

import argparse
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from actions import cpu, load_clips, persistence_errors, pixel_errors, score  # noqa: E402

from ease_cli.core.boundaries import LevelDetector  # noqa: E402
from ease_cli.core.energy import uncertainty  # noqa: E402
from ease_cli.core.predictor import OnlinePredictor, load_default_predictor  # noqa: E402

THRESHOLDS = (0.5, 0.6, 0.75, 0.9, 1.1, 1.3)
DEFAULT = 0.75


def detect(errors, fps: float, threshold: float) -> list[int]:
    d = LevelDetector(window=max(2, round(0.48 * fps)), threshold=threshold, min_gap=max(1, round(0.4 * fps)),
                      warmup=max(3, round(fps)))
    out = []
    for e in errors:
        out += d.update(e)
    return sorted(out + d.flush())


def streams(clip: dict) -> dict[str, list[float]]:
    feats = torch.from_numpy(clip["feats"].astype(np.float32))
    online = OnlinePredictor(load_default_predictor())
    learned = [online.observe(feats[t:t + 1]) for t in range(len(feats))]
    per = persistence_errors(clip["feats"])
    out = {"ease": [0.0], "persistence": [0.0], "pixel": [0.0] + [r[0] for r in pixel_errors(clip["thumbs"])[1:]],
           "ease under alpha": [0.0], "persistence under alpha": [0.0]}
    for rl, rp in zip(learned[1:], per[1:]):
        alpha = uncertainty(rl[1][None], 0.1)[0]
        out["ease"].append(rl[0])
        out["persistence"].append(rp[0])
        out["ease under alpha"].append(float((alpha * rl[1]).sum()))
        out["persistence under alpha"].append(float((alpha * rp[1]).sum()))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--split", choices=["tuning", "test"], default="tuning")
    args = ap.parse_args()
    print(f"CPU: {cpu()}")
    clips = [c for c in load_clips(args.split) if c["kind"] == "sim"]
    if not clips:
        sys.exit("no cached clips: run `python benchmarks/event_clips.py` first")
    per_clip = {c["name"]: streams(c) for c in clips}
    names = list(next(iter(per_clip.values())))
    print(f"\n{len(clips)} simulator clips ({args.split} split), {sum(len(c['truth']) for c in clips)} true boundaries")
    print(f"{'stream':26s} {'at 0.75: strict / relaxed':>26s} {'best of sweep':>22s}")
    found = {}
    for name in names:
        runs = {th: {c["name"]: detect(per_clip[c["name"]][name], c["fps"], th) for c in clips} for th in THRESHOLDS}
        rows = {th: score(clips, preds) for th, preds in runs.items()}
        best = max(THRESHOLDS, key=lambda th: rows[th]["strict_f1"] + rows[th]["relaxed_f1"])
        r, b = rows[DEFAULT], rows[best]
        print(f"{name:26s} {r['strict_f1']:12.3f} / {r['relaxed_f1']:.3f} ({r['predicted']:3d})"
              f"   {b['strict_f1']:.3f} / {b['relaxed_f1']:.3f} at {best}")
        found[name] = runs[DEFAULT]
    kinds = defaultdict(lambda: defaultdict(int))
    for c in clips:
        segs = c["segments"]
        for k in range(1, len(segs)):
            b, key = segs[k][0], f"{segs[k - 1][2]} -> {segs[k][2]}"
            kinds[key]["n"] += 1
            win = max(1, round(0.48 * c["fps"]))
            for name in ("ease", "persistence", "pixel"):
                kinds[key][name] += any(abs(q - b) <= win for q in found[name][c["name"]])
    print(f"\n{'true change':26s} {'n':>4s} {'ease':>6s} {'persist':>8s} {'pixel':>6s}   (share found within 0.48 s)")
    for key, v in sorted(kinds.items(), key=lambda kv: -kv[1]["n"]):
        n = v["n"]
        print(f"{key:26s} {n:4d} {v['ease'] / n:6.2f} {v['persistence'] / n:8.2f} {v['pixel'] / n:6.2f}")


if __name__ == "__main__":
    main()
