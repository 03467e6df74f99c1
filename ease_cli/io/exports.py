"""Segments as the cut lists editors and ffmpeg read: CMX 3600 EDL, OpenTimelineIO, ffmpeg cut times.

Each writer takes one video's record (``outputs.video_record``: fps, frames, segments
with start/end frames and times) and the video's path, and writes one file atomically.

* ``edl``: CMX 3600, one event per segment, NON-DROP FRAME timecodes at the video's
  frame rate rounded to a whole number (29.97 -> 30), source and record times equal.
* ``otio``: OpenTimelineIO's JSON (``.otio``): one video track, one clip per segment
  referring to the source file, times as RationalTime at the video's exact rate.  Written
  by hand (the schema is plain JSON); the tests read it back with opentimelineio.
* ``ffmpeg-cuts``: the cut times, in seconds, comma-separated, each halfway between a segment's last frame and
  the next one's first -- what ffmpeg's segment muxer takes:
  ``ffmpeg -i V -f segment -segment_times "$(cat V.cuts.txt)" -reset_timestamps 1 -c copy part%03d.mp4``
  (with ``-c copy`` ffmpeg can cut only on keyframes; re-encode for frame-exact cuts).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

EXPORTS = {"edl": ".edl", "otio": ".otio", "ffmpeg-cuts": ".cuts.txt"}


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def timecode_rate(fps: float) -> int:
    """The whole-number rate non-drop-frame timecodes count at (29.97 -> 30)."""
    return max(1, round(float(fps)))


def smpte(frame: int, fps: float) -> str:
    """HH:MM:SS:FF at a whole-number rate (non-drop frame)."""
    rate = timecode_rate(fps)
    f = int(frame)
    return f"{f // (3600 * rate):02d}:{f // (60 * rate) % 60:02d}:{f // rate % 60:02d}:{f % rate:02d}"


def timeline_frames(rec: dict, rate: float | None = None) -> list[tuple[int, int]]:
    """Each segment's (in, out) on an editor's timeline, in frames, out exclusive: its frame numbers -- or, where its
    frames' times depart from them at the record's rate (a pause in the recording, a rate that varies: more than a frame
    off somewhere), its times from the first frame's on counted at ``rate`` (the record's, unless given: the EDL's
    timecodes count at the whole-number rate, and a container's average over a pause is not the frames' own rate), as an
    editor conforms such a file to one rate."""
    segs, fps = rec["segments"], float(rec["fps"])
    frames = [(int(s["start_frame"]), int(s["end_frame"]) + 1) for s in segs]
    if not segs or not all(isinstance(s.get(k), (int, float)) for s in segs for k in ("start_time", "end_time")):
        return frames
    t0, f0 = float(segs[0]["start_time"]), int(segs[0]["start_frame"])

    def timed(r):
        return [(f0 + round((float(s["start_time"]) - t0) * r), f0 + round((float(s["end_time"]) - t0) * r) + 1) for s in segs]

    if all(abs(a - b) <= 1 and abs(c - d) <= 1 for (a, c), (b, d) in zip(frames, timed(fps))):  # a frame's jitter is no pause
        return frames
    return timed(rate or fps)


def edl(rec: dict, video: str | Path) -> str:
    name = Path(video).name
    lines = [f"TITLE: {Path(video).stem}", "FCM: NON-DROP FRAME", ""]
    for i, (a, b) in enumerate(timeline_frames(rec, timecode_rate(rec["fps"])), 1):  # EDL out points are exclusive
        tc = f"{smpte(a, rec['fps'])} {smpte(b, rec['fps'])}"
        lines += [f"{i:03d}  AX       V     C        {tc} {tc}", f"* FROM CLIP NAME: {name}", ""]
    return "\n".join(lines)


def _rational(value: float, rate: float) -> dict:
    return {"OTIO_SCHEMA": "RationalTime.1", "rate": float(rate), "value": float(value)}


def _item(schema: str, name: str, **extra) -> dict:
    return {"OTIO_SCHEMA": schema, "metadata": extra.pop("metadata", {}), "name": name, "source_range": None, "effects": [],
            "markers": [], "enabled": True, **extra}


def otio(rec: dict, video: str | Path) -> str:
    url = Path(video).resolve().as_uri()
    rate = float(rec["fps"])
    clips = []
    placed = timeline_frames(rec)
    cursor = placed[0][0] if placed else 0
    for s, (a, b) in zip(rec["segments"], placed):
        n = b - a
        if a > cursor:  # a pause in the recording: a gap on the track, as the EDL leaves a hole in its record times
            clips.append(_item("Gap.1", "pause", source_range={
                "OTIO_SCHEMA": "TimeRange.1", "duration": _rational(a - cursor, rate), "start_time": _rational(0, rate)}))
        cursor = max(cursor, b)
        clip = _item("Clip.2", f"segment {s['segment']}", metadata={"ease": {k: s.get(k) for k in ("kind", "level", "strength", "keyframe")}},
                     media_references={"DEFAULT_MEDIA": {"OTIO_SCHEMA": "ExternalReference.1", "metadata": {}, "name": "",
                                                         "available_range": None, "available_image_bounds": None, "target_url": url}},
                     active_media_reference_key="DEFAULT_MEDIA")
        clip["source_range"] = {"OTIO_SCHEMA": "TimeRange.1", "duration": _rational(n, rate), "start_time": _rational(a, rate)}
        clips.append(clip)
    track = _item("Track.1", "Video", children=clips, kind="Video")
    timeline = {"OTIO_SCHEMA": "Timeline.1", "metadata": {}, "name": Path(video).stem, "global_start_time": None,
                "tracks": _item("Stack.1", "tracks", children=[track])}
    return json.dumps(timeline, indent=1)


def ffmpeg_cuts(rec: dict, video: str | Path) -> str:
    """Each cut halfway between a segment's last frame and the next one's first: ffmpeg's segment muxer starts a part
    at the first frame at or after the time given, so a start time rounded up (29.97 fps: 23.7905 -> 23.791, past
    the frame's 23.790457) would start the part a frame late; halfway, no rounding reaches either frame."""
    segs = rec["segments"]
    return ",".join(f"{(float(a['end_time']) + float(b['start_time'])) / 2:.4f}" for a, b in zip(segs, segs[1:])) + "\n"


WRITERS = {"edl": edl, "otio": otio, "ffmpeg-cuts": ffmpeg_cuts}


def export_path(video: str | Path, fmt: str, folder: str | Path, partial: bool = False) -> Path:
    """``folder``/<video stem><format's suffix>; ``partial``: <stem>.partial<suffix>, the exports of an interrupted run,
    which must not replace a whole run's exports of the same video."""
    return Path(folder) / (Path(video).stem + (".partial" if partial else "") + EXPORTS[fmt])


def write_exports(rec: dict, video: str | Path, formats: tuple[str, ...], folder: str | Path, partial: bool = False) -> list[Path]:
    """Write each format for one video into ``folder``; returns the paths written (``partial``: see export_path).
    A whole run's export removes the partial one an interrupted run of the same video left: it is superseded."""
    out = []
    for fmt in formats:
        path = export_path(video, fmt, folder, partial)
        _atomic_write(path, WRITERS[fmt](rec, video))
        if not partial:
            export_path(video, fmt, folder, partial=True).unlink(missing_ok=True)
        if fmt == "ffmpeg-cuts" and len(rec["segments"]) < 2:  # an empty list: ffmpeg would be given -segment_times ""
            logging.getLogger("ease").warning(f"{path}: one segment, so no cut times: the video itself is the only part")
        out.append(path)
    return out
