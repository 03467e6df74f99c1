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

import json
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


# what a resumed run may change: how it learns, not what its losses measure (the inputs, Eq. 1's lam and
# tau, the held-out share, the windows the training loss is averaged over, the predictor itself)
RESUMABLE = ("epochs", "lr", "batch", "seed", "steps_per_epoch", "grad_clip")
OPTION = {"seq_len": "--seq-len", "lam": "--lam", "tau": "--tau", "hidden": "--hidden", "lr": "--lr", "batch": "--batch",
          "seed": "--seed", "epochs": "--epochs"}  # a config field by the `ease train` option that sets it


def encoded_path(output) -> Path:
    """Where `ease train -o OUTPUT` keeps each video's features once encoded, until its run is complete."""
    return Path(f"{output}.encoded")


def state_path(output) -> Path:
    """OUTPUT.state: the checkpoint (with optimiser state and the inputs' fingerprints) that ``--resume`` goes on from."""
    return Path(output).with_suffix(Path(output).suffix + ".state")


def _digest(path: Path) -> str:
    import hashlib

    h = hashlib.blake2b(digest_size=16)
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 22), b""):
            h.update(chunk)
    return h.hexdigest()


def input_fingerprints(paths, encoder: str = "lite0", weights: str | None = None, fps: float | None = None) -> list[dict]:
    """What each training input is -- its name, a hash of its bytes and, for a video, how it is encoded --
    so that ``--resume`` can tell the inputs of the interrupted run from others (before any video is encoded)."""
    from ..io.features import FeatureInputError
    from .pipeline import PerceptionConfig

    out = []
    for path in paths:
        path = Path(path)
        if path.is_dir():
            raise FeatureInputError(f"{path}: is a folder: give the videos or .npy feature files in it (e.g. {path}/*.mp4)")
        try:
            entry = {"name": path.name, "digest": _digest(path)}
        except OSError as e:
            raise FeatureInputError(f"{path}: {'no such file' if not path.exists() else e.strerror}") from None
        if path.suffix.lower() != ".npy":  # the features of a video depend on how it is encoded
            entry["encoding"] = {"encoder": encoder, "weights": _digest(Path(weights)) if weights and Path(weights).is_file()
                                 else weights, "fps": fps, "precision": PerceptionConfig.precision}
        elif made_by := _features_encoder(path):  # `ease features` names its encoder in the index beside the .npy
            entry["encoding"] = {"encoder": made_by}
        out.append(entry)
    return out


def _features_encoder(npy: Path) -> str | None:
    """The encoder that `ease features` says made ``npy`` (its F.frames.csv's encoder column); None when unsaid."""
    import csv

    from ..io.features import index_path, named_encoders

    try:
        with open(index_path(npy), newline="") as fh:
            names = named_encoders(csv.DictReader(fh))
    except (OSError, UnicodeDecodeError, csv.Error):
        return None
    return names.pop() if len(names) == 1 else None


def array_fingerprints(sequences) -> list[dict]:
    """The fingerprints of feature arrays given directly (the Python API): a hash of their values."""
    import hashlib

    return [{"name": f"sequence {i + 1}", "digest": hashlib.blake2b(np.ascontiguousarray(s, dtype=np.float16).tobytes(),
                                                                     digest_size=16).hexdigest()}
            for i, s in enumerate(sequences)]


def _inputs_differ(saved: list[dict], given: list[dict]) -> str | None:
    """None when ``given`` are the inputs ``saved`` (in any order), else a few words naming what differs."""
    key = lambda e: (e["digest"], json.dumps(e.get("encoding"), sort_keys=True))  # noqa: E731
    left = [key(e) for e in saved]
    extra = []
    for e in given:
        if key(e) in left:
            left.remove(key(e))
        else:
            extra.append(e)
    missing = [e for e in saved if key(e) in left]
    if not missing and not extra:
        return None
    names = lambda es: ", ".join(e["name"] for e in es)  # noqa: E731
    same_names = sorted(e["name"] for e in missing) == sorted(e["name"] for e in extra)
    was = {e["digest"]: e.get("encoding") or {} for e in missing}
    if same_names and all(e["digest"] in was for e in extra):  # the same files, encoded otherwise: say how
        option = {"encoder": "--encoder", "weights": "--weights", "fps": "--fps"}
        changes = sorted({f"{option.get(k, k)} {was[e['digest']].get(k) or 'none'} then, {(e.get('encoding') or {}).get(k) or 'none'} now"
                          for e in extra for k in option if was[e["digest"]].get(k) != (e.get("encoding") or {}).get(k)})
        if changes:
            return f"inputs: {names(extra)} encoded otherwise ({'; '.join(changes)})"
    if same_names:  # the same names with other contents (or encoded otherwise)
        how = "other contents or encoding" if any("encoding" in e for e in missing + extra) else "other contents"
        return f"inputs: {names(extra)} not as when saved ({how})"
    return "inputs: " + "; ".join(part for part in (f"saved with {names(missing)}, not given now" if missing else "",
                                                    f"{names(extra)} not in the saved run" if extra else "") if part)


