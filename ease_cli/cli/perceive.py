"""`ease segment`, `split`, `summarize`, `features`: the perception commands, and the options they share."""

from __future__ import annotations

import json
import time
from collections import deque
from pathlib import Path

import click

from .batch import batch_options, need_videos, run_batch_command, wants_batch
from .common import (
    LOG,
    Finite,
    InputError,
    apply_options,
    distinct_files,
    from_config,
    handle_errors,
    interactive,
    output_format,
    progress,
    quiet,
    say,
)

# ---------------------------------------------------------------- shared options

def _parse_kinds(ctx, param, value):
    from ..core.boundaries import BOUNDARY_KINDS

    kinds = tuple(k.strip().lower() for k in value.split(",") if k.strip())  # any case, as --level
    bad = [k for k in kinds if k not in BOUNDARY_KINDS]
    if bad or not kinds:
        raise click.BadParameter(f"{value!r}: choose from {', '.join(BOUNDARY_KINDS)}, comma-separated")
    return kinds


def _parse_exports(ctx, param, values) -> tuple[str, ...]:
    from ..io.exports import EXPORTS

    out = []
    for v in values:
        for fmt in (x.strip().lower() for x in v.split(",") if x.strip()):
            if fmt not in EXPORTS:
                raise click.BadParameter(f"{fmt!r}: choose from {', '.join(EXPORTS)}")
            if fmt not in out:
                out.append(fmt)
    return tuple(out)


def _parse_min_length(ctx, param, value: str) -> tuple[float, str]:
    from ..api import parse_min_length

    try:
        return parse_min_length(value)
    except ValueError as e:
        raise click.BadParameter(str(e).split(": ", 1)[1]) from None


DEVICE_OPTION = click.option("--device", type=click.Choice(["auto", "cpu", "cuda", "mps"]), default="auto", show_default=True,
                             help="Where the encoder runs; auto picks a GPU when torch sees one.")


def check_device(device: str, runtime: str = "auto") -> None:
    """A device torch cannot use, or OpenVINO off the CPU: one line and exit 2 now, not one failure per video of a batch."""
    from ..core.encoder import placement

    placement(device, runtime)


RUNTIME_OPTION = click.option("--runtime", type=click.Choice(["auto", "torch", "openvino"]), default="auto", show_default=True,
                              help="The encoder's runtime on a CPU: auto uses OpenVINO where it is installed, else torch.")


def perception_options(fn=None, *, json_events: bool = True):
    """The perception options of segment, split and summarize; ``json_events``: the command has
    JSON output, whose ``events`` keep the boundaries that split no segment (only `ease segment`)."""
    if fn is None:
        return lambda f: perception_options(f, json_events=json_events)
    kept = " Finer ones are still listed in the JSON events." if json_events else ""
    opts = [
        click.option("--mode", type=click.Choice(["entropy", "gate"]), default="entropy", show_default=True,
                     help="Boundary detector: entropy window (Eq. 4-5) or error gating."),
        click.option("--window", type=click.IntRange(2, 1000), default=None, help="Window N in processed frames [mode default]."),
        click.option("--threshold", type=Finite(), default=None, help="Detector sensitivity: lower finds more boundaries [mode default]."),
        click.option("--min-gap", type=Finite(0, None), default=0.3, show_default=True, help="Seconds between two boundaries, at every level."),
        click.option("--kinds", default="cut,drop,rise", show_default=True, callback=_parse_kinds,
                     help="Which boundaries split segments: cut (a new view), drop (motion stops, a freeze), "
                          "rise (motion or an action starts). --kinds cut is a shot-cut detector."),
        click.option("--level", type=click.Choice(["coarse", "medium", "fine"], case_sensitive=False), default="fine", show_default=True,
                     help="Which boundaries split segments: coarse (shot cuts), medium (+ freezes and large changes, "
                          "Eq. 4-5), fine (+ actions inside a shot)." + kept),
        click.option("--action-threshold", type=Finite(0, None, min_open=True), default=None,
                     help="The fine level's sensitivity: the change of the error's level, in pooled standard deviations, "
                          "that an action boundary needs; higher finds fewer (slow footage, below ~15 fps, fires more "
                          "often) [0.75, chosen on the tuning clips of benchmarks/actions.py]."),
        click.option("--fps", type=Finite(0, None, min_open=True), default=None, help="Process about this many frames per second [all]."),
        click.option("--min-length", default="0", show_default=True, callback=_parse_min_length, metavar="N|Nf|Ns",
                     help="Shortest segment: N frames of the video (15 or 15f), or N seconds with an s (0.6s); a boundary sooner than "
                          "that after the last one does not split" + (" (it stays in the JSON events)." if json_events else ".")),
        click.option("--encoder", type=click.Choice(["lite0", "b0", "tiny"]), default="lite0", show_default=True,
                     help="Visual encoder: lite0 (EfficientNet-Lite0, ImageNet weights shipped), b0 (needs --weights) or tiny (untrained, for tests)."),
        click.option("--weights", type=click.Path(dir_okay=False), default=None, help="Encoder weights file (needed for b0)."),
        click.option("--predictor", type=click.Path(dir_okay=False), default=None, help="Initial predictor from `ease train` [shipped one]."),
        click.option("--no-adapt", is_flag=True, help="Do not learn online while watching."),
        click.option("--precision", type=click.Choice(["auto", "fp32", "bf16"]), default="fp32", show_default=True,
                     help="Encoder arithmetic: bf16 (auto: bf16 on CPUs with AMX/AVX512-BF16) is faster (1.3x end to end "
                          "here) and costs 1-3 points of F1 on action boundaries (docs/benchmarks.md)."),
        DEVICE_OPTION,
        RUNTIME_OPTION,
        click.option("--exact", is_flag=True, help="The reference path: every frame through eager torch's encoder in fp32 "
                     "(slower; what the fast default is measured against)."),
        click.option("--lam", type=Finite(0, None), default=1.0, show_default=True, help="lambda of Eq. 1."),
        click.option("--tau", type=Finite(0, None, min_open=True), default=0.1, show_default=True, help="tau of Eq. 2."),
        click.option("--lr", type=Finite(0, 1), default=1e-3, show_default=True, help="Online learning rate (0: no learning)."),
    ]
    return apply_options(fn, opts)


