"""Feature files from `ease features` (F.npy and its index F.frames.csv), read back.

* ``load_training_features``: the inputs of `ease train` (feature files, or videos encoded here), in half
  precision, since training holds every frame's features at once.
* ``FeatureSource``: a feature file as a frame source for the pipeline, so that `ease segment F.npy` finds the
  events of a video that is no longer kept, from its features alone.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import EaseError
from ..logs import LOG


class FeatureInputError(EaseError):
    """A training input that is neither a feature file of the right shape nor a readable video."""


def is_feature_file(path) -> bool:
    """A .npy, as `ease features` writes: read as stored features, never decoded as a video."""
    return str(path).lower().endswith(".npy")


def index_path(npy) -> Path:
    """The F.frames.csv that `ease features` writes beside F.npy: the frame and time of each row."""
    return Path(npy).with_suffix(".frames.csv")


def thumbs_path(npy) -> Path:
    """The F.thumbs.npy that `ease features` keeps beside F.npy: colour thumbnails, one a row (one a frame with --fps)."""
    return Path(npy).with_suffix(".thumbs.npy")


def changes_path(npy) -> Path:
    """The F.changes.csv that `ease features --fps` keeps beside F.npy: every original frame's thumbnail change."""
    return Path(npy).with_suffix(".changes.csv")


def sidecars(npy) -> list[Path]:
    """What `ease features` writes beside F.npy: its index, and what the kind rule reads of the pictures."""
    return [index_path(npy), thumbs_path(npy), changes_path(npy)]


def without_thumbnails(inputs) -> tuple:
    """``inputs`` less each F.thumbs.npy whose F.npy is among them: `ease segment feats/*.npy` and `ease train
    feats/*.npy` mean the features, not what `ease features` keeps beside them."""
    kept_beside = {thumbs_path(Path(i).resolve()) for i in inputs if str(i).lower().endswith(".npy")}
    return tuple(i for i in inputs if not (str(i).lower().endswith(".thumbs.npy") and Path(i).resolve() in kept_beside))


def named_encoders(rows) -> set[str]:
    """The encoders the rows of an F.frames.csv name (none: an index written before it said)."""
    return {r.get("encoder") for r in rows} - {None, ""}


def load_training_features(paths, encoder: str = "lite0", weights: str | None = None, fps: float | None = None,
                           progress: Callable[[str, int | None], AbstractContextManager] | None = None,
                           cache: Path | None = None, fingerprints: list[dict] | None = None) -> list[np.ndarray]:
    """One (T, 320, 7, 7) float16 array per input.  ``progress(name, total)`` gives a context whose
    value, ``advance(n, **fields)``, is called with the video's frames done (those between samples too), for the
    encoding of each video; at its end once more with ``total=`` the frames it held (io.video.FrameProgress).

    ``cache``: a folder where each video's features are kept once it is wholly encoded, named by its
    ``fingerprints`` entry (core.train.input_fingerprints: the file's bytes and how it is encoded), and read
    from there instead of encoding it again -- so that a Ctrl-C while encoding, or a run resumed later, does
    not encode again what was done."""
    from ..core.encoder import Encoder
    from ..core.pipeline import PerceptionConfig, encode_batches
    from .video import FrameProgress, VideoSource

    enc = None
    out = []
    for path in paths:
        if is_feature_file(path):
            arr = np.asarray(read_feature_array(path), dtype=np.float16)
            if not np.isfinite(arr).all():  # a NaN would train a NaN predictor, and save it
                raise FeatureInputError(f"{path}: NaN or infinite values (or beyond float16's +-65,504); not features ease can learn from")
            out.append(arr)
            continue
        kept = cached_features(cache, fingerprints[len(out)]) if cache is not None and fingerprints else None
        if kept is not None and kept.is_file():
            out.append(np.load(kept))
            continue
        src = VideoSource(path, fps=fps)
        if enc is None:  # encoded as `ease segment` and `ease features` encode by default: the predictor runs on what it learned
            enc = Encoder(encoder, weights, PerceptionConfig.precision)
            LOG.info(f"encoder {encoder} in {enc.precision} on {enc.device}")
        started = time.perf_counter()
        chunks = []
        shown = progress(f"encoding {src.name}", src.claimed_frames) if progress else nullcontext(lambda n=1, **fields: None)
        try:
            with shown as advance:
                bar = FrameProgress(advance)
                for batch, feats in encode_batches(enc, src, 8):
                    chunks.append(feats.numpy().astype(np.float16))
                    bar.to(batch[-1].index)
                bar.done(src)
        finally:
            src.close()
        out.append(np.concatenate(chunks))
        took = time.perf_counter() - started
        LOG.info(f"{src.name}: {len(out[-1])} frames encoded in {took:.1f} s ({len(out[-1]) / max(took, 1e-9):.0f} frames/s)")
        if kept is not None:  # written whole, then renamed: a file there is always complete
            kept.parent.mkdir(parents=True, exist_ok=True)
            part = kept.with_name(f".{kept.stem}.partial.npy")
            np.save(part, out[-1])
            os.replace(part, kept)
    return out


