"""Designs of the predictor and of the signal the action detector reads, against persistence.

    python benchmarks/event_clips.py          # once (cached features of the action clips)
    python benchmarks/predictor_designs.py    # about 10 minutes; tuning split only

Issue: the shipped LSTM-Event predictor, learning online, gives the action boundaries of
the persistence predictor f_hat = f_t.  This runs the changes of design the issue names --
its learning rate, what it sees, its capacity, what the detector reads -- each as one error
stream through the fine level's detector alone (core.boundaries.LevelDetector, as
benchmarks/error_signals.py), on the **tuning split only** (simulator seed 0 and the two
real tuning clips), so that nothing here is chosen on the test split.  Streams:

* ``persistence``, ``pixel`` (32x32 grey thumbnails), ``ease`` (the shipped predictor,
  online, lr 1e-3): the reference rows;
* ``ease lr X``: the same at learning rate X;
* ``linear 8``: f_hat_t = f_{t-1} + sum_k a_k * (f_{t-k} - f_{t-k-1}), k = 1..8, one
  coefficient per channel and lag, learned online by normalised LMS: a predictor that sees
  the recent motion directly (the ConvLSTM, with a one-step truncated gradient, cannot
  learn to carry it in its state);
* ``smooth m ...``: the features averaged over the last m frames, predicted m frames ahead
  by persistence, constant velocity, or the shipped ConvLSTM stepping every m frames: a
  coarser time scale, where motion might outweigh the frame-to-frame noise;
* ``ease hidden-state change``, ``ease cell-state change``: ||h_t - h_{t-1}||^2 and
  ||c_t - c_{t-1}||^2 of the shipped ConvLSTM learning online (the issue's "change of the
  predictor's hidden state"), instead of its error;
* ``ease / persistence``, ``persistence - linear 8``: the learned predictor's gain over
  persistence as the signal (a change of dynamics is where the gain collapses);
* ``map 28x28`` / ``map 14x14``: persistence on the encoder's earlier, finer maps (40 and
  112 channels), mean and top-10% of locations: what a predictor at finer resolution
  could at best start from.

Each stream: strict / relaxed F1 (boundaries) at the pipeline's threshold 0.75 and the best
of thresholds 0.5-1.3 (shift of 2 frames for the detector's window centre, as
error_signals.py), on the simulator (106 true boundaries) and real (14) tuning clips.

Then a controlled case where persistence should be blind and a learned predictor should not:
a textured square moving at constant speed that reverses (benchmarks' own synthetic clips,
ease_cli.synthetic.make_action_video, 224x224, speeds 1, 2 and 4 px a frame, 4 seeds): the
error at each reversal over the median of the 20 frames before it, per stream.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np
import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from actions import cpu, load_clips, persistence_errors, pixel_errors, score  # noqa: E402
from error_signals import THRESHOLDS, detect  # noqa: E402

from ease_cli.core.encoder import Encoder, build_encoder, preprocess  # noqa: E402
from ease_cli.core.predictor import OnlinePredictor, load_default_predictor  # noqa: E402
from ease_cli.io.video import VideoSource  # noqa: E402
from ease_cli.synthetic import make_action_video  # noqa: E402

SHIFT = 2  # frames: the detector marks the start of its second window; centre it
FINE_MAPS = {4: "map 28x28", 10: "map 14x14"}  # block index of Lite0 -> name (40 and 112 channels)


def mean_sq(a, b) -> np.ndarray:
    return ((a - b) ** 2).reshape(len(a), -1).mean(axis=1)


def lagged_error(x: np.ndarray, lag: int) -> np.ndarray:
    out = np.zeros(len(x))
    out[lag:] = mean_sq(x[lag:], x[:-lag])
    return out


def online_ease(feats: np.ndarray, lr: float = 1e-3, every: int = 1, hidden: dict | None = None) -> np.ndarray:
    """L_E of the shipped predictor learning online; ``every`` > 1 steps it every that many
    frames (predicting that far ahead) and holds its error over the frames between.  A dict
    given as ``hidden`` receives the mean squared change of the ConvLSTM's hidden and cell
    state per step ("h", "c"): the predictor's own state as the signal, which persistence has not."""
    online = OnlinePredictor(load_default_predictor(), lr=lr)
    f = torch.from_numpy(feats.astype(np.float32))
    out = np.zeros(len(f))
    change = {"h": np.zeros(len(f)), "c": np.zeros(len(f))}
    before = None
    for t in range(0, len(f), every):
        r = online.observe(f[t:t + 1])
        if r is not None:
            out[t:t + every] = r[0]
        if online.state is not None:
            now = tuple(s.detach().clone() for s in online.state[:2])
            if before is not None:
                for key, a, b in zip("hc", now, before):
                    change[key][t:t + every] = float(((a - b) ** 2).mean())
            before = now
    if hidden is not None:
        hidden.update({k: v + 1e-9 for k, v in change.items()})  # a floor: the detector takes logs
    return out


