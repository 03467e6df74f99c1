"""Batches over a folder of real-footage clips: 1 and 2 workers and a local Ray, resume after a kill.

    python benchmarks/fetch.py && python benchmarks/batch.py [--frames 60] [--out benchmarks/out/batch.json]

Cuts every raw sample video (benchmarks/fetch.py) into clips of ``--frames`` frames (at most
640 px wide, mp4v) in benchmarks/data/batch/ -- 49 clips at the default -- then times, in
one run, ``ease segment FOLDER -o OUT`` (default Lite0 settings) with ``--workers 1`` (one
process, every core's threads), ``--workers 2`` (two processes, one thread each) and
``--ray`` (a local Ray instance started for the run).  Checks that every run gives the
same rows for every clip.  Then the manifest's cost (an append with fsync and the skip
check, per video) and a resumed run: the 2-worker batch is killed (SIGKILL) once half the
clips are in the manifest, run again, and the clips redone are counted.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2

ROOT = Path(__file__).resolve().parent
RAW, CLIPS = ROOT / "data" / "raw", ROOT / "data" / "batch"
EASE = [sys.executable, "-m", "ease_cli"]


def cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def make_clips(frames: int) -> list[Path]:
    CLIPS.mkdir(parents=True, exist_ok=True)
    out = sorted(CLIPS.glob("*.mp4"))
    if out:
        return out
    for src in sorted(RAW.iterdir()):
        if src.name.startswith("carphone_distorted"):
            continue  # a 7 kB copy of carphone at a broken bitrate
        cap = cv2.VideoCapture(str(src))
        fps = cap.get(cv2.CAP_PROP_FPS) or 25.0
        k, writer, n = 0, None, 0
        while True:
            ok, f = cap.read()
            if not ok:
                break
            if f.shape[1] > 640:
                f = cv2.resize(f, (640, int(f.shape[0] * 640 / f.shape[1]) // 2 * 2), interpolation=cv2.INTER_AREA)
            if writer is None:
                path = CLIPS / f"{src.stem}_{k:02d}.mp4"
                writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (f.shape[1], f.shape[0]))
            writer.write(f)
            n += 1
            if n == frames:
                writer.release()
                writer, n, k = None, 0, k + 1
        if writer is not None:
            writer.release()
            if n < frames // 2:  # a stub at the end: not a clip
                (CLIPS / f"{src.stem}_{k:02d}.mp4").unlink()
        cap.release()
    return sorted(CLIPS.glob("*.mp4"))


def run(out: Path, *extra) -> tuple[float, dict]:
    t = time.perf_counter()
    done = subprocess.run([*EASE, "segment", str(CLIPS), "-o", str(out), "-q", *extra], capture_output=True, text=True)
    took = time.perf_counter() - t
    if done.returncode != 0:
        sys.exit(done.stderr)
    return took, {p.name: p.read_text() for p in sorted(out.glob("*.csv"))}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--out", default=str(ROOT / "out" / "batch.json"))
    a = ap.parse_args()
    if not RAW.is_dir():
        sys.exit("run benchmarks/fetch.py first")
    clips = make_clips(a.frames)
    total = sum(int(cv2.VideoCapture(str(c)).get(cv2.CAP_PROP_FRAME_COUNT)) for c in clips)
    print(f"# {cpu()}, {os.cpu_count()} cores; {len(clips)} clips, {total} frames")
    work = ROOT / "out" / "batch_runs"
    subprocess.run(["rm", "-rf", str(work)], check=True)
    results, outputs = {}, {}
    for name, extra in (("1 worker", ["--workers", "1"]), ("2 workers", ["--workers", "2"]), ("ray (local)", ["--ray"])):
        took, outs = run(work / name.split()[0], *extra)
        results[name] = {"seconds": round(took, 1), "frames_per_s": round(total / took, 1), "videos_per_s": round(len(clips) / took, 3)}
        outputs[name] = outs
        print(f"{name:12s} {took:6.1f} s  {total / took:6.1f} frames/s  {len(clips) / took:.2f} videos/s", flush=True)
    same = all(o == outputs["1 worker"] for o in outputs.values())
    print(f"same rows for every clip in every run: {same}")

    # the manifest's cost per video: append (with fsync) and the skip check, beside a video's time
    from ease_cli.batch import Manifest
    from ease_cli.io.inputs import expand_inputs

    videos = expand_inputs([str(CLIPS)]).videos
    m = Manifest(work / "2")
    t = time.perf_counter()
    for v in videos:
        m.is_current(v, "x")
    check = (time.perf_counter() - t) / len(videos)
    probe = Manifest(work / "probe_manifest")
    (work / "probe_manifest").mkdir(exist_ok=True)
    t = time.perf_counter()
    for v in videos:
        probe.append({"video": str(v.path), "status": "done"})
    append = (time.perf_counter() - t) / len(videos)
    per_video = results["2 workers"]["seconds"] / len(clips)
    print(f"manifest: {append * 1000:.2f} ms to append, {check * 1000:.3f} ms to check, per video "
          f"({(append + check) / per_video:.3%} of a video's {per_video:.2f} s)")

    # kill half-way, resume
    out = work / "resume"
    cmd = [*EASE, "segment", str(CLIPS), "-o", str(out), "-q", "--workers", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    man = out / "manifest.jsonl"
    while not (man.is_file() and man.read_text().count("\n") >= len(clips) // 2):
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = [json.loads(ln) for ln in man.read_text().splitlines()]
    t = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    resumed = time.perf_counter() - t
    after = [json.loads(ln) for ln in man.read_text().splitlines()]
    names = [r["video"] for r in after]
    redone = len(names) - len(set(names))
    rows_same = {p.name: p.read_text() for p in sorted(out.glob("*.csv"))} == outputs["1 worker"]
    print(f"resume: killed with {len(before)} of {len(clips)} in the manifest; the re-run took {resumed:.1f} s, "
          f"did {len(after) - len(before)} clips, redid {redone} finished ones; all rows as in one uninterrupted run: {rows_same}")
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps({"cpu": cpu(), "clips": len(clips), "frames": total, "runs": results, "same_rows": same,
                                       "manifest_ms": {"append": append * 1000, "check": check * 1000},
                                       "resume": {"killed_with": len(before), "rerun_did": len(after) - len(before),
                                                  "redone": redone, "rows_same": rows_same, "seconds": round(resumed, 1)}},
                                      indent=1))


if __name__ == "__main__":
    main()
