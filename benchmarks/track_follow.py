"""How should u_t be read for the greedy controller (and so for the intrinsic reward)?

    python benchmarks/track_follow.py [--envs Room-L0,City-L0,UrbanCity-L0] [--seeds 8]
                                      [--readings peak,follow:0.3,follow:0.6,keep:40,keepraw:40]
                                      [--pid dead=0.1:fast=0.4,dead=0.2:fast=0.4]

Runs `greedy` (a PID onto u_t; no learning, no truth) in closed loop with the Lite0 encoder
and the shipped predictor adapting online, on tuning seeds 1000+ (500-step cap), with u_t
read each way of ``--readings``: ``peak`` (the arg-max neighbourhood), ``follow:SIGMA``
(alpha times a Gaussian of the distance to u_{t-1}), ``keep:WEIGHT`` (``follow`` at its default
sigma with the likeness to the first frame's centre added, at that weight); ``keepraw:WEIGHT``
as ``keep``, likening the raw cells (each frame's mean cell left in, as before KEEP_CENTRED; Locator(centred=False)).
``--pid``: controller settings to run each reading with, comma-separated, each a colon-separated
list of ``PIDConfig`` fields (``dead=0.2:fast=0.6:kp=1.5``); the default is greedy's own controller.
Prints AR (mean summed reward), AL (mean length) and SR (share reaching 500 steps) per
env and reading.
"""

from __future__ import annotations

import argparse
import platform
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from ease_cli.core.pipeline import Perceiver, PerceptionConfig  # noqa: E402
from ease_cli.track import intrinsic  # noqa: E402
from ease_cli.track.loop import Perception, run_loop  # noqa: E402
from ease_cli.track.policies.greedy import GreedyPolicy  # noqa: E402
from ease_cli.track.policies.pid import PIDConfig  # noqa: E402
from ease_cli.track.recording import make_env  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--envs", default="Room-L0,City-L0,UrbanCity-L0")
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--readings", default="peak,follow:0.3,follow:0.6,keep:40")
    ap.add_argument("--pid", default="", help="PIDConfig variants, e.g. dead=0.2:fast=0.6,kp=1.5")
    args = ap.parse_args()
    pids = [dict((k, float(v)) for k, _, v in (f.partition("=") for f in spec.split(":"))) for spec in args.pid.split(",")] if args.pid else [{}]
    torch.set_num_threads(1)
    print(platform.processor() or platform.machine(), file=sys.stderr)
    perception = Perception(Perceiver(PerceptionConfig()))
    readings = [(r.partition(":")[0], r.partition(":")[2]) for r in args.readings.split(",")]
    defaults = intrinsic.FOLLOW_SIGMA, intrinsic.KEEP_WEIGHT
    for env_name in args.envs.split(","):
        for (name, value), pid in ((r, p) for r in readings for p in pids):
            how = name
            intrinsic.FOLLOW_SIGMA, intrinsic.KEEP_WEIGHT = defaults
            centred = None  # the default reading
            if value and how == "follow":
                intrinsic.FOLLOW_SIGMA = float(value)
            if how == "keepraw":  # keep, likening the raw cells (each frame's mean cell left in)
                how, centred = "keep", False
            if value and how == "keep":
                intrinsic.KEEP_WEIGHT = float(value)
            ar, al = [], []
            for seed in range(1000, 1000 + args.seeds):
                steps = list(run_loop(make_env(f"ease/{env_name}-v0", 84), GreedyPolicy(PIDConfig(**{"kd": 0.0, **pid}), how=how, centred=centred), perception, seed=seed, truth=False))
                ar.append(sum(s.reward for s in steps))
                al.append(len(steps) - 1)
            ar, al = np.array(ar), np.array(al)
            label = " ".join([f"{name} {value}".strip()] + [f"{k}={v:g}" for k, v in pid.items()])
            print(f"{env_name:13s} {label:34s} AR {ar.mean():6.1f} ± {ar.std():5.1f}  AL {al.mean():5.0f}  SR {np.mean(al >= 500):.2f}",
                  flush=True)


if __name__ == "__main__":
    main()
