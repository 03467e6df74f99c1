"""`ease score`: boundaries and segments against annotations."""

from __future__ import annotations

import click

from .common import Finite, InputError, distinct_files, handle_errors, output_format


@click.command()
@click.argument("pred", type=click.Path())
@click.option("--gt", required=True, type=click.Path(),
              help="Truth: an annotations CSV (video,frame | video,time | video,start_frame,end_frame[,label] | "
                   "video,start_time,end_time[,label]) or `ease segment` JSON (.json, .jsonl).")
@click.option("--tolerance", default=None, help="Extra window: frames (5f) or seconds (0.5s).")
@click.option("--gebd", is_flag=True, help="Also report Kinetics-GEBD relative thresholds (0.05..0.5 of video length).")
@click.option("--sweep", is_flag=True, help="Print F1 against tolerance.")
@click.option("--sweep-plot", type=click.Path(dir_okay=False), help="Plot the sweep to FILE.png.")
@click.option("--missing", type=click.Choice(["zero", "skip"]), default="zero", show_default=True,
              help="Videos in only one of the files: score as nothing found (zero) or leave out (skip).")
@click.option("--fps", type=Finite(0, None, min_open=True), default=None, help="Frame rate, when frames and seconds must be converted.")
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
@click.option("--csv", "csv_out", type=click.Path(), help="Write per-video rows to FILE.csv.")
@click.option("-o", "--output", type=click.Path(),
              help="OUT.csv: per-video rows (as --csv); OUT.json: the whole report (as --json prints it).")
@click.option("--level", type=click.Choice(["coarse", "medium", "fine"], case_sensitive=False), default=None,
              help="Score only boundaries of this level or coarser (from `ease segment` JSON events or CSV level column).")
@handle_errors
def score(pred, gt, tolerance, gebd, sweep, sweep_plot, missing, fps, as_json, csv_out, output, level):
    """Score boundaries and segments against annotations: precision, recall, F1, MoF, IoU.

    Strict and relaxed tolerance windows by default, micro and macro over videos.

    \b
    Examples:
      ease score events.csv --gt truth.csv
      ease score events.json --gt truth.csv --level coarse --tolerance 0.5s --json
    """
    from ..scoring import run_score

    distinct_files({"-o": output, "--csv": csv_out, "--sweep-plot": sweep_plot}, {"PRED": pred, "--gt": gt})
    if csv_out:  # rows never land in a file named for something else (nor in a folder)
        from ..io.outputs import refuse_folder

        refuse_folder(csv_out, "scores.csv")
        output_format(csv_out, ("csv",), "--csv")
    json_out = None
    if output:
        from ..io.outputs import refuse_folder

        refuse_folder(output, "scores.csv")
        kind = output_format(output, ("csv", "json"))
        if kind == "csv" and csv_out:
            raise InputError(f"-o {output} and --csv {csv_out} both ask for the per-video rows: give one "
                             "(or -o OUT.json for the whole report beside --csv)")
        csv_out, json_out = (output, None) if kind == "csv" else (csv_out, output)
    run_score(pred, gt, tolerance, gebd, sweep, sweep_plot, missing, fps, as_json, csv_out, level, json_out)