def make_config(kw, stored: bool = False):
    """The PerceptionConfig of a command's options; ``stored``: every input is a .npy from `ease features`,
    read at the rate it was stored at."""
    from ..api import config

    predictor = kw["predictor"] or ("untrained (starts as persistence)" if kw["encoder"] == "tiny" else "shipped")
    rate = "at the rate the features were stored at" if stored else f"fps {kw['fps']}" if kw["fps"] else "every frame"
    LOG.info(f"{'features of ' if stored else ''}encoder {kw['encoder']}, predictor {predictor}"
             f"{'' if not kw['no_adapt'] else ', not adapting'}, level {kw['level']}, {rate}")
    if kw["exact"]:
        if kw["fps"] is not None or kw["precision"] == "bf16" or kw["runtime"] == "openvino":
            raise InputError("--exact processes every frame with torch in fp32: leave out --fps, --precision bf16 and --runtime openvino")
        kw = {**kw, "precision": "fp32", "runtime": "torch"}
    check_device(kw["device"], kw["runtime"])
    try:
        return config(
            device=kw["device"], runtime=kw["runtime"], encoder=kw["encoder"], weights=kw["weights"], precision=kw["precision"], predictor=kw["predictor"],
            adapt=not kw["no_adapt"], lr=kw["lr"], lam=kw["lam"], tau=kw["tau"], mode=kw["mode"], window=kw["window"],
            threshold=kw["threshold"], min_gap=kw["min_gap"], fps=kw["fps"], kinds=kw["kinds"], level=kw["level"],
            **({} if kw["action_threshold"] is None else {"action_threshold": kw["action_threshold"]}),
            min_length=kw["min_length"][0], min_length_unit=kw["min_length"][1],
        )
    except ValueError as e:
        raise InputError(str(e)) from None


def open_video(path: str, fps, features_for: str | None = None):
    """The video ``path``; with ``features_for`` (an encoder's name) a .npy from `ease features` too, as its frames."""
    from ..io.features import is_feature_file
    from ..io.video import VideoSource

    if is_feature_file(path):  # features written by `ease features`
        if not features_for:
            raise InputError(f"{path}: a .npy file (features from `ease features`?): this command needs the video's "
                             "pictures; `ease segment` and `ease train` read feature files")
        if fps is not None:
            raise InputError(f"--fps{from_config('fps')} with {path}: stored features are segmented at the rate they "
                             "were stored at (`ease features --fps`)")
        from ..io.features import FeatureInputError, FeatureSource

        try:
            return FeatureSource(path, encoder=features_for)
        except FeatureInputError as e:
            raise InputError(str(e)) from None
    return VideoSource(path, fps=fps)


def feature_index(path) -> Path | None:
    """The F.frames.csv that `ease features` writes beside F.npy, for a .npy input; None for a video."""
    from ..io.features import index_path, is_feature_file

    return index_path(path) if is_feature_file(path) else None


def run_video(perceiver, src, show_progress: bool, keep_keyframes=False, on_signal=None, on_segment=None, keep_segments=True):
    """Run the core over one opened video (``ease_cli.api.segment``) with a progress bar; returns its Result."""
    from ..api import segment as segment_video
    from ..io.video import FrameProgress

    with progress(src.name, src.claimed_frames, show_progress) as advance:
        started = time.perf_counter()
        bar = FrameProgress(advance)

        def signal(sig):
            signal.count += 1
            fps_now = signal.count / max(1e-9, time.perf_counter() - started)
            bar.to(sig.index, rate=f"{fps_now:.0f} frames/s")
            if on_signal:
                on_signal(sig)

        signal.count = 0
        segments = {"n": 0}

        def segment(seg):
            segments["n"] += 1
            if on_segment:
                on_segment(seg)

        result = segment_video(src, perceiver=perceiver, keep_keyframes=keep_keyframes, keep_signals=False, on_signal=signal,
                               on_segment=segment, keep_segments=keep_segments)
        bar.done(src)
    took = time.perf_counter() - started
    from ..io.features import FeatureSource

    how = ("stored features, nothing encoded" if isinstance(src, FeatureSource)
           else f"encoder in {getattr(perceiver.encoder, 'precision', '?')}")
    LOG.info(f"{src.name}: {result.frames} frames, {signal.count} processed in {took:.1f} s ({signal.count / max(took, 1e-9):.0f} "
             f"frames/s, {how}); {segments['n']} segments")
    return result


