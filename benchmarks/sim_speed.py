"""Steps per second of the PanCrop simulator on one core.

    python benchmarks/sim_speed.py

Every environment at L0 and L4, at 84x84 and 224x224, random discrete actions,
OpenCV limited to one thread; resets are counted in.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import cv2
import gymnasium as gym
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from quality import cpu_info  # noqa: E402

import ease_cli.track  # noqa: E402,F401

STEPS = 3000


def measure(env_id: str, size: int) -> float:
    env = gym.make(env_id, size=size, disable_env_checker=True).unwrapped
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.integers(0, env.action_space.n, size=STEPS)
    t = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(int(a))
        if term or trunc:
            env.reset()
    return STEPS / (time.perf_counter() - t)


def main():
    cv2.setNumThreads(1)
    print("CPU:", cpu_info())
    rows = []
    for name in ("Room", "City", "UrbanCity"):
        for level in (0, 4):
            env_id = f"ease/{name}-L{level}-v0"
            row = {"env": env_id, **{f"{s}x{s}": measure(env_id, s) for s in (84, 224)}}
            rows.append(row)
            print(f"{env_id:24s} 84x84 {row['84x84']:7.0f} steps/s   224x224 {row['224x224']:6.0f} steps/s")
    (HERE / "out").mkdir(exist_ok=True)
    (HERE / "out" / "sim_speed.json").write_text(json.dumps({"cpu": cpu_info(), "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