def linear_errors(feats: np.ndarray, lags: int = 8, mu: float = 0.02) -> np.ndarray:
    """Error of f_hat_t = f_{t-1} + sum_k a_k[c] d_{t-k} (d = frame difference), a learned
    online by normalised LMS from a = 0 (persistence)."""
    f = feats.astype(np.float32)
    d = np.zeros_like(f)
    d[1:] = f[1:] - f[:-1]
    a = np.zeros((lags, f.shape[1], 1, 1), np.float32)
    out = np.zeros(len(f))
    for t in range(lags + 1, len(f)):
        x = d[t - lags:t][::-1]
        r = d[t] - (a * x).sum(0)
        out[t] = float((r ** 2).mean())
        a += mu * (x * r[None]).sum(axis=(2, 3), keepdims=True) / ((x ** 2).sum(axis=(0, 2, 3), keepdims=True) + 1e-6)
    out[:lags + 2] = 0.0
    return out


def smoothed(feats: np.ndarray, m: int) -> np.ndarray:
    c = np.cumsum(np.concatenate([np.zeros_like(feats[:1]), feats]), axis=0)
    lo = np.maximum(0, np.arange(len(feats)) - m + 1)
    n = (np.arange(len(feats)) + 1 - lo).reshape(-1, *[1] * (feats.ndim - 1))
    return (c[1:] - c[lo]) / n


def frames_of(video: Path) -> list[np.ndarray]:
    with VideoSource(str(video)) as src:
        return [fr.image for fr in src]


def finer_maps(video: Path) -> dict[str, np.ndarray]:
    """The Lite0 maps of FINE_MAPS for every frame of ``video`` (eager torch, fp32)."""
    enc = build_encoder("lite0").eval()
    frames, out = frames_of(video), {name: [] for name in FINE_MAPS.values()}
    with torch.no_grad():
        for i in range(0, len(frames), 16):
            y = enc.stem((preprocess(frames[i:i + 16]) - enc.mean) / enc.std)
            for j, block in enumerate(enc.blocks[:max(FINE_MAPS) + 1]):
                y = block(y)
                if j in FINE_MAPS:
                    out[FINE_MAPS[j]].append(y.numpy())
    return {k: np.concatenate(v) for k, v in out.items()}


def top_share(x: np.ndarray, share: float = 0.1) -> np.ndarray:
    loc = ((x[1:] - x[:-1]) ** 2).mean(axis=1).reshape(len(x) - 1, -1)
    k = max(1, int(loc.shape[1] * share))
    return np.r_[0.0, np.sort(loc, axis=1)[:, -k:].mean(axis=1)]