def cached_features(cache: Path, fingerprint: dict) -> Path:
    """Where ``load_training_features`` keeps the features of the input ``fingerprint`` describes."""
    import hashlib
    import json

    return cache / f"{hashlib.blake2b(json.dumps(fingerprint, sort_keys=True).encode(), digest_size=12).hexdigest()}.npy"


def read_feature_array(path) -> np.ndarray:
    """The (T, 320, 7, 7) array of a .npy from `ease features`, memory-mapped; a file that is not one is a
    FeatureInputError saying why."""
    from ..core.encoder import FEATURE_SHAPE

    if not Path(path).is_file():
        raise FeatureInputError(f"{path}: no such file")
    if str(path).lower().endswith(".thumbs.npy"):
        raise FeatureInputError(f"{path}: the thumbnails `ease features` keeps beside the features, not features: give "
                                f"{Path(path).name[:-len('.thumbs.npy')]}.npy")
    with open(path, "rb") as fh:
        is_npy = fh.read(6) == b"\x93NUMPY"
    try:
        if not is_npy:
            raise ValueError("it is not a NumPy .npy file at all")
        arr = np.load(path, mmap_mode="r")  # allow_pickle stays off: a feature file holds numbers, never objects
    except Exception as e:
        why = ("it holds no plain array of numbers" if "pickle" in str(e) or "objects" in str(e) else
               "it is shorter than its header says: cut off while written or copied?" if "length is greater" in str(e) else str(e))
        raise FeatureInputError(f"{path}: not a .npy feature file ({why}; `ease features` writes them)") from None
    if arr.ndim != 4 or tuple(arr.shape[1:]) != FEATURE_SHAPE:
        raise FeatureInputError(f"{path}: expected features of shape (T, 320, 7, 7), got {arr.shape}")
    return arr


_FINITE: set = set()  # (path, size, mtime) of the feature files this process has found finite: one scan each


def _check_finite(path: Path, array: np.ndarray) -> None:
    """Refuse a feature file holding a NaN or infinity (a corrupt archive would read as "no events").  In chunks,
    since the file is memory-mapped and may be larger than memory; once per file and version in a process (a
    command that checks its inputs before it runs them opens each twice)."""
    st = path.stat()
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    if key in _FINITE:
        return
    for start in range(0, len(array), 512):
        if not np.isfinite(array[start:start + 512]).all():
            bad = start + int(np.argmin(np.isfinite(array[start:start + 512]).all(axis=(1, 2, 3))))
            raise FeatureInputError(f"{path}: NaN or infinite values, the first in row {bad}: not features ease can segment")
    _FINITE.add(key)


@dataclass
class FeatureFrame:
    """One stored row, in the shape of io.video.Frame: no picture, only its features."""

    index: int
    time: float
    features: np.ndarray
    image: None = None
    changes: tuple = ()  # (frame, time, thumbnail change) of the original frames up to this row (a sampled file)
    thumbnails: tuple = ()  # their colour thumbnails (a sampled file)
    thumbnail: np.ndarray | None = None  # its colour thumbnail (a full-rate file)


