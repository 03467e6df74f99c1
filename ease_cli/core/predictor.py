"""LSTM-Event: a convolutional LSTM that predicts the next feature map f_hat_{t+1}.

f_hat_{t+1} = f_t + delta(f_t, h_t): the network learns the change, so an untrained
predictor already says "the next frame looks like this one", and training teaches it
the dynamics on top of that.  Small on purpose (~0.4 M parameters): it runs and adapts
online at every frame.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from torch import nn

from .encoder import FEATURE_SHAPE
from .energy import free_energy_loss, location_error


@dataclass
class PredictorConfig:
    channels: int = 320
    hidden: int = 64
    kernel: int = 3


class ConvLSTMCell(nn.Module):
    def __init__(self, cin: int, hidden: int, kernel: int):
        super().__init__()
        self.hidden = hidden
        self.gates = nn.Conv2d(cin + hidden, 4 * hidden, kernel, padding=kernel // 2)

    def forward(self, x, state):
        h, c = state
        i, f, o, g = self.gates(torch.cat([x, h], dim=1)).chunk(4, dim=1)
        c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        h = torch.sigmoid(o) * torch.tanh(c)
        return h, c


class EventPredictor(nn.Module):
    def __init__(self, cfg: PredictorConfig | None = None):
        super().__init__()
        self.cfg = cfg or PredictorConfig()
        c, h = self.cfg.channels, self.cfg.hidden
        self.inp = nn.Conv2d(c, h, 1)
        self.cell = ConvLSTMCell(h, h, self.cfg.kernel)
        self.out = nn.Conv2d(h, c, 1)
        nn.init.zeros_(self.out.weight)  # start as the persistence predictor f_hat = f
        nn.init.zeros_(self.out.bias)

    def initial_state(self, batch: int, height: int, width: int, device=None):
        z = torch.zeros(batch, self.cfg.hidden, height, width, device=device)
        return z, z.clone()

    def forward(self, f: torch.Tensor, state=None):
        """f: (B, C, H, W) at time t -> (f_hat_{t+1}, new state)."""
        if state is None:
            state = self.initial_state(f.shape[0], f.shape[2], f.shape[3], f.device)
        h, c = self.cell(torch.relu(self.inp(f)), state)
        return f + self.out(h), (h, c)


# ------------------------------------------------------------------ checkpoints

def save_predictor(model: EventPredictor, path: str | Path, extra: dict | None = None) -> None:
    payload = {"config": asdict(model.cfg), "state_dict": model.state_dict(), "extra": extra or {}}
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)  # atomic: a crash mid-save never leaves a half-written checkpoint


class CheckpointError(RuntimeError):
    pass


def load_predictor(path: str | Path, encoder: str | None = None) -> tuple[EventPredictor, dict]:
    """The predictor saved at ``path`` by ``ease train`` (weights only), checked to fit the encoders' features
    and, given ``encoder``, to have learned that encoder's features (where the file records which)."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"predictor checkpoint not found: {path}")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # not a torch file at all, truncated, or pickled objects weights_only refuses
        raise CheckpointError(f"{path}: not a predictor file from `ease train` "
                              "(torch cannot read it as saved weights: is it the right file, and whole?)") from e
    if not isinstance(payload, dict) or "config" not in payload or "state_dict" not in payload:
        hint = ""
        if isinstance(payload, dict) and "optimizer" in payload:
            hint = " (a training checkpoint? give OUTPUT, not OUTPUT.state)"
        elif isinstance(payload, dict) and "n_actions" in payload:
            hint = " (it is a camera policy from `ease track train`: give it to --policy)"
        raise CheckpointError(f"{path}: not a predictor file from `ease train`{hint}")
    try:
        cfg = PredictorConfig(**payload["config"])
    except TypeError as e:
        raise CheckpointError(f"{path}: not a predictor file from `ease train` (its config: {e})") from e
    if cfg.channels != FEATURE_SHAPE[0]:
        raise CheckpointError(f"{path}: a predictor of {cfg.channels}-channel features; the encoders here give "
                              f"{FEATURE_SHAPE[0]} channels")
    try:
        model = EventPredictor(cfg)
        model.load_state_dict(payload["state_dict"])
    except Exception as e:
        # torch's message is a header line, then one line per tensor that does not fit: say the first of those
        lines = [ln.strip() for ln in str(e).splitlines() if ln.strip()]
        detail = lines[1] if len(lines) > 1 else (lines[0] if lines else e.__class__.__name__)
        raise CheckpointError(f"cannot load predictor {path}: its weights do not fit its config "
                              f"(channels {cfg.channels}, hidden {cfg.hidden}, kernel {cfg.kernel}): {detail}") from e
    if not all(bool(torch.isfinite(p).all()) for p in model.parameters()):
        raise CheckpointError(f"{path}: the predictor's weights are NaN or infinite (its training diverged); retrain it")
    extra = payload.get("extra", {})
    learned = extra.get("encoder") if isinstance(extra, dict) else None
    if encoder is not None and learned is not None and learned != encoder:
        raise CheckpointError(f"{path}: a predictor of the {learned} encoder's features; this run encodes with {encoder} "
                              f"(give --encoder {learned}, or a predictor trained with --encoder {encoder})")
    return model, extra


