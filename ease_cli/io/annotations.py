"""Reading boundary/segment annotations and predictions for `ease score`.

Everything becomes a ``VideoEvents`` per (video, annotator): boundary frames and/or
times, and labelled segments when the file has them.  Videos are matched by file name
without folders.  Malformed input raises ``AnnotationError`` naming file, row and column.
"""

from __future__ import annotations

import csv
import json
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.boundaries import LEVELS


class AnnotationError(ValueError):
    pass


@dataclass
class SegmentLabel:
    start: float
    end: float  # inclusive
    label: str


@dataclass
class VideoEvents:
    video: str
    annotator: str = ""
    frames: list[float] = field(default_factory=list)  # boundary frames (or empty when only times are known)
    times: list[float] = field(default_factory=list)  # boundary times in seconds (or empty)
    segments: list[SegmentLabel] = field(default_factory=list)  # labelled segments (frames or seconds, see unit)
    unit: str = "frame"  # unit of segments: "frame" | "time"
    fps: float | None = None
    length_frames: float | None = None
    length_time: float | None = None
    partial: bool = False  # predictions of a run cut short (`"partial": true` in `ease segment` JSON): its length is where it stopped
    # (frame, time) pairs the file gives for this video (`ease segment` output: each segment's first and last frame), in
    # frame order: frames and times convert by them, so a file with a gap or a varying rate converts as its frames came
    clock: list[tuple[float, float]] = field(default_factory=list)


def clock_seconds(clock, frames, fps: float | None) -> list[float]:
    """``frames`` in seconds by ``clock``'s (frame, time) pairs where it holds two or more (beyond its ends at ``fps``),
    else at ``fps``."""
    return [float(v) for v in _through_clock(clock, fps, frames, from_frames=True)]


def clock_frames(clock, times, fps: float | None) -> list[float]:
    """``times`` as frame numbers (rounded), the inverse of ``clock_seconds``."""
    return [float(round(v)) for v in _through_clock(clock, fps, times, from_frames=False)]


def _through_clock(clock, fps, values, from_frames: bool):
    values = np.asarray(list(values), dtype=np.float64)
    pairs = sorted(set(clock))
    if len(pairs) < 2:
        if not fps:
            raise ValueError("no frame rate")
        return values / fps if from_frames else values * fps
    f = np.array([p[0] for p in pairs])
    t = np.array([p[1] for p in pairs])
    x, y = (f, t) if from_frames else (t, f)
    rate = (1 / fps if from_frames else fps) if fps else (y[-1] - y[0]) / (x[-1] - x[0] or 1)
    out = np.interp(values, x, y)
    out = np.where(values < x[0], y[0] + (values - x[0]) * rate, out)
    return np.where(values > x[-1], y[-1] + (values - x[-1]) * rate, out)


def clock_of(rows) -> list[tuple[float, float]]:
    """(frame, time) pairs of segment rows (start_frame, end_frame, start_time, end_time), times known."""
    def known(v) -> bool:
        return isinstance(v, (int, float)) and math.isfinite(v)

    pairs = set()
    for a, b, ta, tb in rows:
        pairs |= {(float(f), float(t)) for f, t in ((a, ta), (b, tb)) if known(f) and known(t)}
    return sorted(pairs)


def truth_rows(video: str, boundaries) -> list[tuple]:
    """The rows of a truth CSV (``video,frame,kind``) for ``boundaries`` [(frame, kind)]: a video with none has one
    row at frame 0, which is never a boundary, so that the file still names it and `ease score` scores it."""
    return [(video, frame, kind) for frame, kind in boundaries] or [(video, 0, "start")]


def video_key(name: str) -> str:
    """The file name a video is matched by, from a name or path in either file (a Windows path too: C:\\v\\a.mp4)."""
    return Path(str(name).strip().replace("\\", "/")).name


