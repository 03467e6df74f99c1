"""How predictable the encoder's features are, and how much better than persistence the predictor does.

    python benchmarks/event_clips.py && python benchmarks/predictability.py

On the simulator tuning clips (benchmarks/event_clips.py, seed 0), per clip:
* the lag-1 correlation of successive feature differences (f_{t+1} - f_t against f_t - f_{t-1}):
  near 0 or below means the frame-to-frame change is noise nothing can extrapolate;
* the mean L_E of the shipped predictor, frozen and adapting online (as `ease segment`), as a
  ratio to the persistence predictor's (f_hat = f_t) on the same frames, from frame 50 on.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from event_clips import OUT, sim_clips  # noqa: E402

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


if __name__ == "__main__":
    main()