class FeatureSource:
    """A feature file as the frames of the video it came from: ``index`` and ``time`` of each row from
    F.frames.csv, and ``name`` and ``fps`` of the video and ``rate`` (rows per second: the rate
    `ease features --fps` took them at) where the index says them.  An index written before it did names
    the rows by the .npy and takes both rates from its frames and times.  Nothing is decoded or encoded."""

    def __init__(self, path, encoder: str | None = None):
        import csv

        self.path = Path(path)
        self.array = read_feature_array(path)
        _check_finite(self.path, self.array)
        index = index_path(self.path)
        if not index.is_file():
            raise FeatureInputError(f"{path}: no {index.name} beside it, which says the frame and time of each row "
                                    "(`ease features` writes the two together)")

        def a_rate(value, what):  # as io.video.VideoSource takes a container's rate
            r = float(value)
            if not (math.isfinite(r) and 0 < r <= 1000):
                raise ValueError(what)
            return r

        try:
            with open(index, newline="") as fh:
                rows = list(csv.DictReader(fh))
            self.frames = [int(r["frame"]) for r in rows]
            self.times = [float(r["time"]) for r in rows]
            said = {k: a_rate(rows[0][k], k) for k in ("fps", "rate") if rows and rows[0].get(k)}
        except (OSError, UnicodeDecodeError, csv.Error, KeyError, TypeError, ValueError):
            raise FeatureInputError(f"{index}: not the index `ease features` writes (row, frame, time, with a "
                                    "frame rate above 0 where it gives one)") from None
        if len(rows) != len(self.array):
            raise FeatureInputError(f"{index}: {len(rows)} rows for the {len(self.array)} of {self.path.name}; "
                                    "they are not one file's two halves")
        if not rows:
            raise FeatureInputError(f"{path}: no frames")
        if any(b <= a for a, b in zip(self.frames, self.frames[1:])) or self.frames[0] < 0:
            raise FeatureInputError(f"{index}: its frames do not go up row by row from 0 or later")
        if not all(math.isfinite(t) for t in self.times) or any(b < a for a, b in zip(self.times, self.times[1:])):
            raise FeatureInputError(f"{index}: its times are not finite and going up row by row")
        self.encoders = named_encoders(rows)
        if encoder:
            self.check_encoder(encoder)
        self.name = rows[0].get("video") or self.path.name
        span = self.times[-1] - self.times[0]
        # an index that names no rates (written before it did): from the rows' frames and times, as the frames came --
        # the upper quartile of their steps, since a pause in the recording only ever slows the step it falls in
        from .video import rate_of_steps

        f, t = np.diff(self.frames), np.diff(self.times)
        read = rate_of_steps(f, t)
        self.fps = said.get("fps") or read or 25.0
        rows_apart = float(np.median(f[t > 0])) if read else 1.0  # a sampled index: frames per row
        self.rate = said.get("rate") or (read / rows_apart if read else ((len(rows) - 1) / span if span > 0 else self.fps))
        self.total_frames = self.claimed_frames = self.frames[-1] + 1
        self.changes = self._changes()  # (frames, times, changes) arrays and each row's [start, end) in them
        self.thumbs = self._thumbnails()

    def _thumbnails(self) -> np.ndarray | None:
        """F.thumbs.npy, memory-mapped: one a row, or with F.changes.csv one for each of its frames (None where
        `ease features` kept none: the kind rule then reads the maps alone)."""
        from ..core.boundaries import THUMB_SIDE

        path = thumbs_path(self.path)
        if not path.is_file():
            return None
        try:
            arr = np.load(path, mmap_mode="r")
        except Exception:
            raise FeatureInputError(f"{path}: not the thumbnails `ease features` keeps beside {self.path.name}") from None
        rows, of = ((len(self.changes[0]), f"frames of {changes_path(self.path).name}") if self.changes
                    else (len(self.frames), f"rows of {self.path.name}"))
        if arr.shape[:1] != (rows,) or arr.shape[1:] != (THUMB_SIDE, THUMB_SIDE, 3) or arr.dtype.kind not in "uf":
            raise FeatureInputError(f"{path}: thumbnails of shape {arr.shape} ({arr.dtype}) for the {rows} {of}; "
                                    "they are not one run's")
        return arr

    def _changes(self) -> tuple | None:
        """F.changes.csv (None where there is none): its frames, times and changes as arrays, and for each row the
        slice of them that io.video.VideoSource gives that sampled frame -- the original frames after the row
        before, up to this one's.  Rows after the last stored frame (a run stopped between the two files) are read
        by no row."""
        import csv
        from array import array

        path = changes_path(self.path)
        if not path.is_file():
            return None
        frames, times, changes = array("q"), array("d"), array("d")  # 24 bytes a frame: an 11-hour video's is 24 MB
        try:
            with open(path, newline="") as fh:
                for r in csv.DictReader(fh):
                    frames.append(int(r["frame"]))
                    times.append(float(r["time"]))
                    changes.append(float(r["change"]))
        except (OSError, UnicodeDecodeError, csv.Error, KeyError, TypeError, ValueError):
            raise FeatureInputError(f"{path}: not the thumbnail changes `ease features --fps` writes (frame, time, change)") from None
        frames, times, changes = np.frombuffer(frames, np.int64), np.frombuffer(times), np.frombuffer(changes)
        sampled = self.rate < self.fps * 0.999
        ends = np.searchsorted(frames, self.frames, side="right")
        if (not sampled or np.any(np.diff(frames) <= 0) or not np.isfinite(times).all() or not np.isfinite(changes).all()
                or np.any(ends == 0) or np.any(frames[np.maximum(ends - 1, 0)] != self.frames)):
            raise FeatureInputError(f"{path}: its frames are not those of {index_path(self.path).name} ({'sampled' if sampled else 'every frame'})"
                                    "; they are not one run's")
        return frames, times, changes, np.r_[0, ends[:-1]], ends

    def check_encoder(self, encoder: str) -> None:
        """Refuse features that another encoder made than the one whose features the predictor reads."""
        if self.encoders and self.encoders != {encoder}:
            made_by = sorted(self.encoders)
            raise FeatureInputError(f"{self.path}: made by encoder {', '.join(made_by)}, and this run's predictor reads "
                                    f"the features of {encoder}: run with --encoder {made_by[0]}")

    def __iter__(self):
        for k, (i, t) in enumerate(zip(self.frames, self.times)):
            changes, pictures = (), ()
            if self.changes:  # a sampled file: the original frames up to this row, and their thumbnails
                frames, times, values, starts, ends = self.changes
                a, b = starts[k], ends[k]
                changes = tuple((int(f), float(s), float(c)) for f, s, c in zip(frames[a:b], times[a:b], values[a:b]))
                pictures = self.thumbs[a:b] if self.thumbs is not None else ()
            yield FeatureFrame(i, t, np.array(self.array[k], dtype=np.float32),  # a copy: the file stays read-only
                               changes=changes, thumbnails=tuple(p.astype(np.float32) for p in pictures),
                               thumbnail=self.thumbs[k].astype(np.float32) if self.thumbs is not None and not changes else None)

    def close(self) -> None:
        self.array = self.thumbs = None
