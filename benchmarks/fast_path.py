"""The fast path against the exact path: boundary F1 on every set of the quality benchmark.

    python benchmarks/fetch.py && python benchmarks/dataset.py && python benchmarks/event_clips.py
    python benchmarks/fast_path.py [--split tuning|test|both] [--variant LABEL=KEY:VALUE,...] [--json FILE]

Each variant runs `ease segment`'s code end to end on the video files (api.segment:
decoding, sampling, encoder, online predictor, every level of the detector), so what a
variant changes — the processed rate, the encoder's precision, the placement of
boundaries between samples — is measured as a user would get it.  Sets:

* ``cuts``     -- the real and joined cut videos (truth: data/edited/cuts.gt.csv);
* ``freezes``  -- single-shot clips frozen for 1-2 s (data/edited/within.gt.csv);
* ``sim``      -- the simulator action clips of event_clips.py (truth: what the camera sees);
* ``real``     -- real single-shot action clips (annotations/real_actions.csv).

Besides PerceptionConfig fields, a variant may set ``fused:0`` (torch's per-tensor Adam),
``place:0`` (sampled boundaries left on their samples), ``scale:0`` (the full-rate action
threshold in sampled runs) and ``jitter:SEED`` (the shipped predictor's weights moved by a
relative 1e-6 before the run: several seeds show how far rounding alone moves each score,
the noise floor a variant's difference is read against).

Splits are the ones the other benchmarks fixed (quality.TUNING / TEST, event_clips seeds
and REAL_TUNING / REAL_TEST): choose on ``tuning``, report on ``test``.  Scored as
`ease score` does: strict and relaxed F1 (micro over videos, mean over the paper's
windows) at each level of the hierarchy (a level's boundaries and every coarser one's).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

import dataset  # noqa: E402
from actions import f1  # noqa: E402  micro F1 over videos, mean over the tolerances, as `ease score`
from event_clips import OUT as CLIPS  # noqa: E402
from event_clips import RAW, REAL_TEST, REAL_TUNING, sim_clips  # noqa: E402
from quality import TEST, TUNING, cpu_info  # noqa: E402

from ease_cli import api  # noqa: E402
from ease_cli.core import pipeline, predictor  # noqa: E402
from ease_cli.core.boundaries import LEVELS  # noqa: E402
from ease_cli.core.pipeline import Perceiver, PerceptionConfig  # noqa: E402
from ease_cli.metrics import RELAXED, STRICT  # noqa: E402

DEFAULT_VARIANTS = ["exact=precision:fp32,runtime:torch,fps:none", "default="]


def truth_csv(path: Path) -> dict[str, list[int]]:
    out: dict[str, list[int]] = {}
    with open(path) as fh:
        for row in csv.DictReader(fh):
            out.setdefault(row["video"], []).append(int(row["frame"]))
    return out


def videos(split: str) -> dict[str, list[tuple[Path, list[int]]]]:
    """{set: [(video, true boundary frames)]} of one split."""
    names = TUNING if split == "tuning" else TEST
    cuts, within = truth_csv(dataset.EDITED / "cuts.gt.csv"), truth_csv(dataset.EDITED / "within.gt.csv")
    real = truth_csv(HERE / "annotations" / "real_actions.csv")
    sets = {
        "cuts": [(p, cuts.get(p.name, [])) for p in dataset.videos("cuts") if p.name in names],
        "freezes": [(p, within.get(p.name, [])) for p in dataset.videos("within") if p.name in names],
        "sim": [(CLIPS / f"{n}.mp4", json.loads((CLIPS / f"{n}.truth.json").read_text())["bounds"])
                for n, _env, _cam, _seed, s in sim_clips() if s == split and (CLIPS / f"{n}.mp4").is_file()],
        "real": [(RAW / n, sorted(real.get(n, []))) for n in (REAL_TUNING if split == "tuning" else REAL_TEST)],
    }
    return {k: v for k, v in sets.items() if v}


def parse_variant(text: str) -> tuple[str, dict]:
    label, _, opts = text.partition("=")
    cfg = {}
    for item in filter(None, opts.split(",")):
        key, _, value = item.partition(":")
        cfg[key] = None if value == "none" else value if not value.replace(".", "").isdigit() else float(value)
    return label, cfg


def run(cfg: dict, items) -> tuple[dict, float]:
    """({level: per video (predicted s, true s)}, seconds spent) for one variant over one set.

    A level's boundaries are those of that level and every coarser one (`ease segment --level`)."""
    cfg = dict(cfg)
    pipeline.PLACE_BETWEEN_SAMPLES = bool(cfg.pop("place", 1))  # place:0 leaves boundaries on the samples
    pipeline.SCALE_SAMPLED_THRESHOLD = bool(cfg.pop("scale", 1))  # scale:0 keeps the full-rate action threshold
    predictor.FUSED_ADAM = bool(cfg.pop("fused", 1))
    jitter = cfg.pop("jitter", None)
    per = Perceiver(PerceptionConfig(**cfg))
    if jitter is not None:  # the noise floor: the shipped predictor's weights moved by a relative 1e-6, as rounding would
        g = torch.Generator().manual_seed(int(jitter))
        with torch.no_grad():
            for p in per.initial_predictor.parameters():
                p.mul_(1 + 1e-6 * torch.randn(p.shape, generator=g))
    pairs, spent = {lv: [] for lv in LEVELS}, 0.0
    for path, truth in items:
        t = time.perf_counter()
        res = api.segment(path, perceiver=per, keep_signals=False)
        spent += time.perf_counter() - t
        for lv in LEVELS:
            found = sorted({e["frame"] for e in res.events if e["level"] and LEVELS.index(e["level"]) <= LEVELS.index(lv)})
            pairs[lv].append(([b / res.fps for b in found], [b / res.fps for b in truth if b > 0]))
    return pairs, spent


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--split", choices=("tuning", "test", "both"), default="both")
    ap.add_argument("--variant", action="append", help="LABEL=KEY:VALUE,... (PerceptionConfig fields); repeatable")
    ap.add_argument("--sets", default="cuts,freezes,sim,real")
    ap.add_argument("--json", type=Path, default=HERE / "out" / "fast_path.json")
    args = ap.parse_args()
    variants = [parse_variant(v) for v in (args.variant or DEFAULT_VARIANTS)]
    print("CPU:", cpu_info())
    results = {}
    splits = ("tuning", "test") if args.split == "both" else (args.split,)
    for split in splits:
        sets = {k: v for k, v in videos(split).items() if k in args.sets.split(",")}
        for name, items in sets.items():
            print(f"\n{split} / {name}: {len(items)} videos, {sum(len(t) for _, t in items)} true boundaries")
            print(f"  {'variant':<24} {'seconds':>8}" + "".join(f" | {lv + ' strict / relaxed (found)':>32}" for lv in LEVELS))
            for label, cfg in variants:
                pairs, spent = run(cfg, items)
                row = {"seconds": round(spent, 1), "true": sum(len(t) for _, t in pairs["fine"])}
                line = f"  {label:<24} {spent:>8.1f}"
                for lv in LEVELS:
                    row[lv] = {"strict_f1": round(f1(pairs[lv], STRICT), 4), "relaxed_f1": round(f1(pairs[lv], RELAXED), 4),
                               "found": sum(len(p) for p, _ in pairs[lv])}
                    line += f" | {row[lv]['strict_f1']:>13.3f} / {row[lv]['relaxed_f1']:.3f} ({row[lv]['found']:>4})"
                results.setdefault(split, {}).setdefault(name, {})[label] = row
                print(line, flush=True)
                args.json.parent.mkdir(exist_ok=True)
                args.json.write_text(json.dumps({"cpu": cpu_info(), "variants": dict(variants), "results": results}, indent=1))


if __name__ == "__main__":
    main()
