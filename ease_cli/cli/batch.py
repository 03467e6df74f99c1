"""Batch mode of `ease segment`, `ease summarize` and `ease features`: folders, globs and lists of
videos, resumable through a manifest, on every core (--workers) or a Ray cluster (--ray)."""

from __future__ import annotations

import os

import click

from .common import LOG, InputError, apply_options, interactive, progress, quiet, say


def batch_options(fn):
    opts = [
        click.option("--recursive", "-r", is_flag=True, help="Also look for videos in the subfolders of FOLDER inputs."),
        click.option("--from-list", type=click.Path(dir_okay=False), metavar="FILE",
                     help="Also the videos listed in FILE, one path per line (relative to FILE's folder; # comments)."),
        click.option("--workers", type=click.IntRange(1, 512), default=None,
                     help="Videos processed at once (a batch) [all cores, one torch thread each]."),
        click.option("--ray", "ray_address", is_flag=False, flag_value="local", default=None, metavar="[ADDRESS]",
                     help="Run the batch as Ray tasks: no ADDRESS starts a local Ray for the run, auto joins $RAY_ADDRESS, "
                          "HOST:PORT joins that cluster (outputs must be on storage every node sees)."),
        click.option("--force", is_flag=True, help="Redo the videos the batch manifest says are done."),
    ]
    return apply_options(fn, opts)


def need_videos(videos, from_list) -> None:
    if not videos and not from_list:
        raise InputError("say which videos: VIDEO..., a FOLDER, a glob ('clips/*.mp4') or --from-list FILE")


def wants_batch(inputs, recursive, from_list, workers, ray_address, force) -> bool:
    """A batch: a folder, a glob or a list among the inputs, or any batch option."""
    from pathlib import Path

    from ..io.inputs import _is_glob

    return bool(recursive or from_list or workers or ray_address or force
                or any(Path(i).is_dir() or (_is_glob(i) and not Path(i).exists()) for i in inputs))


def run_batch_command(task: str, inputs, out_dir, config: dict, *, options=None, recursive=False, from_list=None,
                      workers=None, ray_address=None, force=False, as_json=False) -> None:
    """Expand the inputs, run the batch with one progress bar, print the summary; exit 1 if any video failed."""
    from pathlib import Path

    from ..batch import MANIFEST, BatchSpec, run_batch
    from ..io.inputs import expand_inputs
    from ..io.outputs import plural, prepare_folder

    found = expand_inputs(list(inputs), recursive=recursive, from_list=from_list)  # first: what the inputs are
    if not out_dir:
        raise InputError(f"a batch writes each video's outputs into a folder: give -o FOLDER (`ease {task} ... -o results/`)")
    if Path(out_dir).suffix.lower() in (".csv", ".json", ".npy"):
        raise InputError(f"-o {out_dir}: a batch writes into a folder, not one file (one output per video, and {MANIFEST})")
    prepare_folder(out_dir, typed=True)
    cores = os.cpu_count() or 1
    executor = "ray" if ray_address else "process"
    workers = workers or cores
    threads = max(1, cores // workers) if executor == "process" else 1
    spec = BatchSpec(task, config, str(Path(out_dir).resolve()), options or {}, threads)
    LOG.info(f"{plural(len(found), 'video')}, {workers} workers x {threads} torch threads ({executor}); outputs in {out_dir}")
    frames_done = {"n": 0}
    import time

    started = time.perf_counter()
    state = {"advance": None}
    shown = interactive()

    def on_plan(todo, skipped):
        if skipped:
            say(f"{skipped} of {plural(len(found), 'video')} already done and unchanged (--force redoes them)", err=as_json)

    def on_frames(n):
        frames_done["n"] += n
        if state["advance"]:
            rate = frames_done["n"] / max(time.perf_counter() - started, 1e-9)
            state["advance"](0, rate=f"{rate:.0f} frames/s")

    def echo_json(name):  # --json: the object each video's run stored, one line each
        if as_json and task == "segment":
            click.echo(Path(out_dir, f"{name}.json").read_text().strip())

    def on_skipped(v):  # a resumed run's JSON stream still holds every video, the ones done before included
        echo_json(v.name)

    def on_record(rec):
        if state["advance"]:
            state["advance"](1)
        if rec["status"] != "done":
            error = rec.get("error", "failed")
            LOG.warning(error if str(error).startswith(str(rec["video"])) else f"{rec['video']}: {error}")  # the path once
        if rec["status"] == "done":
            echo_json(rec["name"])

    try:
        with progress(f"{task}: {plural(len(found), 'video')}", len(found), shown) as advance:
            state["advance"] = advance
            result = run_batch(spec, found.videos, workers=workers, executor=executor, address=ray_address, force=force,
                               on_record=on_record, on_frames=on_frames,
                               on_plan=lambda todo, skipped: (advance(skipped), on_plan(todo, skipped)), on_skipped=on_skipped)
    except KeyboardInterrupt:
        index = task == "summarize" and _write_index(out_dir, spec)  # over the videos finished so far
        if not (Path(out_dir) / MANIFEST).is_file():
            raise KeyboardInterrupt("ease: interrupted before any video was begun: nothing to keep") from None
        raise KeyboardInterrupt(f"ease: interrupted; the videos finished so far are kept ({Path(out_dir) / MANIFEST}"
                                + (f", {index}" if index else "") + "); run the same command again to go on (a video stopped part-way starts "
                                "again from its first frame)") from None
    took = max(result.seconds, 1e-9)
    parts = [f"{result.done} done"] + ([f"{result.failed} failed"] if result.failed else []) + \
            ([f"{result.skipped} already done"] if result.skipped else [])
    line = f"{task}: {plural(len(found), 'video')}: {', '.join(parts)}"
    if result.done:  # a re-run with nothing left to do has no rate to report
        line += (f"; {result.frames:,} frames in {result.seconds:.1f} s "
                 f"({result.frames / took:.0f} frames/s, {result.done / took:.2f} videos/s)")
    if found.skipped:
        line += f"; {plural(found.skipped, 'non-video file')} skipped"
    if not quiet():
        click.echo(line + f"; manifest {Path(out_dir) / MANIFEST}", err=as_json)
    if task == "summarize":
        _write_index(out_dir, spec)
    if result.failed:
        raise BatchFailed(f"{result.failed} of {plural(len(found), 'video')} failed (see {'' if quiet() else 'the warnings above and '}{Path(out_dir) / MANIFEST})")


class BatchFailed(InputError):
    """Some videos of a batch failed; the rest are done: exit 1."""

    exit_code = 1


def _write_index(out_dir, spec):
    """One index.html over every video summarized in the folder (this run's and earlier ones'); its path, or None."""
    from pathlib import Path
    from types import SimpleNamespace

    from ..batch import Manifest
    from ..io.outputs import write_collection_index

    rows, failed = [], []
    for rec in Manifest(out_dir).last.values():
        if rec.get("status") == "done" and rec.get("task") == "summarize" and (Path(out_dir) / rec["name"]).is_dir():
            w = SimpleNamespace(entries=rec.get("entries", []), faces=rec.get("faces", 0), blur=True if rec.get("blurred") else None)
            rows.append((rec["name"], rec["name"], w))
        elif rec.get("status") == "failed" and rec.get("task") == "summarize":
            failed.append((rec.get("name") or rec.get("video", "?"), rec.get("error", "failed")))
    return write_collection_index(Path(out_dir), sorted(rows, key=lambda r: r[0]), sorted(failed)) if rows else None

