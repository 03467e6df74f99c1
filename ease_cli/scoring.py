"""`ease score`: read predictions and truth, evaluate, and present the report."""

from __future__ import annotations

import csv
import json
import logging
import math
from pathlib import Path

from .io.annotations import read_predictions, read_truth
from .io.inputs import VIDEO_EXTENSIONS
from .io.outputs import plural
from .metrics import GEBD, RELAXED, STRICT, ScoreError, WindowSet, evaluate, parse_tolerance, sweep


def _warn(msg: str) -> None:
    logging.getLogger("ease").warning(msg)  # the CLI shows it as "warning: ..." (none with -q)


def _has_extension(name: str) -> bool:  # "take.1" has none, "take.1.mp4" has one
    return Path(name).suffix.lower() in VIDEO_EXTENSIONS


def _stem(name: str) -> str:
    return Path(name).stem.lower() if _has_extension(name) else name.lower()


def same_video(name: str, known, others=()) -> str | None:
    """The one name in ``known`` that ``name`` means: itself; else the only one equal to it but
    for case; else the only one equal but for a video extension that one of the two lacks
    ("clip" and "clip.mp4", "take.1" and "take.1.mp4").  None when there is none or it is
    ambiguous -- also when another name of ``others`` would match it the same way."""
    if name in known:
        return name
    for key, missing_ext in ((str.lower, False), (_stem, True)):
        hits = [k for k in known if key(k) == key(name) and k not in others]
        rivals = [o for o in others if o != name and o not in known and key(o) == key(name)]
        if missing_ext:  # two names that both carry an extension (clip.mp4, clip.avi) are two videos
            hits = [k for k in hits if not (_has_extension(name) and _has_extension(k))]
        if len(hits) == 1 and not rivals:
            return hits[0]
    return None


def load(pred_path, gt_path, level=None):
    preds_raw = read_predictions(pred_path, level)
    truth_raw = read_truth(gt_path)
    preds = {v: ev for (v, _a), ev in preds_raw.items()}
    truths: dict = {}
    for (v, a), ev in truth_raw.items():
        truths.setdefault(v, {})[a] = ev
    # A truth file without a video column names no video: it belongs to the only predicted one.
    if set(truths) == {""}:
        if len(preds) != 1:
            raise ScoreError(f"{gt_path}: has no 'video' column but predictions cover {len(preds)} videos")
        only = next(iter(preds))
        truths = {only: truths[""]}
        for ev in truths[only].values():
            ev.video = only
    if set(preds) == {""} and len(truths) == 1:
        only = next(iter(truths))
        preds = {only: preds[""]}
        if only:  # said, since nothing checks that they are of one video (a summary.csv of another scores too)
            _warn(f"{pred_path}: the predictions name no video: scored as {only}, the only video of the truth")
    # A predicted name that the truth spells otherwise -- in another case (Clip.MP4), or without its
    # extension (clip for clip.mp4) -- is scored as the truth's name when that is unambiguous.
    for v in list(preds):
        name = same_video(v, truths, preds)
        if name is not None and name != v:
            if name.lower() != v.lower():
                _warn(f"{v}: scored against the truth's {name} (the same name without its extension)")
            preds[name] = preds.pop(v)
            preds[name].video = name
    if set(preds) == {""} and len(truths) > 1:  # a list of frames, say, or a summary.csv of before it named its video
        raise ScoreError(f"{pred_path}: the predictions name no video (no 'video' column), and the truth has {len(truths)}: "
                         "score against a truth file of that video alone, or add a video column")
    if preds and truths and not set(preds) & set(truths):
        def few(names):
            names = sorted(names)
            return ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")

        raise ScoreError(f"no video is in both files: predictions name {few(preds)}; the truth names {few(truths)}")
    return preds, truths


def warn_truth_past_end(preds: dict, truths: dict, fps: float | None = None,
                        told: str = "as the predictions say; or they stop short there, as an interrupted run's CSV does",
                        beyond: str = "the scores count what lies beyond as missed") -> None:
    """One warning per video whose truth lies past the video's end, where the predictions tell
    that end (an `ease segment` table or JSON: its last segment's end_frame / end_time): such
    boundaries can never be found and such frames never covered, so they only lower the scores
    -- truth for another, longer video, or in other units.

    ``told``: who tells the video's end; ``beyond``: what becomes of the truth past it (`ease
    segment --plot --gt` warns with this too: the video's end as decoded, and what the plot draws)."""
    for v, pred in preds.items():
        if v not in truths or not (pred.length_frames or pred.length_time):
            continue
        rate = pred.fps or fps
        last_frame = pred.length_frames - 1 if pred.length_frames else None
        duration = pred.length_time or (pred.length_frames / rate if pred.length_frames and rate else None)
        frames = [x for a in truths[v].values() for x in a.frames + [s.end for s in a.segments if a.unit == "frame"]]
        times = [x for a in truths[v].values() for x in a.times + [s.end for s in a.segments if a.unit == "time"]]
        slack = 0.5 / rate if rate else 1e-6  # times rounded to the millisecond, a segment's end one frame on
        past_frames = last_frame is not None and frames and max(frames) > last_frame
        past_times = duration is not None and times and max(times) > duration + slack
        if pred.partial and (past_frames or past_times):
            end = f"frame {last_frame:g}" if last_frame is not None else f"{duration:.3f} s"
            _warn(f"{v}: the predictions are of an interrupted run (partial: to {end}); the truth goes on past it, "
                  "and what lies beyond counts as missed")
        elif past_frames:
            _warn(f"{v}: the truth goes past the video's end: its last frame is {max(frames):g}, the video ends at frame "
                  f"{last_frame:g} ({told}); {beyond}")
        elif past_times:
            _warn(f"{v}: the truth goes past the video's end: its last time is {max(times):g} s, the video ends at "
                  f"{duration:.3f} s ({told}); {beyond}")


