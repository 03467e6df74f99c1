"""Action events inside a shot: ease against its baselines, in one run, on a tuning and a test split.

    python benchmarks/event_clips.py     # once: render, decode and encode the clips (about 8 min)
    python benchmarks/actions.py [--split test|tuning|both] [--json out.json]

Every variant runs the same pipeline code as `ease segment` (core.pipeline.run_observed),
from features computed once per clip; only the prediction-error stream differs:

* ``ease``         -- the shipped LSTM-Event predictor, learning online (Eq. 1), as `ease segment`;
* ``persistence``  -- f_hat_{t+1} = f_t, never learns: what the learned predictor must beat;
* ``pixel``        -- squared difference of 32x32 grey thumbnails, same detector: raw differencing;
* ``every k``      -- a boundary every k frames, k chosen on the tuning split (and the best k
                      on the reported split itself, an upper bound for that baseline);
* ``PySceneDetect``-- `detect-content` at its defaults, on the decoded clip.

Each is scored at every level of the hierarchy (coarse / medium / fine) with `ease score`'s
metrics: strict and relaxed F1 (the paper's windows), MoF and IoU against the labelled
actions.  Simulator truth is what the camera can see (event_clips.visible_truth); real
truth is benchmarks/annotations/real_actions.csv (rule in real_actions.md).
"""

from __future__ import annotations

import argparse
import csv
import json
import platform
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from event_clips import OUT, RAW, REAL_TEST, REAL_TUNING, sim_clips, visible_truth  # noqa: E402

from ease_cli.core.boundaries import LEVELS  # noqa: E402
from ease_cli.core.pipeline import Perceiver, PerceptionConfig  # noqa: E402
from ease_cli.metrics import RELAXED, STRICT, match_count, segment_scores  # noqa: E402

SIM_FPS = 25.0


