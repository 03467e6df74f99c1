"""Boundary F1 of `ease segment` on real footage, beside PySceneDetect's detect-content.

    python benchmarks/fetch.py && python benchmarks/dataset.py
    python benchmarks/quality.py [--quick]

1. Encode every benchmark video once with the default encoder (features cached in memory).
2. Run the online predictor over them (shipped predictor + online adaptation, and the
   ablations: no adaptation; an untrained persistence start) to get L_E per frame.
3. Sweep the detector (mode, N, threshold) over the same errors and score each setting
   with ease's own metrics (strict and relaxed F1, micro over videos) on the two sets:
   real and joined cuts, and within-shot freeze/resume events.
4. Run the chosen defaults end to end through the pipeline and PySceneDetect on the
   same files.
5. Beside them, in the same run and through the same pipeline code as `ease segment`
   (every level): the baselines of the action benchmark -- the persistence predictor
   f_hat_{t+1} = f_t that never learns, 32x32 grey thumbnail differences fed to the same
   detector, and a boundary every k frames (the best k on each set, an upper bound; and
   k chosen on the tuning videos, reported on the test videos).
Results are printed and written to benchmarks/out/quality.json.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import dataset
from actions import KS, run_variant
from event_clips import thumbnail

from ease_cli.core.boundaries import DEFAULTS, LEVELS, colour_thumbnail, make_detector, replay
from ease_cli.core.pipeline import Perceiver, PerceptionConfig
from ease_cli.io.annotations import read_events_csv
from ease_cli.io.video import VideoSource
from ease_cli.metrics import RELAXED, STRICT, WindowSet, evaluate

WINDOWS = [WindowSet("strict", STRICT, "time"), WindowSet("relaxed", RELAXED, "time")]
# A fixed split by video, for choosing constants on some videos and reporting on others.
# Megamind.avi and Megamind_bugy.avi share their cuts, so they stay on the same side.
TUNING = {"Megamind.avi", "Megamind_bugy.avi", "joined_0.mp4", "joined_1.mp4", "freeze_0.mp4", "freeze_1.mp4"}
TEST = {"bikes.mp4", "joined_2.mp4", "joined_3.mp4", "freeze_2.mp4", "freeze_3.mp4", "freeze_4.mp4"}


class Lite:
    """A decoded frame without its pixels (the features are cached instead), but for the colour thumbnail
    the pipeline's picture test reads at full rate (core.boundaries.colour_thumbnail: resizing it again gives it back)."""

    def __init__(self, index, time, image=None):
        self.index, self.time = index, time
        self.image = colour_thumbnail(image)


def cpu_info() -> str:
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
        model = next(x.split(":", 1)[1].strip() for x in lines if x.startswith("model name"))
        flags = next(x.split(":", 1)[1].split() for x in lines if x.startswith("flags"))
        keep = [f for f in flags if f.startswith(("avx512f", "avx512_bf16", "amx", "avx2"))]
        return f"{model}; flags: {' '.join(sorted(keep))}"
    except Exception:
        return platform.processor() or "unknown CPU"


THUMBS = {}  # video -> 32x32 grey thumbnails of every frame (the pixel-differencing baseline)


def encode_all(perceiver: Perceiver, paths):
    cache = {}
    for p in paths:
        src = VideoSource(str(p))
        thumbs = THUMBS[p.name] = []

        def frames(src=src, thumbs=thumbs):
            for f in src:
                thumbs.append(thumbnail(f.image))
                yield f
        pairs = [(Lite(f.index, f.time, f.image), feat) for f, feat in perceiver.encode(frames())]
        cache[p.name] = (pairs, src.fps, src.total_frames)
        print(f"  encoded {p.name}: {len(pairs)} frames", file=sys.stderr)
    return cache


def by_split(preds: dict, names, truth_csv: Path, fps_of) -> dict:
    """Scores of the tuning and of the test videos among names, against truth_csv."""
    return {part: score({n: preds[n] for n in names if n in videos}, truth_csv, fps_of)
            for part, videos in (("tuning", TUNING), ("test", TEST))}