# ---------------------------------------------------------------- commands

@click.command()
@click.argument("videos", nargs=-1)
@click.option("-o", "--output", type=click.Path(), help="Write segments to OUT.csv or OUT.json (a batch: a folder).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object per video on stdout.")
@click.option("--curve", type=click.Path(dir_okay=False), help="Write per-frame signals to FILE.csv.")
@click.option("--plot", type=click.Path(dir_okay=False), help="Draw the signals and boundaries to FILE.png.")
@click.option("--gt", "truth", type=click.Path(dir_okay=False),
              help="Truth (an annotations CSV or `ease segment` JSON, as `ease score --gt`) whose boundaries --plot draws beside ours.")
@click.option("--export", "exports", multiple=True, callback=_parse_exports, metavar="FMT",
              help="Also write each video's segments as edl (CMX 3600), otio (OpenTimelineIO) or ffmpeg-cuts "
                   "(times for ffmpeg -segment_times); repeatable or comma-separated.")
@click.option("--export-dir", type=click.Path(file_okay=False), default=None,
              help="Folder for --export files, named after each video [beside -o, else the current folder].")
@perception_options
@batch_options
@handle_errors
def segment(videos, output, as_json, curve, plot, truth, exports, export_dir, recursive, from_list, workers, ray_address, force, **kw):
    """Find event boundaries; one row per segment.

    \b
    Examples:
      ease segment talk.mp4                            a table on the terminal
      ease segment talk.mp4 -o events.csv --plot p.png
      ease segment edit.mp4 --level coarse             shot cuts only
      ease segment a.mp4 b.mp4 --json | jq .events     every boundary of every level
      ease segment film.mp4 --export edl,otio          cut lists for an editor
      ease segment archive/ -r -o results/             a batch: one CSV + JSON per video, resumable
      ease segment talk.npy -o events.csv              from `ease features` output, the video gone
    """
    need_videos(videos, from_list)
    from ..io.features import without_thumbnails

    videos = without_thumbnails(videos)
    # -o results/ (or several videos and an existing folder): a batch, one CSV + JSON per video
    into_folder = bool(output) and (str(output).endswith(("/", "\\")) or (len(videos) > 1 and Path(output).is_dir()))
    if wants_batch(videos, recursive, from_list, workers, ray_address, force) or into_folder:
        given = [(flag, name) for flag, name, v in (("--curve", "curve", curve), ("--plot", "plot", plot), ("--gt", "truth", truth),
                                                    ("--export", "exports", exports)) if v]
        if given:
            extra = [flag + from_config(name) for flag, name in given]  # a value from ease.toml is named as set there
            one_file = into_folder and len(videos) == 1 and Path(videos[0]).is_file()
            why = (f"-o {output} is a folder, which makes a batch; give -o FILE.csv for one video" if one_file
                   else "not written by a batch (a folder, glob, --from-list or batch option), only by a run over video "
                        "files named without one (ease segment a.mp4 b.mp4 ...)")
            if from_config("exports") and ("--export", "exports") in given:
                why += "; --export '' overrides the config file"
            raise InputError(f"{', '.join(extra)}: {why}")
        from dataclasses import asdict

        run_batch_command("segment", videos, output, asdict(make_config(kw)), recursive=recursive, from_list=from_list,
                          workers=workers, ray_address=ray_address, force=force, as_json=as_json)
        return
    from ..core.pipeline import Perceiver
    from ..io.exports import write_exports
    from ..io.outputs import (
        CURVE_COLUMNS,
        SEGMENT_COLUMNS,
        JSONResults,
        StreamingCSV,
        check_plot_file,
        check_writable_file,
        curve_row,
        plot_curve,
        plural,
        prepare_folder,
        refuse_folder,
        video_record,
    )

    if output:  # one video and an existing folder (no trailing slash): not a file, and no extension to go by
        refuse_folder(output, f"{Path(videos[0]).stem}.csv", f" (or -o {str(output).rstrip('/')}/, with the slash, for a batch "
                                                             "into it: one CSV + JSON per video)")
    kind = output_format(output, ("csv", "json")) if output else None
    indexes = {f"index {index}": index for v in videos if (index := feature_index(v))}  # read as a .npy's frames
    distinct_files({"-o": output, "--curve": curve, "--plot": plot},
                   {"--gt": truth, **{f"video {v}": v for v in videos if not str(v).isdigit()}, **indexes})
    if curve:
        output_format(curve, ("csv",))
    for path in (output, curve):
        if path:
            check_writable_file(path)
    if plot:
        check_plot_file(plot)
    if export_dir and not exports:
        raise InputError("--export-dir without --export: say which formats (--export edl,otio,ffmpeg-cuts)")
    if truth and not plot:
        raise InputError("--gt draws the true boundaries on --plot: give --plot FILE.png too (to score, use `ease score`)")
    names = {}  # what each input's rows are named: the file's name, or for stored features the video's
    for v in videos:  # fail fast on a bad input before spending minutes on the good ones
        src = open_video(v, kw["fps"], features_for=kw["encoder"])
        names[v] = src.name if feature_index(v) else Path(v).name
        src.close()
    stems = [names[v].lower() for v in videos]
    seen = set()
    for v in videos:
        if _file_key(v) in seen:
            raise InputError(f"{v} is given twice: segment it once")
        seen.add(_file_key(v))
    if len(set(stems)) < len(stems):
        raise InputError("two videos share a file name (" + next(s for s in stems if stems.count(s) > 1) + "): their rows and "
                         "files could not be told apart; segment them apart")
    named_by_stem = [Path(names[v]).stem.lower() for v in videos]  # --export and --plot files are named after the stem
    if (exports or (plot and len(videos) > 1)) and len(set(named_by_stem)) < len(named_by_stem):
        a, b = [names[v] for v, st in zip(videos, named_by_stem) if named_by_stem.count(st) > 1][:2]
        raise InputError(f"{a} and {b} differ only in their extension: their {'--export' if exports else '--plot'} files "
                         "would be one file; segment them apart")
    if exports:
        export_dir = prepare_folder(export_dir or (Path(output).parent if output else "."))
    truths: dict = {}  # {video: {annotator: VideoEvents}}, as `ease score --gt` reads them
    if truth:
        from ..io.annotations import read_truth

        for (name, ann), ev in read_truth(truth).items():
            truths.setdefault(name, {})[ann] = ev
        for v in videos:
            if not _truth_of(names[v], truths):
                named = sorted(truths)
                LOG.warning(f"--gt {truth}: no truth for {names[v]} (it names {', '.join(named[:3])}"
                            f"{f' and {len(named) - 3} more' if len(named) > 3 else ''}): its plot shows none")
    stored = bool(videos) and len(indexes) == len(videos)  # only features from `ease features`: no encoder, no --weights
    perceiver = Perceiver(make_config(kw, stored=stored), encodes=not stored)
    writer = jsonw = curvew = None
    if kind == "json":
        jsonw = JSONResults(output)
    elif kind == "csv":
        writer = StreamingCSV(output, SEGMENT_COLUMNS)
    if curve:
        curvew = StreamingCSV(curve, CURVE_COLUMNS)
    table_rows = []

    def draw_plot(signals, name, video, note="", frames=None, fps=None):
        """--plot for one video (FILE_<video>.png when there are several), true boundaries beside ours; returns its path.

        ``frames``: the video's length, when it was read to its end: truth past it is warned of as
        `ease score` warns of it.  Truth past the video's last frame (or, cut short, the last one
        processed) is not drawn: the frame axis stays the video's."""
        target = _plot_path(plot, video, len(videos))
        from ..io.annotations import VideoEvents, clock_frames
        from ..scoring import warn_truth_past_end

        mine = _truth_of(name, truths)
        clock = [(sig.index, sig.time) for sig in signals]  # the frames' own times: gaps and all
        if mine and frames:
            end = signals[-1].time + 1 / fps if signals and fps and signals[-1].index == frames - 1 else None
            warn_truth_past_end({name: VideoEvents(name, fps=fps, length_frames=frames, length_time=end)}, {name: mine},
                                told="as decoded", beyond="the plot leaves out what lies beyond")
        true_frames = {int(f) for ev in mine.values() for f in ev.frames}
        if fps or len(clock) >= 2:  # truth in seconds, placed on the frames that came at those times
            true_frames |= {int(f) for ev in mine.values() if not ev.frames for f in clock_frames(clock, ev.times, fps)}
        last = frames - 1 if frames else (signals[-1].index if signals else 0)
        plot_curve(signals, target, title=name + note, truth=sorted(f for f in true_frames if f <= last))
        return target

    whole = bool(jsonw or as_json or exports)  # outputs that need every segment at the end; the rest stream
    plots, exported = [], []  # files written per video, for the closing line (and what a Ctrl-C kept)
    try:
        for v in videos:
            signals = []
            done = []  # rows of the segments closed so far, kept for -o OUT.json if interrupted (only then)
            seen = {"n": 0, "last": None, "head": [], "tail": deque(maxlen=20)}  # what the table shows: first and last 20

            def on_signal(sig, name=names[v], signals=signals):
                if plot:  # only a plot needs every frame's signals at the end; --curve streams them to disk
                    signals.append(sig)
                if curvew:
                    curvew.write(curve_row(name, sig))

            inner = []  # finer boundaries inside the segments: listed in JSON as events

            def on_segment(seg, done=done, inner=inner, seen=seen):
                row = seg.row()
                seen["n"], seen["last"] = seen["n"] + 1, row
                if whole:
                    done.append(row)
                    inner.extend(seg.inner)
                (seen["head"] if len(seen["head"]) < 20 else seen["tail"]).append(row)
                if writer:
                    writer.write(row)

            src = open_video(v, kw["fps"], features_for=kw["encoder"])
            try:
                result = run_video(perceiver, src, interactive(), on_signal=on_signal, on_segment=on_segment, keep_segments=whole)
            except KeyboardInterrupt:
                # Every requested output is written from what was computed, and the message says where.
                kept = []
                partial = (video_record(src.name, src.fps, done[-1]["end_frame"] + 1, done, inner) | {"partial": True}) if done else None
                if jsonw and partial:
                    jsonw.add(partial)
                if as_json and partial:  # stdout gets the segments found so far too, marked partial
                    click.echo(json.dumps(partial))
                    kept.append(f"the JSON on stdout ({len(done)} segments, frames 0-{done[-1]['end_frame']})")
                finished = f" of {len(table_rows) + 1} videos" if table_rows else ""
                if output and (seen["n"] or table_rows):
                    rows_kept = writer.rows if writer else sum(r.get("count", len(r["segments"])) for r in table_rows) + len(done)
                    kept.append(f"{output} ({rows_kept} segments{finished}; {src.name} to frame {seen['last']['end_frame']})"
                                if seen["n"] else f"{output} ({rows_kept} segments{finished})")
                if curvew and curvew.rows:
                    kept.append(f"{curve} ({curvew.rows} frames)")
                if plot and signals:
                    plots.append(draw_plot(signals, src.name, v, " (interrupted)"))
                kept += [str(p) for p in plots]
                if exports and done:
                    rec = video_record(src.name, src.fps, done[-1]["end_frame"] + 1, done, inner)
                    exported += [str(p) for p in write_exports(rec, Path(v).with_name(names[v]), exports, export_dir, partial=True)]
                kept += exported
                if not output and not as_json and not quiet() and (table_rows or seen["n"]):
                    # the terminal table is the only output asked for: print what was found, the open video marked
                    if seen["n"]:
                        head_tail = seen["head"] + list(seen["tail"])
                        table_rows.append(video_record(src.name, src.fps, seen["last"]["end_frame"] + 1, head_tail)
                                          | {"count": seen["n"], "partial": True})
                    _print_segments(table_rows, None)
                    kept.append(f"the table above ({plural(len(table_rows), 'video')}"
                                + (f", {src.name} to frame {seen['last']['end_frame']}" if seen["n"] else "") + ")")
                raise KeyboardInterrupt("ease: interrupted; kept " + ", ".join(kept) if kept else "ease: interrupted before any result") from None
            rec = result.to_json()
            if jsonw:
                jsonw.add(rec)
            if as_json:
                click.echo(json.dumps(rec))
            table_rows.append(rec if whole else rec | {"segments": seen["head"] + list(seen["tail"]), "count": seen["n"]})
            if plot:
                plots.append(draw_plot(signals, src.name, v, frames=result.frames, fps=src.fps))
            if exports:
                exported += [str(p) for p in write_exports(rec, Path(v).with_name(names[v]), exports, export_dir)]
    finally:
        for w in (writer, curvew):
            if w:
                w.close()
    if not as_json and not quiet():
        written = [f"segments in {output}"] if output else []
        written += [f"per-frame signals in {curve}"] if curve else []
        written += [f"the plot{'s' if len(plots) > 1 else ''} in {', '.join(map(str, plots))}"] if plots else []
        written += [f"exports in {', '.join(exported)}"] if exported else []
        _print_segments(table_rows, output, written)


