"""Offline training of the event predictor with the free-energy loss (Eq. 1).

Read top to bottom: hyper-parameters in one dataclass, random windows of ``seq_len``
frames from the feature sequences, truncated back-propagation through each window,
a checkpoint (with optimiser state) after every epoch so that ``--resume`` continues
where an interrupted run stopped.  The last ``holdout`` share of every sequence is never
trained on: after each epoch the predictor's loss there is reported beside the loss of
the persistence predictor f_hat = f_t on the same frames, so a run says plainly whether
it learned anything a frame difference does not already know.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from .energy import free_energy_loss
from .predictor import EventPredictor, PredictorConfig, save_predictor


@dataclass
class TrainConfig:
    epochs: int = 20
    seq_len: int = 16
    batch: int = 8
    steps_per_epoch: int | None = None  # None: about one pass over the frames
    lr: float = 1e-3
    lam: float = 1.0
    tau: float = 0.1
    hidden: int = 64
    seed: int = 0
    grad_clip: float = 1.0
    holdout: float = 0.1  # last share of each sequence, never trained on: the held-out loss


def _state_path(output: Path) -> Path:
    return output.with_suffix(output.suffix + ".state")


def train_predictor(sequences: list[np.ndarray], output, cfg: TrainConfig, resume=False, on_epoch=None, log=print) -> dict:
    """sequences: list of (T, C, H, W) float arrays. Saves OUTPUT (predictor) and OUTPUT.state (resume).

    Sequences are held in half precision (a 10-minute video at 25 fps is 0.5 GB of
    features, not 1 GB) and each batch is turned back into float32.
    """
    output = Path(output)
    seqs, held = [], []
    for s in sequences:
        cut = len(s) - int(len(s) * cfg.holdout) if cfg.holdout > 0 else len(s)
        if cut > cfg.seq_len:
            seqs.append(torch.from_numpy(np.array(s[:cut], dtype=np.float16)))
            if len(s) - cut >= 2:
                held.append(torch.from_numpy(np.array(s[cut:], dtype=np.float16)))
    if not seqs:
        raise ValueError(f"need at least one sequence longer than seq_len={cfg.seq_len} frames "
                         f"(after holding out the last {cfg.holdout:.0%})")
    persistence = heldout_loss(None, held, cfg)
    torch.manual_seed(cfg.seed)
    torch.set_flush_denormal(True)  # see OnlinePredictor: denormals slow CPUs badly
    rng = np.random.default_rng(cfg.seed)
    model = EventPredictor(PredictorConfig(channels=seqs[0].shape[1], hidden=cfg.hidden))
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    losses: list[float] = []
    heldout: list[float] = []
    start = 0
    state_file = _state_path(output)
    if resume and state_file.is_file():
        st = torch.load(state_file, map_location="cpu", weights_only=True)
        if st["config"] != asdict(cfg) | {"epochs": st["config"]["epochs"]}:
            log("warning: resuming with different hyper-parameters than the interrupted run")
        model = EventPredictor(PredictorConfig(**st["predictor_config"]))
        model.load_state_dict(st["model"])
        opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
        opt.load_state_dict(st["optimizer"])
        losses = list(st["losses"])
        heldout = list(st.get("heldout", []))
        start = len(losses)
        rng = np.random.default_rng([cfg.seed, start])
        log(f"resuming after epoch {start}")
    total_frames = sum(len(s) for s in seqs)
    steps = cfg.steps_per_epoch or max(1, total_frames // (cfg.seq_len * cfg.batch))
    weights = np.array([len(s) - cfg.seq_len for s in seqs], dtype=float)
    weights /= weights.sum()
    saved = start  # epochs the checkpoint on disk holds
    try:
        for epoch in range(start, cfg.epochs):
            model.train()
            total = 0.0
            for _ in range(steps):
                batch = []
                for k in rng.choice(len(seqs), size=cfg.batch, p=weights):
                    t0 = rng.integers(0, len(seqs[k]) - cfg.seq_len)
                    batch.append(seqs[k][t0:t0 + cfg.seq_len])
                x = torch.stack(batch, dim=1).float()  # (L, B, C, H, W)
                state = None
                loss = 0.0
                for t in range(cfg.seq_len - 1):
                    f_hat, state = model(x[t], state)
                    loss = loss + free_energy_loss(x[t + 1], f_hat, cfg.lam, cfg.tau)
                loss = loss / (cfg.seq_len - 1)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
                opt.step()
                total += float(loss.detach())
            if not math.isfinite(total):  # a NaN predictor must not replace the last good checkpoint
                raise ValueError(f"training diverged in epoch {epoch + 1} (loss {total / steps}): lower --lr"
                                 + (f"; {output} still holds epoch {saved}" if saved else "; nothing was saved"))
            losses.append(total / steps)
            heldout.append(heldout_loss(model, held, cfg))
            _checkpoint(model, opt, cfg, losses, output, heldout)
            saved = len(losses)
            if on_epoch:
                on_epoch(epoch + 1, losses[-1], heldout[-1], persistence)
    except KeyboardInterrupt:
        # the caller says what was kept (one message); it gets the curves of the epochs that finished
        e = KeyboardInterrupt(f"interrupted; checkpoint after epoch {saved} kept in {output} (continue with --resume)" if saved
                              else "interrupted before the first epoch ended: nothing was saved")
        e.result = {"losses": losses[:saved], "heldout": heldout[:saved], "persistence": persistence, "model": model}
        raise e from None
    return {"losses": losses, "heldout": heldout, "persistence": persistence, "model": model}


def completed_epochs(output) -> int:
    """Epochs finished by the checkpoint beside OUTPUT (0 without one): where ``--resume`` goes on from."""
    path = _state_path(Path(output))
    if not path.is_file():
        return 0
    try:
        return len(torch.load(path, map_location="cpu", weights_only=True).get("losses", []))
    except Exception:
        return 0


@torch.no_grad()
def heldout_loss(model: EventPredictor | None, held: list[torch.Tensor], cfg: TrainConfig) -> float:
    """Mean Eq. 1 loss over every held-out frame, each sequence run through in order from a fresh state.

    ``model=None`` is the persistence predictor f_hat_{t+1} = f_t.  NaN without held-out frames.
    """
    total, n = 0.0, 0
    if model is not None:
        model.eval()  # the next epoch's model.train() switches back
    for seq in held:
        x = seq.float()
        state = None
        for t in range(len(x) - 1):
            if model is None:
                f_hat = x[t:t + 1]
            else:
                f_hat, state = model(x[t:t + 1], state)
            total += float(free_energy_loss(x[t + 1:t + 2], f_hat, cfg.lam, cfg.tau))
            n += 1
    return total / n if n else float("nan")


def _checkpoint(model, opt, cfg, losses, output: Path, heldout=()):
    save_predictor(model, output, extra={"losses": losses, "heldout": list(heldout), "train_config": asdict(cfg)})
    st = {"model": model.state_dict(), "optimizer": opt.state_dict(), "losses": losses, "heldout": list(heldout),
          "config": asdict(cfg), "predictor_config": asdict(model.cfg)}
    tmp = _state_path(output).with_suffix(".tmp")
    torch.save(st, tmp)
    tmp.replace(_state_path(output))