def resume_mismatch(st: dict, cfg: TrainConfig, inputs: list[dict]) -> list[str]:
    """What a resumed run would change that alters what its losses mean: the inputs, then each setting."""
    diff = []
    if "inputs" in st:
        d = _inputs_differ(st["inputs"], inputs)
        if d:
            diff.append(d)
    now = asdict(cfg)
    for k, v in st["config"].items():
        if k not in RESUMABLE and now.get(k, v) != v:
            diff.append(f"{OPTION.get(k, k)} {v:g} then, {now[k]:g} now" if isinstance(v, (int, float)) else OPTION.get(k, k))
    return diff


def load_state(output) -> dict | None:
    """The checkpoint beside OUTPUT, or None without one; one that cannot be read is a ValueError."""
    path = state_path(output)
    if not path.is_file():
        return None
    try:
        st = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001  a truncated or foreign file
        raise ValueError(f"{path}: not a training checkpoint ease can read ({type(e).__name__}); --overwrite to start afresh") from None
    if not isinstance(st, dict) or not {"model", "optimizer", "losses", "config"} <= set(st):
        raise ValueError(f"{path}: not a training checkpoint of `ease train`; --overwrite to start afresh")
    return st


def check_resume(output, cfg: TrainConfig, inputs: list[dict], st: dict | None = None) -> dict | None:
    """The checkpoint to resume from (None when there is none), or a ValueError naming what differs."""
    st = load_state(output) if st is None else st
    if st is None:
        return None
    diff = resume_mismatch(st, cfg, inputs)
    if diff:
        raise ValueError(f"{output}: saved with other settings ({'; '.join(diff)}); resume with the same inputs and options, "
                         "or --overwrite to start afresh over it")
    return st


def train_predictor(sequences: list[np.ndarray], output, cfg: TrainConfig, resume=False, on_epoch=None, log=print,
                    inputs: list[dict] | None = None, stale=()) -> dict:
    """sequences: list of (T, C, H, W) float arrays. Saves OUTPUT (predictor) and OUTPUT.state (resume).

    ``inputs``: what the sequences are (``input_fingerprints`` of their files; by default a hash of
    the arrays), kept in the checkpoint.  ``resume`` goes on only with the same inputs and the same
    settings that give the losses their meaning (all but RESUMABLE): anything else is a ValueError
    naming what differs, and the curves of the epochs already done are never recomputed or changed.
    A fresh run (nothing resumed) first removes OUTPUT, OUTPUT.state and the ``stale`` files of an
    earlier run there, once its inputs are found usable: nothing of that run is left to mix with this one.

    Sequences are held in half precision (a 10-minute video at 25 fps is 0.5 GB of
    features, not 1 GB) and each batch is turned back into float32.
    """
    output = Path(output)
    inputs = array_fingerprints(sequences) if inputs is None else inputs
    st = check_resume(output, cfg, inputs) if resume else None  # refused before anything is built
    seqs, held = [], []
    for s in sequences:
        cut = len(s) - int(len(s) * cfg.holdout) if cfg.holdout > 0 else len(s)
        if cut > cfg.seq_len:
            seqs.append(torch.from_numpy(np.array(s[:cut], dtype=np.float16)))
            if len(s) - cut >= 2:
                held.append(torch.from_numpy(np.array(s[cut:], dtype=np.float16)))
    if not seqs:
        longest = max((len(s) for s in sequences), default=0)
        kept = longest - int(longest * cfg.holdout) if cfg.holdout > 0 else longest
        held_out = f"after holding out the last {cfg.holdout:.0%} " if cfg.holdout > 0 else ""
        raise ValueError(f"need at least one input longer than --seq-len {cfg.seq_len} frames {held_out}(the longest has "
                         f"{kept} frame{'' if kept == 1 else 's'}{f' of its {longest}' if kept != longest else ''}): "
                         f"give a lower --seq-len or longer inputs")
    windows = sum(len(q) - cfg.seq_len for q in seqs)  # distinct training windows: a batch larger only repeats them
    if cfg.batch > windows:
        raise ValueError(f"--batch {cfg.batch}: the inputs hold {windows} distinct windows of {cfg.seq_len} frames; "
                         f"use --batch {windows} or less (or a shorter --seq-len)")
    if st is None:
        for old in (output, state_path(output), *map(Path, stale)):
            old.unlink(missing_ok=True)
    persistence = heldout_loss(None, held, cfg)
    torch.manual_seed(cfg.seed)
    torch.set_flush_denormal(True)  # see OnlinePredictor: denormals slow CPUs badly
    rng = np.random.default_rng(cfg.seed)
    model = EventPredictor(PredictorConfig(channels=seqs[0].shape[1], hidden=cfg.hidden))
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    losses: list[float] = []
    heldout: list[float] = []
    pers: list[float] = []  # persistence's held-out loss, per epoch: the rows of epochs done are kept as they were
    start = 0
    if st is not None:
        model = EventPredictor(PredictorConfig(**st["predictor_config"]))
        model.load_state_dict(st["model"])
        opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
        opt.load_state_dict(st["optimizer"])
        for group in opt.param_groups:  # --lr may change on resume: it applies from the next step on
            group["lr"] = cfg.lr
        losses = list(st["losses"])
        heldout = list(st.get("heldout", []))
        start = len(losses)
        pers = list(st.get("persistence", [persistence] * start))[:start]
        heldout += [float("nan")] * (start - len(heldout))
        rng = np.random.default_rng([cfg.seed, start])
        if st.get("rng") and cfg.seed == st["config"].get("seed"):  # the sampling goes on as if never stopped
            rng.bit_generator.state = st["rng"]
        changed = [f"{OPTION.get(k, k)} {st['config'][k]:g} -> {v:g}" for k, v in asdict(cfg).items()
                   if k in RESUMABLE and k != "epochs" and k in st["config"] and st["config"][k] != v]
        if start < cfg.epochs:  # else the caller says there is nothing to train
            log(f"resuming after epoch {start}" + (f" ({', '.join(changed)})" if changed else ""))
        if "inputs" not in st:
            log(f"warning: {state_path(output)} is from an older ease and does not record its inputs: "
                "make sure they are the ones it was trained on")
    elif resume:
        log(f"nothing to resume ({state_path(output)} does not exist): training afresh")
    if start >= cfg.epochs:  # nothing to train, and nothing on disk is touched
        return {"losses": losses, "heldout": heldout, "persistence": persistence, "persistence_by_epoch": pers, "model": model,
                "trained": 0}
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
            pers.append(persistence)
            _checkpoint(model, opt, cfg, losses, output, heldout, pers, inputs, rng)
            saved = len(losses)
            if on_epoch:
                on_epoch(epoch + 1, losses[-1], heldout[-1], persistence)
    except KeyboardInterrupt:
        # the caller says what was kept (one message); it gets the curves of the epochs that finished
        e = KeyboardInterrupt(f"interrupted after the last epoch; {output} holds all {saved}" if saved >= cfg.epochs
                              else f"interrupted; checkpoint after epoch {saved} kept in {output} (continue with --resume)" if saved
                              else "interrupted before the first epoch ended: nothing was saved")
        e.result = {"losses": losses[:saved], "heldout": heldout[:saved], "persistence": persistence,
                    "persistence_by_epoch": pers[:saved], "model": model}
        raise e from None
    return {"losses": losses, "heldout": heldout, "persistence": persistence, "persistence_by_epoch": pers, "model": model,
            "trained": len(losses) - start}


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


