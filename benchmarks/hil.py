"""Hardware in the loop: policies on the simulator posing as a serial head and an MJPEG camera.

    python benchmarks/hil.py [--seeds 5] [--policies ease,greedy,mil] [--out benchmarks/out/hil.json]

Every run is two processes, as on real hardware: `ease sim serve Room` (a pty that decodes
Pelco-D and an HTTP camera, the world in real time at 25 steps/s) and
`ease track --device PTY --camera URL` (the policy, with the Lite0 encoder and the event
pipeline; MIL without it).  Test seeds 10000+, 500 steps.  Three heads:
  nominal   the simulator's own speed;
  fast      2.5x faster per command, a dead band of 0.15, 2 steps of delay -- driven raw;
  fast+prof the same head through the profile `ease track calibrate` measured on it.
Prints AR (the rig's summed reward), the share of steps with the target in view and success
(never out of view for more than 10 steps), per policy and head, and the calibration fit.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

EASE = [sys.executable, "-m", "ease_cli"]
FAST = ["--head-gain", "2.5", "--head-dead-band", "0.15", "--head-delay", "2"]


def serve(*args):
    proc = subprocess.Popen([*EASE, "sim", "serve", "Room", "--linger", "30", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    return proc, json.loads(proc.stdout.readline())


def finish(proc) -> dict:
    out, _ = proc.communicate(timeout=120)
    return json.loads(out.strip().splitlines()[-1])


def run(policy: str, seed: int, head: list[str], profile: str | None) -> dict:
    proc, banner = serve(*head, "--seed", str(seed))
    args = ["--policy", policy, "--steps", "500"]
    if policy == "mil":
        args += ["--box", ",".join(map(str, banner["box"])), "--no-events"]
    if profile:
        args += ["--profile", profile]
    t = time.perf_counter()
    done = subprocess.run([*EASE, "track", "--device", banner["pty"], "--camera", banner["camera"], *args, "-q"],
                          capture_output=True, text=True, timeout=300)
    rep = finish(proc)
    rep.update(policy=policy, seed=seed, rc=done.returncode, seconds=round(time.perf_counter() - t, 1),
               boundaries=len(done.stdout.splitlines()))
    return rep


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--policies", default="ease,greedy,mil")
    ap.add_argument("--out", default="benchmarks/out/hil.json")
    a = ap.parse_args()
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, python {platform.python_version()}")
    policies = a.policies.split(",")
    seeds = [10_000 + k for k in range(a.seeds)]
    with tempfile.TemporaryDirectory() as tmp:
        prof = str(Path(tmp) / "fast.json")
        proc, banner = serve(*FAST, "--steps", "100000")
        t = time.perf_counter()
        cal = subprocess.run([*EASE, "track", "calibrate", "--device", banner["pty"], "--camera", banner["camera"], "-o", prof],
                             capture_output=True, text=True, timeout=300)
        finish(proc)
        if cal.returncode != 0:
            sys.exit(cal.stderr)
        fit = json.loads(Path(prof).read_text())["axes"]
        print(f"calibration ({time.perf_counter() - t:.0f} s), truth pan/tilt gain 2.25 views/s, dead band 0.15:")
        for axis, f in fit.items():
            print(f"  {axis}: gain {f['gain']:.3f}, dead band {f['dead_band']:.3f}, latency {f['latency_s'] * 1000:.0f} ms")
        rows = []
        for head_name, head, use in (("nominal", [], None), ("fast", FAST, None), ("fast+prof", FAST, prof)):
            for policy in policies:
                reps = [run(policy, s, head, use) for s in seeds]
                row = {"head": head_name, "policy": policy, "n": len(reps),
                       "reward": float(np.mean([r["reward"] for r in reps])), "reward_std": float(np.std([r["reward"] for r in reps])),
                       "in_view": float(np.mean([r["in_view"] for r in reps])), "success": float(np.mean([r["success"] for r in reps])),
                       "bad_frames": int(sum(r["frames_bad"] for r in reps)), "stopped": all(r["last_is_stop"] for r in reps),
                       "exit_ok": all(r["rc"] == 0 for r in reps), "runs": reps}
                rows.append(row)
                print(f"{head_name:10s} {policy:7s} AR {row['reward']:7.1f} ± {row['reward_std']:5.1f}  in view {row['in_view']:.2f}  "
                      f"success {row['success']:.0%}  bad frames {row['bad_frames']}  last command a stop: {row['stopped']}",
                      flush=True)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps({"calibration": fit, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
