"""How often a DQN policy with the "follow" choice leaves it, and what its departures are worth.

A policy file trained with ``--set follow=true`` picks, each step, either "follow" (the greedy
controller's move on u_t) or a primitive move.  Here a departure is taken only when the
Q-network rates the primitive more than ``margin`` above "follow"; margin 0 is the policy as it
runs, a huge margin is "always follow" (the greedy controller on the policy's adapted predictor).
Per (env, margin): AR and success over the seeds, the share of steps on "follow", on a primitive
that is the move "follow" would make anyway ("same"), and on another one ("other"), and the median
Q gap of the departures taken.

    python benchmarks/track_margin.py --policy ease --envs Room-L0,City-L0,UrbanCity-L0 \
        --seed 1000 --episodes 8 --margins 0,0.02,0.05,0.15,1e9

Tuning seeds only (1000-1999, docs/tracking.md).  One JSON line per (env, margin).
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from ease_cli.core.pipeline import Perceiver, PerceptionConfig
from ease_cli.track.evaluate import run_episode
from ease_cli.track.policies.learned import load_learned


class Margined:
    """A DQNPolicy that departs from "follow" only when the primitive's Q is more than ``margin`` above it."""

    def __init__(self, policy, margin: float):
        self.p, self.margin = policy, margin
        self.needs_truth, self.needs_perception = policy.needs_truth, policy.needs_perception
        self.name, self.location = policy.name, policy.location
        self.counts = {"follow": 0, "same": 0, "other": 0}
        self.gaps: list[float] = []

    @property
    def report(self):
        return self.p.report

    def reset(self, state, seed=None):
        self.p.reset(state, seed)

    def act(self, state) -> int:
        q, follow = self.p.values(state)  # as DQNPolicy.act, with the margin
        choice = int(q.argmax())
        gap = float(q[choice] - q[self.p.n_actions])
        if choice == self.p.n_actions or gap <= self.margin:
            self.counts["follow"] += 1
            return follow
        self.counts["same" if choice == follow else "other"] += 1
        self.gaps.append(gap)
        return choice


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--policy", default="ease", help="a shipped name or a policy file trained with follow=true")
    ap.add_argument("--envs", default="Room-L0,City-L0,UrbanCity-L0")
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--margins", default="0,0.05,1e9")
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    if not (1000 <= a.seed and a.seed + a.episodes <= 2000):
        raise SystemExit("track_margin.py: tuning seeds only (1000-1999)")
    torch.set_num_threads(a.threads)
    perceiver = Perceiver(PerceptionConfig(encoder="lite0"))
    for env in a.envs.split(","):
        for margin in (float(m) for m in a.margins.split(",")):
            pol = Margined(load_learned(a.policy), margin)
            if pol.p.guide is None or not pol.p.cfg.follow:
                raise SystemExit(f"track_margin.py: {a.policy} has no 'follow' choice")
            eps = [run_episode(f"ease/{env}-v0", pol, perceiver, s, events=False) for s in range(a.seed, a.seed + a.episodes)]
            n = sum(pol.counts.values())
            print(json.dumps({"env": env, "policy": a.policy, "margin": margin, "seeds": [a.seed, a.seed + a.episodes - 1],
                              "AR": round(float(np.mean([e.reward for e in eps])), 1),
                              "success": sum(e.length == 500 for e in eps) / len(eps),
                              **{k: round(v / n, 3) for k, v in pol.counts.items()},
                              "median_gap": round(float(np.median(pol.gaps)), 3) if pol.gaps else None}), flush=True)


if __name__ == "__main__":
    main()