def _number(value: str, path, row: int, col: str, integer=False, nonneg=True) -> float:
    v = (value or "").strip()
    try:
        x = float(v)
    except ValueError:
        raise AnnotationError(f"{path}: row {row}, column '{col}': {v!r} is not a number") from None
    if not math.isfinite(x):
        raise AnnotationError(f"{path}: row {row}, column '{col}': {v!r} is not a finite number")
    if nonneg and x < 0:
        raise AnnotationError(f"{path}: row {row}, column '{col}': {v} is negative")
    if integer and x != int(x):
        raise AnnotationError(f"{path}: row {row}, column '{col}': {v} is not a whole frame number")
    return x


def _seconds(value: str, path, row: int, col: str) -> float:
    """A time column's value: seconds (47.2), or a clock time [HH:]MM:SS[.mmm] (00:00:47.200, as `ease segment`'s
    start_timecode writes it).  A timecode with frames (HH:MM:SS:FF) is refused: its frames need the rate."""
    v = (value or "").strip()
    if ":" not in v:
        return _number(v, path, row, col)
    parts = v.split(":")
    if len(parts) == 4:
        raise AnnotationError(f"{path}: row {row}, column '{col}': {v!r} is a timecode with frames (HH:MM:SS:FF), whose "
                              "frames need the rate: write HH:MM:SS.mmm or seconds, or frame numbers under 'frame'")
    try:
        units = [float(p) if k == len(parts) - 1 else int(p) for k, p in enumerate(parts)]
    except ValueError:
        units = None
    if len(parts) > 3 or units is None or any(u < 0 for u in units) or any(u >= 60 for u in units[1:]) \
            or not math.isfinite(units[-1]):
        raise AnnotationError(f"{path}: row {row}, column '{col}': {v!r} is neither seconds nor a time HH:MM:SS.mmm")
    total = 0.0
    for u in units:
        total = total * 60 + u
    return total


def _must_be_a_file(path: Path) -> None:
    if not path.is_file():
        raise AnnotationError(f"{path}: is a folder; give a CSV or JSON file" if path.is_dir() else f"{path}: no such file")


def _length_time(last_frame_time: float, fps: float | None) -> float:
    """A video's length from the time of its last frame: it lasts one frame more."""
    return last_frame_time + (1 / fps if fps else 0.0)


