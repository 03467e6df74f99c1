"""Decoding and resizing on their own thread, against in line, in one process, alternating.

    python benchmarks/prefetch.py [--video benchmarks/data/raw/box.mp4] [--reps 3]

Times the default `ease segment` pipeline (api.segment) on one video with
``pipeline.PREFETCH`` on and off, alternating, and checks the boundaries agree.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
import ease_cli.core.pipeline as pipeline  # noqa: E402
from ease_cli.api import segment  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--video", default="benchmarks/data/raw/box.mp4")
    ap.add_argument("--reps", type=int, default=3)
    a = ap.parse_args()
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores; {a.video}")
    per = pipeline.Perceiver(pipeline.PerceptionConfig())
    segment(a.video, perceiver=per, keep_signals=False)
    times, bounds = {True: [], False: []}, {}
    for _ in range(a.reps):
        for on in (True, False):
            pipeline.PREFETCH = on
            t = time.perf_counter()
            r = segment(a.video, perceiver=per, keep_signals=False)
            times[on].append(time.perf_counter() - t)
            bounds[on] = r.boundaries
            print(f"prefetch {'on ' if on else 'off'}: {times[on][-1]:.2f} s", flush=True)
    m_on, m_off = (sum(times[k]) / len(times[k]) for k in (True, False))
    print(f"mean: on {m_on:.2f} s, off {m_off:.2f} s, ratio {m_on / m_off:.3f}; same boundaries: {bounds[True] == bounds[False]}")


if __name__ == "__main__":
    main()
