"""Many videos in one run: every core of one machine, or a Ray cluster; resumable.

``run_batch(spec, videos, ...)`` runs one *task* (segment, summarize or features) on each
video and yields one record per video as it finishes.  Each worker builds its models once
(one Perceiver or Encoder per process) with ``spec.threads`` torch threads, reads one
video, writes that video's outputs under ``spec.out_dir`` -- each to a temporary name,
then renamed, so a killed run leaves no half file under a final name -- and returns a
plain dict; only the parent writes the manifest.

The manifest, ``out_dir/manifest.jsonl``, has one line per finished attempt: the video's
path, size and modification time, the settings' key, status (done; failed, with its one
line; partial: begun when the run was interrupted), the outputs, frames and seconds.  A video whose last line says done, with
the same size, time and settings and its outputs still there, is skipped on the next run;
everything else -- failed, interrupted, changed, never started -- is run again (``force``
redoes all).

Executors: ``serial`` (in this process), ``process`` (a spawn-started process pool) and
``ray`` (tasks on a Ray cluster, imported only then).  Every video starts from the same
initial predictor and adapts on its own frames only, so results do not depend on the
number of workers or nodes.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import signal
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path

from .errors import EaseError
from .io.inputs import VideoInput
from .logs import log_to_stderr

MANIFEST = "manifest.jsonl"
TASKS = ("segment", "summarize", "features")


@dataclass(frozen=True)
class BatchSpec:
    """What every worker needs (picklable): the task, its settings, where outputs go."""

    task: str
    config: dict  # PerceptionConfig fields (segment, summarize) or {encoder, weights, precision, fps} (features)
    out_dir: str
    options: dict = field(default_factory=dict)  # e.g. {"blur_faces": True}
    threads: int = 1  # torch threads per worker

    def key(self) -> str:
        """Settings that change the outputs: a video done under other settings is done again."""
        # a file named in the settings (--predictor, --weights) counts by what it holds now, not only by its path:
        # a predictor retrained into the same path makes other outputs
        files = {k: file_state(Path(v)) for k in ("predictor", "weights") if (v := self.config.get(k)) and Path(v).is_file()}
        text = json.dumps({"task": self.task, "config": self.config, "options": self.options} | ({"files": files} if files else {}),
                          sort_keys=True, default=str)
        return hashlib.sha1(text.encode()).hexdigest()[:12]


# ---------------------------------------------------------------- the manifest
def file_state(path: Path) -> tuple[int, int]:
    st = path.stat()
    return st.st_size, st.st_mtime_ns


class Manifest:
    def __init__(self, folder: str | Path):
        self.path = Path(folder) / MANIFEST
        self.last: dict[str, dict] = {}
        if self.path.is_file():
            for line in self.path.read_text().splitlines():
                try:
                    rec = json.loads(line)
                    self.last[rec["video"]] = rec
                except (ValueError, KeyError, TypeError):
                    continue  # a line cut by a crash: that video is simply done again

    def is_current(self, video: VideoInput, key: str) -> bool:
        rec = self.last.get(str(video.path))
        if not rec or rec.get("status") != "done" or rec.get("settings") != key:
            return False
        try:
            size, mtime = file_state(video.path)
        except OSError:
            return False
        outputs = [Path(self.path.parent) / o for o in rec.get("outputs", [])]
        return rec.get("size") == size and rec.get("mtime_ns") == mtime and all(o.exists() for o in outputs)

    def append(self, record: dict) -> None:
        with open(self.path, "a") as fh:
            fh.write(json.dumps(record) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        self.last[record["video"]] = record


# ---------------------------------------------------------------- atomic outputs
def partial_path(final: Path) -> Path:
    """Where ``final`` is written before it is renamed into place (same folder, same suffix)."""
    return final.with_name(f".{final.stem}.partial{final.suffix}")


def commit(partial: Path, final: Path) -> None:
    if final.is_dir() and partial.is_dir():
        shutil.rmtree(final)
    os.replace(partial, final)


FEATURE_FILES = (".npy", ".frames.csv", ".thumbs.npy", ".changes.csv")  # io.features.sidecars: what `ease features` writes


def partial_outputs(spec: BatchSpec, video: VideoInput) -> list[Path]:
    """What a task writes for ``video`` before its outputs are complete (each task below writes these)."""
    out = Path(spec.out_dir)
    if spec.task == "summarize":  # a folder per video, beside where it goes (day2/c -> day2/.c.partial)
        final = out / video.name
        return [final.with_name(f".{final.name}.partial")]
    finals = {"segment": (".csv", ".json"), "features": FEATURE_FILES}.get(spec.task, ())
    return [partial_path(out / f"{video.name}{ext}") for ext in finals]


# ---------------------------------------------------------------- the tasks (run inside a worker)
_cache: dict = {}


def _cached(spec: BatchSpec, build):
    """The worker's one model for these settings, built on its first video."""
    key = spec.key()  # the task is part of the key
    if key not in _cache:
        _cache.clear()
        _cache[key] = build()
    return _cache[key]


