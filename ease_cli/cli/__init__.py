"""`ease`: thin click commands that parse options, call the core and write outputs."""

from __future__ import annotations

import json
import sys
import time
from collections import deque
from pathlib import Path

import click

from .. import __version__
from .batch import batch_options, need_videos, run_batch_command, wants_batch
from .common import LOG, InputError, add_verbosity_options, apply_options, env_id, fail, handle_errors, interactive, progress, quiet, say  # noqa: F401  (tests import them from here)

# ---------------------------------------------------------------- shared options

def _parse_kinds(ctx, param, value):
    from ..core.boundaries import BOUNDARY_KINDS

    kinds = tuple(k.strip() for k in value.split(",") if k.strip())
    bad = [k for k in kinds if k not in BOUNDARY_KINDS]
    if bad or not kinds:
        raise click.BadParameter(f"{value!r}: choose from {', '.join(BOUNDARY_KINDS)}, comma-separated")
    return kinds


def output_format(path: str, known: tuple[str, ...]) -> str:
    """The format named by an output file's extension; an unknown one is an error, never a silent default."""
    ext = Path(path).suffix.lower().lstrip(".")
    if ext not in known:
        raise InputError(f"{path}: unknown output format {('.' + ext) if ext else '(no extension)'}; use " +
                         " or ".join(f".{k}" for k in known))
    return ext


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


def perception_options(fn):
    opts = [
        click.option("--mode", type=click.Choice(["entropy", "gate"]), default="entropy", show_default=True,
                     help="Boundary detector: entropy window (Eq. 4-5) or error gating."),
        click.option("--window", type=click.IntRange(2, 1000), default=None, help="Window N in processed frames [mode default]."),
        click.option("--threshold", type=float, default=None, help="Detector sensitivity: lower finds more boundaries [mode default]."),
        click.option("--min-gap", type=click.FloatRange(0, None), default=0.3, show_default=True, help="Seconds between two boundaries."),
        click.option("--kinds", default="cut,drop,rise", show_default=True, callback=_parse_kinds,
                     help="Which boundaries split segments: cut (a new view), drop (motion stops, a freeze), "
                          "rise (motion or an action starts). --kinds cut is a shot-cut detector."),
        click.option("--level", type=click.Choice(["coarse", "medium", "fine"]), default="fine", show_default=True,
                     help="Which boundaries split segments: coarse (shot cuts), medium (+ freezes and large changes, "
                          "Eq. 4-5), fine (+ actions inside a shot). Finer ones are still listed in JSON."),
        click.option("--fps", type=click.FloatRange(0, None, min_open=True), default=None, help="Process about this many frames per second [all]."),
        click.option("--min-length", default="0", show_default=True, callback=_parse_min_length, metavar="N|Ns",
                     help="Shortest segment: N frames of the video, or N seconds with an s (0.6s); a boundary sooner than "
                          "that after the last one does not split (it stays in the JSON events)."),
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
        click.option("--lam", type=click.FloatRange(0, None), default=1.0, show_default=True, help="lambda of Eq. 1."),
        click.option("--tau", type=click.FloatRange(0, None, min_open=True), default=0.1, show_default=True, help="tau of Eq. 2."),
        click.option("--lr", type=click.FloatRange(0, None), default=1e-3, show_default=True, help="Online learning rate."),
    ]
    return apply_options(fn, opts)


def make_config(kw):
    from ..api import config

    predictor = kw["predictor"] or ("untrained (starts as persistence)" if kw["encoder"] == "tiny" else "shipped")
    LOG.info(f"encoder {kw['encoder']}, predictor {predictor}"
             f"{'' if not kw['no_adapt'] else ', not adapting'}, level {kw['level']}, fps {kw['fps'] or 'all'}")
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
            min_length=kw["min_length"][0], min_length_unit=kw["min_length"][1],
        )
    except ValueError as e:
        raise InputError(str(e)) from None


def open_video(path: str, fps):
    from ..io.video import VideoSource

    return VideoSource(path, fps=fps)


