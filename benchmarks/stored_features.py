"""Shot cuts from stored features against the same video's run: what `ease features` keeps of the pictures is worth.

    python benchmarks/fetch.py && python benchmarks/dataset.py && python benchmarks/kind_rule.py   # makes the sets
    python benchmarks/stored_features.py [--fps 5] [--json FILE]

The kind rule reads the frames' colour thumbnails beside the feature maps (a cut must jump in the thumbnail; a cut
between flat pictures is seen there; a fade through black is found there), so `ease segment F.npy` on features
alone (`ease features --no-thumbnails`, or a file written before thumbnails were kept) is not `ease segment VIDEO`.
Here, on every clip of the kind rule's sets (the cut set of quality.py, cuts between look-alike simulator views and
between flat pictures, real shots joined by fades, and as material with no cut the panning shots and the dips to
black), both splits, since no constant is chosen: the coarse level (the cuts, `--kinds cut`) of

* the video itself (`ease segment VIDEO`),
* its features with what `ease features` keeps now (F.thumbs.npy at full rate, F.changes.csv with --fps),
* its features alone (`--no-thumbnails`),

at full rate and at ``--fps`` (5), each scored by strict F1 against the cuts, with the share of clips whose rows are
the video's to the digit.  The commands are the CLI's (CliRunner, in this process); features go to a temporary folder.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import actions  # noqa: E402
import dataset  # noqa: E402
import kind_rule  # noqa: E402

from ease_cli.metrics import STRICT  # noqa: E402

WAYS = ("video", "features + thumbnails", "features alone")


def clips() -> list[tuple[str, Path, list[int]]]:
    """(set, path, true cut frames) of every clip of the kind rule's sets that is on disk."""
    truth = dataset.true_frames()
    out = [("cut set", p, truth.get(p.name, [])) for p in dataset.videos("cuts") if p.is_file()]
    for name, videos in (("look-alike cuts", kind_rule.sim_cut_videos), ("flat-picture cuts", kind_rule.slide_cut_videos),
                         ("panning shots (no cut)", kind_rule.pan_shot_videos), ("fades", kind_rule.fade_videos)):
        for path, _split, cuts in videos():
            kind = "dips to black (no cut)" if path.name.startswith("dip") else name
            out.append((kind, path, cuts))
    return out


def cut_rows(text: str) -> list[tuple[int, float]]:
    return [(int(r["start_frame"]), float(r["start_time"])) for r in csv.DictReader(text.splitlines())][1:]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fps", type=float, default=5.0, help="the sampled rate measured beside full rate")
    ap.add_argument("--json", default=str(HERE / "out" / "stored_features.json"))
    args = ap.parse_args()
    import cv2
    from click.testing import CliRunner

    from ease_cli.cli import cli

    print(f"CPU: {actions.cpu()}", file=sys.stderr)
    runner = CliRunner()

    def ease(*argv) -> str:
        r = runner.invoke(cli, [str(a) for a in argv])
        if r.exit_code != 0:
            raise SystemExit(f"ease {' '.join(map(str, argv))}: {r.output.strip()}")
        return r.output

    started = time.perf_counter()
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        for kind, path, cuts in clips():
            cap = cv2.VideoCapture(str(path))
            fps = cap.get(cv2.CAP_PROP_FPS) or 25.0
            cap.release()
            rec = {"set": kind, "clip": path.name, "truth": cuts, "fps": fps}
            for rate in ("full", args.fps):
                sampled = ("--fps", rate) if rate != "full" else ()
                runs = {}
                ease("segment", path, "--kinds", "cut", "-o", out / "v.csv", "-q", *sampled)
                runs["video"] = (out / "v.csv").read_text()
                for way, keep in (("features + thumbnails", ()), ("features alone", ("--no-thumbnails",))):
                    ease("features", path, "-o", out / "f.npy", "--overwrite", "-q", *sampled, *keep)
                    ease("segment", out / "f.npy", "--kinds", "cut", "-o", out / "f.csv", "-q")
                    runs[way] = (out / "f.csv").read_text()
                rec[str(rate)] = {way: {"cuts": [f for f, _ in cut_rows(text)], "times": [t for _, t in cut_rows(text)],
                                        "same_as_video": text == runs["video"]} for way, text in runs.items()}
            print(f"  {kind}: {path.name} ({time.perf_counter() - started:.0f} s)", file=sys.stderr)
            results.append(rec)

    def f1(recs, rate, way):
        return actions.f1([(r[rate][way]["times"], [c / r["fps"] for c in r["truth"]]) for r in recs], STRICT)

    sets = sorted({r["set"] for r in results}, key=[r["set"] for r in results].index)
    table = {}
    for rate in ("full", str(args.fps)):
        print(f"\n{'full rate' if rate == 'full' else f'--fps {rate}'}: coarse strict F1 (cuts found / true; false cuts where "
              f"there is none) | clips whose rows are the video's")
        print("| set | clips | true cuts | " + " | ".join(WAYS) + " | rows = video's (+ thumbnails / alone) |")
        print("|---|---:|---:|" + "---:|" * len(WAYS) + "---|")
        for s in sets + ["all"]:
            part = [r for r in results if s in ("all", r["set"])]
            true = sum(len(r["truth"]) for r in part)
            cells = []
            for way in WAYS:
                found = sum(len(r[rate][way]["cuts"]) for r in part)
                cells.append(f"{found} false" if not true else f"{f1(part, rate, way):.3f} ({found} / {true})")
                table.setdefault(rate, {}).setdefault(s, {})[way] = {"f1": f1(part, rate, way) if true else None, "found": found}
            same = [sum(r[rate][w]["same_as_video"] for r in part) for w in WAYS[1:]]
            print(f"| {s} | {len(part)} | {true} | " + " | ".join(cells) + f" | {same[0]} / {same[1]} of {len(part)} |")
    print(f"\n{time.perf_counter() - started:.0f} s", file=sys.stderr)
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps({"clips": results, "table": table}, indent=1))


if __name__ == "__main__":
    main()
