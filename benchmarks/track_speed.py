"""Speed of the tracking loop and of a DQN update, and why the DQN stores features.

    python benchmarks/track_speed.py [--steps 300]

1. `ease track` closed loop with the Lite0 encoder (encoder + online predictor + policy +
   simulator, batch 1 as a live camera gives it): steps per second, greedy and ease policies.
2. One TD update (batch 32) of our DQN, from the features stored in its replay buffer,
   against what a Stable-Baselines3 DQN with the encoder as its feature extractor would run
   per update: SB3's replay buffer stores observations, so the extractor encodes the 32
   observations and the 32 next observations of every sampled batch again.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from ease_cli.core.pipeline import Perceiver, PerceptionConfig  # noqa: E402
from ease_cli.track.dqn import QNetwork, ReplayBuffer, td_loss  # noqa: E402
from ease_cli.track.evaluate import run_episode  # noqa: E402
from ease_cli.track.policies import make_policy  # noqa: E402


def cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                name = line.split(":", 1)[1].strip()
                flags = Path("/proc/cpuinfo").read_text()
                extra = [f for f in ("avx512f", "amx_bf16", "avx512_bf16") if f" {f}" in flags]
                return f"{name} ({', '.join(extra)})"
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--threads", type=int, default=torch.get_num_threads())
    ap.add_argument("--policies", default="greedy,ease")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print(f"CPU: {cpu()}; torch threads {args.threads}")
    perceiver = Perceiver(PerceptionConfig())
    for name in [p for p in args.policies.split(",") if p]:
        if name in ("ease", "hybrid", "supervised"):
            from ease_cli.track.policies.learned import load_learned

            pol = load_learned(name)
        else:
            pol = make_policy(name)
        ep = run_episode("ease/Room-L0-v0", pol, perceiver, 10_000, max_steps=args.steps, predictor=getattr(pol, "predictor", None))
        print(f"ease track, {name:7s} policy, Lite0, events on: {ep.length / ep.seconds:6.1f} steps/s ({ep.length} steps)")
    q, tq = QNetwork(11), QNetwork(11)
    buf = ReplayBuffer(256)
    buf.add(torch.randn(256, 320, 7, 7).half(), torch.full((256, 7, 7), 1 / 49), torch.zeros(256, 2, 256), np.zeros(256, int),
            np.zeros(256), torch.randn(256, 320, 7, 7).half(), torch.full((256, 7, 7), 1 / 49), torch.zeros(256, 2, 256),
            np.zeros(256))
    opt = torch.optim.Adam(q.parameters(), 1e-4)
    rng = np.random.default_rng(0)
    n = 30
    t = time.perf_counter()
    for _ in range(n):
        loss = td_loss(q, tq, buf.sample(32, rng), 0.9)
        opt.zero_grad()
        loss.backward()
        opt.step()
    ours = (time.perf_counter() - t) / n
    frames = [np.random.default_rng(k).integers(0, 255, (84, 84, 3), dtype=np.uint8) for k in range(64)]
    t = time.perf_counter()
    for _ in range(3):
        perceiver.encoder(frames)
    sb3 = (time.perf_counter() - t) / 3
    print(f"one TD update, batch 32, from stored features: {ours * 1000:.1f} ms")
    print(f"re-encoding the batch's 64 observations (SB3 + feature extractor): {sb3 * 1000:.1f} ms more per update "
          f"({(ours + sb3) / ours:.0f}x the update)")


if __name__ == "__main__":
    main()