def run_video(perceiver, src, show_progress: bool, keep_keyframes=False, on_signal=None, on_segment=None, keep_segments=True):
    """Run the core over one opened video (``ease_cli.api.segment``) with a progress bar; returns its Result."""
    from ..api import segment as segment_video

    with progress(src.name, src.claimed_frames, show_progress) as advance:
        started = time.perf_counter()

        def signal(sig):
            signal.count += 1
            fps_now = signal.count / max(1e-9, time.perf_counter() - started)
            advance(max(1, sig.index - signal.last), rate=f"{fps_now:.0f} frames/s")
            signal.last = sig.index
            if on_signal:
                on_signal(sig)

        signal.last = -1
        signal.count = 0
        segments = {"n": 0}

        def segment(seg):
            segments["n"] += 1
            if on_segment:
                on_segment(seg)

        result = segment_video(src, perceiver=perceiver, keep_keyframes=keep_keyframes, keep_signals=False, on_signal=signal,
                               on_segment=segment, keep_segments=keep_segments)
    took = time.perf_counter() - started
    precision = getattr(perceiver.encoder, "precision", "?")
    LOG.info(f"{src.name}: {result.frames} frames, {signal.count} processed in {took:.1f} s ({signal.count / max(took, 1e-9):.0f} "
             f"frames/s, encoder in {precision}); {segments['n']} segments")
    return result


# ---------------------------------------------------------------- commands

@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="ease")
@click.option("--config", "config_path", type=click.Path(dir_okay=False), envvar="EASE_CONFIG",
              help="TOML file of default options per command [$EASE_CONFIG, else ./ease.toml if there is one].")
@click.pass_context
def cli(ctx, config_path):
    """EASE: self-supervised event perception in video.

    A predictor learns the dynamics of what it sees; its prediction error tells where
    events begin and end and which frame best sums each one up.

    \b
    Examples:
      ease demo                                  try it on the bundled clip
      ease segment talk.mp4 -o events.csv        event boundaries, one row per segment
      ease summarize talk.mp4 -o keyframes/      one keyframe per event
      ease track --sim Room --policy ease        a camera that follows its own surprise
    """
    from .config import DEFAULT_FILE, ConfigError, load_config

    path = config_path or (DEFAULT_FILE if Path(DEFAULT_FILE).is_file() else None)
    if path:
        try:
            ctx.default_map = load_config(path, cli)
        except ConfigError as e:
            fail(str(e))


