"""The encoder alone with ReLU6 in place (the default) and not, alternating, in one process.

    python benchmarks/encoder_relu.py [--pairs 2] [--batch 4]

Lite0 at the default precision (bf16 on CPUs with AMX/AVX512-BF16), channels-last, folded
BatchNorm; random 224x224 input.  Prints frames/s for each and the largest difference
between the two outputs (in place changes no number).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import torch
from torch import nn

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from ease_cli.core.encoder import Encoder  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--pairs", type=int, default=2)
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--iters", type=int, default=40)
    a = ap.parse_args()
    enc = Encoder("lite0")
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}, {enc.precision}")
    x = torch.rand(a.batch, 3, 224, 224)
    relus = [m for m in enc.model.modules() if isinstance(m, nn.ReLU6)]
    outs = {}
    for _ in range(a.pairs):
        for inplace in (True, False):
            for m in relus:
                m.inplace = inplace
            for _ in range(5):
                enc.encode(x)
            t = time.perf_counter()
            for _ in range(a.iters):
                outs[inplace] = enc.encode(x)
            print(f"ReLU6 {'in place' if inplace else 'copying '}: {a.batch * a.iters / (time.perf_counter() - t):.1f} frames/s", flush=True)
    print(f"largest difference between the outputs: {float((outs[True] - outs[False]).abs().max())}")


if __name__ == "__main__":
    main()
