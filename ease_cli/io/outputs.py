"""Output writers, kept apart from detection: segment tables, per-frame curves, plots, summaries.

Writers that stream (CSV) flush every row, so an interruption loses nothing already
computed.
"""

from __future__ import annotations

import csv
import html
import json
import math
import os
from pathlib import Path
from urllib.parse import quote

import cv2
import numpy as np

SEGMENT_COLUMNS = ["video", "segment", "start_frame", "end_frame", "start_time", "end_time", "start_timecode", "end_timecode",
                   "frames", "keyframe", "mean_error", "kind", "level", "strength"]
CURVE_COLUMNS = ["video", "frame", "time", "error", "entropy", "score", "spread", "is_boundary", "level", "boundary_frame",
                 "boundary_time"]


def boundary_start(sig) -> tuple[int, float] | None:
    """(frame, time) of the exact frame on which the segment that a boundary at the processed frame
    ``sig`` opens starts -- its ``start_frame`` in the segment table -- or None when ``sig`` is no
    boundary.  Every frame is processed: the frame itself.  With --fps the boundary is marked on a
    processed frame, and its exact frame may be up to a few frames before it (the pipeline pins it
    on ``sig.start``)."""
    if not sig.is_boundary:
        return None
    start = sig.start or (sig.index, sig.time)
    return int(start[0]), float(start[1])


def curve_row(video: str, sig) -> dict:
    """One row of `ease segment --curve`: the frame's signals, and where a boundary marked on it starts."""
    start = boundary_start(sig)
    return {"video": video} | sig.row() | {"boundary_frame": start[0] if start else None,
                                           "boundary_time": round(start[1], 4) if start else None}


class OutputError(RuntimeError):
    """An output path cannot be written."""


