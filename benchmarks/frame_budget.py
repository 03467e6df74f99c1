"""Where one frame's time goes: each part of `ease segment`'s work, measured alone, in one process.

    python benchmarks/fetch.py && python benchmarks/dataset.py && python benchmarks/speed.py   # speed_1min.mp4
    python benchmarks/frame_budget.py [--frames 800]

Times, on the speed benchmark's 640x360 clip: decoding; resizing to 224x224 with the BGR->RGB
swap (encoder.resized_rgb); the OpenVINO encoder in f32 and bf16 on 1 and on 2 threads
(batch 4); the online predictor's step with and without learning (one thread, as the
pipeline runs it).  Prints ms a frame of one core, and what every frame through the CNN
would cost on 2 cores with perfect overlap, in units of the decode time: the floor under
`ease segment`'s ratio to a plain decode (docs/benchmarks.md, "Where the time goes").
"""

from __future__ import annotations

import argparse
import copy
import sys
import time
from pathlib import Path

import cv2
import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))
from quality import cpu_info  # noqa: E402

from ease_cli.core import openvino_runtime  # noqa: E402
from ease_cli.core.encoder import Encoder, resized_rgb  # noqa: E402
from ease_cli.core.predictor import OnlinePredictor, load_default_predictor  # noqa: E402


def per_frame(fn, n: int) -> float:
    """ms a frame of ``fn()``, which handles ``n`` frames."""
    t = time.perf_counter()
    fn()
    return (time.perf_counter() - t) / n * 1e3


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--video", default=str(HERE / "out" / "speed_1min.mp4"))
    ap.add_argument("--frames", type=int, default=800)
    a = ap.parse_args()
    print(f"# {cpu_info()}; torch {torch.__version__}; {a.video}, {a.frames} frames")
    cap = cv2.VideoCapture(a.video)
    frames = []
    t = time.perf_counter()
    while len(frames) < a.frames:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(f)
    n = len(frames)
    rows = {"decode": (time.perf_counter() - t) / n * 1e3}
    batches = []
    rows["resize + BGR->RGB"] = per_frame(lambda: batches.extend(resized_rgb(frames[i:i + 4]) for i in range(0, n, 4)), n)
    feats = None
    for precision in ("fp32", "bf16"):
        for threads in (1, 2):
            openvino_runtime.THREADS = threads
            enc = Encoder("lite0", None, precision, "cpu", "openvino")
            enc.encode(batches[0])  # warm up
            out = []
            ms = per_frame(lambda enc=enc, out=out: out.extend(enc.encode(x) for x in batches), n)
            rows[f"encoder {precision}, {threads} thread{'s' if threads > 1 else ''} (core-ms: x{threads})"] = ms * threads
            if precision == "fp32" and threads == 1:
                feats = torch.cat(out)
    openvino_runtime.THREADS = None
    for adapt in (True, False):
        online = OnlinePredictor(copy.deepcopy(load_default_predictor()), adapt=adapt)
        rows[f"online predictor, {'learning' if adapt else 'predicting only'}"] = per_frame(
            lambda online=online: [online.observe(feats[i:i + 1]) for i in range(n)], n)
    for name, ms in rows.items():
        print(f"{name:52s} {ms:7.2f} ms a frame")
    for precision in ("fp32", "bf16"):
        core = rows["decode"] + rows["resize + BGR->RGB"] + rows[f"encoder {precision}, 1 thread (core-ms: x1)"] \
            + rows["online predictor, learning"]
        print(f"every frame, encoder {precision}: {core:.1f} core-ms a frame = {core / 2 / rows['decode']:.1f}x the decode time "
              f"on 2 cores with perfect overlap, before start-up")


if __name__ == "__main__":
    main()
