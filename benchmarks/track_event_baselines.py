"""The Table I analogue beside trivial boundaries: what the event scores give guesses on the same episodes.

    ease track eval --policy ease --envs Room,City,UrbanCity --episodes 20 --threads 1 --episodes-out ease20.jsonl
    python benchmarks/track_event_baselines.py ease20.jsonl [more.jsonl ...]

For every episode of an ``--episodes-out`` file, the seed's truth is replayed (the target's
script does not depend on the camera: ``evaluate.truth_of``) and scored, with the same
``evaluate.event_scores`` as `ease track eval`, for the episode's own boundaries (Mode 1, and
Mode 2 where the policy has one),
the truth's own boundaries (the ceiling of each score), one segment per episode, and a
boundary every k frames.  Prints the episode means per environment: strict / relaxed F1,
MoF and IoU matched to true segments, and by label.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from ease_cli.track.evaluate import event_scores, tiles, truth_of  # noqa: E402
from ease_cli.track.recording import make_env  # noqa: E402

KS = (20, 25, 40, 60)
KEYS = ("strict_f1", "relaxed_f1", "mof", "iou", "mof_label", "iou_label")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("files", nargs="+", type=Path, help="--episodes-out files of `ease track eval` (runs made in parts)")
    args = ap.parse_args()
    missing = [str(p) for p in args.files if not p.is_file()]
    if missing:
        ap.error(f"no such file: {', '.join(missing)}")
    rows = [json.loads(line) for path in args.files for line in open(path) if line.strip()]
    if any(r.get("boundaries") is None for r in rows):
        ap.error("some episodes were recorded with --no-events: they have no boundaries to score")
    scores: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        env = make_env(r["env"], 84)
        env.reset(seed=r["seed"])
        n = r["length"] + 1
        true_b, true_s = truth_of(env, n)
        env.close()
        guesses = {"Mode 1 (the episode's own)": r["boundaries"]}
        if r.get("mode2_boundaries") is not None:  # the policy's own Seg. Mode 2, where it has one
            guesses["Mode 2 (the episode's own)"] = r["mode2_boundaries"]
        guesses.update({"the true boundaries": true_b, "one segment": []})
        guesses.update({f"every {k} frames": list(range(k, n, k)) for k in KS})
        for name, b in guesses.items():
            scores.setdefault((r["env"], name), []).append(event_scores(b, true_b, tiles(b, n), true_s))
    print(f"{'env':22s} {'boundaries':26s} " + " ".join(f"{k:>10s}" for k in KEYS))
    for (env, name), sc in scores.items():
        print(f"{env:22s} {name:26s} " + " ".join(f"{np.nanmean([s[k] for s in sc]):10.2f}" for k in KEYS))


if __name__ == "__main__":
    main()
