"""One switch of the pipeline on and off, in one process, alternating: its time and whether it changes the boundaries.

    python benchmarks/flag.py FLAG [--video benchmarks/data/raw/box.mp4] [--reps 3]

FLAG is one of the module switches the speed levers sit behind:

    pipeline.PREFETCH          decoding and resizing on their own thread, one batch ahead
    pipeline.OVERLAP           the compiled encoder works on the next batch while the predictor learns
    predictor.PIN_ONE_THREAD   the online predictor on one thread (results independent of the thread count)
    predictor.FUSED_ADAM       Adam's fused kernel for the online step

Times the default `ease segment` pipeline (api.segment) on one video with FLAG on and off,
alternating (so the machine's drift falls on both alike), after one warm-up run, and says
whether the boundaries agree.  Prints the CPU and each run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))
import time  # noqa: E402

from quality import cpu_info  # noqa: E402

from ease_cli.api import segment  # noqa: E402
from ease_cli.core import pipeline, predictor  # noqa: E402

FLAGS = {"pipeline.PREFETCH": pipeline, "pipeline.OVERLAP": pipeline, "predictor.PIN_ONE_THREAD": predictor,
         "predictor.FUSED_ADAM": predictor}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("flag", choices=sorted(FLAGS))
    ap.add_argument("--video", default=str(HERE / "data" / "raw" / "box.mp4"))
    ap.add_argument("--reps", type=int, default=3)
    a = ap.parse_args()
    module, name = FLAGS[a.flag], a.flag.split(".")[1]
    print(f"# {cpu_info()}; torch {torch.__version__}, {torch.get_num_threads()} threads; {a.video}")
    per = pipeline.Perceiver(pipeline.PerceptionConfig())
    segment(a.video, perceiver=per, keep_signals=False)  # warm up
    times, bounds = {True: [], False: []}, {True: [], False: []}
    for _ in range(a.reps):
        for on in (True, False):
            setattr(module, name, on)
            t = time.perf_counter()
            r = segment(a.video, perceiver=per, keep_signals=False)
            times[on].append(time.perf_counter() - t)
            bounds[on].append(r.boundaries)
            print(f"{a.flag} {'on ' if on else 'off'}: {times[on][-1]:.2f} s, {len(r.boundaries)} boundaries", flush=True)
    m_on, m_off = (sum(times[k]) / len(times[k]) for k in (True, False))
    faster = sum(x < y for x, y in zip(times[True], times[False]))
    print(f"mean: on {m_on:.2f} s, off {m_off:.2f} s, ratio {m_on / m_off:.3f} ({faster} of {a.reps} pairs faster on); "
          f"same boundaries: {all(b == bounds[True][0] for b in bounds[True] + bounds[False])}")


if __name__ == "__main__":
    main()