def check_one_encoder(inputs, encoder: str | None = None) -> None:
    """Refuse (ValueError) inputs of more than one encoder's features -- one predictor cannot learn two feature
    spaces -- and, with ``encoder`` (an --encoder the user gave), feature files that another encoder made."""
    named = sorted((m, e["name"]) for e in inputs if (m := (e.get("encoding") or {}).get("encoder")))  # a list: names may repeat
    if encoder and (other := next(((m, n) for m, n in named if m != encoder), None)):
        raise ValueError(f"{other[1]}: made by encoder {other[0]}, and --encoder says {encoder}: run with --encoder "
                         f"{other[0]} (or leave --encoder out)")
    if named and named[0][0] != named[-1][0]:
        (ma, a), (mb, b) = named[0], named[-1]
        raise ValueError(f"{a} holds features of encoder {ma} and {b} of {mb}: one predictor learns one "
                         "encoder's features; train on one encoder's at a time")


def trained_encoder(inputs) -> str | None:
    """The encoder whose features the predictor learned: known when every input says the same one (a video
    encoded here, or a .npy whose F.frames.csv from `ease features` names it), else None."""
    names = {(e.get("encoding") or {}).get("encoder") for e in inputs}
    return names.pop() if len(names) == 1 and None not in names else None


def _checkpoint(model, opt, cfg, losses, output: Path, heldout=(), persistence=(), inputs=(), rng=None):
    extra = {"losses": losses, "heldout": list(heldout), "train_config": asdict(cfg)}
    if learned := trained_encoder(inputs):
        extra["encoder"] = learned  # so that a run with another encoder is refused
    save_predictor(model, output, extra=extra)
    st = {"model": model.state_dict(), "optimizer": opt.state_dict(), "losses": losses, "heldout": list(heldout),
          "persistence": list(persistence), "inputs": list(inputs), "config": asdict(cfg),
          "predictor_config": asdict(model.cfg), "rng": rng.bit_generator.state if rng is not None else None}
    tmp = state_path(output).with_suffix(".tmp")
    torch.save(st, tmp)
    tmp.replace(state_path(output))
