"""One video file per segment: what `ease split` writes.

A second pass over the video after segmenting it: every original frame goes to the clip
of the segment it belongs to (segments tile the video), so nothing is held in memory but
the open writer.  OpenCV re-encodes (mp4v in .mp4, MJPG in .avi): quick and dependency
free, not lossless.  For lossless cuts on keyframes use ffmpeg with the cut times
(``ease segment --export ffmpeg-cuts``).
"""

from __future__ import annotations

import csv
import re
import shlex
import shutil
from collections.abc import Callable
from pathlib import Path

import cv2

from .exports import ffmpeg_cuts
from .outputs import OutputError
from .video import VideoSource

FOURCC = {".mp4": "mp4v", ".avi": "MJPG", ".mov": "mp4v", ".mkv": "mp4v"}


def clip_name(video: str | Path, number: int, ext: str) -> str:
    return f"{Path(video).stem}-{number + 1:03d}{ext}"


def earlier_clips(folder: str | Path, video: str | Path) -> list[Path]:
    """The clips of ``video`` that an earlier `ease split` into ``folder`` wrote, to be replaced, not
    mixed with this run's (as `ease summarize` replaces an earlier summary's keyframes): the files its
    ``segments.csv`` lists in the ``clip`` column that are named as this video's clips are
    (``VIDEO-NNN.mp4``/``.avi``) and lie in ``folder``.  Nothing else in the folder is touched."""
    folder = Path(folder)
    table = folder / "segments.csv"
    try:
        with open(table, newline="") as fh:
            reader = csv.DictReader(fh)
            if "clip" not in (reader.fieldnames or ()):
                return []  # not a table `ease split` wrote
            listed = [row.get("clip") or "" for row in reader]
    except (OSError, UnicodeDecodeError, csv.Error):
        return []
    pattern = re.compile(re.escape(Path(video).stem) + r"-\d{3,}(" + "|".join(re.escape(e) for e in FOURCC) + ")")
    return [folder / name for name in dict.fromkeys(listed)
            if pattern.fullmatch(name) and (folder / name).parent == folder and (folder / name).is_file()]


def write_clips(video: str | Path, segments: list[dict], out_dir: str | Path, ext: str = ".mp4",
                on_frame: Callable[[], None] | None = None, written: list[Path] | None = None) -> list[Path]:
    """Write each segment (rows with ``segment``, ``start_frame``, ``end_frame``) as its own clip.

    ``written``: a list each clip's path is appended to once the clip is complete (what a
    caller interrupted mid-way still knows); a clip cut short by an error or Ctrl-C is removed."""
    if ext not in FOURCC:
        raise OutputError(f"cannot write {ext} clips: use {', '.join(FOURCC)}")
    src = VideoSource(str(video))
    starts = {int(s["start_frame"]): int(s["segment"]) for s in segments}
    writer, current = None, None
    paths = written if written is not None else []
    try:
        for frame in src:
            if frame.index in starts:
                if writer is not None:
                    writer.release()
                    writer = None
                    paths.append(current)
                current = Path(out_dir) / clip_name(video, starts[frame.index], ext)
                h, w = frame.image.shape[:2]
                writer = cv2.VideoWriter(str(current), cv2.VideoWriter_fourcc(*FOURCC[ext]), src.fps, (w, h))
                if not writer.isOpened():
                    raise OutputError(f"cannot write video {current}")
            if writer is not None:
                writer.write(frame.image)
            if on_frame:
                on_frame()
        if writer is not None:
            writer.release()
            writer = None
            paths.append(current)
    finally:
        if writer is not None:  # cut short: an incomplete clip is not left behind
            writer.release()
            current.unlink(missing_ok=True)
        src.close()
    return paths


def lossless_hint(video: str | Path, segments: list[dict], folder: str | Path = ".") -> str:
    """How to cut the same segments without re-encoding, with ffmpeg, into ``folder``.

    Its parts are named ``VIDEO-keyframe-cut-NNN``, not as this module's clips: they start on the
    keyframe at or before each cut, so they are other files than segments.csv describes, and
    running the command must not overwrite the clips that table lists."""
    times = ffmpeg_cuts({"segments": segments}, video).strip()  # the list `--export ffmpeg-cuts` writes
    parts = shlex.quote(str(Path(folder) / f"{Path(video).stem}-keyframe-cut-%03d{Path(video).suffix}"))
    cmd = (f"ffmpeg -i {shlex.quote(str(video))} -f segment -segment_times {times} -segment_start_number 1 "
           f"-reset_timestamps 1 -c copy {parts}" if times else "(one segment: the video itself)")
    where = "" if shutil.which("ffmpeg") else "; ffmpeg is not installed here"
    return (f"lossless cuts (ffmpeg cuts only on keyframes, so these parts may start earlier than segments.csv says{where}):"
            f"\n{cmd}")  # the command alone on the last line: copied as it is
