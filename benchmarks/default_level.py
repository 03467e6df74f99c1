"""Which level `ease segment` uses by default: the one that scores best over the tuning sets.

    python benchmarks/actions.py --split both --no-scenedetect --json benchmarks/out/actions.json
    python benchmarks/quality.py
    python benchmarks/default_level.py [--actions benchmarks/out/actions.json] [--quality benchmarks/out/quality.json]

The rule: for each level, the mean of (strict F1 + relaxed F1) / 2 over four tuning sets -- the
simulator action clips and the real action clips of the tuning split (actions.py), and the tuning
videos of the cut set and of the freeze set (quality.py), these scored against the truth with every
event inside a shot annotated (dataset.py's *.all.gt.csv).  The level with the highest mean is the
default; the same means on the test sets are printed beside, never used to choose.

Before 2026-12-24 the cut and freeze sets were scored against their cut-, freeze- and resume-only
truth over all their videos; that reading is printed too ("cut/freeze truth only").
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

HERE = Path(__file__).resolve().parent
LEVELS = ("coarse", "medium", "fine")


def mean_f1(block: dict) -> float:
    """(strict + relaxed) / 2 of a quality.py score block or an actions.py row."""
    if "strict_f1" in block:
        return (block["strict_f1"] + block["relaxed_f1"]) / 2
    return (block["strict"]["f1"] + block["relaxed"]["f1"]) / 2


def table(actions: dict, quality: dict, part: str) -> dict[str, dict[str, float]]:
    """{level: {set: mean F1}} on the tuning or the test part of every set."""
    out = {}
    for lv in LEVELS:
        row = {f"{kind} actions": mean_f1(actions[f"{kind}/{part}"][f"ease {lv}"]) for kind in ("sim", "real")}
        for s in ("cuts", "within"):
            row[f"{s} (every event)"] = mean_f1(quality["levels_all"][lv][s][part])
        out[lv] = row
    return out


def old_reading(actions: dict, quality: dict) -> dict[str, float]:
    return {lv: (mean_f1(actions["sim/tuning"][f"ease {lv}"]) + mean_f1(actions["real/tuning"][f"ease {lv}"])
                 + mean_f1(quality["levels"][lv]["cuts"]) + mean_f1(quality["levels"][lv]["within"])) / 4 for lv in LEVELS}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--actions", type=Path, default=HERE / "out" / "actions.json")
    ap.add_argument("--quality", type=Path, default=HERE / "out" / "quality.json")
    args = ap.parse_args()
    for p in (args.actions, args.quality):
        if not p.is_file():
            raise SystemExit(f"{p} missing: run the commands in this script's docstring first")
    actions, quality = json.loads(args.actions.read_text()), json.loads(args.quality.read_text())
    if "levels_all" not in quality:
        raise SystemExit(f"{args.quality} has no scores against every event: rerun benchmarks/quality.py")
    means = {}
    for part in ("tuning", "test"):
        rows = table(actions, quality, part)
        sets = list(next(iter(rows.values())))
        print(f"\n{part} sets, (strict F1 + relaxed F1) / 2")
        print(f"{'level':8s}" + "".join(f"{s:>22s}" for s in sets) + f"{'mean':>8s}")
        for lv, row in rows.items():
            m = sum(row.values()) / len(row)
            means.setdefault(part, {})[lv] = m
            print(f"{lv:8s}" + "".join(f"{row[s]:22.3f}" for s in sets) + f"{m:8.3f}")
    chosen = max(LEVELS, key=means["tuning"].get)
    old = old_reading(actions, quality)
    print(f"\nchosen on the tuning sets: {chosen} (mean {means['tuning'][chosen]:.3f}); on the test sets it scores "
          f"{means['test'][chosen]:.3f}, the best there being {max(LEVELS, key=means['test'].get)}")
    print("cut/freeze truth only (the reading before 2026-12-24): "
          + ", ".join(f"{lv} {m:.3f}" for lv, m in old.items()) + f" -> {max(LEVELS, key=old.get)}")


if __name__ == "__main__":
    main()
