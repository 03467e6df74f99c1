"""What --threads and OpenMP's wait policy should default to: `ease segment` alone and beside another job, in one run.

    python benchmarks/threads.py [--video benchmarks/data/raw/bikes.mp4] [--repeats 2]

Times `ease segment VIDEO -q --threads N` end to end (a fresh process, start-up included)
for N = 1 and 2, with OpenMP threads that sleep while they wait (PASSIVE, what ease sets
unless OMP_WAIT_POLICY is already set) or spin (ACTIVE), alone and with a second identical
`ease segment` job running at the same time (the shared machine: two users, or an archive
run beside a notebook).  Prints the CPU model, the median seconds per setting and the
ratio to --threads 1, passive, alone.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def cpu() -> str:
    model = next((ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo") if ln.startswith("model name")), "?")
    flags = next((ln.split(":", 1)[1].split() for ln in open("/proc/cpuinfo") if ln.startswith("flags")), [])
    return f"{model}, {os.cpu_count()} cores ({' '.join(f for f in ('avx512f', 'amx_bf16') if f in flags)})"


def command(video: str, threads: int) -> list[str]:
    return [sys.executable, "-m", "ease_cli", "segment", video, "-q", "--threads", str(threads)]


def timed(video: str, threads: int, beside: bool, policy: str) -> float:
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "EASE_THREADS")} | {"OMP_WAIT_POLICY": policy}
    other = subprocess.Popen(command(video, threads), env=env, stdout=subprocess.DEVNULL) if beside else None
    t0 = time.perf_counter()
    subprocess.run(command(video, threads), env=env, check=True, stdout=subprocess.DEVNULL)
    took = time.perf_counter() - t0
    if other is not None:
        other.wait()
    return took


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--video", default=str(HERE / "data" / "raw" / "bikes.mp4"))
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    print(cpu())
    print(f"video: {args.video}")
    base = None
    for beside in (False, True):
        for policy in ("PASSIVE", "ACTIVE"):
            for threads in (1, 2):
                secs = statistics.median(timed(args.video, threads, beside, policy) for _ in range(args.repeats))
                base = base or secs
                print(f"{'beside another job' if beside else 'alone':20s} {policy:8s} --threads {threads}  {secs:6.1f} s  "
                      f"({secs / base:.2f}x)", flush=True)


if __name__ == "__main__":
    main()