def streams(clip: dict) -> dict[str, np.ndarray]:
    f = clip["feats"].astype(np.float32)
    s = {"persistence": np.r_[0.0, [r[0] for r in persistence_errors(clip["feats"])[1:]]],
         "pixel": np.r_[0.0, [r[0] for r in pixel_errors(clip["thumbs"])[1:]]],
         "ease": online_ease(f, hidden=(state := {}))}
    s["ease hidden-state change"], s["ease cell-state change"] = state["h"], state["c"]
    for lr in (3e-3, 1e-2, 3e-2):
        s[f"ease lr {lr:g}"] = online_ease(f, lr)
    s["linear 8"] = linear_errors(f)
    for m in (3, 6):
        sm = smoothed(f, m)
        s[f"smooth {m}, persistence"] = lagged_error(sm, m)
        cv = np.zeros(len(f))
        cv[2 * m:] = mean_sq(sm[2 * m:], 2 * sm[m:-m] - sm[:-2 * m])
        s[f"smooth {m}, constant velocity"] = cv
        s[f"smooth {m}, ease every {m}"] = online_ease(sm, every=m)
    p = s["persistence"]
    s["ease / persistence"] = np.where(p > 0, s["ease"] / np.maximum(p, 1e-12), 0.0)
    s["persistence - linear 8"] = np.clip(p - s["linear 8"], 0, None) + 0.01 * np.median(p)
    for name, x in finer_maps(clip["video"]).items():
        s[f"{name}, mean"] = lagged_error(x, 1)
        s[f"{name}, top 10%"] = top_share(x)
    return s


def detector_table(clips: list[dict], per: dict) -> None:
    for kind in ("sim", "real"):
        cl = [c for c in clips if c["kind"] == kind]
        if not cl:
            continue
        print(f"\n{kind} tuning clips: {len(cl)}, {sum(len(c['truth']) for c in cl)} true boundaries")
        print(f"{'stream':34s} {'at 0.75':>22s} {'best of 0.5-1.3':>28s}")
        for name in per[cl[0]["name"]]:
            rows = {th: score(cl, {c["name"]: [max(0, b - SHIFT) for b in detect(per[c["name"]][name], c["fps"], th)] for c in cl})
                    for th in THRESHOLDS}
            best = max(THRESHOLDS, key=lambda th: rows[th]["strict_f1"] + rows[th]["relaxed_f1"])
            r, b = rows[0.75], rows[best]
            print(f"{name:34s} {r['strict_f1']:.3f} / {r['relaxed_f1']:.3f} ({r['predicted']:3d})"
                  f"    {b['strict_f1']:.3f} / {b['relaxed_f1']:.3f} ({b['predicted']:3d}) at {best}", flush=True)


def reversals() -> None:
    print("\nA square at constant speed that reverses (moves 60, back 60, on 60, back 60, on 60 frames):"
          "\nerror at each reversal (max over frames -2..+3) over the median of the 20 frames before it")
    enc = Encoder("lite0")
    ratios: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(4):
            for speed in (1.0, 2.0, 4.0):
                path = Path(tmp) / f"rev_{seed}_{speed}.mp4"
                truth = make_action_video(path, phases=(("move", 60), ("turn", 60), ("move", 60), ("turn", 60), ("move", 60)),
                                          size=(224, 224), seed=seed, speed=speed)
                frames = frames_of(path)
                f = torch.cat([enc(frames[i:i + 8]) for i in range(0, len(frames), 8)]).float().numpy()
                grey = np.stack([cv2.cvtColor(cv2.resize(fr, (32, 32), interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2GRAY)
                                 for fr in frames]).astype(np.float32) / 255
                s = {"persistence": lagged_error(f, 1), "pixel": lagged_error(grey, 1), "ease": online_ease(f),
                     "linear 8": linear_errors(f)}
                for name, e in s.items():
                    ratios.setdefault(name, []).extend(e[b - 2:b + 4].max() / np.median(e[b - 22:b - 2]) for b in truth.boundaries)
    for name, r in ratios.items():
        r = np.asarray(r)
        print(f"  {name:12s} median {np.median(r):5.2f}  (min {r.min():.2f}, max {r.max():.2f}; {len(r)} reversals)")


def main():
    torch.set_num_threads(1)
    print(f"CPU: {cpu()}")
    clips = load_clips("tuning")
    if not clips:
        sys.exit("no cached clips: run `python benchmarks/event_clips.py` first")
    per = {}
    for i, c in enumerate(clips):
        print(f"[{i + 1}/{len(clips)}] {c['name']}", file=sys.stderr, flush=True)
        per[c["name"]] = streams(c)
    detector_table(clips, per)
    reversals()


if __name__ == "__main__":
    main()
