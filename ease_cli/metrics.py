"""What `ease score` computes: boundary precision/recall/F1 and segment MoF/IoU.

Boundary matching is a maximum one-to-one matching within an inclusive tolerance
window |pred - true| <= w.  On a line with one common window the greedy rule "take the
truths in order and give each the earliest still-free prediction inside its window" is
optimal (intervals of equal width sorted by their right end); the tests check it
against scipy's general bipartite matching.  Nearest-first greedy matching is not.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

# The paper's windows (Section III) were given in frames at 30 fps.
STRICT = [k / 30 for k in range(2, 16)]  # 0.067 s .. 0.5 s
RELAXED = [k / 30 for k in range(15, 46)]  # 0.5 s .. 1.5 s
GEBD = [round(0.05 * k, 2) for k in range(1, 11)]  # Kinetics-GEBD: 0.05 .. 0.5 of the video length


def match_count(pred, truth, tol: float) -> int:
    """Size of a maximum matching of pred to truth with |p - t| <= tol."""
    p = sorted(pred)
    j = 0
    n = 0
    for t in sorted(truth):
        while j < len(p) and p[j] < t - tol - 1e-9:
            j += 1
        if j < len(p) and p[j] <= t + tol + 1e-9:
            n += 1
            j += 1
    return n


@dataclass
class Counts:
    matched: int = 0
    predicted: int = 0
    true: int = 0

    def __add__(self, o):
        return Counts(self.matched + o.matched, self.predicted + o.predicted, self.true + o.true)

    @property
    def precision(self) -> float:
        # No predictions and no truth: nothing was missed and nothing is wrong.
        return self.matched / self.predicted if self.predicted else (1.0 if self.true == 0 else 0.0)

    @property
    def recall(self) -> float:
        return self.matched / self.true if self.true else (1.0 if self.predicted == 0 else 0.0)

    @property
    def f1(self) -> float:
        p, r = self.precision, self.recall
        return 2 * p * r / (p + r) if p + r else 0.0


def boundary_counts(pred, truth, tol: float) -> Counts:
    return Counts(match_count(pred, truth, tol), len(pred), len(truth))


def prf(c: Counts) -> dict:
    return {"precision": c.precision, "recall": c.recall, "f1": c.f1}


def parse_tolerance(text: str) -> tuple[float, str]:
    """'5f' -> (5, 'frame'); '0.5s' -> (0.5, 'time'); a bare number is frames."""
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*(f|frames?|s|sec|seconds?)?\s*", text or "")
    if not m:
        raise ValueError(f"bad tolerance {text!r}: use frames like 5f or seconds like 0.5s")
    value = float(m.group(1))
    unit = "time" if (m.group(2) or "f").startswith("s") else "frame"
    return value, unit


# ---------------------------------------------------------------- segments

def segment_scores(pred_segments, true_segments) -> dict:
    """MoF and IoU of predicted segments against true ones, with one-to-one Hungarian matching.

    Both lists hold objects with ``start``, ``end`` (inclusive frames) and ``label``.
    Predicted segments carry no classes (each is its own), so they are matched to the true
    segments themselves: ``mof`` is the share of true-segment frames covered by the
    predicted segment matched to their segment, ``iou`` the mean over true segments of
    |segment ∩ matched| / |segment ∪ matched|.  Perfect boundaries score 1 on both.

    ``mof_label`` / ``iou_label`` match predicted segments to true *labels* instead (all
    "walk" frames one class), the reading of clustering methods whose segments share
    classes.  For boundaries alone it caps below 1 whenever a label recurs -- one predicted
    segment can take "walk", the other walks count as wrong: on the simulator's action clips
    the perfect boundaries score 0.65 on average, and one segment for the whole clip 0.50
    (docs/benchmarks.md).
    """
    by_segment = _matched_scores(pred_segments, true_segments, list(range(len(true_segments))))
    by_label = _matched_scores(pred_segments, true_segments, [s.label for s in true_segments])
    return {**by_segment, "mof_label": by_label["mof"], "iou_label": by_label["iou"]}


def _matched_scores(pred_segments, true_segments, classes) -> dict:
    """MoF / IoU with predicted segments matched one-to-one to the true ``classes`` (one per true segment)."""
    from scipy.optimize import linear_sum_assignment

    labels = sorted(set(classes), key=str)
    if not labels:
        return {"mof": float("nan"), "iou": float("nan"), "frames": 0}
    lab_index = {name: i for i, name in enumerate(labels)}
    n_frames = int(max(max(s.end for s in true_segments), max((s.end for s in pred_segments), default=0))) + 1
    truth = np.full(n_frames, -1)
    for s, cls in zip(true_segments, classes):
        truth[int(s.start):int(s.end) + 1] = lab_index[cls]
    pred = np.full(n_frames, -1)
    for k, s in enumerate(pred_segments):
        pred[int(s.start):int(s.end) + 1] = k
    n_pred = len(pred_segments)
    overlap = np.zeros((n_pred, len(labels)))
    valid = (truth >= 0) & (pred >= 0)
    np.add.at(overlap, (pred[valid], truth[valid]), 1)
    rows, cols = linear_sum_assignment(-overlap) if n_pred else (np.array([], int), np.array([], int))
    matched = {c: r for r, c in zip(rows, cols)}
    total = int((truth >= 0).sum())
    correct = sum(overlap[r, c] for r, c in zip(rows, cols))
    ious = []
    for c in range(len(labels)):
        lab_n = int((truth == c).sum())
        if c in matched:
            r = matched[c]
            inter = overlap[r, c]
            union = lab_n + int((pred == r).sum()) - inter
            ious.append(inter / union if union else 0.0)
        else:
            ious.append(0.0)
    return {"mof": correct / total if total else float("nan"), "iou": float(np.mean(ious)), "frames": total}


def _in_frames(ev, fps, video: str, warn, clock=()) -> list:
    """``ev.segments`` in frames (inclusive ends); segments given in seconds need the frame rate, or the (frame,
    time) pairs of the run scored (``clock``)."""
    if getattr(ev, "unit", "frame") == "frame":
        return ev.segments
    from .io.annotations import SegmentLabel, clock_frames

    clock = clock or ev.clock
    if not fps and len(clock) < 2:
        warn(f"{video}: segments in seconds and no frame rate known: no MoF / IoU (pass --fps)")
        return []
    starts = clock_frames(clock, [s.start for s in ev.segments], fps)
    ends = clock_frames(clock, [s.end for s in ev.segments], fps)
    return [SegmentLabel(a, max(a, b), s.label) for a, b, s in zip(starts, ends, ev.segments)]


# ---------------------------------------------------------------- whole evaluation

class ScoreError(ValueError):
    pass


def run_clock(pred, truth) -> list:
    """The (frame, time) pairs frames and times of one video convert by: the run's own (an `ease segment` table or
    JSON) where it has two or more, else the truth's."""
    return pred.clock if len(pred.clock) >= 2 else truth.clock