def _perceiver(spec: BatchSpec):
    from .core.pipeline import Perceiver, PerceptionConfig

    return _cached(spec, lambda: Perceiver(PerceptionConfig(**spec.config)))


def _segment(spec: BatchSpec, video: VideoInput, on_frames) -> tuple[list[str], int, dict]:
    from .api import segment
    from .io.outputs import SEGMENT_COLUMNS, StreamingCSV

    out = Path(spec.out_dir)
    csv_final, json_final = out / f"{video.name}.csv", out / f"{video.name}.json"
    csv_final.parent.mkdir(parents=True, exist_ok=True)
    counter = _Counter(on_frames)
    result = segment(str(video.path), perceiver=_perceiver(spec), keep_signals=False, on_signal=counter)
    # the object `ease segment VIDEO --json` prints ("video": the file's name, as in its rows), and the
    # batch name that tells apart two videos of one name in different folders (day1/cam, day2/cam)
    rec = result.to_json() | {"name": video.name}
    w = StreamingCSV(partial_path(csv_final), SEGMENT_COLUMNS)
    for row in result.segments:  # the rows `ease segment VIDEO -o OUT.csv` writes, unchanged
        w.write(row)
    w.close()
    partial_path(json_final).write_text(json.dumps(rec) + "\n")
    commit(partial_path(csv_final), csv_final)
    commit(partial_path(json_final), json_final)
    counter.flush()
    return [f"{video.name}.csv", f"{video.name}.json"], result.frames, {"segments": len(result.segments)}


def _summarize(spec: BatchSpec, video: VideoInput, on_frames) -> tuple[list[str], int, dict]:
    from .api import segment
    from .io.outputs import SummaryWriter

    final = Path(spec.out_dir) / video.name
    (work,) = partial_outputs(spec, video)
    if work.exists():
        shutil.rmtree(work)
    work.parent.mkdir(parents=True, exist_ok=True)
    counter = _Counter(on_frames)
    writer = None
    try:
        up = "../" * len(Path(video.name).parts) + "index.html"  # DIR/index.html from DIR/day1/cam/index.html
        writer = SummaryWriter(work, video.path.name, blur_faces=bool(spec.options.get("blur_faces")), up=up)
        result = segment(str(video.path), perceiver=_perceiver(spec), keep_keyframes=True, keep_signals=False,
                         on_signal=lambda s: (writer.add_signal(s), counter(s)), on_segment=writer.add)
        writer.close()
    except BaseException:  # Ctrl-C or a failure: no half-written folder is left behind (a re-run does the video again)
        try:
            if writer is not None:
                writer.close()  # the files it holds open; what it writes is deleted next
        except Exception:  # noqa: S110 -- already failing: the first error is the one to report
            pass
        finally:
            shutil.rmtree(work, ignore_errors=True)
        raise
    commit(work, final)
    counter.flush()
    return [video.name], result.frames, {"segments": len(result.segments), "keyframes": len(writer.entries),
                                         "entries": writer.entries, "faces": writer.faces, "blurred": writer.blur is not None}


