"""`ease demo`: segment, summarize and score the bundled example, then say where to look."""

from __future__ import annotations

from pathlib import Path

from .cli.common import say, verbosity_flags

DATA = Path(__file__).resolve().parent / "data"
EXAMPLE = DATA / "example.mp4"
EXAMPLE_TRUTH = DATA / "example.gt.csv"


def run_demo(out_dir: str, encoder: str = "lite0") -> None:
    import shutil

    from .cli import cli
    from .io.outputs import prepare_folder

    out = prepare_folder(out_dir, typed=True)
    # the clip and its truth go into the folder too, so that every command printed below runs as shown
    clip, truth = out / EXAMPLE.name, out / EXAMPLE_TRUTH.name
    for src, dst in ((EXAMPLE, clip), (EXAMPLE_TRUTH, truth)):
        shutil.copyfile(src, dst)
    seg_csv, plot, curve = out / "segments.csv", out / "signals.png", out / "signals.csv"
    common = ["--encoder", encoder]
    steps = [  # paths as Path: shown relative to the folder, run as they are
        ["segment", clip, "-o", seg_csv, "--plot", plot, "--gt", truth, "--curve", curve, *common],
        ["summarize", clip, "--out", out / "summary", *common],
        ["score", seg_csv, "--gt", truth],
    ]
    for k, args in enumerate(steps, 1):
        shown = " ".join(a.relative_to(out).as_posix() if isinstance(a, Path) else a for a in args if a not in common)
        say(f"{k}/{len(steps)} (in {out}) ease {shown}")
        _invoke(cli, [str(args[0]), *verbosity_flags()] + [str(a) for a in args[1:]])  # -q / -v reach the steps too
    where = [(seg_csv, "one row per detected event"),
             (plot, "prediction error and detector score, boundaries in red, truth dashed"),
             (out / "summary" / "index.html", "one keyframe per event, in your browser")]
    width = max(len(str(p)) for p, _ in where)
    say("\nWhere to look:\n" + "".join(f"  {str(p):<{width}}  {what}\n" for p, what in where)
        + "Try it on your own footage:  ease segment your_video.mp4 --plot signals.png")


def _invoke(group, args):
    # Call the command in-process, as itself and not through the group: the group would read ./ease.toml or
    # $EASE_CONFIG, and the steps must run as they are printed.  A failure surfaces through the demo's own handling.
    import click

    try:
        group.commands[args[0]].main(args=args[1:], prog_name=f"ease {args[0]}", standalone_mode=False)
    except click.exceptions.Abort as e:  # click turns Ctrl-C into Abort: the step's own word on what it kept is its cause
        if isinstance(e.__cause__, KeyboardInterrupt):
            raise e.__cause__ from None
        raise
