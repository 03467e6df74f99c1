"""A controlled case for point 4 of the events issue: a square that stops and starts again on a
background that pans steadily -- motion that is perfectly regular, so a predictor that learns the
dynamics should predict it and be surprised only by the square.

    python benchmarks/steady_pan.py [--seeds 3] [--pans 0,1,2]

For each clip (ease_cli.synthetic.make_action_video: the square moves 60 frames, stands 60, moves 60;
true boundaries at 60 and 120):
* the boundaries of `ease segment` (every level) with the shipped predictor adapting online, and with
  persistence f_hat = f_t that never learns;
* the learned predictor's error over persistence's, in the median over the clip;
* how far any linear predictor of the Lite0 features could get, fitted in hindsight on the clip itself:
  the best 3x3 spatial kernel shared by every channel and cell (a learnable shift, what a pan is), the
  same plus the last change f_t - f_{t-1}, and constant velocity 2 f_t - f_{t-1}; each as a share of
  persistence's error.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from ease_cli.api import segment  # noqa: E402
from ease_cli.core.pipeline import Perceiver, PerceptionConfig  # noqa: E402
from ease_cli.core.predictor import EventPredictor, save_predictor  # noqa: E402
from ease_cli.io.video import VideoSource  # noqa: E402
from ease_cli.synthetic import make_action_video  # noqa: E402


def hindsight_fits(F: np.ndarray) -> dict[str, float]:
    """Error of linear predictors fitted on the clip itself, over persistence's (F: T x C x h x w)."""
    T = len(F)
    persistence = float(((F[1:] - F[:-1]) ** 2).mean())
    velocity = float(((F[2:] - (2 * F[1:-1] - F[:-2])) ** 2).mean())
    h, w = F.shape[2:]
    pad = np.pad(F, ((0, 0), (0, 0), (1, 1), (1, 1)), mode="edge")
    X = np.stack([pad[:-1, :, 1 + di:h + 1 + di, 1 + dj:w + 1 + dj] for di in (-1, 0, 1) for dj in (-1, 0, 1)], -1).reshape(-1, 9)
    y = F[1:].reshape(-1)
    k, *_ = np.linalg.lstsq(X, y, rcond=None)
    shift = float(((X @ k - y) ** 2).mean())
    X2 = np.concatenate([X[len(X) // (T - 1):], (F[1:-1] - F[:-2]).reshape(-1, 1)], 1)
    k2, *_ = np.linalg.lstsq(X2, F[2:].reshape(-1), rcond=None)
    shift_velocity = float(((X2 @ k2 - F[2:].reshape(-1)) ** 2).mean())
    return {"3x3 shift": shift / persistence, "3x3 shift + last change": shift_velocity / persistence,
            "constant velocity": velocity / persistence}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--pans", default="0,1,2", help="px per frame the background slides, comma-separated")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        persistence = Path(tmp) / "persistence.pt"
        save_predictor(EventPredictor(), persistence)
        learned = Perceiver(PerceptionConfig())
        plain = Perceiver(PerceptionConfig(predictor=str(persistence), adapt=False), encoder=learned.encoder)
        print(f"{'pan':>4s} {'seed':>4s}  {'learned, online (frame, level)':40s} {'persistence':40s} {'err ratio':>9s}  hindsight fits")
        for pan in (float(p) for p in args.pans.split(",")):
            for seed in range(args.seeds):
                path = Path(tmp) / f"pan{pan}_{seed}.mp4"
                truth = make_action_video(path, phases=(("move", 60), ("still", 60), ("move", 60)), pan=pan, seed=seed)
                assert truth.boundaries == [60, 120]
                runs = {}
                for name, per in (("learned", learned), ("persistence", plain)):
                    res = segment(path, perceiver=per, keep_signals=True)
                    runs[name] = res
                events = {n: [(e["frame"], e["level"][0]) for e in r.events] for n, r in runs.items()}
                err = {n: np.array([np.nan if s["error"] in (None, "") else float(s["error"]) for s in r.signals])
                       for n, r in runs.items()}
                ok = (err["persistence"] > 0) & np.isfinite(err["learned"]) & np.isfinite(err["persistence"])
                ratio = float(np.median(err["learned"][ok] / err["persistence"][ok]))
                F = np.stack([feat.float().numpy() for _, feat in learned.encode(iter(VideoSource(str(path))))])
                fits = hindsight_fits(F)
                print(f"{pan:4g} {seed:4d}  {str(events['learned']):40s} {str(events['persistence']):40s} {ratio:9.3f}  "
                      + ", ".join(f"{k} x{v:.3f}" for k, v in fits.items()))


if __name__ == "__main__":
    main()
