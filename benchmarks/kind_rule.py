"""The kind rule's constants (core.boundaries: CUT_JUMP, CUT_BACK, CUT_SPREAD, CUT_MOVED, CUT_PIXELS, CUT_PIXELS_SPREAD), chosen on a tuning split
and reported on a test split.

    python benchmarks/fetch.py && python benchmarks/dataset.py && python benchmarks/event_clips.py
    python benchmarks/kind_rule.py [--json FILE]

A boundary is a `cut` -- the `coarse` level, what `--kinds cut` keeps -- when L_E jumps to CUT_JUMP x the level
before, falls back below CUT_BACK of the jump on the next frame, the jump covers the picture evenly
(spatial spread >= CUT_SPREAD), and the picture after it is another (picture_change >= CUT_MOVED), or, at full
rate, pixel_change of the colour thumbnails >= CUT_PIXELS with spread >= CUT_PIXELS_SPREAD; at full rate either way
the thumbnail must jump into the frame (pixel_jump >= CUT_PIXEL_JUMP).  A fade through black is a cut where the
picture after it is another (FadeCuts: FADE_MOVED).  The constants only label boundaries: which frames are boundaries at the fine
level does not depend on them, so each setting is one replay of the pipeline's detector path
(core.pipeline.run_observed) over error streams computed once.

What is scored, on each split, is the coarse level against shot cuts:
* the cut set of benchmarks/quality.py (real cuts and joined clips; cuts.gt.csv);
* cuts between look-alike pictures: simulator shots of random layouts joined (sim_cut_clips; made here) and, on
  the test split, the bundled demo clip, whose two cuts the rule once missed;
* cuts between flat pictures that share a fixed part (slide_cut_clips; made here), where the spike does not
  cover the picture evenly;
* real shots joined by fades through black (fade_videos; made here);
* and, as material with no cut at all, where every coarse boundary is a false cut: the freeze set of
  quality.py, the simulator and real action clips of benchmarks/actions.py, synthetic panning shots whose codec
  keyframes surprise as cuts do (pan_shot_videos) and real shots that dip to black and come back (fade_videos).
The splits are the ones those benchmarks fix (quality.TUNING / TEST, event_clips' seed 0 / seeds 1-3 and
REAL_TUNING / REAL_TEST).  The objective is the strict F1 of the coarse level, micro over every tuning clip of
the three sets (false cuts in single-shot footage count against it as they would for a user who asks for
shots).  Beside it, the medium level's strict F1 on the freeze set (a fine boundary the rule calls a cut joins
the medium level too).
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import actions  # noqa: E402
import dataset  # noqa: E402
import quality  # noqa: E402

import ease_cli.core.boundaries as boundaries  # noqa: E402
from ease_cli.core.pipeline import Perceiver, PerceptionConfig  # noqa: E402
from ease_cli.metrics import RELAXED, STRICT  # noqa: E402

GRID = {"CUT_JUMP": (2.0, 3.0, 4.0, 6.0), "CUT_BACK": (0.3, 0.5, 0.7), "CUT_SPREAD": (0.6, 0.7, 0.8, 0.85, 0.9, 0.95)}
MOVED = (0.0, 0.1, 0.3, 0.5, 0.7)  # CUT_MOVED (centred), swept with the others at today's values (0: no picture test)
# CUT_PIXELS x CUT_PIXELS_SPREAD, the same way (CUT_PIXELS inf: no pixel test)
PIXELS = {"CUT_PIXELS": (10.0, 20.0, 30.0, 40.0, 60.0, float("inf")), "CUT_PIXELS_SPREAD": (0.0, 0.6, 0.7, 0.8, 0.85, 0.9)}
JUMP = (0.0, 1.5, 2.0, 3.0, 5.0, 8.0)  # CUT_PIXEL_JUMP at today's others (0: the thumbnail need not jump)
FADE = (0.0, 0.1, 0.16, 0.2, 0.25, 0.3, float("inf"))  # FADE_MOVED at today's others (inf: no fade is a cut)
TODAY = (*GRID, "CUT_MOVED", *PIXELS, "CUT_PIXEL_JUMP", "FADE_MOVED")


def settings(moved: float | None = None) -> list[dict]:
    """The grid of the three L_E constants at CUT_MOVED ``moved`` (default today's) and today's pixel test, then
    CUT_MOVED swept at today's others, then the pixel test's grid at today's others, then CUT_PIXEL_JUMP, then
    FADE_MOVED."""
    today = {k: getattr(boundaries, k) for k in TODAY}
    at = today["CUT_MOVED"] if moved is None else moved
    out = [today | dict(zip(GRID, v)) | {"CUT_MOVED": at} for v in itertools.product(*GRID.values())]
    out += [s for m in sorted({*MOVED, today["CUT_MOVED"]}) if (s := today | {"CUT_MOVED": m}) not in out]
    out += [s for v in itertools.product(*PIXELS.values()) if (s := today | dict(zip(PIXELS, v))) not in out]
    out += [s for j in JUMP if (s := today | {"CUT_PIXEL_JUMP": j}) not in out]
    return out + [s for m in FADE if (s := today | {"FADE_MOVED": m}) not in out]


def edited_clips(perceiver: Perceiver) -> list[dict]:
    """The cut and freeze sets of quality.py as action-benchmark clips: features, times, and the truth of each
    (``truth``: its cuts, none for a freeze clip; ``freezes``: a freeze clip's freezes and resumes)."""
    truth = dataset.true_frames()
    clips = []
    for s in ("cuts", "within"):
        paths = dataset.videos(s)
        missing = [p for p in paths if not p.is_file()]
        if missing:
            raise SystemExit(f"{missing[0]}: missing; run benchmarks/fetch.py and benchmarks/dataset.py first")
        for name, (pairs, fps, _frames) in quality.encode_all(perceiver, paths).items():
            split = "tuning" if name in quality.TUNING else "test" if name in quality.TEST else None
            clips.append({"name": name, "kind": s, "split": split, "fps": fps,
                          "feats": np.stack([feat.float().numpy() for _, feat in pairs]),
                          "times": np.array([f.time for f, _ in pairs]),
                          "truth": truth.get(name, []) if s == "cuts" else [],
                          "freezes": truth.get(name, []) if s == "within" else None,
                          "colour": np.stack([f.image for f, _ in pairs])})  # quality.Lite keeps each frame's colour thumbnail
    return clips


SIM_CUTS = HERE / "out" / "sim_cuts"
LAYOUTS = ("Room-L0", "City-L0", "UrbanCity-L0", "Room-L2", "City-L2", "UrbanCity-L2")


def sim_cut_videos(per_split: int = 6) -> list[tuple[Path, str, list[int]]]:
    """(path, split, cut frames) of hard cuts between simulator views: three rendered shots of random layouts, seeds and cameras joined in one
    224 x 224 mp4 each (two cuts).  Views of one kind of world share most of their features, so these cuts are
    the ones a raw picture test and Eq. 4-5 found hardest.  Tuning: the clips of generator seed 1; test: seed 2;
    and the bundled demo clip (`ease demo`; its cuts at 50 and 135) as a test clip.  Rendered once, with
    `ease sim render`, under benchmarks/out/sim_cuts/."""
    import subprocess

    import cv2

    SIM_CUTS.mkdir(parents=True, exist_ok=True)

    def shot(env, seed, camera, steps):
        path = SIM_CUTS / f"{env}_{seed}_{camera}_{steps}.mp4"
        if not path.is_file():
            subprocess.run([sys.executable, "-m", "ease_cli", "sim", "render", env, "--seed", str(seed), "--steps",
                            str(steps), "-o", str(path), "--size", "224", "--camera", camera, "-q"], check=True)
        cap = cv2.VideoCapture(str(path))
        frames = []
        while (got := cap.read())[0]:
            frames.append(got[1])
        return frames

    videos = []
    for gen, split in ((1, "tuning"), (2, "test")):
        rng = np.random.default_rng(gen)
        for k in range(per_split):
            path = SIM_CUTS / f"simcuts_{gen}_{k}.mp4"
            shots = [shot(LAYOUTS[rng.integers(len(LAYOUTS))], int(rng.integers(100, 10000)),
                          ("fixed", "follow", "scripted")[rng.integers(3)], int(rng.integers(50, 90))) for _ in range(3)]
            cuts = list(np.cumsum([len(s) for s in shots])[:-1])
            if not path.is_file():
                dataset.write(path, (cv2.resize(f, (224, 224)) for s in shots for f in s), size=(224, 224))
            videos.append((path, split, [int(c) for c in cuts]))
    videos.append((HERE.parent / "ease_cli" / "data" / "example.mp4", "test", [50, 135]))
    return videos


def sim_cut_clips(perceiver: Perceiver, per_split: int = 6) -> list[dict]:
    return [encoded_clip(perceiver, path, split, "sim cuts" if path.name.startswith("simcuts") else "demo cuts", cuts)
            for path, split, cuts in sim_cut_videos(per_split)]


def encoded_clip(perceiver: Perceiver, path: Path, split: str, kind: str, cuts: list[int]) -> dict:
    from ease_cli.io.video import VideoSource

    src = VideoSource(str(path))
    pairs = list(perceiver.encode(iter(src)))
    print(f"  encoded {path.name}: {len(pairs)} frames", file=sys.stderr)
    return {"name": path.name, "kind": kind, "split": split, "fps": src.fps, "feats": np.stack([feat.float().numpy() for _, feat in pairs]),
            "times": np.array([f.time for f, _ in pairs]), "truth": cuts, "freezes": None, "video": path}


SLIDES = HERE / "out" / "slide_cuts"


def slide_cut_videos(per_split: int = 6) -> list[tuple[Path, str, list[int]]]:
    """(path, split, cut frames) of hard cuts between flat pictures that share a fixed part: 3-4 shots of a plain or graded background of
    random colours, each with a disc that moves and then stops, and in every shot the same static element (a
    box or disc of 4-25% of the picture, in one place: a logo, a caption, a slide's frame).  Where that element
    stays, the cut surprises nothing, so the spike does not cover the picture evenly (a user trial found two of
    three such cuts labelled `rise`).  160 x 120 mp4 at 25 fps; generator seed 1 tuning, seed 2 test; made once
    under benchmarks/out/slide_cuts/."""

    SLIDES.mkdir(parents=True, exist_ok=True)
    videos = []
    for gen, split in ((1, "tuning"), (2, "test")):
        rng = np.random.default_rng(100 + gen)
        for k in range(per_split):
            path = SLIDES / f"slides_{gen}_{k}.mp4"
            share = rng.uniform(0.04, 0.25)  # of the picture the static element covers
            ew, eh = int(160 * np.sqrt(share) * rng.uniform(0.8, 1.25)), int(120 * np.sqrt(share))
            ex, ey = int(rng.integers(0, 160 - ew)), int(rng.integers(0, 120 - eh))
            colour = tuple(int(c) for c in rng.integers(0, 256, 3))
            disc = rng.random() < 0.5
            lengths = [int(rng.integers(30, 70)) for _ in range(int(rng.integers(3, 5)))]
            cuts = [int(c) for c in np.cumsum(lengths)[:-1]]
            shots = [(n, rng.integers(0, 256, 3), rng.integers(0, 256, 3), rng.random() < 0.5, rng.uniform(20, 140),
                      rng.uniform(20, 100), rng.uniform(-4, 4), int(rng.integers(n // 3, n)), int(rng.integers(6, 16)))
                     for n in lengths]  # drawn whether or not the clip is made: the same truth either way
            if not path.is_file():
                dataset.write(path, slide_frames(shots, disc, (ex, ey, ew, eh), colour), size=(160, 120))
            videos.append((path, split, cuts))
    return videos


def slide_frames(shots, disc: bool, element: tuple[int, int, int, int], colour):
    """The frames of slide_cut_videos' shots: a plain or graded background, a disc that moves and stops, and the
    static element (a disc or a box) in one place."""
    import cv2

    ex, ey, ew, eh = element
    for n, a, b, graded, x0, y0, vx, stop, r in shots:
        ramp = np.linspace(0, 1, 160)[None, :, None] if graded else np.zeros((1, 1, 1))
        back = (a + (b - a) * ramp) * np.ones((120, 160, 1))
        for i in range(n):
            f = back.astype(np.uint8)
            x = int(np.clip(x0 + vx * min(i, stop), r, 160 - r))
            cv2.circle(f, (x, int(y0)), r, tuple(int(c) for c in 255 - a), -1)
            if disc:
                cv2.ellipse(f, (ex + ew // 2, ey + eh // 2), (ew // 2, eh // 2), 0, 0, 360, colour, -1)
            else:
                cv2.rectangle(f, (ex, ey), (ex + ew, ey + eh), colour, -1)
            yield f


def slide_cut_clips(perceiver: Perceiver, per_split: int = 6) -> list[dict]:
    return [encoded_clip(perceiver, path, split, "slide cuts", cuts) for path, split, cuts in slide_cut_videos(per_split)]


PANS = HERE / "out" / "pan_shots"


def pan_shot_videos(per_split: int = 6) -> list[tuple[Path, str, list[int]]]:
    """(path, split, no cuts) of single shots with no cut at all: a textured background that pans while 2-4 shapes move
    across it (`ease_cli.synthetic.make_video` with one scene, 500 frames, 320 x 240 mp4v at 25 fps).  The codec's
    periodic keyframe (every 12th frame) refreshes the texture's detail, which surprises the features over the whole
    map as a cut does, and the picture moves across it, since the camera pans (before the thumbnail jump of the kind
    rule: 4-7 false cuts a clip).  Generator seeds 1 (tuning) and 2 (test); made once under benchmarks/out/pan_shots/."""
    from ease_cli.synthetic import make_video

    PANS.mkdir(parents=True, exist_ok=True)
    videos = []
    for gen, split in ((1, "tuning"), (2, "test")):
        for k in range(per_split):
            path = PANS / f"pan_{gen}_{k}.mp4"
            if not path.is_file():
                make_video(path, scenes=(500,), size=(320, 240), seed=1000 * gen + k)
            videos.append((path, split, []))
    return videos


def pan_shot_clips(perceiver: Perceiver, per_split: int = 6) -> list[dict]:
    return [encoded_clip(perceiver, path, split, "panning shots", cuts) for path, split, cuts in pan_shot_videos(per_split)]


FADES = HERE / "out" / "fades"
FADE_SOURCES = {"tuning": ("cup.mp4", "carphone_pristine.mp4", "sports2d_demo.mp4", "node_opencv_motion.mov"),
                "test": ("box.mp4", "vtest.avi", "bigbuckbunny.mp4")}  # single shots; the action benchmark's split


def fade_videos(per_split: int = 6) -> list[tuple[Path, str, list[int]]]:
    """(path, split, cut frames) of real shots joined by fades through black: 3 stretches of 60-110 frames of the
    real single-shot clips (no two in a row from one clip), each fade 2-40 frames out and as many in (linear, the
    next shot's first frame black: the truth), 320 x 240 mp4v at 25 fps -- and, as material with no cut,
    per_split // 2 stretches of 200 frames of one clip that dip to black and come back (a light switched off and
    on: 2-30 frames down, 0-25 black, 2-30 up).  Tuning: the action benchmark's real tuning clips; test: its test
    clips and bigbuckbunny.mp4 (tree.avi left out: 68 frames).  Generator seeds 1 and 2; made once under
    benchmarks/out/fades/."""

    from ease_cli.synthetic import fade_gains

    FADES.mkdir(parents=True, exist_ok=True)
    cache: dict[str, list] = {}

    def frames_of(name):
        if name not in cache:
            cache[name] = dataset.read_frames(HERE / "data" / "raw" / name, size=(320, 240))
        return cache[name]

    def stretch(rng, name, n):
        frames = frames_of(name)
        at = int(rng.integers(0, max(1, len(frames) - n)))
        return [f.astype(np.float32) for f in frames[at:at + n]]

    videos = []
    for gen, split in ((1, "tuning"), (2, "test")):
        rng = np.random.default_rng(300 + gen)
        sources = FADE_SOURCES[split]
        for k in range(per_split):
            path = FADES / f"fade_{gen}_{k}.mp4"
            fade = int(rng.integers(2, 41))
            names = [sources[int(rng.integers(len(sources)))]]
            while len(names) < 3:
                if (name := sources[int(rng.integers(len(sources)))]) != names[-1]:
                    names.append(name)
            shots = [stretch(rng, name, int(rng.integers(60, 111))) for name in names]
            cuts = [int(c) for c in np.cumsum([len(sh) for sh in shots])[:-1]]
            if not path.is_file():
                out = []
                for i, sh in enumerate(shots):
                    out += [f * g for f, g in zip(sh, fade_gains(len(sh), fade, fade_in=i > 0, fade_out=i < len(shots) - 1))]
                dataset.write(path, out, size=(320, 240))
            videos.append((path, split, cuts))
        for k in range(per_split // 2):
            path = FADES / f"dip_{gen}_{k}.mp4"
            name = sources[int(rng.integers(len(sources)))]
            sh = stretch(rng, name, 200)
            down, hold, up = int(rng.integers(2, 31)), int(rng.integers(0, 26)), int(rng.integers(2, 31))
            at = int(rng.integers(40, max(41, len(sh) - down - hold - up - 40)))
            if not path.is_file():
                gain = np.ones(len(sh))
                gain[at:at + down] = np.arange(down, 0, -1) / (down + 1)
                gain[at + down:at + down + hold] = 0.0
                gain[at + down + hold:at + down + hold + up] = np.arange(1, up + 1) / (up + 1)
                dataset.write(path, [f * g for f, g in zip(sh, gain)], size=(320, 240))
            videos.append((path, split, []))
    return videos


def fade_clips(perceiver: Perceiver, per_split: int = 6) -> list[dict]:
    return [encoded_clip(perceiver, path, split, "fades" if path.name.startswith("fade") else "dips to black", cuts)
            for path, split, cuts in fade_videos(per_split)]


def action_clips() -> list[dict]:
    out = []
    for split in ("tuning", "test"):
        for c in actions.load_clips(split):
            out.append(c | {"kind": c["kind"] + " actions", "split": split, "truth": [], "freezes": None})
    return out


def scores(perceiver: Perceiver, clips: list[dict], split: str) -> dict:
    """The coarse level against the cuts and the medium level against the freezes, on one split."""
    part = [c for c in clips if c["split"] == split]
    runs = {c["name"]: actions.run_variant(perceiver, c, "ease") for c in part}

    def secs(c, frames):
        return [float(c["times"][min(f, len(c["times"]) - 1)]) for f in frames]

    coarse = [(secs(c, runs[c["name"]]["coarse"]), secs(c, c["truth"])) for c in part]
    freeze = [c for c in part if c["freezes"] is not None]
    medium = [(secs(c, runs[c["name"]]["medium"]), secs(c, c["freezes"])) for c in freeze]
    cut_set = [c for c in part if c["kind"] == "cuts"]
    look_alike = [c for c in part if c["kind"] in ("sim cuts", "demo cuts")]
    slides = [c for c in part if c["kind"] == "slide cuts"]
    fades = [c for c in part if c["kind"] == "fades"]
    return {"coarse_strict_f1": actions.f1(coarse, STRICT), "coarse_relaxed_f1": actions.f1(coarse, RELAXED),
            "cut_set_strict_f1": actions.f1([(secs(c, runs[c["name"]]["coarse"]), secs(c, c["truth"])) for c in cut_set], STRICT),
            "cuts_found": sum(len(runs[c["name"]]["coarse"]) for c in cut_set), "true_cuts": sum(len(c["truth"]) for c in cut_set),
            "look_alike_strict_f1": actions.f1([(secs(c, runs[c["name"]]["coarse"]), secs(c, c["truth"])) for c in look_alike], STRICT),
            "look_alike_found": sum(len(runs[c["name"]]["coarse"]) for c in look_alike),
            "look_alike_true": sum(len(c["truth"]) for c in look_alike),
            "slides_strict_f1": actions.f1([(secs(c, runs[c["name"]]["coarse"]), secs(c, c["truth"])) for c in slides], STRICT),
            "slides_found": sum(len(runs[c["name"]]["coarse"]) for c in slides), "slides_true": sum(len(c["truth"]) for c in slides),
            "fades_strict_f1": actions.f1([(secs(c, runs[c["name"]]["coarse"]), secs(c, c["truth"])) for c in fades], STRICT),
            "fades_found": sum(len(runs[c["name"]]["coarse"]) for c in fades), "fades_true": sum(len(c["truth"]) for c in fades),
            "false_cuts_in_single_shots": {k: sum(len(runs[c["name"]]["coarse"]) for c in part if c["kind"] == k)
                                           for k in ("within", "sim actions", "real actions", "panning shots", "dips to black")},
            "freeze_set_medium_strict_f1": actions.f1(medium, STRICT)}


def beside_pyscenedetect(clips: list[dict]) -> None:
    """PySceneDetect at its defaults on the sets of made clips, each split: `detect-content` (hard cuts) and
    `detect-threshold` (fades to and from black; its cut at the middle of the black, fade_bias 0)."""
    try:
        from scenedetect import ContentDetector, ThresholdDetector, detect
    except ImportError:
        print("PySceneDetect not installed (pip install --no-deps scenedetect && pip install platformdirs tqdm): no rows beside it")
        return
    print("\nPySceneDetect at its defaults, coarse strict F1 (cuts found, true) / false cuts:")
    for kind in ("fades", "dips to black", "panning shots", "slide cuts", "sim cuts"):
        for split in ("tuning", "test"):
            part = [c for c in clips if c["kind"] == kind and c["split"] == split]
            if not part:
                continue
            row = []
            for name, make in (("detect-content", ContentDetector), ("detect-threshold", ThresholdDetector)):
                pairs, found = [], 0
                for c in part:
                    cuts = [s[0].frame_num for s in detect(str(c["video"]), make(), show_progress=False)[1:]]
                    found += len(cuts)
                    pairs.append(([float(c["times"][min(f, len(c["times"]) - 1)]) for f in cuts],
                                  [float(c["times"][f]) for f in c["truth"]]))
                true = sum(len(c["truth"]) for c in part)
                row.append(f"{name} {actions.f1(pairs, STRICT):.3f} ({found}, {true})" if true else f"{name} {found} false")
            print(f"  {kind:14s} {split:6s} " + "; ".join(row))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", type=Path, help="write every setting's figures here")
    ap.add_argument("--moved", type=float, default=None, help="the CUT_MOVED of the grid (0: no picture test) [today's]")
    args = ap.parse_args()
    t0 = time.time()
    print("CPU:", quality.cpu_info())
    perceiver = Perceiver(PerceptionConfig())
    clips = (edited_clips(perceiver) + sim_cut_clips(perceiver) + slide_cut_clips(perceiver) + pan_shot_clips(perceiver)
             + fade_clips(perceiver) + action_clips())
    for split in ("tuning", "test"):
        part = [c for c in clips if c["split"] == split]
        print(f"{split}: {len(part)} clips ({', '.join(sorted({c['kind'] for c in part}))}), "
              f"{sum(len(c['truth']) for c in part)} true cuts", file=sys.stderr)
    current = {k: getattr(boundaries, k) for k in TODAY}
    rows = []
    try:
        for setting in settings(args.moved):
            for k, v in setting.items():
                setattr(boundaries, k, v)
            row = {"setting": setting, "tuning": scores(perceiver, clips, "tuning")}
            rows.append(row)
            print(f"  {setting}: tuning coarse strict F1 {row['tuning']['coarse_strict_f1']:.3f}, "
                  f"flat-picture cuts {row['tuning']['slides_found']} of {row['tuning']['slides_true']}, "
                  f"false cuts in single shots {row['tuning']['false_cuts_in_single_shots']}", file=sys.stderr)
        today = next(r for r in rows if r["setting"] == current)
        best = max(r["tuning"]["coarse_strict_f1"] for r in rows)
        tied = [r for r in rows if r["tuning"]["coarse_strict_f1"] == best]
        # a tie keeps today's constants (no change without a gain); else the fewest false cuts in single-shot
        # footage, then the fewest constants changed, then the least change (relative to today's values)
        chosen = today if today in tied else min(tied, key=lambda r: (
            sum(r["tuning"]["false_cuts_in_single_shots"].values()), sum(r["setting"][k] != current[k] for k in current),
            sum(abs(r["setting"][k] - current[k]) / max(abs(current[k]), 1e-9) for k in current
                if r["setting"][k] != current[k] and np.isfinite(r["setting"][k] - current[k]))))
        for r in rows:  # the test split of every setting, after the choice: how much the choice matters there
            for k, v in r["setting"].items():
                setattr(boundaries, k, v)
            r["test"] = scores(perceiver, clips, "test")
    finally:
        for k, v in current.items():
            setattr(boundaries, k, v)
    print(f"\n{len(rows)} settings; objective: coarse strict F1 on the tuning split; {len(tied)} tie at its best, {best:.3f}")
    on_test = sorted(r["test"]["coarse_strict_f1"] for r in tied)
    print(f"the tied settings on the test split (not looked at to choose): coarse strict F1 {on_test[0]:.3f} to {on_test[-1]:.3f}; "
          f"every setting: {min(r['test']['coarse_strict_f1'] for r in rows):.3f} to {max(r['test']['coarse_strict_f1'] for r in rows):.3f}")
    for name, r in (("today's constants", today), ("chosen on tuning", chosen)):
        print(f"{name:18s} {r['setting']}")
        for split in ("tuning", "test"):
            s = r[split]
            print(f"  {split:6s} coarse strict / relaxed F1 {s['coarse_strict_f1']:.3f} / {s['coarse_relaxed_f1']:.3f}; "
                  f"cut set alone {s['cut_set_strict_f1']:.3f} ({s['cuts_found']} found, {s['true_cuts']} true); "
                  f"look-alike cuts {s['look_alike_strict_f1']:.3f} ({s['look_alike_found']} found, {s['look_alike_true']} true); "
                  f"cuts between flat pictures {s['slides_strict_f1']:.3f} ({s['slides_found']} found, {s['slides_true']} true); "
                  f"fades through black {s['fades_strict_f1']:.3f} ({s['fades_found']} found, {s['fades_true']} true); "
                  f"false cuts in single shots {s['false_cuts_in_single_shots']}; "
                  f"freeze set, medium level {s['freeze_set_medium_strict_f1']:.3f}")
    beside_pyscenedetect(clips)
    print(f"({time.time() - t0:.0f} s)")
    if args.json:
        args.json.write_text(json.dumps({"cpu": quality.cpu_info(), "rows": rows, "chosen": chosen["setting"],
                                         "today": current, "tied": [r["setting"] for r in tied]}, indent=1))


if __name__ == "__main__":
    main()
