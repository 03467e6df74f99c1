"""Which u_t (the high-uncertainty location of Eq. 3) points at the target?

    python benchmarks/track_uncertainty.py [--seeds 3 --steps 300]

Runs the closed loop (Lite0 encoder, shipped predictor adapting online) under two camera
policies -- the truth-following oracle (the camera mostly on the target, as a good tracker
would hold it) and random actions (ego-motion everywhere) -- and measures, for each way of
reading u_t off alpha_t, how far u_t lies from the target's true centre (view-normalised
units; the view spans [-1, 1]) and how often it lies within 0.3 of it.  Tuning seeds 1000+.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from ease_cli.core.energy import uncertainty  # noqa: E402
from ease_cli.core.pipeline import Perceiver, PerceptionConfig  # noqa: E402
from ease_cli.track.intrinsic import LOCATIONS, uncertainty_location  # noqa: E402
from ease_cli.track.loop import Perception, run_loop  # noqa: E402
from ease_cli.track.policies import make_policy  # noqa: E402
from ease_cli.track.recording import make_env  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--envs", default="Room-L0,City-L0,UrbanCity-L0")
    ap.add_argument("--taus", default="0.01,0.03,0.1,0.3")
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(platform.processor() or platform.machine(), file=sys.stderr)
    taus = [float(x) for x in args.taus.split(",")]
    perception = Perception(Perceiver(PerceptionConfig()))
    rows = []
    for env_name in args.envs.split(","):
        for pol_name in ("oracle", "random"):
            dist = {(how, tau): [] for how in LOCATIONS for tau in taus}
            dist[("centre (no alpha)", 0.0)] = []  # the null reading: u_t = c_t, how near the target sits anyway
            for seed in range(1000, 1000 + args.seeds):
                env = make_env(f"ease/{env_name}-v0", 84)
                policy = make_policy(pol_name)
                for step in run_loop(env, policy, perception, seed=seed, steps=args.steps):
                    info = step.state.info
                    if step.result is None or not info["target_in_view"]:
                        continue
                    cx, cy = info["target_center"]
                    true = np.array([cx / 42 - 1, cy / 42 - 1])
                    dist[("centre (no alpha)", 0.0)].append(float(np.hypot(*true)))
                    for tau in taus:
                        alpha = uncertainty(step.result[1].unsqueeze(0), tau)[0].numpy()
                        for how in LOCATIONS:
                            dist[(how, tau)].append(float(np.hypot(*(np.array(uncertainty_location(alpha, how)) - true))))
            for (how, tau), d in dist.items():
                d = np.array(d)
                rows.append({"env": env_name, "camera": pol_name, "location": how, "tau": tau, "frames": len(d),
                             "median_distance": float(np.median(d)), "within_0.3": float((d < 0.3).mean())})
                print(f"{env_name:13s} {pol_name:7s} {how:8s} tau {tau:<5g} median |u - target| {rows[-1]['median_distance']:.3f}"
                      f"  within 0.3: {rows[-1]['within_0.3']:.2f}  ({len(d)} frames)")
    out = Path(__file__).resolve().parent / "out"
    out.mkdir(exist_ok=True)
    (out / "track_uncertainty.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