def default_predictor_path() -> Path:
    return Path(__file__).resolve().parent.parent / "data" / "predictor.pt"


def load_default_predictor() -> EventPredictor:
    path = default_predictor_path()
    if path.is_file():
        return load_predictor(path)[0]
    return EventPredictor()  # persistence start; still adapts online


# ------------------------------------------------------------------ online learning

PIN_ONE_THREAD = True  # False: the predictor uses torch's thread count (benchmarks/threads.py compares)


@contextmanager
def one_thread():
    n = torch.get_num_threads()
    if n == 1 or not PIN_ONE_THREAD:
        yield
        return
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(n)


FUSED_ADAM = True  # False: torch's per-tensor Adam (benchmarks/fast_path.py compares)


class OnlineAdam:
    """Adam with torch's fused kernel, called directly: torch.optim.Adam(fused=True)'s arithmetic
    (a test checks the steps are bitwise equal) without the torch.optim machinery around it.

    Why not torch.optim.Adam itself: its first call imports torch._dynamo, which took 1.5 s of
    every run's start-up here (a 1-minute video takes 20 s), and each step pays Python
    bookkeeping that the one small update per frame does not need (measured in
    docs/benchmarks.md).  Its state_dict is torch.optim.Adam's, so checkpoints move between the two."""

    def __init__(self, params, lr: float, betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8):
        self.params = [p for p in params if p.requires_grad]
        self.lr, self.betas, self.eps = float(lr), betas, eps
        self.exp_avg = [torch.zeros_like(p, memory_format=torch.preserve_format) for p in self.params]
        self.exp_avg_sq = [torch.zeros_like(p, memory_format=torch.preserve_format) for p in self.params]
        self.steps = [torch.tensor(0.0, device=p.device) for p in self.params]
        self.defaults = {"lr": self.lr, "betas": betas, "eps": eps, "fused": True}

    @staticmethod
    def available(params) -> bool:
        """Whether torch has the fused kernel for these parameters (CPU from torch 2.4, CUDA): one trial step on copies."""
        if not hasattr(torch, "_fused_adam_"):
            return False
        try:
            p = [torch.zeros(1, device=q.device, dtype=q.dtype) for q in params[:1]]
            torch._fused_adam_(p, [torch.zeros_like(x) for x in p], [torch.zeros_like(x) for x in p], [torch.zeros_like(x) for x in p],
                               [], [torch.ones((), device=x.device) for x in p], lr=1e-3, beta1=0.9, beta2=0.999,
                               weight_decay=0.0, eps=1e-8, amsgrad=False, maximize=False)
            return True
        except (RuntimeError, NotImplementedError, TypeError):
            return False

    def zero_grad(self, set_to_none: bool = True) -> None:
        for p in self.params:
            p.grad = None

    def step(self) -> None:
        live = [i for i, p in enumerate(self.params) if p.grad is not None]  # as torch.optim skips parameters without a gradient
        if not live:
            return
        steps = [self.steps[i] for i in live]
        torch._foreach_add_(steps, 1)
        torch._fused_adam_([self.params[i] for i in live], [self.params[i].grad for i in live], [self.exp_avg[i] for i in live],
                           [self.exp_avg_sq[i] for i in live], [], steps, lr=self.lr, beta1=self.betas[0], beta2=self.betas[1],
                           weight_decay=0.0, eps=self.eps, amsgrad=False, maximize=False)

    def state_dict(self) -> dict:
        state = {i: {"step": self.steps[i].clone(), "exp_avg": self.exp_avg[i].clone(), "exp_avg_sq": self.exp_avg_sq[i].clone()}
                 for i in range(len(self.params)) if float(self.steps[i]) > 0}
        group = {"lr": self.lr, "betas": self.betas, "eps": self.eps, "weight_decay": 0.0, "amsgrad": False, "maximize": False,
                 "foreach": None, "capturable": False, "differentiable": False, "fused": True, "decoupled_weight_decay": False,
                 "params": list(range(len(self.params)))}
        return {"state": state, "param_groups": [group]}

    def load_state_dict(self, sd: dict) -> None:
        """As torch.optim.Adam's: the saved moments and steps, on each parameter's device; a
        parameter the state has nothing for starts afresh."""
        groups = sd.get("param_groups") or [{}]
        group = groups[0]
        if len(groups) != 1 or len(group.get("params", ())) != len(self.params):
            raise ValueError("the optimizer state is for another set of parameters")
        if group.get("weight_decay", 0.0) or group.get("amsgrad", False) or group.get("maximize", False):
            raise ValueError("the optimizer state is for an Adam with weight decay, AMSGrad or maximize, which OnlineAdam does not run")
        self.lr = float(group["lr"])
        self.betas = tuple(group.get("betas", self.betas))
        self.eps = float(group.get("eps", self.eps))
        for i, key in enumerate(group["params"]):
            p, saved = self.params[i], sd["state"].get(key)
            if saved is None:
                self.steps[i] = torch.tensor(0.0, device=p.device)
                self.exp_avg[i], self.exp_avg_sq[i] = torch.zeros_like(p), torch.zeros_like(p)
                continue
            self.steps[i] = saved["step"].detach().to(dtype=torch.float32, device=p.device).reshape(()).clone()
            self.exp_avg[i] = saved["exp_avg"].detach().to(p).clone()
            self.exp_avg_sq[i] = saved["exp_avg_sq"].detach().to(p).clone()