def windows_for(tolerance, gebd):
    ws = [WindowSet("strict", STRICT, "time"), WindowSet("relaxed", RELAXED, "time")]
    if tolerance is not None:  # an empty --tolerance "" is refused by parse_tolerance, not taken as none
        try:
            value, unit = parse_tolerance(tolerance)
        except ValueError as e:
            raise ScoreError(str(e)) from None
        ws.append(WindowSet("tolerance", [value], unit))
    if gebd:
        ws.append(WindowSet("gebd", GEBD, "relative"))
    return ws


def _fmt(x):
    return "" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.3f}"


def run_score(pred, gt, tolerance, gebd, do_sweep, sweep_plot, missing, fps, as_json, csv_out, level=None, json_out=None):
    from .io.outputs import check_plot_file, check_writable_file

    for path in (csv_out, json_out):  # fail before scoring, not after
        if path:
            check_writable_file(path)
    if sweep_plot:
        check_plot_file(sweep_plot)
    preds, truths = load(pred, gt, level)
    warn_truth_past_end(preds, truths, fps)
    windows = windows_for(tolerance, gebd)
    report = evaluate(preds, truths, windows, missing=missing, fps=fps, warn=_warn)
    sweep_rows = None
    if do_sweep or sweep_plot:
        tols = sorted(set(STRICT + RELAXED))
        sweep_rows = sweep(preds, truths, tols, "time", fps=fps, missing=missing)
        report["sweep"] = sweep_rows
        if sweep_plot:
            plot_sweep(sweep_rows, sweep_plot)
    if csv_out:
        rows = [_clean(r) for r in report["videos"]]
        # a stable order: the video, its counts, then each window set as asked (f1, precision, recall), then the rest
        lead = ["video", "true", "predicted"] + [f"{w.name}_{m}" for w in windows for m in ("f1", "precision", "recall")]
        present = {k for r in rows for k in r}
        cols = [c for c in lead if c in present] + sorted(present - set(lead))
        with open(csv_out, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=cols)
            w.writeheader()
            for r in rows:
                w.writerow(r)
    if json_out:
        with open(json_out, "w") as fh:
            json.dump(_clean(report), fh, indent=2)
    if as_json:
        print(json.dumps(_clean(report), indent=2))
        return report
    from .cli.common import quiet

    if not quiet():
        print_report(report, windows, sweep_rows if do_sweep else None)
    return report


def _clean(x):
    """NaN to null, floats to 6 decimals (no 0.9000000000000001), recursively."""
    if isinstance(x, float):
        return None if math.isnan(x) else round(x, 6)
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_clean(v) for v in x]
    return x


def print_report(report, windows, sweep_rows):
    from rich.console import Console
    from rich.table import Table

    c = Console()
    t = Table(title="boundary detection")
    for col in ("window", "tolerances", "aggregate", "precision", "recall", "F1"):
        t.add_column(col, justify="right" if col not in ("window", "aggregate") else "left")
    for w in windows:
        b = report[w.name]
        rng = f"{min(w.tolerances):.3g}-{max(w.tolerances):.3g} {b['unit']}" if len(w.tolerances) > 1 else f"{w.tolerances[0]:g} {b['unit']}"
        for agg in ("micro", "macro"):
            m = b[agg]
            t.add_row(w.name if agg == "micro" else "", rng if agg == "micro" else "", agg, _fmt(m["precision"]), _fmt(m["recall"]), _fmt(m["f1"]))
        if any(f"{w.name}_annotator" in r for r in report["videos"]):  # the rows above take each video's best annotator
            t.add_row("", "", "annotator mean", "", "", _fmt(b["annotator_mean_f1"]))
    c.print(t)
    if any(any(k.endswith("_annotator") for k in r) for r in report["videos"]):
        c.print("several annotators: micro and macro score each video against its best-matching one; "
                "'annotator mean' averages over all of them")
    if "segments" in report:
        s = report["segments"]
        c.print(f"segments: MoF {_fmt(s['mof'])} (of all frames), IoU {_fmt(s['iou'])} (mean of the videos') over "
                f"{plural(s['videos'], 'video')} "
                f"(matched to true segments; to true labels: MoF {_fmt(s['mof_label'])}, IoU {_fmt(s['iou_label'])})")
    if len(report["videos"]) > 1:
        v = Table(title="per video")
        v.add_column("video")
        for col in ("true", "predicted", "strict F1", "relaxed F1"):
            v.add_column(col, justify="right")
        for r in report["videos"]:
            v.add_row(r["video"], str(r.get("true", "")), str(r["predicted"]), _fmt(r.get("strict_f1")), _fmt(r.get("relaxed_f1")))
        c.print(v)
    if sweep_rows:
        s = Table(title="F1 against tolerance (micro)")
        for col in ("tolerance (s)", "precision", "recall", "F1"):
            s.add_column(col, justify="right")
        for r in sweep_rows:
            s.add_row(f"{r['tolerance']:.3f}", _fmt(r["precision"]), _fmt(r["recall"]), _fmt(r["f1"]))
        c.print(s)


def plot_sweep(rows, path):
    from .io.outputs import pyplot, save_figure

    plt = pyplot()

    fig, ax = plt.subplots(figsize=(7, 3.5), constrained_layout=True)
    x = [r["tolerance"] for r in rows]
    for k in ("precision", "recall", "f1"):
        ax.plot(x, [r[k] for r in rows], label=k)
    ax.axvspan(min(STRICT), max(STRICT), color="#eee", zorder=0, label="strict windows")
    ax.set_xlabel("tolerance (s)")
    ax.set_ylim(0, 1.02)
    ax.legend()
    save_figure(fig, path)