@cli.command()
@click.argument("videos", nargs=-1)
@click.option("-o", "--output", type=click.Path(), help="Write segments to OUT.csv or OUT.json (a batch: a folder).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object per video on stdout.")
@click.option("--curve", type=click.Path(dir_okay=False), help="Write per-frame signals to FILE.csv.")
@click.option("--plot", type=click.Path(dir_okay=False), help="Draw the signals and boundaries to FILE.png.")
@click.option("--gt", "truth", type=click.Path(dir_okay=False), help="Annotations CSV whose boundaries --plot draws beside ours.")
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
    """
    need_videos(videos, from_list)
    if wants_batch(videos, recursive, from_list, workers, ray_address, force):
        extra = [flag for flag, v in (("--curve", curve), ("--plot", plot), ("--gt", truth), ("--export", exports)) if v]
        if extra:
            raise InputError(f"{', '.join(extra)}: not in a batch (a folder, glob, list or batch option); run such videos alone")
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
        plot_curve,
        prepare_folder,
        video_record,
    )

    kind = output_format(output, ("csv", "json")) if output else None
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
    stems = [Path(v).name.lower() for v in videos]
    if len(set(stems)) < len(stems):
        raise InputError("two videos share a file name (" + next(s for s in stems if stems.count(s) > 1) + "): their rows and "
                         "files could not be told apart; segment them apart")
    if exports:
        export_dir = prepare_folder(export_dir or (Path(output).parent if output else "."))
    true_frames = {}
    if truth:
        from ..io.annotations import read_events_csv

        for (name, _ann), ev in read_events_csv(truth).items():
            true_frames.setdefault(name, set()).update(int(f) for f in ev.frames)
    for v in videos:  # fail fast on a bad input before spending minutes on the good ones
        open_video(v, kw["fps"]).close()
    perceiver = Perceiver(make_config(kw))
    writer = jsonw = curvew = None
    if kind == "json":
        jsonw = JSONResults(output)
    elif kind == "csv":
        writer = StreamingCSV(output, SEGMENT_COLUMNS)
    if curve:
        curvew = StreamingCSV(curve, CURVE_COLUMNS)
    table_rows = []

    def draw_plot(signals, name, video, note=""):
        """--plot for one video (FILE_<video>.png when there are several), true boundaries beside ours; returns its path."""
        target = plot if len(videos) == 1 else str(Path(plot).with_name(f"{Path(plot).stem}_{Path(video).stem}{Path(plot).suffix}"))
        plot_curve(signals, target, title=name + note, truth=sorted(true_frames.get(name, true_frames.get("", set()))))
        return target

    whole = bool(jsonw or as_json or exports)  # outputs that need every segment at the end; the rest stream
    try:
        for v in videos:
            signals = []
            done = []  # rows of the segments closed so far, kept for -o OUT.json if interrupted (only then)
            seen = {"n": 0, "last": None, "head": [], "tail": deque(maxlen=20)}  # what the table shows: first and last 20

            def on_signal(sig, name=Path(v).name, signals=signals):
                if plot:  # only a plot needs every frame's signals at the end; --curve streams them to disk
                    signals.append(sig)
                if curvew:
                    curvew.write({"video": name} | sig.row())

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

            src = open_video(v, kw["fps"])
            try:
                result = run_video(perceiver, src, interactive(), on_signal=on_signal, on_segment=on_segment, keep_segments=whole)
            except KeyboardInterrupt:
                # Every requested output is written from what was computed, and the message says where.
                kept = []
                if jsonw and done:
                    jsonw.add(video_record(src.name, src.fps, done[-1]["end_frame"] + 1, done, inner) | {"partial": True})
                if output and seen["n"]:
                    kept.append(f"{output} ({seen['n']} segments, frames 0-{seen['last']['end_frame']})")
                if curvew and curvew.rows:
                    kept.append(f"{curve} ({curvew.rows} frames)")
                if plot and signals:
                    kept.append(draw_plot(signals, src.name, v, " (interrupted)"))
                if exports and done:
                    rec = video_record(src.name, src.fps, done[-1]["end_frame"] + 1, done, inner)
                    kept += [str(p) for p in write_exports(rec, v, exports, export_dir)]
                raise KeyboardInterrupt("ease: interrupted; kept " + ", ".join(kept) if kept else "ease: interrupted before any result") from None
            rec = result.to_json()
            if jsonw:
                jsonw.add(rec)
            if as_json:
                click.echo(json.dumps(rec))
            table_rows.append(rec if whole else rec | {"segments": seen["head"] + list(seen["tail"]), "count": seen["n"]})
            if plot:
                draw_plot(signals, src.name, v)
            if exports:
                write_exports(rec, v, exports, export_dir)
    finally:
        for w in (writer, curvew):
            if w:
                w.close()
    if not as_json and not quiet():
        _print_segments(table_rows, output)


def _print_segments(records, output):
    from rich import box
    from rich.console import Console
    from rich.table import Table

    console = Console()
    for rec in records:
        t = Table(title=f"{rec['video']}: {rec.get('count', len(rec['segments']))} segments, {rec['frames']} frames @ {rec['fps']:.3g} fps",
                  box=box.SIMPLE_HEAD, pad_edge=False, padding=(0, 1, 0, 1), collapse_padding=True)
        # fits an 80-column terminal (9 columns, the widest 12 characters); the CSV / JSON have every column
        cols = {"segment": "#", "start_timecode": "start", "end_timecode": "end", "start_frame": "first", "end_frame": "last",
                "frames": "frames", "keyframe": "key", "kind": "kind", "level": "level"}
        for c in cols.values():
            t.add_column(c, justify="right", no_wrap=True, min_width=len("coarse") if c == "level" else None)
        shown = rec["segments"] if len(rec["segments"]) <= 40 else rec["segments"][:20] + rec["segments"][-20:]
        for s in shown:
            t.add_row(*(str(s[c]) if s.get(c) is not None else "" for c in cols))
        console.print(t)
    if output:
        console.print(f"segments written to [bold]{output}[/bold]")


@cli.command()
@click.argument("video")
@click.option("-o", "--output", "--out", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Folder for the clips, VIDEO-001.mp4, VIDEO-002.mp4, ..., and segments.csv.")
@click.option("--format", "ext", type=click.Choice(["mp4", "avi"]), default="mp4", show_default=True,
              help="Container of the clips (OpenCV re-encodes: mp4v in mp4, MJPG in avi).")
@perception_options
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
    from ..io.clips import lossless_hint, write_clips
    from ..io.outputs import SEGMENT_COLUMNS, StreamingCSV, prepare_folder

    src = open_video(video, kw["fps"])  # a bad input fails before any folder is made
    folder = prepare_folder(out_dir)
    result = run_video(Perceiver(make_config(kw)), src, interactive())
    rows = result.segments
    total = result.frames
    with progress(f"{src.name}: writing clips", total, interactive()) as advance:
        paths = write_clips(video, rows, folder, "." + ext, on_frame=lambda: advance(1))
    table = StreamingCSV(folder / "segments.csv", SEGMENT_COLUMNS + ["clip"])
    for row, path in zip(rows, paths):
        table.write(row | {"clip": path.name})
    table.close()
    say(f"{len(paths)} clips in {out_dir}/ (segments.csv lists them)")
    say(lossless_hint(video, rows))


@cli.command()
@click.argument("videos", nargs=-1)
@click.option("-o", "--output", "--out", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Folder for keyframes, summary.csv, contact sheet and index.html (several videos: one subfolder each "
                   "and one index.html over all).")
@click.option("--blur-faces", is_flag=True, help="Blur faces (OpenCV's Haar cascade) in the saved keyframes.")
@click.option("-n", "--keyframes", "n_keyframes", type=click.IntRange(1, 10), default=1, show_default=True,
              help="Keyframes per segment: the best-predicted frame of each of N equal parts (1: Eq. 6 alone).")
@perception_options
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
    from ..io.outputs import SummaryWriter, prepare_folder, write_collection_index

    for v in videos:  # a bad input fails before any folder is made or any minute is spent
        open_video(v, kw["fps"]).close()
    stems = [Path(v).stem for v in videos]
    if len(set(stems)) < len(stems):
        raise InputError("two videos share a name (" + next(s for s in stems if stems.count(s) > 1) + "): summarize them apart")
    perceiver = Perceiver(replace(make_config(kw), keyframes=n_keyframes))
    done = []
    for v in videos:
        folder = Path(out_dir) if len(videos) == 1 else Path(out_dir) / Path(v).stem
        src = open_video(v, kw["fps"])
        writer = SummaryWriter(folder, src.name, blur_faces=blur_faces)
        try:
            result = run_video(perceiver, src, interactive(), keep_keyframes=True, on_signal=writer.add_signal, on_segment=writer.add)
        finally:
            writer.close()
            if len(videos) > 1 and writer.entries:  # the index over all stays current, even if interrupted
                done.append((src.name, folder.name, writer))
                write_collection_index(prepare_folder(out_dir), done)
        msg = f"{len(writer.entries)} keyframes of {len(result.segments)} segments in {folder}/ (open {folder}/index.html)"
        if blur_faces:
            msg += f"; {writer.faces} faces blurred"
        say(msg)
    if len(videos) > 1:
        say(f"{len(videos)} videos: open {out_dir}/index.html")


@cli.command()
@click.argument("videos", nargs=-1)
@click.option("-o", "--output", required=True, type=click.Path(), help="feats.npy: (T, 320, 7, 7) float32 (a batch: a folder).")
@click.option("--fps", type=click.FloatRange(0, None, min_open=True), default=None, help="Sample about this many frames per second [all].")
@click.option("--encoder", type=click.Choice(["lite0", "b0", "tiny"]), default="lite0", show_default=True,
              help="Visual encoder: lite0 (EfficientNet-Lite0, ImageNet weights shipped), b0 (needs --weights) or tiny (untrained, for tests).")
@click.option("--weights", type=click.Path(dir_okay=False), default=None,
              help="Encoder weights file (needed for b0).")
@click.option("--precision", type=click.Choice(["auto", "fp32", "bf16"]), default="fp32", show_default=True,
              help="Encoder arithmetic of the saved features; auto picks bf16 on CPUs with AMX/AVX512-BF16.")
@DEVICE_OPTION
@RUNTIME_OPTION
@batch_options
@handle_errors
def features(videos, output, fps, encoder, weights, precision, device, runtime, recursive, from_list, workers, ray_address, force):
    """Write encoder features f_t, (T, 320, 7, 7), for research use.

    Also writes OUT.frames.csv: row, frame, time.

    \b
    Example:
      ease features talk.mp4 -o talk.npy --fps 5
      ease features archive/ -r -o feats/ --fps 5      a batch: feats/<video>.npy each
    """
    need_videos(videos, from_list)
    check_device(device, runtime)
    if wants_batch(videos, recursive, from_list, workers, ray_address, force) or len(videos) > 1:
        run_batch_command("features", videos, output, {"encoder": encoder, "weights": weights, "precision": precision, "fps": fps,
                                                       "device": device, "runtime": runtime},
                          recursive=recursive, from_list=from_list, workers=workers, ray_address=ray_address, force=force)
        return
    video = videos[0]
    from ..core.encoder import FEATURE_SHAPE, Encoder
    from ..core.pipeline import encode_batches
    from ..io.outputs import write_features

    enc = Encoder(encoder, weights, precision, device, runtime)  # a bad --device fails before the video is opened
    src = open_video(video, fps)
    output_format(output, ("npy",))
    try:
        with progress(src.name, src.claimed_frames, interactive()) as advance:
            rows = write_features(encode_batches(enc, src, 8), output, Path(output).with_suffix(".frames.csv"), FEATURE_SHAPE,
                                  advance)
    finally:
        src.close()
    if rows == 0:
        raise InputError(f"{video}: no decodable frames")
    say(f"{rows} x {FEATURE_SHAPE} features written to {output}")


@cli.command()
@click.argument("inputs", nargs=-1, required=True)
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="predictor.pt")
@click.option("--epochs", type=click.IntRange(1, None), default=20, show_default=True,
              help="Passes over the training frames.")
@click.option("--seq-len", type=click.IntRange(2, None), default=16, show_default=True, help="Truncated BPTT length in frames.")
@click.option("--batch", type=click.IntRange(1, None), default=8, show_default=True,
              help="Sequences per optimiser step.")
@click.option("--lr", type=click.FloatRange(0, None, min_open=True), default=1e-3, show_default=True,
              help="Adam learning rate.")
@click.option("--lam", type=click.FloatRange(0, None), default=1.0, show_default=True, help="lambda of Eq. 1.")
@click.option("--tau", type=click.FloatRange(0, None, min_open=True), default=0.1, show_default=True, help="tau of Eq. 2.")
@click.option("--hidden", type=click.IntRange(4, 1024), default=64, show_default=True,
              help="Channels of the predictor's ConvLSTM state.")
@click.option("--fps", type=click.FloatRange(0, None, min_open=True), default=None,
              help="Train on about this many frames per second of each video [all].")
@click.option("--encoder", type=click.Choice(["lite0", "b0", "tiny"]), default="lite0", show_default=True,
              help="Visual encoder: lite0 (EfficientNet-Lite0, ImageNet weights shipped), b0 (needs --weights) or tiny (untrained, for tests).")
@click.option("--weights", type=click.Path(dir_okay=False), default=None,
              help="Encoder weights file (needed for b0).")
@click.option("--resume", is_flag=True, help="Continue from OUTPUT's checkpoint if it exists.")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed of initialisation, shuffling and the held-out split.")
@handle_errors
def train(inputs, output, **kw):
    """Train the predictor with the free-energy loss on videos or feature .npy files.

    The loss is Eq. 1 of the paper: global prediction error plus lambda times the
    uncertainty-weighted error.  The last 10% of each input is held out, and the run
    says whether the predictor beats the persistence predictor there.

    \b
    Examples:
      ease train clip1.mp4 clip2.mp4 -o predictor.pt --epochs 30
      ease train clip1.mp4 -o predictor.pt --epochs 60 --resume   after Ctrl-C
      ease segment talk.mp4 --predictor predictor.pt
    """
    from ..core.train import TrainConfig, completed_epochs, train_predictor

    cfg = TrainConfig(epochs=kw["epochs"], seq_len=kw["seq_len"], batch=kw["batch"], lr=kw["lr"], lam=kw["lam"],
                      tau=kw["tau"], hidden=kw["hidden"], seed=kw["seed"])
    from ..io.outputs import check_writable_file

    output_format(output, ("pt", "pth"))
    check_writable_file(output)
    feats = _load_training_features(inputs, kw)
    from ..io.outputs import write_loss_curve

    done = completed_epochs(output) if kw["resume"] else 0
    try:
        with progress("training", cfg.epochs, interactive(), completed=min(done, cfg.epochs)) as advance:
            try:
                result = train_predictor(feats, output, cfg, resume=kw["resume"], on_epoch=lambda e, loss, held, pers: advance(
                    1, rate=f"epoch {e}: loss {loss:.4g}, held out {held:.4g} (persistence {pers:.4g})"),
                    log=lambda m: click.echo(m, err=True))
            except ValueError as e:
                raise InputError(str(e)) from None
    except KeyboardInterrupt as e:
        res = getattr(e, "result", None)
        msg = f"ease: {e.args[0]}" if e.args else "ease: interrupted"
        if res and res["losses"]:  # the curves of the epochs that finished are kept too
            msg += f"; loss curve in {write_loss_curve(res['losses'], output, res['heldout'], res['persistence'])}"
        raise KeyboardInterrupt(msg) from None

    curve = write_loss_curve(result["losses"], output, result["heldout"], result["persistence"])
    say(f"predictor saved to {output}; loss {result['losses'][0]:.4g} -> {result['losses'][-1]:.4g} "
               f"over {len(result['losses'])} epochs; curve in {curve}")
    say(_verdict(result["heldout"], result["persistence"], cfg.holdout))


def _verdict(heldout: list[float], persistence: float, share: float) -> str:
    """One plain sentence: does the trained predictor beat f_hat = f_t on frames it never saw?"""
    import math

    if not heldout or not math.isfinite(heldout[-1]) or not math.isfinite(persistence):
        return "no held-out frames (inputs too short): cannot say whether the predictor beats persistence"
    gain = 1 - heldout[-1] / persistence
    where = f"on the held-out last {share:.0%} of each input"
    if gain > 0:
        return f"{where}: loss {heldout[-1]:.4g} against persistence's {persistence:.4g}: the predictor beats it by {gain:.1%}"
    return (f"{where}: loss {heldout[-1]:.4g} against persistence's {persistence:.4g}: the predictor does NOT beat "
            f"persistence ({-gain:.1%} worse)")


def _load_training_features(inputs, kw):
    import numpy as np

    from ..core.encoder import FEATURE_SHAPE, Encoder
    from ..core.pipeline import encode_batches

    enc = None
    out = []
    for path in inputs:
        if path.lower().endswith(".npy"):
            if not Path(path).is_file():
                raise InputError(f"{path}: no such file")
            try:
                arr = np.load(path, mmap_mode="r")
            except Exception as e:
                raise InputError(f"{path}: not a .npy feature file ({e})") from None
            if arr.ndim != 4 or tuple(arr.shape[1:]) != FEATURE_SHAPE:
                raise InputError(f"{path}: expected features of shape (T, 320, 7, 7), got {arr.shape}")
            out.append(np.asarray(arr, dtype=np.float16))  # training keeps features in half precision
            continue
        src = open_video(path, kw["fps"])
        enc = enc or Encoder(kw["encoder"], kw["weights"], "auto")
        chunks = []
        with progress(f"encoding {src.name}", src.claimed_frames, interactive()) as advance:
            for batch, feats in encode_batches(enc, src, 8):
                chunks.append(feats.numpy().astype(np.float16))  # half the memory
                advance(len(batch))
        src.close()
        out.append(np.concatenate(chunks))
    return out


@cli.command()
@click.argument("pred", type=click.Path())
@click.option("--gt", required=True, type=click.Path(), help="Annotations CSV.")
@click.option("--tolerance", default=None, help="Extra window: frames (5f) or seconds (0.5s).")
@click.option("--gebd", is_flag=True, help="Also report Kinetics-GEBD relative thresholds (0.05..0.5 of video length).")
@click.option("--sweep", is_flag=True, help="Print F1 against tolerance.")
@click.option("--sweep-plot", type=click.Path(dir_okay=False), help="Plot the sweep to FILE.png.")
@click.option("--missing", type=click.Choice(["zero", "skip"]), default="zero", show_default=True,
              help="Videos in only one of the files: score as nothing found (zero) or leave out (skip).")
@click.option("--fps", type=click.FloatRange(0, None, min_open=True), default=None, help="Frame rate, when frames and seconds must be converted.")
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
@click.option("--csv", "csv_out", type=click.Path(dir_okay=False), help="Write per-video rows to FILE.csv.")
@click.option("-o", "--output", type=click.Path(dir_okay=False),
              help="OUT.csv: per-video rows (as --csv); OUT.json: the whole report (as --json prints it).")
@click.option("--level", type=click.Choice(["coarse", "medium", "fine"]), default=None,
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

    json_out = None
    if output:
        kind = output_format(output, ("csv", "json"))
        csv_out, json_out = (output, None) if kind == "csv" else (csv_out, output)
    run_score(pred, gt, tolerance, gebd, sweep, sweep_plot, missing, fps, as_json, csv_out, level, json_out)


@cli.command()
@click.option("-o", "--output", "--out", "out_dir", type=click.Path(file_okay=False), default="ease-demo", show_default=True,
              help="Folder for the demo clip, its segments, plot and keyframes.")
@click.option("--encoder", type=click.Choice(["lite0", "tiny"]), default="lite0", show_default=True,
              help="Visual encoder: lite0 (EfficientNet-Lite0, ImageNet weights shipped) or tiny (untrained, for tests).")
@handle_errors
def demo(out_dir, encoder):
    """Run segment, summarize and score on the bundled example.

    \b
    Example:
      ease demo --out ease-demo/
    """
    from ..demo import run_demo

    run_demo(out_dir, encoder)


@cli.group()
def sim():
    """The built-in PanCrop simulator: a pan/tilt/zoom camera over a 2-D scene.

    \b
    Examples:
      ease sim list
      ease sim render City-L2 -o city.mp4 --steps 250
    """


@sim.command("list")
def sim_list():
    """Name the environments and their levels.

    \b
    Example:
      ease sim list
    """
    from ..track import ENV_IDS
    from ..track.world import LAYOUTS, LEVELS

    for name, lay in LAYOUTS.items():
        click.echo(f"{name:10s} {'outdoor' if lay.outdoor else 'indoor '}  props {lay.props:2d}, distractors {lay.distractors}"
                   f" ({lay.lookalikes} dressed like the target)")
    for i, lev in enumerate(LEVELS):
        click.echo(f"L{i}: appearance {'random' if lev.appearance else 'fixed '}, lighting {'drifts' if lev.lighting else 'fixed '}, "
                   f"textures {'random' if lev.textures else 'layout'}, target speed x{lev.motion:g}, noise {lev.noise:g}")
    click.echo("ids: " + ", ".join(ENV_IDS))


@sim.command("render")
@click.argument("env")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Scene and script seed: the same seed renders the same clip.")
@click.option("--steps", type=click.IntRange(2, None), default=500, show_default=True,
              help="Frames to render (25 per second).")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="clip.mp4 (truth goes to clip.gt.csv)")
@click.option("--camera", type=click.Choice(["fixed", "scripted", "follow"]), default="follow", show_default=True,
              help="fixed: never moves; scripted: pans on a schedule; follow: keeps the target in view (from the truth).")
@click.option("--size", type=click.IntRange(32, 1024), default=224, show_default=True,
              help="View side in pixels.")
@click.option("--scene", type=click.Path(dir_okay=False, exists=True), help="Your own image or video as the backdrop.")
@handle_errors
def sim_render(env, seed, steps, output, camera, size, scene):
    """Write a clip and its true event boundaries (the target's actions), for `ease segment` and `ease score`.

    ENV: Room, City or UrbanCity, with a level L0-L4 (Room = Room-L0; see `ease sim list`).

    \b
    Example:
      ease sim render City-L2 --seed 3 -o city.mp4 && ease segment city.mp4 -o s.csv && ease score s.csv --gt city.gt.csv
    """
    from ..io.outputs import check_video_file
    from ..track.recording import render_clip

    check_video_file(output)
    with progress("rendering", steps - 1, interactive()) as advance:
        truth = render_clip(env_id(env), seed, steps, output, camera, size, scene, on_step=lambda t: advance(1))
    say(f"{output}: {steps} frames; true boundaries in {truth}")


@sim.command("play")
@click.argument("env")
@click.option("--policy", type=click.Choice(["random", "scripted"]), default="scripted", show_default=True,
              help="Who moves the camera: random actions or the scripted follower.")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="The agent's view beside the whole scene, as a video (.mp4 or .avi).")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Episode seed.")
@click.option("--steps", type=click.IntRange(1, None), default=500, show_default=True,
              help="Steps to play (25 per second).")
@click.option("--size", type=click.IntRange(32, 1024), default=224, show_default=True,
              help="View side in pixels.")
@click.option("--scene", type=click.Path(dir_okay=False, exists=True), help="Your own image or video as the backdrop.")
@handle_errors
def sim_play(env, policy, output, seed, steps, size, scene):
    """Record what the agent sees beside an overview of the scene (view, target, reward).

    \b
    Example:
      ease sim play UrbanCity --policy random -o run.mp4
    """
    from ..io.outputs import check_video_file
    from ..track.recording import play

    check_video_file(output)
    with progress("playing", steps, interactive()) as advance:
        stats = play(env_id(env), policy, output, seed, steps, size, scene, on_step=lambda t: advance(1))
    end = "target lost" if stats["terminated"] else ("step limit" if stats["truncated"] else "steps asked")
    say(f"{output}: {stats['steps']} steps, return {stats['return']:+.1f} ({end})")


from .hardware import sim_serve  # noqa: E402
from .track import track  # noqa: E402  (the group lives in its own module)

sim.add_command(sim_serve)

cli.add_command(track)
add_verbosity_options(cli)  # -q / -v on every command


def main():
    """Entry point: click usage errors become one line on stderr and exit 2."""
    try:
        cli.main(standalone_mode=False)
    except click.exceptions.NoArgsIsHelpError as e:
        click.echo(e.ctx.get_help() if e.ctx else str(e))
        sys.exit(2)
    except click.UsageError as e:
        cmd = e.ctx.command_path if e.ctx else "ease"
        fail(f"{e.format_message()} (see `{cmd} --help`)")
    except click.exceptions.Abort:
        click.echo("ease: interrupted", err=True)
        sys.exit(130)
    except click.ClickException as e:
        fail(e.format_message())
    except click.exceptions.Exit as e:
        sys.exit(e.exit_code)


if __name__ == "__main__":
    main()