def baselines(cache, sets, gts, fps_of, gts_all) -> dict:
    """ease's stream beside the three baselines of the action benchmark, every level, in the same run.

    ease, persistence and pixel go through the same pipeline code as `ease segment`
    (actions.run_variant: core.pipeline.run_observed); only the error stream differs.
    """
    per = Perceiver(PerceptionConfig(), encoder=object())
    clips = {n: {"name": n, "feats": np.stack([feat.float().numpy() for _, feat in pairs]), "thumbs": np.stack(THUMBS[n]),
                 "times": np.array([f.time for f, _ in pairs]), "fps": fps} for n, (pairs, fps, _) in cache.items()}
    out = {"streams": {}, "every_k": {}, "split": {}, "medium_boundaries": {}, "inside_frozen": {}, "streams_all": {}, "every_k_all": {}}
    spans = {}  # freeze video -> [(first frozen frame, first moving frame after it)]
    for (v, _a), ev in read_events_csv(gts["within"]).items():
        b = sorted(int(f) for f in ev.frames)
        spans[v] = list(zip(b[::2], b[1::2]))
    for variant in ("ease", "persistence", "pixel"):
        runs = {n: run_variant(per, c, variant) for n, c in clips.items()}
        out["streams"][variant] = {lv: {s: score({p.name: runs[p.name][lv] for p in sets[s]}, gts[s], fps_of) for s in sets}
                                   for lv in LEVELS}
        out["medium_boundaries"][variant] = {n: r["medium"] for n, r in runs.items()}
        # every level's boundaries strictly inside a frozen stretch (2 frames of slack, as benchmarks/frozen.py)
        out["inside_frozen"][variant] = {v: [f for f in runs[v]["fine"] for a, e in spans[v] if a + 2 < f < e - 2] for v in spans}
        out["split"][variant] = {lv: {s: score({p.name: runs[p.name][lv] for p in sets[s] if p.name in TEST}, gts[s], fps_of)
                                      ["strict"]["f1"] for s in sets} for lv in LEVELS}
        # against the truth with every event inside a shot annotated (dataset.py's *.all.gt.csv)
        out["streams_all"][variant] = {lv: {s: by_split({n: r[lv] for n, r in runs.items()}, [p.name for p in sets[s]], gts_all[s], fps_of)
                                            for s in sets} for lv in LEVELS}

    def every(names, k):
        return {n: list(range(k, len(clips[n]["times"]), k)) for n in names}

    for s in sets:
        names = [p.name for p in sets[s]]
        for w in ("strict", "relaxed"):
            f1 = {k: score(every(names, k), gts[s], fps_of)[w]["f1"] for k in KS}
            best = max(KS, key=f1.get)
            tuning = [n for n in names if n in TUNING]
            k_tuned = max(KS, key=lambda k: score(every(tuning, k), gts[s], fps_of)[w]["f1"])
            test = score(every([n for n in names if n in TEST], k_tuned), gts[s], fps_of)[w]["f1"]
            out["every_k"].setdefault(s, {})[w] = {"best_k": best, "f1": f1[best], "k_from_tuning": k_tuned, "test_f1": test}
            test_names = [n for n in names if n in TEST]
            k_all = max(KS, key=lambda k: score(every(tuning, k), gts_all[s], fps_of)[w]["f1"])
            k_best = max(KS, key=lambda k: score(every(test_names, k), gts_all[s], fps_of)[w]["f1"])
            out["every_k_all"].setdefault(s, {})[w] = {
                "k_from_tuning": k_all, "test_f1": score(every(test_names, k_all), gts_all[s], fps_of)[w]["f1"],
                "best_k_on_test": k_best, "best_test_f1": score(every(test_names, k_best), gts_all[s], fps_of)[w]["f1"]}
    return out


KINDS = {}  # video -> {start_frame: kind} of the last default run (see errors_for)
LEVELED = {}  # video -> [(frame, level)] of every boundary of the last default run, at any level


