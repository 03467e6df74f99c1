"""The encoder alone, per runtime and precision, on real frames, alternating in one process.

    python benchmarks/fetch.py && python benchmarks/dataset.py && python benchmarks/speed.py   # speed_1min.mp4
    python benchmarks/encoder_runtime.py [--reps 3] [--onnxruntime]

Eager torch (fp32, bf16 autocast) against OpenVINO (f32, bf16), batch 4, on 240 frames of
the speed benchmark's clip resized once; each round times every variant once, in turn,
so the machine's drift falls on all alike.  Also prints each variant's cosine similarity
to eager fp32.  ``--onnxruntime`` adds ONNX Runtime's CPU provider (fp32) if installed.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import cv2
import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))
from quality import cpu_info  # noqa: E402

from ease_cli.core.encoder import Encoder, resized_rgb, to_float  # noqa: E402


def frames(path: Path, n: int = 240) -> list:
    cap = cv2.VideoCapture(str(path))
    out = [cap.read()[1] for _ in range(n)]
    cap.release()
    return [resized_rgb(out[i:i + 4]) for i in range(0, n, 4)]


def onnx_variant(model, batches):
    import numpy as np
    import onnxruntime as ort

    path = HERE / "out" / "_lite0.onnx"
    torch.onnx.export(model.float(), (torch.zeros(4, 3, 224, 224),), str(path), input_names=["x"], opset_version=17, dynamo=False)
    so = ort.SessionOptions()
    so.intra_op_num_threads = torch.get_num_threads()
    sess = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])

    xs = [to_float(b).contiguous().numpy() for b in batches]

    def run(k):
        return torch.from_numpy(np.asarray(sess.run(None, {"x": xs[k]})[0]))
    return run


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--onnxruntime", action="store_true")
    ap.add_argument("--video", type=Path, default=HERE / "out" / "speed_1min.mp4")
    args = ap.parse_args()
    if not args.video.is_file():
        raise SystemExit(f"{args.video} missing: run benchmarks/speed.py once (it builds the clip)")
    print("CPU:", cpu_info(), f"| torch {torch.__version__}, {torch.get_num_threads()} threads")
    batches = frames(args.video)
    encoders = {
        "torch fp32": Encoder("lite0", precision="fp32", runtime="torch"),
        "torch bf16 (autocast)": Encoder("lite0", precision="bf16", runtime="torch"),
        "OpenVINO f32": Encoder("lite0", precision="fp32", runtime="openvino"),
        "OpenVINO bf16": Encoder("lite0", precision="bf16", runtime="openvino"),
    }
    # each gets what its ``prepare`` hands over (torch: float NCHW; OpenVINO: uint8 NHWC), made outside the timing
    inputs = {name: [b if e.compiled is not None else to_float(b) for b in batches] for name, e in encoders.items()}
    runs = {name: (lambda k, e=e, xs=inputs[name]: e.encode(xs[k])) for name, e in encoders.items()}
    if args.onnxruntime:
        runs["ONNX Runtime fp32"] = onnx_variant(encoders["torch fp32"].model.to(memory_format=torch.contiguous_format), batches)
    ks = range(len(batches))
    ref = [runs["torch fp32"](k) for k in ks]
    times = {name: [] for name in runs}
    for _ in range(args.reps):
        for name, run in runs.items():
            run(0)  # warm
            t = time.perf_counter()
            for k in ks:
                run(k)
            times[name].append(len(batches) * 4 / (time.perf_counter() - t))
    base = statistics.median(times["torch fp32"])
    for name, run in runs.items():
        cos = min(torch.nn.functional.cosine_similarity(run(k).flatten(1), ref[k].flatten(1)).min().item() for k in ks)
        fps = statistics.median(times[name])
        print(f"{name:24s} {fps:7.1f} frames/s (median of {args.reps}; {', '.join(f'{x:.0f}' for x in times[name])})"
              f"  {fps / base:4.2f}x torch fp32  cosine to torch fp32 >= {cos:.5f}")


if __name__ == "__main__":
    main()
