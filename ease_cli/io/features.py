"""Training inputs for `ease train`: feature files from `ease features` (.npy) or videos, encoded here.

Kept in half precision: training holds every frame's features at once.
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path

import numpy as np

from ..errors import EaseError


class FeatureInputError(EaseError):
    """A training input that is neither a feature file of the right shape nor a readable video."""


def load_training_features(paths, encoder: str = "lite0", weights: str | None = None, fps: float | None = None,
                           progress: Callable[[str, int | None], AbstractContextManager] | None = None) -> list[np.ndarray]:
    """One (T, 320, 7, 7) float16 array per input.  ``progress(name, total)`` gives a context whose
    value is called with the frames done, for the encoding of each video."""
    from ..core.encoder import FEATURE_SHAPE, Encoder
    from ..core.pipeline import encode_batches
    from .video import VideoSource

    enc = None
    out = []
    for path in paths:
        if str(path).lower().endswith(".npy"):
            if not Path(path).is_file():
                raise FeatureInputError(f"{path}: no such file")
            try:
                arr = np.load(path, mmap_mode="r")  # allow_pickle stays off: a feature file holds numbers, never objects
            except Exception as e:
                why = "it holds no plain array of numbers" if "pickle" in str(e) or "objects" in str(e) else str(e)
                raise FeatureInputError(f"{path}: not a .npy feature file ({why}; `ease features` writes them)") from None
            if arr.ndim != 4 or tuple(arr.shape[1:]) != FEATURE_SHAPE:
                raise FeatureInputError(f"{path}: expected features of shape (T, 320, 7, 7), got {arr.shape}")
            arr = np.asarray(arr, dtype=np.float16)
            if not np.isfinite(arr).all():  # a NaN would train a NaN predictor, and save it
                raise FeatureInputError(f"{path}: NaN or infinite values (or beyond float16's +-65,504); not features ease can learn from")
            out.append(arr)
            continue
        src = VideoSource(path, fps=fps)
        enc = enc or Encoder(encoder, weights, "auto")
        chunks = []
        shown = progress(f"encoding {src.name}", src.claimed_frames) if progress else nullcontext(lambda n: None)
        try:
            with shown as advance:
                for batch, feats in encode_batches(enc, src, 8):
                    chunks.append(feats.numpy().astype(np.float16))
                    advance(len(batch))
        finally:
            src.close()
        out.append(np.concatenate(chunks))
    return out