def _features(spec: BatchSpec, video: VideoInput, on_frames) -> tuple[list[str], int, dict]:
    from .core.encoder import FEATURE_SHAPE, Encoder
    from .core.pipeline import encode_batches
    from .io.outputs import write_features
    from .io.video import VideoError, VideoSource

    cfg = spec.config
    encoder = _cached(spec, lambda: Encoder(cfg["encoder"], cfg.get("weights"), cfg.get("precision", "fp32"), cfg.get("device", "auto"), cfg.get("runtime", "auto")))
    npy, frames_csv, thumbs, changes = (Path(spec.out_dir) / f"{video.name}{ext}" for ext in FEATURE_FILES)
    npy.parent.mkdir(parents=True, exist_ok=True)
    src = VideoSource(str(video.path), fps=cfg.get("fps"))
    pictures = cfg.get("thumbnails", True)
    try:
        rows = write_features(encode_batches(encoder, src, 8), partial_path(npy), partial_path(frames_csv), FEATURE_SHAPE,
                              lambda batch: on_frames(len(batch)), encoder=encoder.name, video=src.name, fps=src.fps,
                              rate=src.rate, dtype=cfg.get("dtype", "float32"),
                              thumbs_path=partial_path(thumbs) if pictures else None,
                              changes_path=partial_path(changes) if pictures else None)
        if rows == 0:
            raise VideoError(f"{video.path}: no decodable frames")
    except BaseException:  # Ctrl-C or a failure: no half-written files are left behind
        for part in partial_outputs(spec, video):
            part.unlink(missing_ok=True)
        raise
    finally:
        src.close()
    for old in (thumbs, changes):  # an earlier run's (--force): gone before its features are, never read with others
        old.unlink(missing_ok=True)
    done = []
    for final in (npy, frames_csv, thumbs, changes):  # a failure between two renames leaves the features alone, valid
        if partial_path(final).exists():
            commit(partial_path(final), final)
            done.append(final.name)
    return done, rows, {}


RUNNERS = {"segment": _segment, "summarize": _summarize, "features": _features}


class _Counter:
    """Reports processed frames to the parent in steps of 25 (a queue put per frame would cost)."""

    def __init__(self, on_frames):
        self.on_frames, self.pending = on_frames, 0

    def __call__(self, sig) -> None:
        self.pending += 1
        if self.pending >= 25:
            self.flush()

    def flush(self) -> None:
        if self.pending:
            self.on_frames(self.pending)
            self.pending = 0


def _known_errors() -> tuple:
    from .core.encoder import EncoderError
    from .core.predictor import CheckpointError
    from .io.outputs import OutputError
    from .io.video import VideoError

    return (EaseError, VideoError, EncoderError, CheckpointError, OutputError)


def process_video(spec: BatchSpec, video: VideoInput, on_frames: Callable[[int], None] = lambda n: None) -> dict:
    """Run ``spec.task`` on one video; -> its manifest record.  Never raises for a bad video."""
    started = time.perf_counter()
    rec = {"video": str(video.path), "name": video.name, "task": spec.task, "settings": spec.key()}
    try:
        rec["size"], rec["mtime_ns"] = file_state(video.path)
        outputs, frames, extra = RUNNERS[spec.task](spec, video, on_frames)
        rec.update(status="done", outputs=outputs, frames=frames, **extra)
    except _known_errors() as e:
        rec.update(status="failed", error=_one_line(e))
    except OSError as e:
        rec.update(status="failed", error=f"{e.filename}: {e.strerror}" if e.filename and e.strerror else _one_line(e))
    except Exception as e:  # noqa: BLE001  one bad file never stops the batch
        rec.update(status="failed", error=f"{type(e).__name__}: {_one_line(e)}")
    rec["seconds"] = round(time.perf_counter() - started, 3)
    rec["worker"] = os.getpid()
    return rec


def _one_line(e: BaseException) -> str:
    return next((ln.strip() for ln in str(e).splitlines() if ln.strip()), type(e).__name__)


# ---------------------------------------------------------------- executors
_queue = None


def _init_worker(threads: int, queue, log_level: int = logging.WARNING) -> None:
    import cv2
    import torch

    global _queue
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and stops the pool
    # ... with SIGTERM (terminate()), which must end a worker at once and quietly, not raise a KeyboardInterrupt in it as
    # the CLI's handler does (a spawned worker starts with the default; a forked one would inherit the CLI's)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    log_to_stderr(log_level)  # -q / -v reach the workers' warnings too, worded as the CLI's ("warning: ...")
    torch.set_num_threads(threads)
    cv2.setNumThreads(1)
    _queue = queue