def _print_segments(records, output, written=()):
    from rich import box
    from rich.console import Console
    from rich.table import Table
    from rich.text import Text

    from ..io.outputs import plural

    console = Console()
    for rec in records:
        n = rec.get("count", len(rec["segments"]))
        title = (f"{rec['video']}: {plural(n, 'segment')}, {plural(rec['frames'], 'frame')} @ {rec['fps']:.3g} fps"
                 + (" (interrupted)" if rec.get("partial") else ""))
        t = Table(title=Text(title),  # a file name is shown as it is, never read as rich markup
                  box=box.SIMPLE_HEAD, pad_edge=False, padding=(0, 1, 0, 1), collapse_padding=True)
        # fits an 80-column terminal (9 columns, the widest 12 characters); the CSV / JSON have every column
        cols = {"segment": "#", "start_timecode": "start", "end_timecode": "end", "start_frame": "first", "end_frame": "last",
                "frames": "frames", "keyframe": "key", "kind": "kind", "level": "level"}
        for c in cols.values():
            t.add_column(c, justify="right", no_wrap=True, min_width=len("coarse") if c == "level" else None)
        segs, total = rec["segments"], rec.get("count", len(rec["segments"]))
        shown = segs if len(segs) <= 40 else segs[:20] + segs[-20:]
        for i, s in enumerate(shown):
            if i == 20 and total > 40:  # the middle is left out of the table, not of the outputs
                t.add_row(*["…"] * len(cols))
                t.caption = (f"segments 20-{total - 21} are left out here"
                             + (f"; every one is in {output}" if output else "; -o OUT.csv keeps every one"))
            t.add_row(*(str(s[c]) if s.get(c) is not None else "" for c in cols))
        console.print(t)
    if written:
        console.print("written: " + ", ".join(written), markup=False, highlight=False, soft_wrap=True)