def check_writable_file(path: str | Path, example: str | None = None) -> Path:
    """A file that can be written, or an OutputError saying why not; ``example``: a file name to
    suggest inside ``path`` when it is a folder (``-o results`` -> ``results/talk.csv``)."""
    refuse_folder(path, example)
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        above = next((a for a in (parent, *parent.parents) if a.exists()), None)  # what stands where a folder should
        if above is not None and not above.is_dir():
            raise OutputError(f"{path}: {above} is a file, not a folder")
        raise OutputError(f"{path}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise OutputError(f"{path}: not writable")
    existed = path.exists()
    try:  # permissions are not the whole story (/proc, read-only mounts as root): try it
        with open(path, "a"):
            pass
    except OSError as e:
        raise OutputError(f"{path}: cannot write ({e.strerror})") from None
    if not existed:
        path.unlink()  # nothing is left behind before something was computed
    return path


def refuse_folder(path: str | Path, example: str | None = None, also: str = "") -> None:
    """An output file given as an existing folder: one line saying so, and what to give instead
    (checked before its extension, which a folder lacks: "unknown format" would mislead)."""
    if Path(path).is_dir():
        hint = f", e.g. {Path(path) / example}" if example else ""
        raise OutputError(f"{path}: is a folder; give a file name{hint}{also}")


PLOT_EXTENSIONS = (".png", ".pdf", ".svg", ".jpg", ".jpeg")


def check_plot_file(path: str | Path) -> Path:
    """A picture to write: a writable place and a format the plotting library writes."""
    path = Path(path)
    if path.suffix.lower() not in PLOT_EXTENSIONS:
        raise OutputError(f"{path}: unknown picture format {path.suffix or '(no extension)'}; use {', '.join(PLOT_EXTENSIONS)}")
    return check_writable_file(path)


VIDEO_EXTENSIONS = (".mp4", ".avi", ".mkv", ".mov", ".m4v")


def check_video_file(path: str | Path, example: str | None = "run.mp4") -> Path:
    """A video to write: a writable place and an extension OpenCV's writer knows (``example``: what to suggest
    inside ``path`` when it is a folder)."""
    path = check_writable_file(path, example)
    if path.suffix.lower() not in VIDEO_EXTENSIONS:
        raise OutputError(f"{path}: unknown video extension {path.suffix or '(none)'!r}: use one of {', '.join(VIDEO_EXTENSIONS)}")
    return path


FILE_EXTENSIONS = (*VIDEO_EXTENSIONS, ".csv", ".json", ".jsonl", ".jpg", ".png", ".html", ".npy", ".pt")


def prepare_folder(path: str | Path, typed: bool = False) -> Path:
    """The output folder ``path``, made if missing.  ``typed``: the user named it (-o, --out), and a new one named like
    a file (clips/x.mp4) is refused -- they meant a file, and would find a folder of that name holding the outputs; a
    folder the program names (a video's own in a summary of several: DIR/clip.avi for clip.avi.mp4) is never refused."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"{path}: exists and is not a folder")
    if typed and not path.exists() and path.suffix.lower() in FILE_EXTENSIONS:
        raise OutputError(f"{path}: names a {path.suffix} file, and this is the folder the outputs go in: "
                          f"give a folder (e.g. {path.with_suffix('')}/)")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"{path}: cannot create folder ({e.strerror})") from e
    if not os.access(path, os.W_OK):
        raise OutputError(f"{path}: folder is not writable")
    return path


def _num(x):
    if isinstance(x, float):
        return "" if not math.isfinite(x) else f"{x:.6g}"
    return x


class StreamingCSV:
    """A CSV file written one row at a time, flushed after each row.

    The file is created with its first row: a run that fails before computing anything
    leaves no header-only file behind (the path is checked for writing at once).
    """

    def __init__(self, path: str | Path, columns: list[str]):
        self.path = check_writable_file(path)
        self.columns = columns
        self.fh = None
        self.rows = 0  # written so far

    def write(self, row: dict):
        if self.fh is None:
            self.fh = open(self.path, "w", newline="")
            self.writer = csv.DictWriter(self.fh, fieldnames=self.columns, extrasaction="ignore")
            self.writer.writeheader()
        self.writer.writerow({k: _num(v) if v is not None else "" for k, v in row.items()})
        self.fh.flush()
        self.rows += 1

    def close(self):
        if self.fh is not None and not self.fh.closed:
            self.fh.close()


class JSONResults:
    """One JSON object per video, written out in full whenever a video is added."""

    def __init__(self, path: str | Path):
        self.path = check_writable_file(path)
        self.videos: list[dict] = []
        self.flush()

    def add(self, obj: dict):
        self.videos.append(obj)
        self.flush()

    def flush(self):
        write_whole(self.path, json.dumps(self.videos if len(self.videos) != 1 else self.videos[0], indent=2) + "\n")


def write_whole(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file beside it: an interrupt or a crash leaves the
    old file or the new one, never an empty or half-written one (index.html is rewritten at every segment)."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def video_record(video: str, fps: float, frames: int, segments: list[dict], inner: list[dict] | None = None) -> dict:
    """The JSON object `ease segment --json` prints for one video.

    ``boundaries`` are the segment starts (the chosen level); ``events`` lists every boundary
    found at any level, with its kind, level and strength, so one run serves every granularity
    (``inner``: the finer boundaries that did not split a segment).
    """
    events = [{"frame": s["start_frame"], "time": s["start_time"], "kind": s["kind"], "level": s["level"], "strength": s["strength"]}
              for s in segments[1:]] + list(inner or [])
    return {
        "video": video,
        "fps": round(fps, 6),
        "frames": frames,
        "boundaries": [s["start_frame"] for s in segments[1:]],
        "events": sorted(events, key=lambda e: e["frame"]),
        "segments": segments,
    }


def pyplot():
    """matplotlib.pyplot on the file-only Agg backend (no display is needed or opened)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: str | Path) -> None:
    """Write ``fig`` and free it.  A title or label in a script the font lacks (a video named in CJK, say) is drawn
    as boxes; matplotlib's warning of each missing glyph, with its source line, is not the user's business."""
    import warnings

    plt = pyplot()
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=r"Glyph \d+ .*missing from")  # "font(s) X"; 3.7: "current font"
            fig.savefig(path, dpi=110)
    finally:
        plt.close(fig)


def plot_curve(signals: list, path: str | Path, title: str = "", truth: list[int] | None = None,
               keyframes: list[int] | None = None) -> None:
    """Per-frame L_E (log scale) and detector score, with detected (and true) boundaries and keyframes.

    The frame axis runs from 0 to the last processed frame (or true boundary): ``truth`` is drawn
    as given, so a caller leaves out what lies past the video's end (`ease segment --plot --gt`
    does, and warns of it)."""
    plt = pyplot()

    frames = np.array([s.index for s in signals])
    last = max([int(frames[-1]) if len(frames) else 0, *(truth or [])])
    err = np.array([s.error for s in signals], dtype=float)
    score = np.array([s.score for s in signals], dtype=float)
    bounds = [boundary_start(s)[0] for s in signals if s.is_boundary]  # on their exact frames, as the segment table
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(11, 5), sharex=True, constrained_layout=True)
    a1.plot(frames, err, lw=0.9, color="#1f77b4")
    a1.set_yscale("log")
    a1.set_ylabel("prediction error L_E")
    a2.plot(frames, score, lw=0.9, color="#ff7f0e")
    a2.set_ylabel("detector score")
    a2.set_xlabel("frame")
    for ax in (a1, a2):
        for b in bounds:
            ax.axvline(b, color="#d62728", lw=1.0, alpha=0.8)
        for b in truth or []:
            ax.axvline(b, color="#2ca02c", lw=1.0, ls="--", alpha=0.8)
    if keyframes:
        by_index = {s.index: s.error for s in signals}
        a1.plot(keyframes, [by_index.get(k, np.nan) for k in keyframes], "v", color="#9467bd", ms=7)
    handles = [plt.Line2D([], [], color="#d62728", label="detected boundary")]
    if keyframes:
        handles.append(plt.Line2D([], [], color="#9467bd", marker="v", ls="", label="keyframe (Eq. 6)"))
    if truth:
        handles.append(plt.Line2D([], [], color="#2ca02c", ls="--", label="true boundary"))
    a1.legend(handles=handles, loc="upper right", fontsize=8)
    a2.set_xlim(0, max(last, 1))  # shared with a1
    a1.set_title(title)
    save_figure(fig, path)