def positions(ev, unit: str, fps: float | None, clock=None) -> list[float]:
    """Boundary positions of one VideoEvents in frames or seconds.  Frames and times convert through ``clock`` (the
    (frame, time) pairs of the run scored, so that truth in frames meets a run's times as its frames came, gaps and
    all), else ``ev``'s own, else at ``fps``."""
    from .io.annotations import clock_frames, clock_seconds

    clock = clock or ev.clock
    if unit == "frame":
        if ev.frames or not ev.times:
            return list(ev.frames)
        if not fps and len(clock) < 2:
            raise ScoreError(f"{ev.video or 'video'}: truth is in seconds, tolerance in frames: pass --fps")
        return clock_frames(clock, ev.times, fps)
    if ev.times or not ev.frames:
        return list(ev.times)
    if not fps and len(clock) < 2:
        raise ScoreError(f"{ev.video or 'video'}: boundaries are frame numbers, tolerance in seconds: pass --fps")
    return clock_seconds(clock, ev.frames, fps)


@dataclass
class WindowSet:
    name: str
    tolerances: list[float]
    unit: str  # frame | time | relative


def _mean(xs):
    xs = list(xs)
    return float(np.mean(xs)) if xs else float("nan")


def evaluate(preds: dict, truths: dict, windows: list[WindowSet], missing: str = "zero", fps: float | None = None, warn=None):
    """Score predictions against truth.

    preds: {video: VideoEvents}; truths: {video: {annotator: VideoEvents}}.
    Returns a dict with one block per window set (micro, macro, annotator_mean) and per-video rows.
    """
    warn = warn or (lambda m: None)
    videos = sorted(set(preds) | set(truths))
    rows = []
    per_set_counts = {w.name: [] for w in windows}  # list per video of list per tolerance of Counts (best annotator)
    per_set_videos = {w.name: [] for w in windows}
    per_set_annmean = {w.name: [] for w in windows}
    from .io.annotations import VideoEvents

    for v in videos:
        if v not in truths:
            warn(f"{v}: in predictions but not in the truth ({'scored against no boundaries' if missing == 'zero' else 'skipped'})")
            if missing == "skip":
                continue
            anns = {"": VideoEvents(v)}
        else:
            anns = truths[v]
        if v not in preds:
            warn(f"{v}: in the truth but not in predictions ({'scored as nothing found' if missing == 'zero' else 'skipped'})")
            if missing == "skip":
                continue
            pred = VideoEvents(v)
        else:
            pred = preds[v]
        vfps = pred.fps or fps or next((a.fps for a in anns.values() if a.fps), None)
        row = {"video": v, "predicted": len(pred.frames or pred.times)}
        for w in windows:
            best = None
            ann_f1s = []
            for ann, truth in anns.items():
                if w.unit == "relative":
                    length = pred.length_frames or truth.length_frames
                    if not length:
                        raise ScoreError(f"{v}: relative tolerances need the video length (score `ease segment` output)")
                    tols = [r * length for r in w.tolerances]
                    unit = "frame"
                else:
                    tols, unit = w.tolerances, w.unit
                clock = run_clock(pred, truth)
                try:
                    p, t = positions(pred, unit, vfps, clock), positions(truth, unit, vfps, clock)
                except ScoreError:
                    # Frames only and no frame rate anywhere: the paper's windows were
                    # frame counts at 30 fps, so that is the honest fallback.
                    warn(f"{v}: no frame rate known; using the paper's 30 fps windows (pass --fps to set it)")
                    vfps = 30.0
                    p, t = positions(pred, unit, vfps, clock), positions(truth, unit, vfps, clock)
                counts = [boundary_counts(p, t, tol) for tol in tols]
                f1 = _mean(c.f1 for c in counts)
                ann_f1s.append(f1)
                if best is None or f1 > best[0]:
                    best = (f1, ann, counts)
            f1, ann, counts = best
            per_set_counts[w.name].append(counts)
            per_set_videos[w.name].append(counts)
            per_set_annmean[w.name].append(_mean(ann_f1s))
            row[f"{w.name}_precision"] = _mean(c.precision for c in counts)
            row[f"{w.name}_recall"] = _mean(c.recall for c in counts)
            row[f"{w.name}_f1"] = f1
            row["true"] = counts[0].true
            if len(anns) > 1:
                row[f"{w.name}_annotator"] = ann
                row[f"{w.name}_f1_annotator_mean"] = _mean(ann_f1s)
        # segments matched to segments need no labels; truth in seconds is put in frames, as the predictions are
        segs = [_in_frames(a, vfps, v, warn, run_clock(pred, a)) for a in anns.values() if a.segments]
        segs = [a for a in segs if a]
        if segs and pred.segments:
            sc = max((segment_scores(_in_frames(pred, vfps, v, warn), a) for a in segs), key=lambda d: d["iou"])
            row["mof"], row["iou"], row["_seg_frames"] = sc["mof"], sc["iou"], sc.get("frames", 0)
            row["mof_label"], row["iou_label"] = sc["mof_label"], sc["iou_label"]
        rows.append(row)

    report = {}
    for w in windows:
        vids = per_set_counts[w.name]
        n_tol = len(w.tolerances)
        micro_per_tol = [sum((vc[i] for vc in vids), Counts()) for i in range(n_tol)] if vids else []
        block = {
            "tolerances": w.tolerances,
            "unit": {"frame": "frames", "time": "seconds", "relative": "fraction of video length"}[w.unit],
            "micro": {
                "precision": _mean(c.precision for c in micro_per_tol),
                "recall": _mean(c.recall for c in micro_per_tol),
                "f1": _mean(c.f1 for c in micro_per_tol),
            },
            "macro": {
                "precision": _mean(_mean(c.precision for c in vc) for vc in vids),
                "recall": _mean(_mean(c.recall for c in vc) for vc in vids),
                "f1": _mean(_mean(c.f1 for c in vc) for vc in vids),
            },
            "annotator_mean_f1": _mean(per_set_annmean[w.name]),
            "matched": sum(sum(c.matched for c in vc) for vc in vids) / max(1, n_tol),
        }
        report[w.name] = block
    seg_rows = [r for r in rows if "iou" in r]
    if seg_rows:
        frames = sum(r["_seg_frames"] for r in seg_rows)
        report["segments"] = {
            "mof": sum(r["mof"] * r["_seg_frames"] for r in seg_rows) / frames if frames else float("nan"),
            "iou": _mean(r["iou"] for r in seg_rows),
            "mof_label": sum(r["mof_label"] * r["_seg_frames"] for r in seg_rows) / frames if frames else float("nan"),
            "iou_label": _mean(r["iou_label"] for r in seg_rows),
            "videos": len(seg_rows),
        }
    for r in rows:
        r.pop("_seg_frames", None)
    report["videos"] = rows
    return report


def sweep(preds: dict, truths: dict, tolerances: list[float], unit: str, fps=None, missing="zero") -> list[dict]:
    """Micro P/R/F1 at each single tolerance."""
    out = []
    for tol in tolerances:
        rep = evaluate(preds, truths, [WindowSet("w", [tol], unit)], missing=missing, fps=fps)
        out.append({"tolerance": tol, **rep["w"]["micro"]})
    return out
