"""Speed and memory of default `ease segment` on 640x360, 25 fps footage.

    python benchmarks/fetch.py && python benchmarks/dataset.py
    python benchmarks/speed.py [--long-minutes 10] [--variants] [--against REV]

Builds 1-minute and 10-minute videos by looping the benchmark's real clips, then in
one run times (a) a plain OpenCV decode of each file and (b) `ease segment` on it as a
separate process, sampling that process's resident memory.  Reports frames/s, the
real-time factor, the ratio to plain decoding, and peak memory (1 min vs 10 min).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import dataset
from quality import cpu_info

OUT = HERE / "out"


def make_long(minutes: float, path: Path) -> Path:
    if path.is_file():
        return path
    clips = [dataset.read_frames(p) for p in dataset.videos("within") + sorted(dataset.EDITED.glob("joined_*.mp4"))]
    need = int(minutes * 60 * dataset.FPS)
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), dataset.FPS, dataset.SIZE)
    n = 0
    while n < need:
        for c in clips:
            for f in c[: need - n]:
                w.write(f)
                n += 1
    w.release()
    return path


def decode_time(path: Path) -> tuple[float, int]:
    t = time.perf_counter()
    cap = cv2.VideoCapture(str(path))
    n = 0
    while cap.read()[0]:
        n += 1
    return time.perf_counter() - t, n


def run_ease(path: Path, extra: list[str], source: Path | None = None, command: str = "segment") -> dict:
    """``ease segment`` (or ``ease features``) as its own process; ``source``: another checkout of ease to run instead (--against)."""
    import os

    import psutil

    out = OUT / f"{command}_{path.stem}{'_' + source.name if source else ''}.{'csv' if command == 'segment' else 'npy'}"
    cmd = [sys.executable, "-m", "ease_cli", command, str(path), "-o", str(out), *extra]
    env = {**os.environ, "PYTHONPATH": str(source)} if source else None
    t = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, cwd=str(source) if source else None)
    proc = psutil.Process(p.pid)
    peak = 0
    samples = []
    stop = threading.Event()

    def sample():
        nonlocal peak
        while not stop.is_set():
            try:
                rss = proc.memory_info().rss
            except psutil.Error:
                break
            peak = max(peak, rss)
            samples.append(rss)
            time.sleep(0.2)

    th = threading.Thread(target=sample, daemon=True)
    th.start()
    _, err = p.communicate()
    stop.set()
    th.join()
    wall = time.perf_counter() - t
    if p.returncode:
        raise SystemExit(f"ease failed: {err.decode()[-500:]}")
    return {"wall_s": wall, "peak_rss_mb": peak / 2**20, "cmd": " ".join(["ease", command, path.name, *extra]),
            "boundaries": _boundaries(out) if command == "segment" else None}


def run_scenedetect(path: Path) -> float | None:
    """Wall seconds of PySceneDetect's `detect-content` on the file, as its own process (start-up included)."""
    try:
        import scenedetect  # noqa: F401
    except ImportError:
        return None
    t = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "scenedetect", "-q", "-i", str(path), "detect-content"], capture_output=True)
    if p.returncode:
        print(f"PySceneDetect failed: {p.stderr.decode()[-300:]}", file=sys.stderr)
        return None
    return time.perf_counter() - t


def _boundaries(csv_path: Path) -> list[int]:
    import csv

    with open(csv_path, newline="") as fh:
        return [int(r["start_frame"]) for r in csv.DictReader(fh)][1:]


def checkout(rev: str) -> Path:
    """A read-only checkout of ``rev`` (git worktree) under benchmarks/out/, to time against."""
    path = OUT / f"rev-{rev}"
    if not path.is_dir():
        subprocess.run(["git", "worktree", "add", "--detach", str(path), rev], check=True, cwd=HERE.parent, capture_output=True)
    return path


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--long-minutes", type=float, default=10.0)
    ap.add_argument("--variants", action="store_true", help="also time --exact (every frame, eager torch, fp32), --runtime torch, --precision bf16 and --fps 12.5 on the 1-minute file")
    ap.add_argument("--against", metavar="REV", help="also time git revision REV on the 1-minute file, alternating, twice each")
    args = ap.parse_args()
    OUT.mkdir(exist_ok=True)
    short = make_long(1.0, OUT / "speed_1min.mp4")
    long = make_long(args.long_minutes, OUT / f"speed_{args.long_minutes:g}min.mp4")
    res = {"cpu": cpu_info(), "runs": []}
    print("CPU:", res["cpu"])
    runs = [(short, []), (long, [])]
    if args.variants:
        runs += [(short, ["--exact"]), (short, ["--runtime", "torch"]), (short, ["--precision", "bf16"]), (short, ["--fps", "12.5"])]
    if args.variants:  # `ease features` gets the encoder's speed-up too
        runs += [(short, ["features"]), (short, ["features", "--runtime", "torch"])]
    for path, extra in runs:
        dt, n = decode_time(path)
        command, extra = (extra[0], extra[1:]) if extra[:1] == ["features"] else ("segment", extra)
        r = run_ease(path, extra, command=command)
        duration = n / dataset.FPS
        row = {
            "video": path.name, "frames": n, "duration_s": duration, "decode_s": dt, "decode_fps": n / dt,
            **r, "ease_fps": n / r["wall_s"], "realtime_factor": duration / r["wall_s"], "ease_over_decode": r["wall_s"] / dt,
        }
        if not extra and command == "segment":  # PySceneDetect on the same file in the same run
            row["scenedetect_s"] = run_scenedetect(path)
        res["runs"].append(row)
        if row.get("scenedetect_s"):
            print(f"{'scenedetect detect-content ' + path.name:48s} {row['scenedetect_s']:.1f} s "
                  f"({row['scenedetect_s'] / dt:.1f}x decode time); ease / scenedetect {r['wall_s'] / row['scenedetect_s']:.2f}")
        print(f"{row['cmd']:48s} {n:6d} frames  decode {row['decode_fps']:7.0f} fps | ease {row['ease_fps']:6.1f} fps "
              f"= {row['realtime_factor']:.2f}x real time, {row['ease_over_decode']:.1f}x decode time | peak {row['peak_rss_mb']:.0f} MB")
    if args.against:
        other = checkout(args.against)
        pairs = []
        for _ in range(2):
            dt, n = decode_time(short)
            new, old = run_ease(short, []), run_ease(short, [], other)
            pairs.append((dt, new["wall_s"], old["wall_s"]))
            same = new["boundaries"] == old["boundaries"]
            print(f"1 min, decode {dt:.2f} s: this checkout {new['wall_s']:.1f} s ({new['wall_s'] / dt:.1f}x decode), "
                  f"{args.against} {old['wall_s']:.1f} s ({old['wall_s'] / dt:.1f}x decode); same boundaries: {same}", flush=True)
        res["against"] = {"rev": args.against, "pairs": pairs}
    a, b = res["runs"][0], res["runs"][1]
    res["memory_growth"] = b["peak_rss_mb"] / a["peak_rss_mb"] - 1
    print(f"peak memory {a['peak_rss_mb']:.0f} MB (1 min) vs {b['peak_rss_mb']:.0f} MB ({args.long_minutes:g} min): {100 * res['memory_growth']:+.1f}%")
    (OUT / "speed.json").write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