def loss_curve_paths(checkpoint: str | Path) -> tuple[Path, Path]:
    """CHECKPOINT.loss.csv and CHECKPOINT.loss.png: where `write_loss_curve` writes."""
    checkpoint = Path(checkpoint)
    return checkpoint.with_suffix(".loss.csv"), checkpoint.with_suffix(".loss.png")


def write_loss_curve(losses: list[float], checkpoint: str | Path, heldout: list[float] | None = None,
                     persistence: float | list[float] | None = None) -> Path:
    """CHECKPOINT.loss.csv and CHECKPOINT.loss.png beside a trained predictor; returns the PNG path.

    With ``heldout`` (per epoch) and ``persistence`` (the persistence predictor's held-out loss:
    one number, or one per epoch as the checkpoint keeps them), both are written and drawn beside
    the training loss.
    """
    csv_path, png = loss_curve_paths(checkpoint)
    heldout = list(heldout or [])
    per_epoch = list(persistence) if isinstance(persistence, (list, tuple)) else [persistence] * len(losses)
    with open(csv_path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["epoch", "loss", "heldout_loss", "persistence_heldout_loss"])
        for i, loss in enumerate(losses, 1):
            h = heldout[i - 1] if i <= len(heldout) else float("nan")
            p = per_epoch[i - 1] if i <= len(per_epoch) else None
            w.writerow([i, f"{loss:.6g}", _num(h), _num(p) if p is not None else ""])
    plot_loss(losses, png, heldout, per_epoch[-1] if per_epoch else None)
    return png


def plot_loss(losses: list[float], path: str | Path, heldout: list[float] | None = None, persistence: float | None = None) -> None:
    plt = pyplot()

    fig, ax = plt.subplots(figsize=(7, 3.5), constrained_layout=True)
    ax.plot(np.arange(1, len(losses) + 1), losses, marker="o", ms=3, label="training")
    if heldout:
        ax.plot(np.arange(1, len(heldout) + 1), heldout, marker="s", ms=3, label="held out")
    if persistence is not None and math.isfinite(persistence):
        ax.axhline(persistence, color="#888", ls="--", label="persistence f̂ = f, held out")
    if heldout or persistence is not None:
        ax.legend(fontsize=8)
    ax.set_xlabel("epoch")
    ax.set_ylabel("free-energy loss (Eq. 1)")
    ax.set_yscale("log")
    save_figure(fig, path)


def plot_learning_curve(rows: list[dict], path: str | Path, title: str = "") -> None:
    """A DQN training log (``ease track train``): returns and episode length against steps."""
    plt = pyplot()

    steps = [r["step"] for r in rows]
    dots = {"marker": "o", "markersize": 3}  # a row between two with no episode ended (NaN) is a point, not a line
    fig, (a0, a1) = plt.subplots(2, 1, figsize=(8, 5), sharex=True, constrained_layout=True)
    a0.plot(steps, [r["extrinsic_return"] for r in rows], color="tab:orange", label="simulator return (AR)", **dots)
    a0.set_ylabel("AR per episode")
    a0.legend(loc="upper left", fontsize=8)
    if "intrinsic_per_step" in rows[0]:  # per step: longer episodes must not look like a worse policy
        a2 = a0.twinx()
        a2.plot(steps, [r["intrinsic_per_step"] for r in rows], color="tab:blue", label="intrinsic reward per step (Eq. 3)", **dots)
        a2.set_ylabel("intrinsic reward per step")
        a2.legend(loc="lower right", fontsize=8)
    a1.plot(steps, [r["length"] for r in rows], color="tab:green", **dots)
    a1.set_ylabel("episode length")
    a1.set_xlabel("environment steps")
    if not any(math.isfinite(float(r["length"])) for r in rows):  # no episode has ended yet: say so, not blank axes
        a0.text(0.5, 0.5, f"no episode has ended by step {int(steps[-1]):,}: returns and lengths are drawn once one has"
                + ("\n(the TD loss of each row is in the log)" if "td_loss" in rows[0] else ""),
                transform=a0.transAxes, ha="center", va="center", fontsize=9)
    a0.set_title(title)
    save_figure(fig, path)