def errors_for(cfg: PerceptionConfig, encoder, cache, keep_kinds=False):
    per = Perceiver(cfg, encoder=encoder)
    out = {}
    for name, (pairs, fps, frames) in cache.items():
        sigs = []
        segs = list(per.run_encoded(pairs, name, fps, on_signal=sigs.append))
        if keep_kinds:
            KINDS[name] = {s.start_frame: s.kind for s in segs[1:]}
            LEVELED[name] = [(s.start_frame, s.level) for s in segs[1:]] + [(e["frame"], e["level"]) for s in segs for e in s.inner]
        pooled = np.stack([feat.float().mean(dim=(1, 2)).numpy() for _, feat in pairs])
        maps = [feat for _, feat in pairs]  # the glitch filter reads what lasted from the whole maps
        out[name] = (np.array([s.index for s in sigs]), np.array([s.error for s in sigs]), fps, frames, pooled, maps)
    return out


def boundaries_from(errors, mode, window, threshold, min_gap_s=0.3, transient=3):
    """Exactly what the pipeline does with a detector, replayed on cached errors."""
    preds = {}
    for name, (idx, err, fps, frames, pooled, maps) in errors.items():
        det = make_detector(mode, window, threshold, min_gap=max(1, int(round(min_gap_s * fps))))
        glitches = Perceiver(PerceptionConfig(transient=transient), encoder=object())._glitch_filter(fps)
        pos = replay(err, pooled, det, glitches, [m.float().numpy() for m in maps])
        preds[name] = [int(idx[p]) for p in pos]
    return preds


def score(preds: dict, truth_csv: Path, fps_of: dict):
    from ease_cli.io.annotations import VideoEvents

    truth = {}
    for (v, a), ev in read_events_csv(truth_csv).items():
        if v in preds:  # the videos scored are the ones predicted (a split scores part of a set)
            truth.setdefault(v, {})[a] = ev
    p = {}
    for v, frames in preds.items():
        ev = VideoEvents(v, frames=[float(f) for f in frames if f > 0], fps=fps_of[v])
        p[v] = ev
    for v in truth:
        for ev in truth[v].values():
            ev.fps = fps_of.get(v)
    rep = evaluate(p, truth, WINDOWS, missing="zero", fps=None)
    return {w: rep[w]["micro"] for w in ("strict", "relaxed")} | {"videos": rep["videos"]}