def _pool_task(spec: BatchSpec, video: VideoInput) -> dict:
    return process_video(spec, video, on_frames=lambda n: _queue.put(n) if _queue is not None else None)


def _serial(spec, todo, workers, on_frames, address, inflight) -> Iterator[dict]:
    import torch

    old = torch.get_num_threads()
    torch.set_num_threads(spec.threads)
    try:
        for video in todo:
            inflight.add(video)
            rec = process_video(spec, video, on_frames)
            inflight.discard(video)
            yield rec
    finally:
        torch.set_num_threads(old)


def _process(spec, todo, workers, on_frames, address, inflight) -> Iterator[dict]:
    import multiprocessing as mp
    import queue as queue_mod
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    ctx = mp.get_context("spawn")  # no fork after torch has started its threads
    frames = ctx.Queue()
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker,
                               initargs=(spec.threads, frames, logging.getLogger("ease").getEffectiveLevel()))
    pending = {pool.submit(_pool_task, spec, v): v for v in todo}
    clean = False
    try:
        while pending:
            done, _ = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
            inflight.clear()
            inflight.update(v for f, v in pending.items() if f.running() and f not in done)
            while True:
                try:
                    on_frames(frames.get_nowait())
                except queue_mod.Empty:
                    break
            for fut in done:
                video = pending.pop(fut)
                try:
                    yield fut.result()
                except Exception as e:  # noqa: BLE001  a worker that died (killed, out of memory)
                    yield {"video": str(video.path), "name": video.name, "task": spec.task, "settings": spec.key(),
                           "status": "failed", "error": f"worker died: {_one_line(e) or type(e).__name__}"}
        clean = True
    finally:
        if not clean:  # Ctrl-C or an error: stop the workers now, do not finish the queue
            procs = list(getattr(pool, "_processes", {}).values())
            for p in procs:
                p.terminate()
            for p in procs:  # gone before their half-written files are removed (run_batch)
                p.join(timeout=5)
        pool.shutdown(wait=clean, cancel_futures=True)


def _ray(spec, todo, workers, on_frames, address, inflight) -> Iterator[dict]:
    try:
        import ray
    except ImportError:
        raise EaseError("--ray needs Ray: pip install -e \".[ray]\" (or pip install ray)") from None
    started_here = not ray.is_initialized()
    if started_here:
        import logging

        # Ray's own INFO lines ("Started a local Ray instance") are not the run's to say
        kwargs = {"include_dashboard": False, "log_to_driver": False, "ignore_reinit_error": True, "logging_level": logging.WARNING}
        if address in (None, "", "local"):
            ray.init(num_cpus=workers, **kwargs)
        else:
            _check_reachable(address)
            ray.init(address=address, **kwargs)
    refs: dict = {}
    try:
        task = ray.remote(num_cpus=spec.threads)(process_video)
        refs = {task.remote(spec, v): v for v in todo}
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1, timeout=0.5)
            for ref in ready:
                video = refs.pop(ref)
                try:
                    rec = ray.get(ref)
                except Exception as e:  # noqa: BLE001  a node or worker that died
                    rec = {"video": str(video.path), "name": video.name, "task": spec.task, "settings": spec.key(),
                           "status": "failed", "error": f"ray task failed: {_one_line(e)}"}
                on_frames(rec.get("frames", 0) or 0)
                yield rec
    finally:
        for ref in refs:  # interrupted: what has not finished is cancelled
            ray.cancel(ref, force=True)
        if started_here:
            ray.shutdown()


def _check_reachable(address: str, timeout: float = 5.0) -> None:
    """An address of a cluster (HOST:PORT, or ray://HOST:PORT) that takes no connection is one line now:
    Ray itself would retry for minutes and fill the terminal with its log."""
    import socket

    hostport = address.split("://", 1)[-1]
    host, sep, port = hostport.rpartition(":")
    if address == "auto" or not sep or not port.isdigit():
        return  # "auto", or a form Ray resolves itself
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as e:
        raise EaseError(f"--ray {address}: no Ray cluster answers there ({e.strerror or e}); start one with "
                        "`ray start --head`, or give --ray alone for a local instance") from None


EXECUTORS = {"serial": _serial, "process": _process, "ray": _ray}