# ---------------------------------------------------------------- summaries

class FaceBlur:
    """Blurs the faces that OpenCV's Haar frontal-face cascade finds: upright, and in the picture
    turned by each of TILTS degrees, for a tilted head (the cascade itself finds few faces tilted
    more than 15 to 20 degrees).

    Measured (docs/design.md, "Face blurring"): on the carphone clip the upright pass alone finds
    the face in 70 of 120 frames and in 2 of its 4 keyframes; with the tilted passes in 109 and 4,
    with no box on the faceless frames of three other clips.  A tilted pass asks for more
    neighbouring windows (TILTED_NEIGHBOURS) than the upright one: each extra pass is another
    chance to take something for a face.  Faces turned to the side, tilted further, smaller than
    ``min_size`` pixels, dim or partly hidden can still be missed."""

    TILTS = (-20, 20, -35, 35)
    NEIGHBOURS = 5
    TILTED_NEIGHBOURS = 16

    def __init__(self, min_size: int = 24):
        if not hasattr(cv2, "CascadeClassifier") or not hasattr(cv2, "data"):
            # OpenCV 5 dropped the Haar cascades; pyproject asks for opencv-python-headless < 5,
            # so this is another OpenCV wheel installed over ours (the CLI warns of that too)
            raise OutputError(f"--blur-faces needs OpenCV's Haar face cascade, which cv2 {cv2.__version__} lacks: "
                              "install opencv-python-headless>=4.8,<5 (and no other OpenCV wheel beside it)")
        path = Path(cv2.data.haarcascades) / "haarcascade_frontalface_default.xml"
        self.cascade = cv2.CascadeClassifier(str(path))
        if self.cascade.empty():
            raise OutputError(f"cannot load OpenCV's face cascade from {path}")
        self.min_size = min_size

    def _pass(self, gray: np.ndarray, angle: float) -> list[tuple[int, int, int, int]]:
        """Faces found in ``gray`` turned by ``angle`` degrees, as boxes (x0, y0, x1, y1) of ``gray``
        (for a turned pass: the upright box around the turned face's square)."""
        if not angle:
            found = self.cascade.detectMultiScale(gray, scaleFactor=1.1, minNeighbors=self.NEIGHBOURS,
                                                  minSize=(self.min_size, self.min_size))
            return [(int(x), int(y), int(x + w), int(y + h)) for x, y, w, h in found]
        h, w = gray.shape
        m = cv2.getRotationMatrix2D((w / 2, h / 2), angle, 1.0)
        cos, sin = abs(m[0, 0]), abs(m[0, 1])
        size = (int(h * sin + w * cos + 0.5), int(h * cos + w * sin + 0.5))  # the whole picture, corners too
        m[0, 2] += size[0] / 2 - w / 2
        m[1, 2] += size[1] / 2 - h / 2
        turned = cv2.warpAffine(gray, m, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        back = cv2.invertAffineTransform(m)
        boxes = []
        for x, y, bw, bh in self.cascade.detectMultiScale(turned, scaleFactor=1.1, minNeighbors=self.TILTED_NEIGHBOURS,
                                                          minSize=(self.min_size, self.min_size)):
            corners = np.array([[x, y, 1], [x + bw, y, 1], [x, y + bh, 1], [x + bw, y + bh, 1]], dtype=float) @ back.T
            x0, y0 = np.clip(corners.min(axis=0), 0, [w, h])
            x1, y1 = np.clip(corners.max(axis=0), 0, [w, h])
            if x1 > x0 and y1 > y0:
                boxes.append((int(x0), int(y0), int(np.ceil(x1)), int(np.ceil(y1))))
        return boxes

    def detect(self, image: np.ndarray) -> list[tuple[int, int, int, int]]:
        """One box (x0, y0, x1, y1) per face: what several passes found of one face (their centres
        inside each other's boxes) becomes the box around them all."""
        gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
        faces: list[tuple[int, int, int, int]] = []
        for angle in (0, *self.TILTS):
            for b in self._pass(gray, angle):
                for k, f in enumerate(faces):
                    if _inside(_centre(b), f) or _inside(_centre(f), b):
                        faces[k] = (min(b[0], f[0]), min(b[1], f[1]), max(b[2], f[2]), max(b[3], f[3]))
                        break
                else:
                    faces.append(b)
        return faces

    def __call__(self, image: np.ndarray) -> tuple[np.ndarray, int]:
        faces = self.detect(image)
        out = image.copy()
        for x0, y0, x1, y1 in faces:
            # grow the box a little so hair and chin go too
            gw, gh = (x1 - x0) // 6, (y1 - y0) // 6
            x0, y0, x1, y1 = max(0, x0 - gw), max(0, y0 - gh), min(out.shape[1], x1 + gw), min(out.shape[0], y1 + gh)
            roi = out[y0:y1, x0:x1]
            k = max(3, (max(roi.shape[:2]) // 3) | 1)
            out[y0:y1, x0:x1] = cv2.GaussianBlur(roi, (k, k), 0)
        return out, len(faces)


def _centre(box) -> tuple[float, float]:
    return (box[0] + box[2]) / 2, (box[1] + box[3]) / 2


def _inside(point, box) -> bool:
    return box[0] <= point[0] <= box[2] and box[1] <= point[1] <= box[3]


NO_FACE_NAMED = 10  # keyframes named in the warning; index.html marks every one


class SummaryWriter:
    """Writes DIR/keyframes/*.jpg, DIR/summary.csv, DIR/contact_sheet.jpg and DIR/index.html."""

    def __init__(self, folder: str | Path, video: str, blur_faces: bool = False, segments: bool = False, up: str | None = None):
        """``segments``: also DIR/segments.csv (the `ease segment` columns), a row as each segment is
        added, so a run cut short keeps its segments too (the tracking commands)."""
        self.folder = prepare_folder(folder)
        (self.folder / "keyframes").mkdir(exist_ok=True)
        self._drop_previous()
        self.segments = StreamingCSV(self.folder / "segments.csv", SEGMENT_COLUMNS) if segments else None
        if self.segments is not None:
            self.segments.path.unlink(missing_ok=True)  # a reused folder: no earlier run's rows beside this one's
        self.video = video
        self.up = up  # a link back to the page over several videos' summaries (relative), if this is one of them
        self.blur = FaceBlur() if blur_faces else None
        self.faces = 0
        self.faceless: list[str] = []  # with blur_faces: the keyframes (file names) in which no face was found
        self._closed = False
        # one row per keyframe: ``part`` of the segment it is the best of (1 unless -n), ``eq6`` 1 for the segment's Eq. 6 keyframe
        self.csv = StreamingCSV(self.folder / "summary.csv", ["video", "segment", "start_frame", "end_frame", "start_time", "end_time",
                                                              "keyframe", "part", "eq6", "level", "file"])
        self.entries: list[dict] = []
        self.thumbs: list[np.ndarray] = []
        self.signals: list = []  # per-frame L_E, for the timeline picture

    def _drop_previous(self) -> None:
        """A summary written into this folder before is replaced, not mixed with this one: the
        keyframes its summary.csv lists are removed (only those: nothing else in the folder is touched)."""
        old = self.folder / "summary.csv"
        if not old.is_file():
            return
        try:
            with open(old, newline="") as fh:
                reader = csv.DictReader(fh)
                if not {"segment", "keyframe", "eq6", "file"} <= set(reader.fieldnames or ()):
                    return  # not a summary ease wrote: nothing is removed
                listed = [row.get("file") or "" for row in reader]
        except (OSError, UnicodeDecodeError, csv.Error):
            return
        for name in listed:
            path = self.folder / name
            if name.startswith("keyframes/") and path.parent == self.folder / "keyframes" and path.is_file():
                path.unlink()

    def add_signal(self, sig) -> None:
        self.signals.append(sig)

    def add(self, seg) -> None:
        """Write the segment's keyframe -- or, with ``keyframes`` > 1, the best frame of each part of it."""
        if self.segments is not None:
            self.segments.write(seg.row())
        shots = seg.keyframes or [(seg.keyframe, seg.keyframe_time, seg.keyframe_image)]
        for part, (index, _time, image) in enumerate(shots, 1):
            name = f"keyframes/segment_{seg.segment:04d}_frame_{index:06d}.jpg"
            if self.blur is not None:
                image, n = self.blur(image)
                self.faces += n
                if not n:
                    self.faceless.append(name)
            if not cv2.imwrite(str(self.folder / name), image, [cv2.IMWRITE_JPEG_QUALITY, 90]):
                raise OutputError(f"cannot write {self.folder / name}")
            row = {"video": getattr(seg, "video", self.video), "segment": seg.segment, "start_frame": seg.start_frame, "end_frame": seg.end_frame,
                   "start_time": round(seg.start_time, 4), "end_time": round(seg.end_time, 4), "keyframe": index,
                   "part": part, "eq6": int(index == seg.keyframe), "level": getattr(seg, "level", ""), "file": name}
            self.csv.write(row)
            self.entries.append(row)
            h, w = image.shape[:2]
            tw = 240
            self.thumbs.append(cv2.resize(image, (tw, max(1, int(h * tw / w))), interpolation=cv2.INTER_AREA))
        self._write_index()  # keep the browsable page current, so an interruption leaves a usable one

    def _write_index(self) -> None:
        def card(e):
            return (f'<figure><a href="{_href(e["file"])}"><img src="{_href(e["file"])}" loading="lazy" '
                    f'alt="keyframe {e["keyframe"]} of segment {e["segment"]}"></a>'
                    f'<figcaption>segment {e["segment"]}: frames {e["start_frame"]}&ndash;{e["end_frame"]} '
                    f'({e["start_time"]:.2f}&ndash;{e["end_time"]:.2f} s), keyframe {e["keyframe"]}'
                    f'{no_face if e["file"] in faceless else ""}</figcaption></figure>')

        faceless = set(self.faceless)
        no_face = ' <strong class="noface">&mdash; no face found to blur: check it</strong>'

        def span(group):
            return (f'frames {group[0]["start_frame"]}&ndash;{group[-1]["end_frame"]} '
                    f'({group[0]["start_time"]:.2f}&ndash;{group[-1]["end_time"]:.2f} s)')

        # The tree of the hierarchy: shots (split at coarse boundaries), the events inside each
        # (medium), and the finer keyframes inside those.
        sections = []
        for i, shot in enumerate(_split_at(self.entries, ("coarse",))):
            events = _split_at(shot, ("coarse", "medium"))
            inner = "\n".join(f'<h3>event {j + 1}: {span(ev)}, {plural(_segments(ev), "segment")}</h3>'
                               f'<div class="grid">{"".join(card(e) for e in ev)}</div>' for j, ev in enumerate(events))
            sections.append(f'<section><h2>shot {i + 1}: {span(shot)}, {plural(len(events), "event")}</h2>\n{inner}</section>')
        cards = "\n".join(sections)
        n = max((e["part"] for e in self.entries), default=1)
        keyframes = "one keyframe each" if n == 1 else f"up to {n} keyframes each, one per equal part of the segment"
        page = f"""<!doctype html>
<html><head><meta charset="utf-8"><title>ease summary: {html.escape(self.video)}</title>
<style>body{{font-family:system-ui,sans-serif;margin:1.5em;background:#fafafa}}
.grid{{display:grid;grid-template-columns:repeat(auto-fill,minmax(260px,1fr));gap:14px}}
figure{{margin:0;background:#fff;border:1px solid #ddd;border-radius:6px;padding:6px}}
section{{border-left:3px solid #bbb;padding-left:12px;margin:1em 0}}h3{{font-size:15px;color:#444}}
img{{width:100%;display:block;border-radius:4px}}figcaption{{font-size:13px;color:#333;margin-top:4px}}</style></head>
<body>{f'<p><a href="{_href(self.up)}">&larr; all videos</a></p>' if self.up else ""}<h1>{html.escape(self.video)}</h1><p>{plural(_segments(self.entries), "segment")}, {keyframes} (the frame the predictor
found easiest to predict), as a tree: shots (split at shot changes), the events inside each (freezes, large changes),
and the segments inside those (actions, at the finest level asked for).</p>
{'<p><img src="timeline.png" style="max-width:100%"></p>' if (self.folder / "timeline.png").exists() else ''}
{cards}
</body></html>
"""
        write_whole(self.folder / "index.html", page)

    def close(self) -> None:
        self.csv.close()
        if self.segments is not None:
            self.segments.close()
        if self.signals:
            plot_curve(self.signals, self.folder / "timeline.png", title=self.video, keyframes=[e["keyframe"] for e in self.entries])
            self._write_index()
        if self.thumbs:
            cv2.imwrite(str(self.folder / "contact_sheet.jpg"), contact_sheet(self.thumbs), [cv2.IMWRITE_JPEG_QUALITY, 88])
        if self.faceless and not self._closed:
            import logging

            logging.getLogger("ease").warning(no_face_warning(self.video, self.faceless, len(self.entries)))
        self._closed = True


def no_face_warning(video: str, faceless: list[str], keyframes: int) -> str:
    """The line `--blur-faces` ends with when it found no face in some keyframes: they are saved as
    they are, and a face the detector missed is in them unblurred."""
    names = [Path(f).name for f in faceless]
    shown = ", ".join(names[:NO_FACE_NAMED]) + (f" and {len(names) - NO_FACE_NAMED} more (index.html marks each)"
                                               if len(names) > NO_FACE_NAMED else "")
    return (f"{video}: --blur-faces found no face in {len(names)} of {plural(keyframes, 'keyframe')}, saved unblurred: {shown}; "
            "check them before sharing (a face turned to the side, tilted past about 45 degrees, under 24 pixels, "
            "dim or partly hidden is missed)")


def _href(path: str) -> str:
    """A relative file path as a link target: '#', '?', '%' and spaces in a video's name would otherwise end or bend the URL."""
    return html.escape(quote(path, safe="/"))


def write_collection_index(folder: Path, summaries: list[tuple[str, str, SummaryWriter]],
                           failed: list[tuple[str, str]] = ()) -> Path:
    """``folder/index.html`` over several videos' summaries: (video name, subfolder, its SummaryWriter); ``failed``:
    (video name, why) of the videos a batch could not summarize, listed so the page does not pass over them."""
    rows = []
    for video, sub, w in summaries:
        first = w.entries[0]["file"] if w.entries else ""
        sheet = f"{sub}/contact_sheet.jpg" if (folder / sub / "contact_sheet.jpg").exists() else f"{sub}/{first}"
        rows.append(f'<section><h2><a href="{_href(sub + "/index.html")}">{html.escape(video)}</a></h2>'
                    f'<p>{plural(_segments(w.entries), "segment")}, {plural(len(w.entries), "keyframe")}'
                    f'{", " + plural(w.faces, "face") + " blurred" if w.blur is not None else ""}</p>'
                    f'<a href="{_href(sub + "/index.html")}"><img src="{_href(sheet)}" alt="keyframes of {html.escape(video)}"></a></section>')
    not_done = ""
    if failed:
        items = "".join(f"<li>{html.escape(video)}: {html.escape(why)}</li>" for video, why in failed)
        not_done = f"<section><h2>Not summarized: {plural(len(failed), 'video')}</h2><ul>{items}</ul></section>\n"
    page = f"""<!doctype html>
<html><head><meta charset="utf-8"><title>ease summaries: {plural(len(summaries), "video")}</title>
<style>body{{font-family:system-ui,sans-serif;margin:1.5em;background:#fafafa}}section{{margin:1.5em 0}}
img{{max-width:100%;border-radius:4px;border:1px solid #ddd}}</style></head>
<body><h1>{plural(len(summaries), "video")}</h1>
{chr(10).join(rows)}
{not_done}</body></html>
"""
    path = folder / "index.html"
    write_whole(path, page)
    return path


def plural(n: int, noun: str) -> str:
    """'1 video', '3 videos'."""
    return f"{n} {noun}" + ("" if n == 1 else "s")


def _segments(entries: list[dict]) -> int:
    return len({e["segment"] for e in entries})


def _split_at(entries: list[dict], levels: tuple) -> list[list[dict]]:
    """Consecutive runs of entries, a new run at every entry opened by a boundary of ``levels``."""
    runs: list[list[dict]] = []
    for e in entries:
        if not runs or (e.get("level") in levels and e.get("part", 1) == 1):
            runs.append([])
        runs[-1].append(e)
    return runs


def contact_sheet(thumbs: list[np.ndarray], columns: int = 5, pad: int = 4) -> np.ndarray:
    h = max(t.shape[0] for t in thumbs)
    w = max(t.shape[1] for t in thumbs)
    rows = math.ceil(len(thumbs) / columns)
    cols = min(columns, len(thumbs))
    sheet = np.full((rows * (h + pad) + pad, cols * (w + pad) + pad, 3), 255, np.uint8)
    for i, t in enumerate(thumbs):
        r, c = divmod(i, columns)
        y, x = pad + r * (h + pad), pad + c * (w + pad)
        sheet[y:y + t.shape[0], x:x + t.shape[1]] = t
        cv2.putText(sheet, str(i), (x + 4, y + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 2, cv2.LINE_AA)
    return sheet


class FeatureFile:
    """Streams (T, C, H, W) features (float32, or float16 with ``dtype="<f2"``) into a .npy whose header is fixed up on close.

    A header of fixed size is reserved up front and rewritten with the final frame count,
    so an interrupted run still leaves a valid .npy of the frames done so far.
    """

    HEADER = 128

    def __init__(self, path: str | Path, shape: tuple[int, ...], dtype: str = "<f4"):
        self.path = check_writable_file(path)
        self.shape, self.dtype = tuple(shape), dtype
        self.count = 0
        self.fh = open(self.path, "wb")
        self._header()

    def _header(self):
        d = {"descr": self.dtype, "fortran_order": False, "shape": (self.count, *self.shape)}
        body = repr(d).encode("latin1")
        pre = b"\x93NUMPY\x01\x00"
        space = self.HEADER - len(pre) - 2 - len(body) - 1
        hdr = pre + (self.HEADER - len(pre) - 2).to_bytes(2, "little") + body + b" " * space + b"\n"
        self.fh.seek(0)
        self.fh.write(hdr)
        self.fh.seek(0, 2)

    def write(self, feats: np.ndarray):
        feats = np.ascontiguousarray(feats, dtype=self.dtype)
        assert feats.shape[1:] == self.shape
        self.fh.write(feats.tobytes())
        self.count += feats.shape[0]

    def keep(self, rows: int):
        """Keep only the first ``rows`` rows (those the index got to, when an interrupt fell between the two)."""
        if rows < self.count or self.fh.tell() != self.HEADER + self.count * self.row_bytes:
            self.count = min(rows, self.count)
            self.fh.truncate(self.HEADER + self.count * self.row_bytes)

    @property
    def row_bytes(self) -> int:
        return int(np.prod(self.shape)) * np.dtype(self.dtype).itemsize

    def close(self):
        if not self.fh.closed:
            self._header()
            self.fh.close()


def write_features(batches, npy_path: str | Path, frames_path: str | Path, shape: tuple[int, ...],
                   on_batch=lambda batch: None, written: dict | None = None, encoder: str | None = None,
                   video: str | None = None, fps: float | None = None, rate: float | None = None,
                   dtype: str = "float32", thumbs_path: str | Path | None = None,
                   changes_path: str | Path | None = None) -> int:
    """Stream (frames, features) batches (``core.pipeline.encode_batches``) of feature maps of
    ``shape`` into a .npy and its row -> frame, time index CSV (`ease features`, alone and in
    a batch); -> rows written.  ``written``: also gets ``rows`` (in the .npy) and ``last_frame``
    (the video frame of its last row) as they are written, for a caller interrupted mid-way.
    ``encoder``: its name goes into every row of the index (a .npy cannot say what made it;
    `ease train` reads it there, so that its predictor records the encoder).  ``video``, ``fps`` and ``rate``:
    the source video's name and frame rate and the rate the rows were taken at, in every row too, so that
    `ease segment F.npy` names, times and runs its segments as `ease segment` of the video would
    (io.features.FeatureSource); times and rates are written in full (repr), not to the 6 digits of other CSVs.
    ``dtype``: float32 or float16 (half the file) in the .npy.

    What the kind rule reads of the pictures, kept beside the features when their paths are given (io.features.
    thumbs_path, changes_path): the colour thumbnails (THUMB_SIDE x THUMB_SIDE x 3, uint8 as the frames' area
    resize gives them: 768 bytes, 1.2% of a row's float32 features) -- at full rate one a row; in a sampled run
    (frames that carry ``changes``) one for every original frame, each with its frame, time and thumbnail change
    in the changes CSV, since a sampled run reads every frame's thumbnail."""
    from ..core.boundaries import THUMB_SIDE, colour_thumbnail

    written = {} if written is None else written
    written.update(rows=0, last_frame=None)
    descr = {"float32": "<f4", "float16": "<f2"}[dtype]
    out = FeatureFile(npy_path, shape, descr)
    thumbs: FeatureFile | None = None  # opened with the first batch
    sampled = False  # frames that carry ``changes``: one thumbnail per original frame, one changes row each
    changes = StreamingCSV(changes_path, ["frame", "time", "change"]) if changes_path else None
    said = {k: v if isinstance(v, str) else repr(float(v))
            for k, v in (("encoder", encoder), ("video", video), ("fps", fps), ("rate", rate)) if v}
    index = StreamingCSV(frames_path, ["row", "frame", "time", *said])
    try:
        for batch, feats in batches:
            first = out.count
            out.write(feats.numpy())
            sampled = any(f.changes for f in batch)
            if thumbs_path:
                thumbs = thumbs or FeatureFile(thumbs_path, (THUMB_SIDE, THUMB_SIDE, 3), "|u1")
                pictures = [t for f in batch for t in f.thumbnails] if sampled else [colour_thumbnail(f.image) for f in batch]
                thumbs.write(np.rint(np.stack(pictures)))  # integers already (a uint8 frame's resize): kept exactly
            for f in batch if changes and sampled else ():
                for i, t, c in f.changes:
                    changes.write({"frame": i, "time": repr(float(t)), "change": repr(float(c))})
            for k, f in enumerate(batch):  # each row after its features, so the index never names a row the .npy lacks
                index.write({"row": first + k, "frame": f.index, "time": repr(float(f.time))} | said)
                written.update(rows=index.rows, last_frame=f.index)
            on_batch(batch)  # the frames just written
    finally:
        out.keep(index.rows)  # an interrupt between the features and their rows: the .npy ends where the index does
        out.close()
        if thumbs is not None:  # and the thumbnails with them (a sampled run's: where the changes do)
            thumbs.keep(changes.rows if sampled else index.rows)
            thumbs.close()
        index.close()
        if changes:
            changes.close()
    return out.count