def pyscenedetect(paths):
    from scenedetect import ContentDetector, detect

    out = {}
    for p in paths:
        scenes = detect(str(p), ContentDetector(), show_progress=False)
        out[p.name] = [s[0].frame_num for s in scenes[1:]]
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="smaller sweep")
    args = ap.parse_args()
    sets = {"cuts": dataset.videos("cuts"), "within": dataset.videos("within")}
    gts = {"cuts": dataset.EDITED / "cuts.gt.csv", "within": dataset.EDITED / "within.gt.csv"}
    gts_all = {s_: dataset.EDITED / f"{s_}.all.gt.csv" for s_ in gts}  # + every event inside a shot
    missing = [p for ps in sets.values() for p in ps if not p.is_file()]
    if not all(g.is_file() for g in gts_all.values()):
        raise SystemExit("truth with the events inside shots missing: run benchmarks/dataset.py --truth-only")
    if missing or not all(g.is_file() for g in gts.values()):
        raise SystemExit("benchmark videos missing: run benchmarks/fetch.py and benchmarks/dataset.py first")
    t0 = time.time()
    print("CPU:", cpu_info())
    base = Perceiver(PerceptionConfig())
    all_paths = sets["cuts"] + sets["within"]
    cache = encode_all(base, all_paths)
    fps_of = {n: c[1] for n, c in cache.items()}
    variants = {
        "shipped predictor, online adaptation (default)": PerceptionConfig(),
        "shipped predictor, no adaptation": PerceptionConfig(adapt=False),
        "untrained (persistence) start, online adaptation": PerceptionConfig(predictor=str(HERE / "out" / "_persistence.pt")),
    }
    (HERE / "out").mkdir(exist_ok=True)
    from ease_cli.core.predictor import EventPredictor, save_predictor

    save_predictor(EventPredictor(), HERE / "out" / "_persistence.pt")
    errors = {name: errors_for(cfg, base.encoder, cache, keep_kinds=name.endswith("(default)")) for name, cfg in variants.items()}
    default_errors = errors["shipped predictor, online adaptation (default)"]

    grid = {
        "entropy": {"window": [4, 6, 8, 12, 16], "threshold": [0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5]},
        "gate": {"window": [4, 8, 16, 32], "threshold": [2.0, 3.0, 4.0, 5.0, 6.0, 8.0]},
    }
    if args.quick:
        grid = {"entropy": {"window": [8], "threshold": [0.2, 0.3]}, "gate": {"window": [8], "threshold": [4.0]}}
    sweep_rows = []
    for mode, g in grid.items():
        for w in g["window"]:
            for th in g["threshold"]:
                preds = boundaries_from(default_errors, mode, w, th)
                row = {"mode": mode, "window": w, "threshold": th}
                for s in sets:
                    sc = score({p.name: preds[p.name] for p in sets[s]}, gts[s], fps_of)
                    row[f"{s}_strict_f1"] = sc["strict"]["f1"]
                    row[f"{s}_relaxed_f1"] = sc["relaxed"]["f1"]
                row["objective"] = (row["cuts_strict_f1"] + row["within_strict_f1"]) / 2
                sweep_rows.append(row)
    sweep_rows.sort(key=lambda r: -r["objective"])
    best = {m: next(r for r in sweep_rows if r["mode"] == m) for m in grid}

    # The same sweep with a split: choose on the tuning videos, report on the test videos.
    def split_scores(preds_all, names):
        out = {}
        for s_ in sets:
            vids = [p.name for p in sets[s_] if p.name in names]
            sc = score({v: preds_all[v] for v in vids}, gts[s_], fps_of)
            out[s_] = sc["strict"]["f1"]
        return out

    split_rows = []
    for mode, g in grid.items():
        for w in g["window"]:
            for th in g["threshold"]:
                preds = boundaries_from(default_errors, mode, w, th)
                tu, te = split_scores(preds, TUNING), split_scores(preds, TEST)
                split_rows.append({"mode": mode, "window": w, "threshold": th, "tuning": tu, "test": te,
                                   "tuning_objective": (tu["cuts"] + tu["within"]) / 2})
    chosen = max(split_rows, key=lambda r: r["tuning_objective"])
    current = next(r for r in split_rows if r["mode"] == "entropy" and r["window"] == DEFAULTS["entropy"]["window"]
                   and r["threshold"] == DEFAULTS["entropy"]["threshold"])

    def full(errs, mode, w, th, transient=3):
        preds = boundaries_from(errs, mode, w, th, transient=transient)
        return {s: score({p.name: preds[p.name] for p in sets[s]}, gts[s], fps_of) for s in sets}

    cur = {m: DEFAULTS[m] for m in DEFAULTS}
    results = {"cpu": cpu_info(), "sweep": sweep_rows, "best": best, "current_defaults": cur}
    results["ease_default"] = {m: full(default_errors, m, cur[m]["window"], cur[m]["threshold"]) for m in cur}
    results["ablation"] = {name: full(errs, "entropy", cur["entropy"]["window"], cur["entropy"]["threshold"]) for name, errs in errors.items()}
    half = {n: (pairs[::2], fps / 2, frames) for n, (pairs, fps, frames) in cache.items()}  # what --fps 12.5 feeds the core
    results["ablation"]["default at half the frame rate (--fps of half the video's)"] = full(
        errors_for(PerceptionConfig(), base.encoder, half), "entropy", cur["entropy"]["window"], cur["entropy"]["threshold"])
    results["ablation"]["default, without the glitch filter"] = full(default_errors, "entropy", cur["entropy"]["window"],
                                                                     cur["entropy"]["threshold"], transient=0)
    try:
        psd = pyscenedetect(all_paths)
        results["pyscenedetect"] = {s: score({p.name: psd[p.name] for p in sets[s]}, gts[s], fps_of) for s in sets}
        results["pyscenedetect_all"] = {s: by_split(psd, [p.name for p in sets[s]], gts_all[s], fps_of) for s in sets}
    except ImportError:
        print("PySceneDetect not installed: pip install --no-deps scenedetect && pip install platformdirs tqdm", file=sys.stderr)
    # Boundary kinds (cut | drop | rise) of the default run: how the cut-labelled ones alone score on cuts.
    cut_only = {v: sorted(b for b, k in KINDS[v].items() if k == "cut") for v in KINDS}
    results["kinds"] = {
        "cut-labelled boundaries only": {s: score({p.name: cut_only[p.name] for p in sets[s]}, gts[s], fps_of) for s in sets},
        "per video": {v: sorted(KINDS[v].items()) for v in KINDS},
    }
    # The hierarchy of the default run, end to end: each level scored on both sets.
    results["levels"] = {}
    for lv in LEVELS:
        keep = LEVELS[:LEVELS.index(lv) + 1]
        at = {v: sorted(f for f, level in LEVELED[v] if level in keep) for v in LEVELED}
        results["levels"][lv] = {s: score({p.name: at[p.name] for p in sets[s]}, gts[s], fps_of) for s in sets}
        results.setdefault("levels_all", {})[lv] = {s: by_split(at, [p.name for p in sets[s]], gts_all[s], fps_of) | {
            "all": score({p.name: at[p.name] for p in sets[s]}, gts_all[s], fps_of)} for s in sets}
    preds = boundaries_from(default_errors, "entropy", cur["entropy"]["window"], cur["entropy"]["threshold"])
    truth_rows = {}
    for s in sets:
        for (v, _a), ev in read_events_csv(gts[s]).items():
            truth_rows[v] = [int(f) for f in ev.frames]
    results["default_boundaries"] = {v: {"predicted": preds[v], "true": truth_rows.get(v, [])} for v in preds}
    results["split"] = {"tuning": sorted(TUNING), "test": sorted(TEST), "chosen_on_tuning": chosen, "current_default": current}
    no_glitch = boundaries_from(default_errors, "entropy", cur["entropy"]["window"], cur["entropy"]["threshold"], transient=0)
    results["split"]["current_default_without_glitch_filter"] = split_scores(no_glitch, TEST)
    results["split"]["cut_labelled_only_test"] = split_scores(cut_only, TEST)
    results["baselines"] = baselines(cache, sets, gts, fps_of, gts_all)
    results["seconds"] = round(time.time() - t0, 1)
    (HERE / "out" / "quality.json").write_text(json.dumps(results, indent=1, default=float))
    print(f"\nTop settings (objective = mean strict F1 of the two sets), {len(sweep_rows)} tried:")
    for r in sweep_rows[:10]:
        print(f"  {r['mode']:7s} N={r['window']:2d} thr={r['threshold']:<5} cuts strict {r['cuts_strict_f1']:.3f} relaxed {r['cuts_relaxed_f1']:.3f}"
              f" | within strict {r['within_strict_f1']:.3f} relaxed {r['within_relaxed_f1']:.3f}")
    for name, block in [("ease defaults " + m, results["ease_default"][m]) for m in cur] + [("PySceneDetect detect-content", results.get("pyscenedetect"))]:
        if block:
            print(f"{name:34s} cuts strict F1 {block['cuts']['strict']['f1']:.3f} relaxed {block['cuts']['relaxed']['f1']:.3f}"
                  f" | within strict {block['within']['strict']['f1']:.3f} relaxed {block['within']['relaxed']['f1']:.3f}")
    for lv, block in results["levels"].items():
        print(f"{'default run, level ' + lv:34s} cuts strict F1 {block['cuts']['strict']['f1']:.3f} relaxed {block['cuts']['relaxed']['f1']:.3f}"
              f" | within strict {block['within']['strict']['f1']:.3f} relaxed {block['within']['relaxed']['f1']:.3f}")
    print("Each level against the truth with every event inside a shot annotated (*.all.gt.csv), strict / relaxed F1:")
    for lv, block in results["levels_all"].items():
        print(f"  level {lv:7s}" + "".join(
            f" | {s_} {part} {block[s_][part]['strict']['f1']:.3f} / {block[s_][part]['relaxed']['f1']:.3f}"
            for s_ in block for part in ("all", "tuning", "test")))
    for name, block in results["ablation"].items():
        print(f"ablation {name:50s} cuts strict {block['cuts']['strict']['f1']:.3f} | within strict {block['within']['strict']['f1']:.3f}")
    k = results["kinds"]["cut-labelled boundaries only"]
    print(f"default, boundaries labelled 'cut' only: cuts strict F1 {k['cuts']['strict']['f1']:.3f} "
          f"(P {k['cuts']['strict']['precision']:.3f} R {k['cuts']['strict']['recall']:.3f}) | within strict F1 {k['within']['strict']['f1']:.3f}")
    within_kinds = {}
    for v, d in results["kinds"]["per video"].items():
        if v.startswith("freeze_"):
            for _b, kind in d:
                within_kinds[kind] = within_kinds.get(kind, 0) + 1
    print(f"kinds given to within-shot boundaries: {within_kinds}")
    print("default setting, videos where prediction and truth differ:")
    for v, d in results["default_boundaries"].items():
        if d["predicted"] != d["true"]:
            print(f"  {v:20s} predicted {d['predicted']}  true {d['true']}")
    sp = results["split"]
    print("\nSplit by video (strict F1; tuning: " + ", ".join(sp["tuning"]) + "):")
    for name, r in (("chosen on tuning", sp["chosen_on_tuning"]), ("current default", sp["current_default"])):
        print(f"  {name:18s} {r['mode']} N={r['window']} thr={r['threshold']}: tuning cuts {r['tuning']['cuts']:.3f} within "
              f"{r['tuning']['within']:.3f} | test cuts {r['test']['cuts']:.3f} within {r['test']['within']:.3f}")
    g = sp["current_default_without_glitch_filter"]
    k = sp["cut_labelled_only_test"]
    print(f"  test, current default without the glitch filter: cuts {g['cuts']:.3f} within {g['within']:.3f}; "
          f"cut-labelled boundaries only: cuts {k['cuts']:.3f}")
    b = results["baselines"]
    print("\nThe baselines of the action benchmark, same run, same pipeline code (strict / relaxed F1):")
    for variant, by_level in b["streams"].items():
        for lv, block in by_level.items():
            print(f"  {variant:12s} level {lv:7s} cuts {block['cuts']['strict']['f1']:.3f} / {block['cuts']['relaxed']['f1']:.3f}"
                  f" | within {block['within']['strict']['f1']:.3f} / {block['within']['relaxed']['f1']:.3f}"
                  f" | test videos: cuts {b['split'][variant][lv]['cuts']:.3f} within {b['split'][variant][lv]['within']:.3f}")
    for variant, per_video in b["inside_frozen"].items():
        inside = {v: f for v, f in per_video.items() if f}
        print(f"  {variant:12s} boundaries inside frozen stretches (any level): {sum(map(len, inside.values()))} {inside}")
    for s_, by_tol in b["every_k"].items():
        for w, r in by_tol.items():
            print(f"  every k, {s_:6s} {w:7s}: best k {r['best_k']} gives {r['f1']:.3f} (an upper bound); "
                  f"k {r['k_from_tuning']} from the tuning videos gives {r['test_f1']:.3f} on the test videos")
    print("\nThe same streams against the truth with every event inside a shot annotated (strict / relaxed F1):")
    for variant, by_level in b["streams_all"].items():
        for lv, block in by_level.items():
            print(f"  {variant:12s} level {lv:7s}" + "".join(
                f" | {s_} {part} {block[s_][part]['strict']['f1']:.3f} / {block[s_][part]['relaxed']['f1']:.3f}"
                for s_ in block for part in ("tuning", "test")))
    if "pyscenedetect_all" in results:
        block = results["pyscenedetect_all"]
        print("  PySceneDetect detect-content" + "".join(
            f" | {s_} {part} {block[s_][part]['strict']['f1']:.3f} / {block[s_][part]['relaxed']['f1']:.3f}"
            for s_ in block for part in ("tuning", "test")))
    for s_, by_tol in b["every_k_all"].items():
        for w, r in by_tol.items():
            print(f"  every k, {s_:6s} {w:7s}: k {r['k_from_tuning']} from the tuning videos gives {r['test_f1']:.3f} on the test videos; "
                  f"the best k there, {r['best_k_on_test']}, {r['best_test_f1']:.3f} (an upper bound)")
    print(f"({results['seconds']} s)")


if __name__ == "__main__":
    main()