def cpu() -> str:
    model = next((ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo") if ln.startswith("model name")), platform.processor())
    flags = next((ln.split(":", 1)[1].split() for ln in open("/proc/cpuinfo") if ln.startswith("flags")), [])
    keep = [f for f in ("avx2", "avx512f", "avx512_bf16", "amx_bf16", "amx_int8") if f in flags]
    return f"{model} ({' '.join(keep)}), {torch.get_num_threads()} threads"


# ---------------------------------------------------------------- the clips

def load_clips(split: str) -> list[dict]:
    clips = []
    for name, env, camera, seed, s in sim_clips():
        if s != split or not (OUT / f"{name}.npz").is_file():
            continue
        z = np.load(OUT / f"{name}.npz")
        tr = visible_truth(env, camera, seed)
        clips.append({"name": name, "kind": "sim", "feats": z["feats"], "thumbs": z["thumbs"],
                      "times": np.arange(len(z["feats"])) / SIM_FPS, "fps": SIM_FPS, "truth": tr["bounds"],
                      "segments": tr["segments"], "video": OUT / f"{name}.mp4"})
    real = {}
    with open(HERE / "annotations" / "real_actions.csv") as fh:
        for row in csv.DictReader(fh):
            real.setdefault(row["video"], []).append(int(row["frame"]))
    for name in (REAL_TUNING if split == "tuning" else REAL_TEST):
        path = OUT / f"real_{name}.npz"
        if not path.is_file():
            continue
        z = np.load(path)
        times = z["times"]
        fps = (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 and times[-1] > times[0] else 25.0
        clips.append({"name": name, "kind": "real", "feats": z["feats"], "thumbs": z["thumbs"], "times": times, "fps": fps,
                      "truth": sorted(real.get(name, [])), "segments": None, "video": RAW / name})
    return clips


# ---------------------------------------------------------------- error streams

def persistence_errors(feats):
    f = torch.from_numpy(feats.astype(np.float32))
    loc = (f[1:] - f[:-1]).pow(2).mean(dim=1)
    return [None] + [(float(m.mean()), m) for m in loc]


def pixel_errors(thumbs):
    import cv2

    th = thumbs.astype(np.float32) / 255.0
    out = [None]
    for t in range(1, len(th)):
        m = torch.from_numpy(cv2.resize((th[t] - th[t - 1]) ** 2, (7, 7), interpolation=cv2.INTER_AREA))
        out.append((float(m.mean()), m))
    return out


def error_stream(perceiver: Perceiver, clip: dict, variant: str) -> list:
    """Per frame: None (first frame) or (L_E, per-location error map), as OnlinePredictor.observe returns.

    Cached in the clip: detector settings do not change it, so sweeps reuse one pass.
    """
    key = f"_stream_{variant}"
    if key not in clip:
        if variant == "ease":
            feats = torch.from_numpy(clip["feats"].astype(np.float32))
            online = perceiver.online_predictor()
            clip[key] = [online.observe(feats[t:t + 1]) for t in range(len(feats))]
        elif variant == "persistence":
            clip[key] = persistence_errors(clip["feats"])
        elif variant == "pixel":
            clip[key] = pixel_errors(clip["thumbs"])
        else:
            raise ValueError(variant)
    return clip[key]


def colour_thumbnails(clip: dict) -> np.ndarray | None:
    """The clip's frames as the pipeline's colour thumbnails (core.boundaries.colour_thumbnail), decoded from its
    video once and kept in the clip; None when its video is not at hand or decodes to another number of frames."""
    if "colour" not in clip:
        from ease_cli.core.boundaries import colour_thumbnail
        from ease_cli.io.video import VideoSource

        video = clip.get("video")
        thumbs = [colour_thumbnail(f.image) for f in VideoSource(str(video))] if video and Path(video).is_file() else []
        clip["colour"] = np.stack(thumbs) if len(thumbs) == len(clip["feats"]) else None
        if video and clip["colour"] is None:
            print(f"  {clip['name']}: no colour thumbnails ({len(thumbs)} frames decoded for {len(clip['feats'])})", file=sys.stderr)
    return clip["colour"]


def run_variant(perceiver: Perceiver, clip: dict, variant: str) -> dict:
    """Boundaries per level ({level: [frames]}) from one pass of the pipeline (core.pipeline.run_observed)."""
    results = error_stream(perceiver, clip, variant)
    feats = clip["feats"]  # the pipeline reads the feature maps in the glitch filter and the kind rule's picture test
    colour = colour_thumbnails(clip)  # and, at full rate, the frames' colour thumbnails in the picture test
    frames = (SimpleNamespace(index=t, time=float(clip["times"][t]), image=None if colour is None else colour[t])
              for t in range(len(results)))
    triples = ((f, torch.from_numpy(feats[f.index].astype(np.float32)), r) for f, r in zip(frames, results))
    found = {lv: [] for lv in LEVELS}
    for seg in perceiver.run_observed(triples, clip["name"], clip["fps"]):
        marks = ([(seg.start_frame, seg.level)] if seg.level else []) + [(b["frame"], b["level"]) for b in seg.inner]
        for frame, level in marks:
            for lv in LEVELS[LEVELS.index(level):]:
                found[lv].append(frame)
    return {lv: sorted(v) for lv, v in found.items()}


# ---------------------------------------------------------------- readings of Eq. 4

def nms_peaks(score: np.ndarray, threshold: float, gap: int) -> list[int]:
    """Positions of scores >= threshold, strongest first, none within ``gap`` of a stronger one."""
    taken: list[int] = []
    for t in np.argsort(-score, kind="stable"):
        if score[t] < threshold:
            break
        if all(abs(int(t) - u) > gap for u in taken):
            taken.append(int(t))
    return sorted(taken)


def eq4_signal(perceiver: Perceiver, clip: dict, reading: str, window: int = 6) -> np.ndarray:
    """Per-frame score of one reading of Eq. 4 on the ease error stream.

    * ``literal``: H_t / log N over the last N frames (the paper: boundaries at peaks of H_t);
    * ``locations``: H over the 49 locations of one frame's error map / log 49 (i indexes locations).
    """
    from ease_cli.core.boundaries import spatial_spread, window_entropy

    stream = error_stream(perceiver, clip, "ease")
    if reading == "locations":
        return np.array([spatial_spread(r[1].numpy()) if r is not None else 0.0 for r in stream])
    errs = np.array([r[0] if r is not None else np.nan for r in stream])
    out = np.zeros(len(errs))
    for t in range(window, len(errs)):
        w = errs[t - window + 1:t + 1]
        if np.isfinite(w).all():
            out[t] = window_entropy(w) / np.log(window)
    return out


EQ4_THRESHOLDS = (0.9, 0.95, 0.98, 0.99, 0.995)


def eq4_rows(clips, perceiver, thresholds: dict | None = None) -> tuple[dict, dict]:
    """Rows for the two other readings of Eq. 4; thresholds chosen here when none are given (tuning)."""
    rows, chosen = {}, {}
    for reading in ("literal", "locations"):
        sig = {c["name"]: eq4_signal(perceiver, c, reading) for c in clips}

        def run(th, sig=sig):
            return score(clips, {c["name"]: nms_peaks(sig[c["name"]], th, max(1, int(round(perceiver.cfg.action_gap * c["fps"]))))
                                 for c in clips})

        th = thresholds[reading] if thresholds else max(EQ4_THRESHOLDS, key=lambda t: run(t)["strict_f1"] + run(t)["relaxed_f1"])
        chosen[reading] = th
        rows[f"Eq. 4 {reading}: peaks of H (threshold {th})"] = run(th)
    return rows, chosen


def scenedetect_bounds(path: Path) -> list[int]:
    from scenedetect import ContentDetector, detect

    scenes = detect(str(path), ContentDetector())
    return [s[0].get_frames() for s in scenes[1:]]


# ---------------------------------------------------------------- scoring

def f1(pairs, tolerances) -> float:
    """Micro F1 over clips, averaged over the tolerances (as `ease score`); pairs of (pred s, true s)."""
    out = []
    for tol in tolerances:
        m = p = t = 0
        for pred, truth in pairs:
            m += match_count(pred, truth, tol)
            p += len(pred)
            t += len(truth)
        P, R = (m / p if p else 0.0), (m / t if t else 0.0)
        out.append(2 * P * R / (P + R) if P + R else 0.0)
    return float(np.mean(out))


def score(clips, preds: dict) -> dict:
    def secs(c, frames):
        return [float(c["times"][min(f, len(c["times"]) - 1)]) for f in frames]

    pairs = [(secs(c, preds[c["name"]]), secs(c, c["truth"])) for c in clips]
    seg = {k: [] for k in ("mof", "iou", "mof_label", "iou_label")}
    for c in clips:
        if c["segments"] is None:
            continue
        b = [0] + sorted(preds[c["name"]]) + [len(c["times"])]
        pred = [SimpleNamespace(start=b[i], end=b[i + 1] - 1, label=i) for i in range(len(b) - 1) if b[i + 1] > b[i]]
        truth = [SimpleNamespace(start=s, end=e, label=lab) for s, e, lab in c["segments"]]
        r = segment_scores(pred, truth)
        for k in seg:
            seg[k].append(r[k])
    out = {"strict_f1": round(f1(pairs, STRICT), 3), "relaxed_f1": round(f1(pairs, RELAXED), 3)}
    out.update({k: round(float(np.mean(v)), 3) if v else None for k, v in seg.items()})
    out.update(predicted=sum(len(preds[c["name"]]) for c in clips), true=sum(len(c["truth"]) for c in clips))
    return out


def every_k(clips, k):
    return {c["name"]: list(range(k, len(c["times"]), k)) for c in clips}


KS = (5, 8, 10, 12, 15, 20, 25, 30, 40, 50, 60, 75, 100, 125)


def best_k(clips, key) -> int:
    return max(KS, key=lambda k: key(score(clips, every_k(clips, k))))


def evaluate(clips, perceiver, tuned_k: dict | None = None, scenedetect=True, eq4: dict | None = None) -> tuple[dict, dict]:
    rows = {}
    for variant in ("ease", "persistence", "pixel"):
        runs = {c["name"]: run_variant(perceiver, c, variant) for c in clips}
        for lv in LEVELS:
            rows[f"{variant} {lv}"] = score(clips, {n: r[lv] for n, r in runs.items()})
    for tol in ("strict_f1", "relaxed_f1"):
        k_here = best_k(clips, lambda r, tol=tol: r[tol])
        rows[f"every k, best k here for {tol[:-3]} (k={k_here})"] = score(clips, every_k(clips, k_here))
        if tuned_k:
            rows[f"every k, k from tuning for {tol[:-3]} (k={tuned_k[tol]})"] = score(clips, every_k(clips, tuned_k[tol]))
    for seg in ("mof", "iou", "mof_label"):  # the segment scores' own best k (clips with labelled truth only)
        if any(c["segments"] for c in clips):
            k_here = best_k(clips, lambda r, seg=seg: r[seg])
            rows[f"every k, best k here for {seg.replace('_', ' by ')} (k={k_here})"] = score(clips, every_k(clips, k_here))
    # what the segment scores give the truth's own boundaries: the ceiling of each reading
    rows["the true boundaries (ceiling of each score)"] = score(clips, {c["name"]: c["truth"] for c in clips})
    if scenedetect:
        try:
            rows["PySceneDetect detect-content"] = score(clips, {c["name"]: scenedetect_bounds(c["video"]) for c in clips})
        except ImportError:
            print("PySceneDetect not installed: skipped (see docs/benchmarks.md)", file=sys.stderr)
    more, chosen = eq4_rows(clips, perceiver, eq4)
    rows.update(more)
    return rows, chosen


def print_table(title, rows):
    print(f"\n{title}")
    print("(MoF / IoU: predicted segments matched to true segments; 'by label': to true labels, ease_cli.metrics.segment_scores)")
    print(f"{'variant':58s} {'strict F1':>9s} {'relaxed F1':>10s} {'MoF':>6s} {'IoU':>6s} {'MoF by label':>12s} {'IoU by label':>12s} "
          f"{'pred':>5s} {'true':>5s}")
    for name, r in rows.items():
        fmt = lambda x: f"{x:.3f}" if x is not None else "-"  # noqa: E731
        print(f"{name:58s} {fmt(r['strict_f1']):>9s} {fmt(r['relaxed_f1']):>10s} {fmt(r['mof']):>6s} {fmt(r['iou']):>6s} "
              f"{fmt(r['mof_label']):>12s} {fmt(r['iou_label']):>12s} {r['predicted']:5d} {r['true']:5d}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--split", choices=["tuning", "test", "both"], default="both")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--no-scenedetect", action="store_true")
    ap.add_argument("--predictor", default=None, help="initial predictor of the ease variant [the shipped one]")
    args = ap.parse_args()
    print(f"CPU: {cpu()}")
    perceiver = Perceiver(PerceptionConfig(predictor=args.predictor), encoder=object())  # features are cached: no encoder
    out = {}
    tuned, eq4 = {}, {}
    for split in (("tuning", "test") if args.split == "both" else (args.split,)):
        for kind in ("sim", "real"):
            clips = [c for c in load_clips(split) if c["kind"] == kind]
            if not clips:
                continue
            if split == "tuning":
                tuned[kind] = {tol: best_k(clips, lambda r, tol=tol: r[tol]) for tol in ("strict_f1", "relaxed_f1")}
            rows, chosen = evaluate(clips, perceiver, tuned.get(kind) if split == "test" else None, not args.no_scenedetect,
                                    eq4.get(kind) if split == "test" else None)
            if split == "tuning":
                eq4[kind] = chosen
            title = f"{kind} / {split}: {len(clips)} clips ({', '.join(c['name'] for c in clips) if kind == 'real' else 'seeds of this split'})"
            print_table(title, rows)
            out[f"{kind}/{split}"] = rows
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
