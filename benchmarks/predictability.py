"""How predictable the encoder's features are, and how much better than persistence the predictor does.

    python benchmarks/event_clips.py && python benchmarks/predictability.py

On the simulator tuning clips (benchmarks/event_clips.py, seed 0), per clip:
* the lag-1 correlation of successive feature differences (f_{t+1} - f_t against f_t - f_{t-1}):
  near 0 or below means the frame-to-frame change is noise nothing can extrapolate;
* the mean L_E of the shipped predictor, frozen and adapting online (as `ease segment`), as a
  ratio to the persistence predictor's (f_hat = f_t) on the same frames, from frame 50 on.

Then, over the whole tuning split (12 simulator and 2 real clips), whether motion becomes
predictable at a longer horizon: the signal averaged over the last m frames, s_t, and its
change over h frames, s_t - s_{t-h}, against the change before, s_{t-h} - s_{t-2h}.  Per
horizon, for the encoder's features and for the 32x32 grey thumbnails: the correlation of
the two changes (median and range over clips) and the error of the best constant-velocity
extrapolation s_hat_t = s_{t-h} + g (s_{t-h} - s_{t-2h}) (g >= 0 fitted per clip, in
hindsight: a bound on what any linear extrapolator could gain) over persistence's
(s_hat_t = s_{t-h}).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from actions import load_clips  # noqa: E402
from event_clips import OUT, sim_clips  # noqa: E402
from predictor_designs import smoothed  # noqa: E402

from ease_cli.core.predictor import OnlinePredictor, load_default_predictor  # noqa: E402


def online_errors(feats: np.ndarray, adapt: bool) -> np.ndarray:
    torch.manual_seed(0)
    op = OnlinePredictor(load_default_predictor(), adapt=adapt)
    out = [np.nan]
    f = torch.from_numpy(feats.astype(np.float32))
    for t in range(len(f)):
        r = op.observe(f[t:t + 1])
        if r is not None:
            out.append(r[0])
    return np.array(out)


HORIZONS = ((1, 1), (4, 4), (4, 8), (8, 8), (8, 16), (12, 12))  # (m frames averaged, h frames ahead)


def extrapolation(x: np.ndarray, m: int, h: int) -> tuple[float, float]:
    """(correlation of successive h-frame changes of the m-frame average, best constant-velocity error / persistence's)."""
    s = smoothed(x.astype(np.float32), m)
    now = (s[2 * h:] - s[h:-h]).reshape(len(s) - 2 * h, -1)[30:]  # the first 30 frames: the averages fill up
    before = (s[h:-h] - s[:-2 * h]).reshape(len(s) - 2 * h, -1)[30:]
    dot = float((now * before).sum())
    gain = max(0.0, dot / float((before ** 2).sum()))
    return dot / float(np.sqrt((now ** 2).sum() * (before ** 2).sum())), float(((now - gain * before) ** 2).sum() / (now ** 2).sum())


def horizon_table() -> None:
    clips = load_clips("tuning")
    print(f"\nlonger horizons, tuning split ({len(clips)} clips): correlation of successive changes, median [min, max]; "
          "best constant-velocity error / persistence's, median")
    print(f"{'m':>3s} {'h':>3s}  {'features corr':>24s} {'cv/persist':>10s}  {'thumbnails corr':>24s} {'cv/persist':>10s}")
    for m, h in HORIZONS:
        row = f"{m:3d} {h:3d}"
        for key in ("feats", "thumbs"):
            r = np.array([extrapolation(c[key], m, h) for c in clips])
            row += f"  {np.median(r[:, 0]):+8.2f} [{r[:, 0].min():+.2f}, {r[:, 0].max():+.2f}] {np.median(r[:, 1]):10.3f}"
        print(row, flush=True)


def main():
    print(f"{'clip':24s} {'lag-1 corr':>10s} {'frozen/persist':>15s} {'adapting/persist':>17s}")
    for name, *_rest, split in sim_clips():
        if split != "tuning" or not (OUT / f"{name}.npz").is_file():
            continue
        feats = np.load(OUT / f"{name}.npz")["feats"].astype(np.float32)
        d = (feats[1:] - feats[:-1]).reshape(len(feats) - 1, -1)
        corr = float((d[1:] * d[:-1]).sum() / (d[:-1] ** 2).sum())
        persist = np.r_[np.nan, (d ** 2).mean(axis=1)]
        ratio = {a: np.nanmean(online_errors(feats, a)[50:]) / np.nanmean(persist[50:]) for a in (False, True)}
        print(f"{name:24s} {corr:10.3f} {ratio[False]:15.3f} {ratio[True]:17.3f}", flush=True)
    horizon_table()


if __name__ == "__main__":
    main()
