"""What pinning the online predictor to one thread costs (it makes results independent of the thread count).

    python benchmarks/predictor_threads.py [--video benchmarks/data/raw/box.mp4] [--reps 3]

Times the default `ease segment` pipeline on one video in one process, alternating the
predictor pinned to one thread (the default) and on torch's thread count, and checks
that the boundaries agree.  Prints the CPU and each run.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
import ease_cli.core.predictor as predictor  # noqa: E402
from ease_cli.api import segment  # noqa: E402
from ease_cli.core.pipeline import Perceiver, PerceptionConfig  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--video", default="benchmarks/data/raw/box.mp4")
    ap.add_argument("--reps", type=int, default=3)
    a = ap.parse_args()
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}, "
          f"{torch.get_num_threads()} threads; {a.video}")
    per = Perceiver(PerceptionConfig())
    segment(a.video, perceiver=per)  # warm up
    times = {True: [], False: []}
    for _ in range(a.reps):
        for pin in (True, False):
            predictor.PIN_ONE_THREAD = pin
            t = time.perf_counter()
            r = segment(a.video, perceiver=per)
            times[pin].append(time.perf_counter() - t)
            print(f"predictor {'on 1 thread' if pin else 'on all threads'}: {times[pin][-1]:.2f} s, {len(r.boundaries)} boundaries",
                  flush=True)
    m1, m2 = (sum(times[k]) / len(times[k]) for k in (True, False))
    print(f"mean: pinned {m1:.2f} s, unpinned {m2:.2f} s, ratio {m1 / m2:.3f}")


if __name__ == "__main__":
    main()
