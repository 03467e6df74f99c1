"""The Table II analogue from episode files, merged: runs made in parts make one table.

    ease track eval --policy ease --envs Room,City,UrbanCity --episodes 50 --seed 10000 --episodes-out a.jsonl
    ease track eval --policy ease --envs Room,City,UrbanCity --episodes 50 --seed 10050 --episodes-out b.jsonl
    python benchmarks/track_table.py a.jsonl b.jsonl greedy.jsonl [--paired ease,greedy]

Reads every ``--episodes-out`` line of the files (one episode each), drops repeats of a
(policy, environment, seed), and prints per policy and environment what `ease track eval`
prints for one run -- AR and AL mean +- std, success rate and the mean Mode 1 / Mode 2
event scores where the episodes have them -- through the same ``evaluate.summarize``.
``--paired A,B``: B's AR less A's on the seeds both ran, per environment: mean +- standard
error, and in how many episodes B did better.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from ease_cli.track.evaluate import Episode, summarize  # noqa: E402


def load(paths: list[str]) -> dict[tuple[str, str], dict[int, Episode]]:
    runs: dict[tuple[str, str], dict[int, Episode]] = {}
    for path in paths:
        for line in open(path):
            if not line.strip():
                continue
            r = json.loads(line)
            scores = {m: r[m] for m in ("mode1", "mode2") if m in r}
            ep = Episode(r["env"], r["policy"], int(r["seed"]), float(r["reward"]), int(r["length"]), bool(r["success"]),
                         scores=scores)
            runs.setdefault((r["policy"], r["env"]), {}).setdefault(ep.seed, ep)
    return runs


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("files", nargs="+", help="--episodes-out files of `ease track eval` or `ease track --json`")
    ap.add_argument("--paired", help="A,B: B's AR less A's on the seeds both ran")
    args = ap.parse_args()
    runs = load(args.files)
    print(f"{'policy':12s} {'env':22s} {'n':>4s} {'seeds':>12s} {'AR':>14s} {'AL':>14s} {'success':>8s}"
          f" {'Mode 1 strict/relaxed, MoF, IoU':>34s}")
    for (policy, env), eps in sorted(runs.items()):
        s = summarize(list(eps.values()))
        seeds = f"{min(eps)}-{max(eps)}"
        events = ""
        if "mode1_strict_f1" in s:
            events = (f"{s['mode1_strict_f1']:.2f} / {s['mode1_relaxed_f1']:.2f}, {s['mode1_mof']:.2f}, "
                      f"{s['mode1_iou']:.2f}")
        print(f"{policy:12s} {env:22s} {s['episodes']:4d} {seeds:>12s} {s['reward_mean']:7.1f} ± {s['reward_std']:5.1f}"
              f" {s['length_mean']:6.0f} ± {s['length_std']:5.0f} {100 * s['success_rate']:7.0f}% {events:>34s}")
    if args.paired:
        a, b = args.paired.split(",")
        print(f"\n{b}'s AR less {a}'s, paired on the seeds both ran:")
        for env in sorted({e for _, e in runs}):
            ea, eb = runs.get((a, env), {}), runs.get((b, env), {})
            common = sorted(set(ea) & set(eb))
            if not common:
                continue
            d = np.array([eb[k].reward - ea[k].reward for k in common])
            print(f"  {env:22s} {d.mean():+7.1f} ± {d.std(ddof=1) / np.sqrt(len(d)):5.1f} (s.e.), {b} better in "
                  f"{int((d > 0).sum())} of {len(d)}")


if __name__ == "__main__":
    main()