@click.command()
@click.argument("video")
@click.option("-o", "--output", "--out", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Folder for the clips, VIDEO-001.mp4, VIDEO-002.mp4, ..., and segments.csv.")
@click.option("--format", "ext", type=click.Choice(["mp4", "avi"]), default="mp4", show_default=True,
              help="Container of the clips (OpenCV re-encodes: mp4v in mp4, MJPG in avi).")
@perception_options(json_events=False)
@handle_errors
def split(video, out_dir, ext, **kw):
    """Cut a video into one clip per segment.

    Segments as `ease segment` finds them (same options); every frame lands in exactly
    one clip.  OpenCV re-encodes the clips; the command for lossless cuts with ffmpeg is
    printed at the end.

    \b
    Examples:
      ease split lecture.mp4 -o clips/
      ease split film.mp4 -o shots/ --level coarse --min-length 1s
    """
    from ..core.pipeline import Perceiver
    from ..io.clips import clip_name, earlier_clips, lossless_hint, write_clips
    from ..io.outputs import SEGMENT_COLUMNS, StreamingCSV, plural, prepare_folder

    src = open_video(video, kw["fps"])  # a bad input fails before any folder is made
    folder = prepare_folder(out_dir, typed=True)
    table_path = folder / "segments.csv"
    rows, paths = [], []
    stale = earlier_clips(folder, video)  # an earlier split of this video into this folder: replaced, not mixed with this one

    def drop_stale():  # just before this run's table or clips take the earlier ones' place
        while stale:
            stale.pop().unlink(missing_ok=True)

    def write_table():  # every segment found; "clip" names its clip once written (empty: not cut yet)
        done = {p.name for p in paths}
        tmp = table_path.with_name(table_path.name + ".tmp")  # then renamed: a second Ctrl-C leaves the table whole
        table = StreamingCSV(tmp, SEGMENT_COLUMNS + ["clip"])
        for row in rows:
            name = clip_name(video, int(row["segment"]), "." + ext)
            table.write(row | {"clip": name if name in done else ""})
        table.close()
        tmp.replace(table_path)

    try:
        run_video(Perceiver(make_config(kw)), src, interactive(), on_segment=lambda seg: rows.append(seg.row()))
    except KeyboardInterrupt:
        if rows:
            if stale:  # an earlier split of this video is here: it stays whole, this run's table goes beside it
                table_path = folder / "segments.partial.csv"
            write_table()
        raise KeyboardInterrupt(f"ease: interrupted; kept {table_path} ({len(rows)} segments, frames 0-{rows[-1]['end_frame']}; "
                                "no clips cut yet" + ("; the earlier split in this folder is untouched" if stale else "") + ")"
                                if rows else "ease: interrupted before any segment closed") from None
    total = rows[-1]["end_frame"] + 1 if rows else 0
    drop_stale()
    try:
        with progress(f"{src.name}: writing clips", total, interactive()) as advance:
            write_clips(video, rows, folder, "." + ext, on_frame=lambda: advance(1), written=paths)
    except KeyboardInterrupt:
        write_table()  # the clip being written when Ctrl-C came was removed: it is not listed
        raise KeyboardInterrupt(f"ease: interrupted; kept {table_path} ({len(rows)} segments) and {len(paths)} of their clips") from None
    except BaseException:
        write_table()  # whatever stopped the clips (a full disk ...): the table lists only the clips that exist
        raise
    write_table()
    say(f"{plural(len(paths), 'clip')} in {folder}/ (segments.csv lists them)")
    say(lossless_hint(video, rows, folder))


@click.command()
@click.argument("videos", nargs=-1)
@click.option("-o", "--output", "--out", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Folder for keyframes, summary.csv, contact sheet and index.html (several videos: one subfolder each "
                   "and one index.html over all).")
@click.option("--blur-faces", is_flag=True,
              help="Blur faces (OpenCV's Haar cascade: frontal, upright or tilted) in the saved keyframes; it can miss "
                   "some, and names the keyframes it found none in.")
@click.option("-n", "--keyframes", "n_keyframes", type=click.IntRange(1, 10), default=1, show_default=True,
              help="Keyframes per segment: the best-predicted frame of each of N nearly equal parts (1: Eq. 6 alone).")
@perception_options(json_events=False)
@batch_options
@handle_errors
def summarize(videos, out_dir, blur_faces, n_keyframes, recursive, from_list, workers, ray_address, force, **kw):
    """Keep one keyframe per event, its best-predicted frame, and nothing else.

    The keyframe of each segment is its frame with the lowest prediction error (Eq. 6).

    \b
    Examples:
      ease summarize talk.mp4 --out keyframes/
      ease summarize ward.mp4 --out ward/ --blur-faces --level medium
      ease summarize talk.mp4 --out talk/ -n 3         three keyframes per segment
      ease summarize day1/*.mp4 --out days/            one index over all the videos
      ease summarize archive/ -r --out summaries/      a batch: resumable, on every core
    """
    from dataclasses import asdict, replace

    need_videos(videos, from_list)
    if wants_batch(videos, recursive, from_list, workers, ray_address, force):
        run_batch_command("summarize", videos, out_dir, asdict(replace(make_config(kw), keyframes=n_keyframes)),
                          options={"blur_faces": blur_faces}, recursive=recursive, from_list=from_list, workers=workers,
                          ray_address=ray_address, force=force)
        return

    from ..core.pipeline import Perceiver
    from ..io.outputs import SummaryWriter, plural, prepare_folder, write_collection_index

    for v in videos:  # a bad input fails before any folder is made or any minute is spent
        open_video(v, kw["fps"]).close()
    stems = [Path(v).stem for v in videos]
    if len(set(stems)) < len(stems):
        raise InputError("two videos share a name (" + next(s for s in stems if stems.count(s) > 1) + "): summarize them apart")
    prepare_folder(out_dir, typed=True)  # --out as typed; each video's own folder inside it is the program's to name
    perceiver = Perceiver(replace(make_config(kw), keyframes=n_keyframes))
    done = []
    for v in videos:
        folder = Path(out_dir) if len(videos) == 1 else Path(out_dir) / Path(v).stem
        src = open_video(v, kw["fps"])
        writer = SummaryWriter(folder, src.name, blur_faces=blur_faces, up="../index.html" if len(videos) > 1 else None)
        try:
            try:
                result = run_video(perceiver, src, interactive(), keep_keyframes=True, on_signal=writer.add_signal,
                                   on_segment=writer.add)
            finally:
                writer.close()
                if len(videos) > 1 and writer.entries:  # the index over all stays current, even if interrupted
                    done.append((src.name, folder.name, writer))
                    write_collection_index(prepare_folder(out_dir), done)
        except KeyboardInterrupt:
            files = [f for f in ("index.html", "summary.csv", "timeline.png", "contact_sheet.jpg") if (folder / f).is_file()]
            kept = f"{plural(len(writer.entries), 'keyframe')} of the segments closed so far in {folder}/" + \
                   (f" ({', '.join(files)})" if files else "")
            raise KeyboardInterrupt(f"ease: interrupted; kept {kept}" if writer.entries else
                                    "ease: interrupted before any segment closed") from None
        msg = (f"{plural(len(writer.entries), 'keyframe')} of {plural(len(result.segments), 'segment')} in {folder}/ "
               f"(open {folder}/index.html)")
        if blur_faces:
            msg += f"; {plural(writer.faces, 'face')} blurred"
        say(msg)
    if len(videos) > 1:
        say(f"{len(videos)} videos: open {Path(out_dir) / 'index.html'}")  # Path: no "dir//index.html" for "dir/"


@click.command()
@click.argument("videos", nargs=-1)
@click.option("-o", "--output", required=True, type=click.Path(), help="feats.npy: (T, 320, 7, 7) float32 or --dtype (a batch: a folder).")
@click.option("--fps", type=Finite(0, None, min_open=True), default=None, help="Sample about this many frames per second [all].")
@click.option("--encoder", type=click.Choice(["lite0", "b0", "tiny"]), default="lite0", show_default=True,
              help="Visual encoder: lite0 (EfficientNet-Lite0, ImageNet weights shipped), b0 (needs --weights) or tiny (untrained, for tests).")
@click.option("--weights", type=click.Path(dir_okay=False), default=None,
              help="Encoder weights file (needed for b0).")
@click.option("--precision", type=click.Choice(["auto", "fp32", "bf16"]), default="fp32", show_default=True,
              help="Encoder arithmetic of the saved features; auto picks bf16 on CPUs with AMX/AVX512-BF16.")
@click.option("--dtype", type=click.Choice(["float32", "float16"]), default="float32", show_default=True,
              help="Number format stored: float16 halves the file (what `ease segment F.npy` finds from it: docs/usage.md).")
@click.option("--thumbnails/--no-thumbnails", default=True, show_default=True,
              help="Keep what the kind rule reads of the pictures beside the features: 16x16 colour thumbnails, uint8 "
                   "(OUT.thumbs.npy: one a row; with --fps one for every frame, and OUT.changes.csv), so that `ease segment "
                   "OUT.npy` tells cuts and fades as from the video.")
@click.option("--overwrite", is_flag=True, help="Replace -o and what is kept beside it (index, thumbnails) if they exist "
                                                "(refused otherwise: they may be the only copy).")
@DEVICE_OPTION
@RUNTIME_OPTION
@batch_options
@handle_errors
def features(videos, output, fps, encoder, weights, precision, dtype, thumbnails, overwrite, device, runtime, recursive, from_list,
             workers, ray_address, force):
    """Write encoder features f_t, (T, 320, 7, 7), for research use.

    Also writes OUT.frames.csv (row, frame, time, encoder, video, fps, rate), OUT.thumbs.npy and,
    with --fps, OUT.changes.csv: what `ease segment OUT.npy` reads to segment the features as it
    would the video.

    \b
    Example:
      ease features talk.mp4 -o talk.npy --fps 5
      ease features talk.mp4 -o talk.npy --overwrite   replace the features written before
      ease features archive/ -r -o feats/ --fps 5      a batch: feats/<video>.npy each
    """
    need_videos(videos, from_list)
    check_device(device, runtime)
    if wants_batch(videos, recursive, from_list, workers, ray_address, force) or len(videos) > 1:
        if overwrite:
            raise InputError("--overwrite replaces one video's -o file; a batch skips the videos it has done (--force redoes them)")
        run_batch_command("features", videos, output, {"encoder": encoder, "weights": weights, "precision": precision, "fps": fps,
                                                       "device": device, "runtime": runtime, "dtype": dtype,
                                                       "thumbnails": thumbnails},
                          recursive=recursive, from_list=from_list, workers=workers, ray_address=ray_address, force=force)
        return
    video = videos[0]
    from ..core.encoder import FEATURE_SHAPE, Encoder
    from ..core.pipeline import encode_batches
    from ..io.features import changes_path, sidecars, thumbs_path
    from ..io.outputs import refuse_folder, write_features
    from ..io.video import FrameProgress

    refuse_folder(output, f"{Path(video).stem}.npy")
    output_format(output, ("npy",))
    if str(output).lower().endswith(".thumbs.npy"):  # the name of the thumbnails kept beside another F.npy
        raise InputError(f"-o {output}: a .thumbs.npy name is the thumbnails `ease features` keeps beside F.npy; choose another -o")
    index, *pictures = sidecars(output)
    distinct_files({"-o": output, "the index of -o,": index, "the thumbnails of -o,": pictures[0], "the changes of -o,": pictures[1]},
                   {f"video {video}": video, "--weights": weights})  # a link onto the video
    kept = [str(p) for p in (Path(output), index, *pictures) if p.exists()]
    if kept and not overwrite:  # once the video is gone, the features may be all there is of it
        raise InputError(f"{', '.join(kept[:-1]) + ' and ' if len(kept) > 1 else ''}{kept[-1]} {'exist' if len(kept) > 1 else 'exists'}: --overwrite to replace "
                         f"{'them' if len(kept) > 1 else 'it'}, or choose another -o")
    enc = Encoder(encoder, weights, precision, device, runtime)  # a bad --device fails before the video is opened
    src = open_video(video, fps)
    for old in pictures:  # an earlier run's, at another rate or with thumbnails: not this run's rows
        old.unlink(missing_ok=True)
    written: dict = {}
    try:
        with progress(src.name, src.claimed_frames, interactive()) as advance:
            bar = FrameProgress(advance)
            rows = write_features(encode_batches(enc, src, 8), output, index, FEATURE_SHAPE, lambda batch: bar.to(batch[-1].index),
                                  written, encoder=enc.name, video=src.name, fps=src.fps, rate=src.rate, dtype=dtype,
                                  thumbs_path=thumbs_path(output) if thumbnails else None,
                                  changes_path=changes_path(output) if thumbnails else None)
            bar.done(src)
    except KeyboardInterrupt:  # the .npy is valid with the rows written so far (FeatureFile): say so
        n = written.get("rows", 0)
        if not n:  # an empty .npy and no index would only be mistaken for a run's features later
            for path in (Path(output), index, *pictures):
                path.unlink(missing_ok=True)
        also = "".join(f", {p}" for p in pictures if p.exists())
        raise KeyboardInterrupt(f"ease: interrupted; kept {output} ({n} frames, a valid .npy, up to frame {written['last_frame']}), "
                                f"{index}{also}" if n else "ease: interrupted before any frame was encoded; nothing kept") from None
    finally:
        src.close()
    if rows == 0:
        raise InputError(f"{video}: no decodable frames")
    beside = [p.name for p in (index, *pictures) if p.exists()]
    say(f"{rows} x {FEATURE_SHAPE} features written to {output} (and beside it {', '.join(beside)})")


def _file_key(video):
    """What a video argument is, to tell one file given twice: its device and inode (a URL or a camera: as given)."""
    try:
        st = Path(video).stat()
        return st.st_dev, st.st_ino
    except OSError:
        return str(video)


def _truth_of(name: str, truths: dict) -> dict:
    """The truth --gt gives video ``name``, spelled as `ease score` allows ({} if none): a truth file without a
    video column is every video's."""
    from ..scoring import same_video

    return truths.get(same_video(name, truths), truths.get("", {}))


def _plot_path(plot: str, video: str, n_videos: int) -> str:
    """--plot FILE for ``video``: FILE itself for one video, FILE_<video stem>.png for each of several."""
    return plot if n_videos == 1 else str(Path(plot).with_name(f"{Path(plot).stem}_{Path(video).stem}{Path(plot).suffix}"))
