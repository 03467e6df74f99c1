"""`ease demo`: segment, summarize and score the bundled example, then say where to look."""

from __future__ import annotations

from pathlib import Path

from .cli.common import say

DATA = Path(__file__).resolve().parent / "data"
EXAMPLE = DATA / "example.mp4"
EXAMPLE_TRUTH = DATA / "example.gt.csv"


def run_demo(out_dir: str, encoder: str = "lite0") -> None:
    from .cli import cli
    from .io.outputs import prepare_folder

    out = prepare_folder(out_dir)
    seg_csv, plot, curve = out / "segments.csv", out / "signals.png", out / "signals.csv"
    say(f"1/3 ease segment {EXAMPLE.name} -> {seg_csv}")
    common = ["--encoder", encoder]
    _invoke(cli, ["segment", str(EXAMPLE), "-o", str(seg_csv), "--plot", str(plot), "--gt", str(EXAMPLE_TRUTH),
                  "--curve", str(curve), *common])
    say(f"2/3 ease summarize {EXAMPLE.name} -> {out / 'summary'}/")
    _invoke(cli, ["summarize", str(EXAMPLE), "--out", str(out / "summary"), *common])
    say(f"3/3 ease score {seg_csv.name} --gt {EXAMPLE_TRUTH.name}")
    _invoke(cli, ["score", str(seg_csv), "--gt", str(EXAMPLE_TRUTH)])
    say(
        "\nWhere to look:\n"
        f"  {seg_csv}            one row per detected event\n"
        f"  {plot}             prediction error and detector score, boundaries in red, truth dashed\n"
        f"  {out / 'summary' / 'index.html'}  one keyframe per event, in your browser\n"
        f"Try it on your own footage:  ease segment your_video.mp4 --plot signals.png"
    )


def _invoke(group, args):
    # Call the command in-process; a failure surfaces through the demo's own error handling.
    group.main(args=args, standalone_mode=False)