@dataclass
class BatchResult:
    done: int = 0
    failed: int = 0
    partial: int = 0  # not finished when the run was interrupted
    skipped: int = 0  # already done and unchanged
    frames: int = 0
    seconds: float = 0.0
    failures: list = field(default_factory=list)  # (video, error)
    records: list = field(default_factory=list)

    def as_dict(self) -> dict:
        return {k: v for k, v in asdict(self).items() if k != "records"}


def run_batch(spec: BatchSpec, videos: list[VideoInput], *, workers: int = 1, executor: str = "process",
              address: str | None = None, force: bool = False, on_record: Callable[[dict], None] | None = None,
              on_frames: Callable[[int], None] = lambda n: None,
              on_plan: Callable[[int, int], None] = lambda todo, skipped: None,
              on_skipped: Callable[[VideoInput], None] | None = None) -> BatchResult:
    """Run the batch; the manifest is written as each video finishes.  KeyboardInterrupt marks the
    videos in flight as partial and re-raises (a re-run goes on from there)."""
    if spec.task not in RUNNERS:
        raise ValueError(f"unknown task {spec.task!r}")
    for v in videos:  # every output goes inside out_dir (io.inputs names videos so): a name that leads out is refused
        if Path(v.name).is_absolute() or ".." in Path(v.name).parts or not v.name:
            raise EaseError(f"{v.path}: its outputs would be named {v.name!r}, outside {spec.out_dir}")
    Path(spec.out_dir).mkdir(parents=True, exist_ok=True)
    manifest = Manifest(spec.out_dir)
    key = spec.key()
    result = BatchResult()
    todo = []
    for v in videos:
        if not force and manifest.is_current(v, key):
            result.skipped += 1
            if on_skipped:
                on_skipped(v)
        else:
            todo.append(v)
    on_plan(len(todo), result.skipped)
    if executor == "process" and (workers <= 1 or len(todo) <= 1):
        executor = "serial"  # a pool of one would only add its start-up
    started = time.perf_counter()
    finished: set[str] = set()
    succeeded: set[str] = set()
    interrupted = False
    existed = {f for v in todo for f in (Path(spec.out_dir) / v.name).parents if f.is_dir()}  # never pruned
    inflight: set = set()  # videos being worked on now, for the manifest if the run is interrupted
    try:
        for rec in EXECUTORS[executor](spec, todo, max(1, workers), on_frames, address, inflight):
            manifest.append(rec)
            finished.add(rec["video"])
            result.records.append(rec)
            if rec["status"] == "done":
                succeeded.add(rec["video"])
                result.done += 1
                result.frames += rec.get("frames", 0)
            else:
                result.failed += 1
                result.failures.append((rec["video"], rec.get("error", "")))
            if on_record:
                on_record(rec)
    except KeyboardInterrupt:
        interrupted = True
        for v in sorted(inflight, key=lambda v: v.name):  # begun, not finished: a re-run does them again
            manifest.append({"video": str(v.path), "name": v.name, "task": spec.task, "settings": key, "status": "partial",
                             "error": "interrupted"})
            for path in partial_outputs(spec, v):  # a worker stopped mid-video cannot clean up after itself
                if path.is_dir():
                    shutil.rmtree(path, ignore_errors=True)
                else:
                    path.unlink(missing_ok=True)
        result.partial = sum(str(v.path) not in finished for v in todo)
        raise
    finally:
        result.seconds = time.perf_counter() - started
        # a video named day1/cam that failed leaves day1/ empty; pruned here, once no worker can still write there
        # (a cancelled Ray task may still be running after an interrupt: nothing is pruned then)
        if not (interrupted and executor == "ray"):
            _prune_empty_folders(Path(spec.out_dir), [v.name for v in todo if str(v.path) not in succeeded], existed)
    return result


def _prune_empty_folders(out_dir: Path, names: list[str], keep: set[Path]) -> None:
    """Remove the empty folders this run made for the outputs of ``names``, up to out_dir (never one in ``keep``)."""
    for name in names:
        folder = (out_dir / name).parent
        while folder not in keep and out_dir in folder.parents:
            try:
                folder.rmdir()  # only an empty folder goes; one that holds another video's outputs stays
            except OSError:
                break
            folder = folder.parent