def make_adam(params, lr: float):
    """Adam in one fused kernel where torch has it for the device (OnlineAdam): the same update
    rule with one pass over the weights instead of a dozen small ops per tensor (the online step
    is mostly such overhead: 0.75 of its 4.4 ms here, measured); else torch's per-tensor Adam."""
    params = list(params)
    if FUSED_ADAM and OnlineAdam.available(params):
        return OnlineAdam(params, lr)
    return torch.optim.Adam(params, lr=lr)


class OnlinePredictor:
    """Watches a stream of feature maps, predicts each next one, and learns as it goes.

    One optimiser step per observed frame, truncated back-propagation of one step:
    bounded work per frame whatever the video's length.
    """

    def __init__(self, model: EventPredictor, lr: float = 1e-3, lam: float = 1.0, tau: float = 0.1, adapt: bool = True):
        # Adam's second moments decay towards denormal floats over thousands of steps,
        # and CPUs crawl on denormals (measured: 234 -> 33 steps/s over 12k frames).
        torch.set_flush_denormal(True)
        self.model = model
        self.lam, self.tau, self.adapt = lam, tau, adapt
        self.opt = make_adam(model.parameters(), lr) if adapt else None
        self.state = None
        self.f_prev = None

    def observe(self, f: torch.Tensor):
        """f: (1, C, H, W). Returns (L_E, per-location error map) for this frame, or None for the first.

        One stream runs on one thread: the LSTM's sums then come out the same to the last bit
        whatever torch's thread count, and online learning cannot drift apart over a video
        (on 2 threads against 1 it did by 1e-7 a step, enough to move a boundary at a
        threshold's edge); the encoder, where the time goes, keeps every thread."""
        with one_thread():
            res = self.observe_batch(f)
        return None if res is None else (float(res[0][0]), res[1][0])

    def restart_streams(self, streams: torch.Tensor, f: torch.Tensor) -> None:
        """Streams ``streams`` (indices) start anew with the frames ``f`` (len(streams), C, H, W):
        their past is forgotten; the next observe_batch predicts from ``f``."""
        if self.f_prev is None:
            return
        self.f_prev = self.f_prev.clone()
        self.f_prev[streams] = f.detach()
        if self.state is not None:
            self.state = tuple(s.clone() for s in self.state)
            for s in self.state:
                s[streams] = 0

    def observe_batch(self, f: torch.Tensor, fresh: torch.Tensor | None = None):
        """f: (B, C, H, W), B parallel streams sharing the weights (each keeps its own hidden state).

        ``fresh`` (B,) bool marks streams that start anew with this frame (a new episode):
        their past is forgotten, nothing predicted this frame, so their error is NaN and
        they add nothing to the loss.  Returns (L_E per stream (B,), per-location errors
        (B, H, W)), or None on the very first call.  One optimiser step on the mean loss.
        """
        result = None
        if self.f_prev is not None:
            prev, state = self.f_prev, self.state
            if fresh is not None and bool(fresh.any()):
                keep = (~fresh).float().view(-1, 1, 1, 1)
                prev = torch.where(fresh.view(-1, 1, 1, 1), f.detach(), prev)
                state = tuple(s * keep for s in state) if state is not None else None
            with torch.set_grad_enabled(self.adapt):
                f_hat, new_state = self.model(prev, state)
                with torch.no_grad():
                    loc = location_error(f, f_hat)
                    result = (loc.flatten(1).mean(dim=1).clone(), loc.clone())
                    if fresh is not None:
                        result[0][fresh] = float("nan")
                        result[1][fresh] = float("nan")
                if self.adapt and (fresh is None or not bool(fresh.all())):
                    live = slice(None) if fresh is None else ~fresh
                    loss = free_energy_loss(f[live], f_hat[live], self.lam, self.tau)
                    self.opt.zero_grad(set_to_none=True)
                    loss.backward()
                    self.opt.step()
            self.state = tuple(s.detach() for s in new_state)
        self.f_prev = f.detach()
        return result