def _read_csv(path: Path) -> tuple[list[str], list[dict]]:
    _must_be_a_file(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:  # -sig: a spreadsheet's byte-order mark is not a column name
            reader = csv.DictReader(fh, strict=True)  # strict: a quote never closed is an error, not a field to the file's end
            cols = [c.strip().lower() for c in (reader.fieldnames or [])]  # Video,Frame as a spreadsheet writes it
            rows = []
            for r in reader:
                # more fields than the header names, or a value under a last column with no name (a header that
                # ends in a comma): a decimal comma, as in 2,5, would otherwise be read as 2
                extra = [v for v in r.get(None) or () if (v or "").strip()]
                if extra or (cols and not cols[-1] and (r.get(reader.fieldnames[-1]) or "").strip()):
                    n = len(cols) + len(r.get(None) or ())
                    raise AnnotationError(f"{path}: line {reader.line_num}: " + (
                        f"{n} fields where the header names {len(cols)}" if extra else "a value under the header's last column, "
                        "which has no name") + " (a decimal comma, as in 2,5? write 2.5, or quote the field)")
                rows.append({(k or "").strip().lower(): v for k, v in r.items() if k is not None})
    except UnicodeDecodeError:
        raise AnnotationError(f"{path}: not UTF-8 text (a binary file, or a CSV saved in another encoding: save it as UTF-8)") from None
    except csv.Error as e:
        why = ('a quote (") opens a field and is never closed' if "unexpected end of data" in str(e) else str(e))
        raise AnnotationError(f"{path}: malformed CSV in the row from line {reader.line_num + 1}: {why}") from None
    if not cols:
        raise AnnotationError(f"{path}: empty file (no header row)")
    _not_json(cols, path)
    if not rows:  # it names no video: not "no boundaries" (a video named with none is a row, e.g. video,frame 0)
        raise AnnotationError(f"{path}: empty file (a header and no rows: it names no video)")
    return cols, rows


def _not_json(cols: list[str], path) -> None:
    if cols and cols[0].lstrip().startswith(("{", "[")):
        raise AnnotationError(f"{path}: looks like JSON, not CSV: give it a .json name (`ease segment` JSON is read as such)")


def _layout(cols: list[str], path) -> str:
    c = set(cols)
    if {"start_frame", "end_frame"} <= c:
        return "segments_frame"
    if {"start_time", "end_time"} <= c:
        return "segments_time"
    if "frame" in c:
        return "frame"
    if "time" in c:
        return "time"
    _not_json(cols, path)
    raise AnnotationError(
        f"{path}: unknown column layout {cols}: expected video,frame | video,time | "
        "video,start_frame,end_frame[,label] | video,start_time,end_time[,label] (or `ease segment` JSON, named .json)"
    )


def read_events_csv(path: str | Path, prediction=False) -> dict[tuple[str, str], VideoEvents]:
    """Truth or plain prediction CSV -> {(video, annotator): VideoEvents}."""
    path = Path(path)
    cols, rows = _read_csv(path)
    layout = _layout(cols, path)
    has_video = "video" in cols
    out: dict[tuple[str, str], VideoEvents] = {}
    seg_rows: dict[tuple[str, str], list] = {}
    for i, r in enumerate(rows, start=2):  # row 1 is the header
        video = video_key(r.get("video") or "") if has_video else ""
        if has_video and not video:
            raise AnnotationError(f"{path}: row {i}, column 'video': empty")
        ann = (r.get("annotator") or "").strip()
        ev = out.setdefault((video, ann), VideoEvents(video, ann))
        if layout == "frame":
            ev.frames.append(_number(r["frame"], path, i, "frame", integer=True))
        elif layout == "time":
            ev.times.append(_seconds(r["time"], path, i, "time"))
        else:
            unit = "frame" if layout == "segments_frame" else "time"
            a, b = (_number(r[f"{end}_frame"], path, i, f"{end}_frame", integer=True) if unit == "frame" else
                    _seconds(r[f"{end}_time"], path, i, f"{end}_time") for end in ("start", "end"))
            if b < a:
                raise AnnotationError(f"{path}: row {i}, column 'end_{unit}': end {b:g} is before start {a:g}")
            seg_rows.setdefault((video, ann), []).append((a, b, (r.get("label") or "").strip(), i, unit))
            ev.unit = unit
    for key, segs in seg_rows.items():
        ev = out[key]
        segs.sort()
        unit = segs[0][4]
        reach = None  # the segment reaching furthest so far: (end, start, row)
        for a, b, label, i, _u in segs:
            # frames are inclusive (0-49 then 50-99), times are not (0-2.0 then 2.0-4.0): both only touch
            if reach is not None and (a <= reach[0] if unit == "frame" else a < reach[0]):
                logging.getLogger("ease").warning(  # scored as given, but the boundaries between them are then ambiguous
                    f"{path}: row {i}: segment {a:g}-{b:g} overlaps the one of row {reach[2]} ({reach[1]:g}-{reach[0]:g})"
                    f"{' for ' + key[0] if key[0] else ''}; each boundary is a segment's start")
            if reach is None or b > reach[0]:
                reach = (b, a, i)
            ev.segments.append(SegmentLabel(a, b, label or f"segment{len(ev.segments)}"))
        starts = [s[0] for s in segs[1:]]
        if unit == "frame":
            ev.frames = starts
            ev.length_frames = segs[-1][1] + 1
        else:
            ev.times = starts
            ev.length_time = segs[-1][1]
    repeats = []
    for ev in out.values():
        # the first frame is never a boundary; one instant listed twice is one boundary (rows repeated by hand or by a merge)
        ev.frames, again = _unique(f for f in ev.frames if f > 0)
        repeats += [(ev, "frame", f, n) for f, n in again]
        ev.times, again = _unique(t for t in ev.times if t > 0)
        repeats += [(ev, "time", t, n) for t, n in again]
    if repeats and layout in ("frame", "time"):  # overlapping segments are warned of above, row by row
        _warn_repeats(path, repeats)
    return out


def _unique(values) -> tuple[list[float], list[tuple[float, int]]]:
    """The values sorted, each once; and those that came more than once, with how often."""
    counts: dict[float, int] = {}
    for v in values:
        counts[v] = counts.get(v, 0) + 1
    return sorted(counts), [(v, n) for v, n in sorted(counts.items()) if n > 1]


def _warn_repeats(path, repeats) -> None:
    """One warning line for a file that lists boundaries more than once: each counts once."""
    ev, what, value, n = repeats[0]
    where = f"{ev.video} " if ev.video else ""
    more = f" (and {len(repeats) - 1} more)" if len(repeats) > 1 else ""
    unit = " s" if what == "time" else ""
    logging.getLogger("ease").warning(
        f"{path}: {plural_boundaries(len(repeats))} listed more than once, each counted once: {where}{what} {value:g}{unit} "
        f"({n} times){more}")


def plural_boundaries(n: int) -> str:
    return "1 boundary" if n == 1 else f"{n} boundaries"


JSON_SUFFIXES = (".json", ".jsonl", ".ndjson")


def read_truth(path: str | Path) -> dict[tuple[str, str], VideoEvents]:
    """Truth for `ease score --gt` (and `ease segment --plot --gt`): an annotations CSV
    (``read_events_csv``), or `ease segment` JSON (.json, .jsonl: its boundaries and segments,
    read as predictions are)."""
    path = Path(path)
    _must_be_a_file(path)
    if path.suffix.lower() in JSON_SUFFIXES:
        return _read_prediction_json(path)
    return read_events_csv(path)


def read_predictions(path: str | Path, level: str | None = None) -> dict[tuple[str, str], VideoEvents]:
    """`ease segment` CSV or JSON, or a plain video,frame / video,time boundary list.

    ``level``: keep only boundaries of that level or coarser (JSON ``events``; a CSV's
    ``level`` column, which holds the level its run split at and the coarser ones).
    """
    path = Path(path)
    _must_be_a_file(path)
    if level is not None and level not in LEVELS:
        raise AnnotationError(f"unknown level {level!r}: choose {', '.join(LEVELS)}")
    if path.suffix.lower() in JSON_SUFFIXES:
        return _read_prediction_json(path, level)
    cols, _ = _read_csv(path)
    if {"segment", "start_frame", "end_frame"} <= set(cols):
        if level is not None and "level" not in cols:
            raise AnnotationError(f"{path}: has no 'level' column (written by an older `ease segment`): drop --level")
        return _read_segment_csv(path, level)
    if level is not None:
        raise AnnotationError(f"{path}: a plain boundary list has no levels: drop --level")
    return read_events_csv(path, prediction=True)


def _finer(level_of_row: str, level: str | None, where: str = "") -> bool:
    """True when a boundary of ``level_of_row`` is finer than the asked ``level``."""
    if level is None:
        return False
    if not level_of_row:  # nothing to compare with the level asked for
        raise AnnotationError(f"{where}: no level (written by an older `ease segment`?): drop --level")
    if level_of_row not in LEVELS:
        raise AnnotationError(f"{where}: unknown level {level_of_row!r} (expected {', '.join(LEVELS)})")
    return LEVELS.index(level_of_row) > LEVELS.index(level)


def _read_segment_csv(path: Path, level: str | None = None) -> dict[tuple[str, str], VideoEvents]:
    """An `ease segment` table, or the ``summary.csv`` of `ease summarize`, which has one row per
    keyframe: with ``-n N`` a segment's row N times, by design (its ``part`` column), read once."""
    cols, rows = _read_csv(path)
    keyframe_rows = "part" in cols  # summary.csv: a segment's repeated rows are its keyframes, not repeated boundaries
    out: dict[tuple[str, str], VideoEvents] = {}
    segs: dict[str, list] = {}
    repeats = []
    for i, r in enumerate(rows, start=2):
        video = video_key(r.get("video") or "")
        a = _number(r["start_frame"], path, i, "start_frame", integer=True)
        b = _number(r["end_frame"], path, i, "end_frame", integer=True)
        if b < a:
            raise AnnotationError(f"{path}: row {i}, column 'end_frame': end {b:g} is before start {a:g}")
        ta = _number(r["start_time"], path, i, "start_time") if r.get("start_time") not in (None, "") else None
        tb = _number(r["end_time"], path, i, "end_time") if r.get("end_time") not in (None, "") else None
        lvl = (r.get("level") or "").strip()  # empty: a video's first segment, which no boundary opened
        if lvl and lvl not in LEVELS:  # an error whether or not --level asks for levels: the file is not what it claims
            raise AnnotationError(f"{path}: row {i}, column 'level': unknown level {lvl!r} (expected {', '.join(LEVELS)})")
        segs.setdefault(video, []).append((a, b, ta, tb, lvl))
    for video, ss in segs.items():
        ss.sort()
        if keyframe_rows:  # the rows of one segment (same frames) become one
            ss = [s for k, s in enumerate(ss) if k == 0 or s[:2] != ss[k - 1][:2]]
        _, again = _unique(s[0] for s in ss)
        if again:  # one start listed twice: one boundary (the longer segment is kept)
            repeats += [(VideoEvents(video), "frame", a, n) for a, n in again]
            ss = [s for k, s in enumerate(ss) if k + 1 == len(ss) or ss[k + 1][0] != s[0]]
        merged = []  # a segment opened by a finer boundary than asked joins the one before it
        for s in ss:
            if merged and _finer(s[4], level, f"{path}: video {video}, segment starting at frame {s[0]:g}"):
                p = merged[-1]
                merged[-1] = (p[0], s[1], p[2], s[3], p[4])
            else:
                merged.append(s)
        every_row = [s[:4] for s in ss]  # before --level merged rows: their frames and times still tell the clock
        ss = [s[:4] for s in merged]
        ev = VideoEvents(video)
        ev.frames = [s[0] for s in ss[1:] if s[0] > 0]
        if all(s[2] is not None for s in ss):
            ev.times = [s[2] for s in ss[1:] if s[0] > 0]
        ev.segments = [SegmentLabel(a, b, str(k)) for k, (a, b, _, _) in enumerate(ss)]
        ev.length_frames = ss[-1][1] + 1
        ev.fps = _fps_from(every_row)
        ev.clock = clock_of(every_row)
        if ss[-1][3] is not None:
            ev.length_time = _length_time(ss[-1][3], ev.fps)
        out[(video, "")] = ev
    if repeats:
        _warn_repeats(path, repeats)
    return out


def _fps_from(ss) -> float | None:
    """Frame rate implied by frame/time pairs of an `ease segment` table: its segments' (io.video.rate_of_steps)."""
    from .video import rate_of_steps

    steps = [(b - a, tb - ta) for a, b, ta, tb in ss if ta is not None and tb is not None]
    rate = rate_of_steps(*zip(*steps)) if steps else None
    if rate:
        return rate
    pts = [(s[1], s[3]) for s in ss if s[3] is not None and s[3] > 0]  # one-frame segments only: from the start
    if not pts:
        return None
    f, t = pts[-1]
    return f / t if t > 0 and f > 0 else None


def _read_prediction_json(path: Path, level: str | None = None) -> dict[tuple[str, str], VideoEvents]:
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise AnnotationError(f"{path}: not UTF-8 text (a binary file?): give `ease segment` JSON") from None
    if not text.strip():
        raise AnnotationError(f"{path}: empty file (no JSON object)")
    try:
        if path.suffix.lower() in (".jsonl", ".ndjson"):
            objs = [json.loads(line) for line in text.splitlines() if line.strip()]
        else:
            try:
                data = json.loads(text)
                objs = data if isinstance(data, list) else [data]
            except json.JSONDecodeError:
                objs = [json.loads(line) for line in text.splitlines() if line.strip()]  # `--json` stdout
    except json.JSONDecodeError as e:
        raise AnnotationError(f"{path}: not valid JSON (line {e.lineno}: {e.msg})") from None
    if not objs:
        raise AnnotationError(f"{path}: holds no video (an empty list): give `ease segment` JSON, one object per video")
    out = {}
    repeats = []
    for k, o in enumerate(objs):
        if not isinstance(o, dict) or "video" not in o or "boundaries" not in o:
            lacks = [key for key in ("video", "boundaries") if not isinstance(o, dict) or key not in o]
            raise AnnotationError(f"{path}: object {k + 1} has no {' and no '.join(repr(key) for key in lacks)} key"
                                  " (each object: one video's 'video' and 'boundaries', as `ease segment --json` writes)")
        ev = VideoEvents(video_key(o["video"]))
        if "events" in o and not isinstance(o["events"], list):
            raise AnnotationError(f"{path}: object {k + 1}: 'events' is not a list")
        for e in o.get("events") or []:  # an unknown level is an error whether or not --level asks for one
            if isinstance(e, dict) and e.get("level") not in (None, "", *LEVELS):
                raise AnnotationError(f"{path}: object {k + 1}, event at frame {e.get('frame')}: unknown level "
                                      f"{e['level']!r} (expected {', '.join(LEVELS)})")
        if level is not None:
            if not isinstance(o.get("events"), list):
                raise AnnotationError(f"{path}: object {k + 1} has no 'events' (written by an older `ease segment`): drop --level")
            kept = sorted((e for e in o["events"] if isinstance(e, dict)
                           and not _finer(e.get("level", ""), level, f"{path}: object {k + 1}, event at frame {e.get('frame')}")),
                          key=lambda e: e["frame"])
            o = dict(o, boundaries=[e["frame"] for e in kept], segments=_segments_from(
                [e["frame"] for e in kept], {e["frame"]: e.get("time") for e in kept}, o))
        for j, b in enumerate(o["boundaries"]):
            if not isinstance(b, (int, float)) or b < 0 or b != int(b):
                raise AnnotationError(f"{path}: object {k + 1}, boundaries[{j}]: {b!r} is not a frame number")
        ev.frames, again = _unique(float(b) for b in o["boundaries"] if b > 0)
        if level is None:  # the file's own list; with --level it is made from `events`, where a frame may recur by design
            repeats += [(ev, "frame", b, n) for b, n in again]
        ev.fps = float(o["fps"]) if o.get("fps") else None
        ev.length_frames = float(o["frames"]) if o.get("frames") else None
        ev.partial = bool(o.get("partial"))
        segs = o.get("segments") or []
        last = segs[-1].get("end_time") if segs and isinstance(segs[-1], dict) else None
        if isinstance(last, (int, float)):
            ev.length_time = _length_time(float(last), ev.fps)
        elif ev.fps and ev.length_frames:
            ev.length_time = ev.length_frames / ev.fps
        if segs and all("start_time" in s for s in segs):
            by_start = {s["start_frame"]: s["start_time"] for s in segs}
            if all(f in by_start for f in ev.frames):
                ev.times = [float(by_start[f]) for f in ev.frames]
        ev.segments = [SegmentLabel(float(s["start_frame"]), float(s["end_frame"]), str(i)) for i, s in enumerate(segs)]
        ev.clock = clock_of((s.get("start_frame"), s.get("end_frame"), s.get("start_time"), s.get("end_time"))
                            for s in segs if isinstance(s, dict))
        out[(ev.video, "")] = ev
    if repeats:
        _warn_repeats(path, repeats)
    return out


def _segments_from(starts: list, times: dict, record: dict) -> list[dict]:
    """Segments (start_frame, end_frame, start_time) that boundaries ``starts`` cut a video record into."""
    n = record.get("frames") or (max([s["end_frame"] for s in record.get("segments", [])], default=0) + 1)
    first = (record.get("segments") or [{"start_frame": 0, "start_time": 0.0}])[0]
    bounds = [first["start_frame"]] + [b for b in starts if b > first["start_frame"]] + [n]
    segs = [{"start_frame": a, "end_frame": b - 1, "start_time": first.get("start_time") if i == 0 else times.get(a)}
            for i, (a, b) in enumerate(zip(bounds, bounds[1:])) if b > a]
    if any(s["start_time"] is None for s in segs):
        segs = [{k: v for k, v in s.items() if k != "start_time"} for s in segs]
    return segs
