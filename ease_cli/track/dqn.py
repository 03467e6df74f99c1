"""A recurrent DQN for the motor half of EASE, readable top to bottom (after CleanRL's dqn.py).

What it learns: Q(s_t, a) for the 11 discrete camera actions, with the state
s_t = {f_t, alpha_t} (Sec. II.A.2): the encoder's 320x7x7 features and the uncertainty
map of Eq. 2 from the online LSTM-Event predictor, both of the same stream the policy
steers.  The Q-network follows the paper's shape, shrunk for a CPU: a 1x1 convolution
(321 -> 32 channels) before the LSTM-QVal (256 units instead of 1024), then FC 256 ->
FC 64 -> one Q per action.  With ``follow`` it has one choice more, "follow the surprise":
the greedy controller's move on u_t (policies/greedy.py), so the DQN starts from the
mapping that the intrinsic reward alone favours and learns when another move pays more.
``state`` chooses what it reads besides: "features+u" adds the likeness map and u_t the reward
is read from, "maps" reads alpha_t, the likeness map and u_t without the raw f_t (neither
beat the paper's s_t in the measurement of docs/tracking.md).

Reward (the ``reward`` field):
* ``intrinsic`` -- EASE: r_t = -||c_t - u_t|| (Eq. 3's reward; track/intrinsic.py).  It never
  reads the environment's reward or truth; an episode that the simulator ends (target
  lost) is a cut in the stream, not a terminal state, because the target is a thing it
  does not know of.
* ``hybrid`` -- int_coef * r_int + ext_coef * r_ext (the simulator's tracking reward).
* ``extrinsic`` -- EASE-Supervised: the simulator's reward only.

Training has the paper's two stages: for ``align_steps`` steps the predictor alone adapts
to the stream (random actions fill the replay buffer); then TD learning (Eq. 3's loss, a
Huber loss on r + gamma * max_a' Q_target(s', a')) with epsilon-greedy exploration while
the predictor goes on adapting.  ``num_envs`` simulators run in lock step so that the
encoder and predictor see a batch per call.

The LSTM-QVal is trained from stored states (R2D2's "stored state"): each transition keeps
the recurrent state the acting network had before and after it, and a TD update unrolls one
step from it -- or, with ``seq_len`` > 1, a run of ``seq_len`` steps of one stream from the
state stored with its first, the first ``burn_in`` without a gradient, so that the
recurrence itself is trained (``td_loss_sequences``).

Files (``torch.save`` of tensors and plain values, loaded with ``weights_only=True``):
``OUTPUT`` is the policy -- config, Q-network and adapted predictor (fp16 storage): a few
MB (fp16 storage), what ``ease track --policy OUTPUT`` loads.  ``OUTPUT.ckpt`` is the training checkpoint
-- also the target network, both optimisers, the step, the RNG states and the episode
counter -- and ``OUTPUT.replay.pt`` the replay buffer.  ``resume=True`` restores all of it
and goes on from the saved step, with the config it is given: the saved run's but for
``CHANGEABLE`` (a longer ``total_steps``, another ``log_every`` or ``checkpoint_every``);
``saved_run`` reads that config and step back (``ease track train --resume`` starts from it).  A Ctrl-C lets the step it arrives in finish, and the
checkpoint then also holds the running episodes (each one's seed and moves, which its
simulator replays, and every per-stream state: the predictor's and the Q-network's hidden
states, u_t and its template, the controller's PID): the resumed run is the uninterrupted
one, bit for bit (a test checks it).  The periodic checkpoints hold them too (a run killed
outright resumes exactly from the last one), and so does the save at the end of a run that
reached its ``total_steps``: a resume with a larger ``total_steps`` goes on with the episodes
that were running and drops the log row the end added (the longer run logs what it held in
its next row), so that it is the run to the larger total, but for epsilon, whose decay is then
spread over the longer stage 2.  The steps go in whole lock steps: a ``total_steps`` that is
no multiple of ``num_envs`` ends past it (300 asked of 8 simulators: 304; ``steps_said``).
A second Ctrl-C stops at once, mid-step, and its checkpoint holds no running episodes: they
restart with the next seeds.  A fresh run
(``resume=False``) first removes what an earlier run left under the same name -- checkpoint,
replay, log and curve -- so that no row or state of that run is mixed into the new one
(``ease track train`` refuses to do that unasked: ``--overwrite``).
"""

from __future__ import annotations

import copy
import math
import numbers
import signal
import threading
import time
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from ..core.energy import uncertainty
from ..core.pipeline import Perceiver, PerceptionConfig
from ..core.predictor import EventPredictor, PredictorConfig
from ..errors import NOT_A_POLICY, PolicyError
from .intrinsic import DEFAULT_LOCATION, LIKENESS, LOCATIONS, Locator, reward_at
from .policies.greedy import GreedyPolicy
from .recording import make_env

REWARDS = ("intrinsic", "hybrid", "extrinsic")
# what the Q-network reads (the ``state`` field): every reading is a function of f_t and alpha_t
# (and, through the recurrence, of their past); "u" adds what the reward is computed from
STATES = ("features", "features+u", "maps")
FORMAT = "ease-dqn-1"
CHANGEABLE = ("total_steps", "checkpoint_every", "log_every")  # settings a resumed run may be given anew (a longer run)
RESUMABLE = (*CHANGEABLE, "init")  # settings a resumed run may differ in (init is read only at the start)
SAME_SIGNAL_S = 1.0  # a second Ctrl-C this soon after the first is the same request (cli.common.REPEAT_S)


MAX_ENVS = 64  # parallel simulators a run may ask for (--set num_envs)


@dataclass
class DQNConfig:
    # where it trains (the paper: Random Room at the hardest augmentation); several ids, comma-separated, put the
    # parallel simulators on them in turn (simulator i on the i-th mod their number)
    env: str = "ease/Room-L4-v0"
    reward: str = "intrinsic"  # intrinsic (EASE) | hybrid | extrinsic (EASE-Supervised)
    total_steps: int = 60_000  # environment steps, summed over the parallel simulators
    num_envs: int = 8  # simulators in lock step (one encoder batch per step)
    align_steps: int = 4_000  # stage 1: only the predictor learns; random actions fill the buffer
    buffer_size: int = 30_000  # transitions kept (features in fp16: ~62 KB each)
    batch: int = 32  # transitions per TD update
    # replay whole stretches of one stream: each TD update unrolls the LSTM over seq_len steps from the
    # state stored with the first, the first burn_in of them without a gradient (R2D2), so that the
    # recurrence itself is trained; seq_len 1 updates one step from the stored state (the shipped files)
    seq_len: int = 1
    burn_in: int = 0
    gamma: float = 0.9  # discount per step (25 steps = 1 s; 0.9 looks ~0.4 s ahead)
    lr: float = 2.5e-4  # Adam, Q-network
    train_every: int = 4  # environment steps per TD update (SB3's default train_freq)
    target_every: int = 2_000  # environment steps between target-network syncs
    eps_start: float = 1.0  # exploration at the start of stage 2
    eps_end: float = 0.02  # final epsilon (the paper's)
    eps_fraction: float = 0.4  # share of stage 2 over which epsilon decays linearly
    ext_coef: float = 1.0  # weight of the simulator's reward (hybrid, extrinsic)
    int_coef: float = 1.0  # weight of the intrinsic reward (intrinsic, hybrid)
    location: str = DEFAULT_LOCATION  # how u_t is read off alpha (track/intrinsic.py)
    # how u_t 'keep' likens cells while training (the reward and the guide): "centred" (the default reading) or
    # "raw" (the cosines as they are: how the shipped ease file was trained, before centring became the default).
    # A trained policy always runs with the default reading, whatever it was trained with.
    train_likeness: str = "centred"
    guide: float = 0.0  # share of exploratory actions taken from the greedy controller on u_t (no truth) instead of at random
    follow: bool = False  # one more action: "follow the surprise" (the greedy controller's move on u_t); the rest stay primitive
    # with follow: an exploratory move taken from the guide is kept in the buffer as the "follow" choice (the same
    # move), not as the primitive action it resolved to -- else "follow" gets ~1/12 of the exploratory data
    follow_label: bool = False
    # what the Q-network reads: "features" = f_t and alpha_t (the paper's s_t); "features+u" adds the
    # likeness map and u_t that the reward is read from (track/intrinsic.py); "maps" = alpha_t, the
    # likeness map and u_t without the raw f_t channels (what they do not depend on: the scene's look)
    state: str = "features"
    # dueling heads (Wang et al. 2016): Q = V(s) + A(s, a) - mean_a A(s, a).  The actions' values here differ by a
    # few hundredths against a value near -3 (the camera moves little in one step), so learning V apart lets the
    # advantage head spend its capacity on what separates the actions
    dueling: bool = False
    encoder: str = "lite0"  # phi; the policy only runs with the encoder it was trained on
    size: int = 84  # view side in px
    hidden: int = 256  # LSTM-QVal units (the paper: 1024)
    reduce: int = 32  # channels of the 1x1 convolution before the LSTM
    checkpoint_every: int = 10_000  # environment steps
    log_every: int = 1_000  # environment steps per row of the training log
    seed: int = 0
    # a policy file (or "ease", "hybrid", "supervised": the shipped ones) whose Q-network and adapted
    # predictor this run starts from instead of from scratch: e.g. hybrid fine-tuned from a trained ease
    init: str = ""

    @property
    def envs(self) -> list[str]:
        """The simulator ids it trains on, in the order the parallel simulators take them."""
        return [e.strip() for e in self.env.split(",")]

    def __post_init__(self):
        from . import ENV_IDS

        for f in fields(self):  # an integer setting given 1.5 would be cut to 1 somewhere below: refuse it
            value = getattr(self, f.name)
            if f.type == "int" and (isinstance(value, bool) or not isinstance(value, numbers.Integral)):
                raise PolicyError(f"{f.name} takes an integer, not {value!r}")
        for env in self.envs:
            if env not in ENV_IDS:
                raise PolicyError(f"unknown environment {env!r}: see `ease sim list` (ids like ease/Room-L4-v0)")
        self.env = ",".join(self.envs)  # one spelling, so that a resume compares like with like
        positive = ("total_steps", "num_envs", "buffer_size", "batch", "train_every", "target_every", "checkpoint_every",
                    "log_every", "hidden", "reduce")
        for name in positive:
            if getattr(self, name) < 1:
                raise PolicyError(f"{name} must be at least 1, not {getattr(self, name)}")
        if self.num_envs > MAX_ENVS:  # each holds its own scene and frames: a typo of 1e6 would fill the memory
            raise PolicyError(f"num_envs must be at most {MAX_ENVS} (parallel simulators in this process), not {self.num_envs}")
        if len(self.envs) > self.num_envs:
            raise PolicyError(f"{len(self.envs)} environments for {self.num_envs} parallel simulators: give at most "
                              f"num_envs ({self.num_envs})")
        if self.seq_len < 1 or not 0 <= self.burn_in < self.seq_len:
            raise PolicyError(f"seq_len must be at least 1 and burn_in in [0, seq_len) (seq_len {self.seq_len}, "
                              f"burn_in {self.burn_in})")
        if self.batch > self.buffer_size:
            raise PolicyError(f"batch ({self.batch}) must not exceed buffer_size ({self.buffer_size})")
        if self.size < 32:
            raise PolicyError(f"size must be at least 32 px, not {self.size}")
        for name, lo, hi in (("gamma", 0.0, 1.0), ("eps_start", 0.0, 1.0), ("eps_end", 0.0, 1.0), ("eps_fraction", 0.0, 1.0),
                             ("guide", 0.0, 1.0)):
            if not lo <= getattr(self, name) <= hi:
                raise PolicyError(f"{name} must be in [{lo:g}, {hi:g}], not {getattr(self, name)}")
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise PolicyError(f"lr must be a positive finite number, not {self.lr}")
        if self.align_steps < 0:
            raise PolicyError(f"align_steps must be at least 0, not {self.align_steps}")
        if self.seed < 0:
            raise PolicyError(f"seed must be at least 0, not {self.seed}")
        if self.location not in LOCATIONS:
            raise PolicyError(f"unknown u_t reading {self.location!r}: choose {', '.join(LOCATIONS)}")
        if self.train_likeness not in LIKENESS:
            raise PolicyError(f"unknown train_likeness {self.train_likeness!r}: choose {', '.join(LIKENESS)}")
        for name in ("int_coef", "ext_coef"):
            if not math.isfinite(getattr(self, name)):
                raise PolicyError(f"{name} must be a finite number, not {getattr(self, name)}")
        if self.reward not in REWARDS:
            raise PolicyError(f"unknown reward {self.reward!r}: choose {', '.join(REWARDS)}")
        if self.state not in STATES:
            raise PolicyError(f"unknown state {self.state!r}: choose {', '.join(STATES)}")
        if self.state != "features" and self.location != "keep":
            raise PolicyError(f"state {self.state!r} reads the likeness map of u_t 'keep', not {self.location!r}")


# ------------------------------------------------------------------ network

class QNetwork(nn.Module):
    """s_t and the LSTM state -> (Q for each action, new state).

    ``state`` = "features": f_t (320x7x7) and alpha_t (7x7); "features+u": also the likeness
    map (7x7) and u_t (2); "maps": alpha_t, the likeness map and u_t only.
    """

    def __init__(self, n_actions: int, channels: int = 320, hidden: int = 256, reduce: int = 32, cells: int = 49,
                 state: str = "features", dueling: bool = False):
        super().__init__()
        self.hidden, self.state = hidden, state
        self.uses_features, self.uses_u = state != "maps", state != "features"
        maps = 1 + int(self.uses_u)  # alpha (+ the likeness map)
        self.reduce = nn.Conv2d(channels * int(self.uses_features) + maps, reduce, 1)
        self.lstm = nn.LSTMCell(reduce * cells + 2 * int(self.uses_u), hidden)  # LSTM-QVal
        self.head = nn.Sequential(nn.Linear(hidden, 256), nn.ReLU(), nn.Linear(256, 64), nn.ReLU(), nn.Linear(64, n_actions))
        self.value = nn.Linear(64, 1) if dueling else None  # with dueling the head's last layer gives advantages

    @classmethod
    def for_config(cls, cfg: DQNConfig, n_actions: int) -> QNetwork:
        """The network a run with ``cfg`` trains, for a camera with ``n_actions`` actions (+ "follow")."""
        return cls(n_actions + int(cfg.follow), hidden=cfg.hidden, reduce=cfg.reduce, state=cfg.state, dueling=cfg.dueling)

    def initial_state(self, batch: int):
        z = torch.zeros(batch, self.hidden)
        return z, z.clone()

    def forward(self, feats, alpha, state, like=None, u=None):
        # alpha sums to 1 over 49 cells: scaled by 49 it is ~1 where the error is average
        parts = [feats] if self.uses_features else []
        parts.append(alpha.unsqueeze(1) * alpha[0].numel())
        if self.uses_u:
            parts.append(like.unsqueeze(1))
        x = F.relu(self.reduce(torch.cat(parts, dim=1))).flatten(1)
        if self.uses_u:
            x = torch.cat([x, u], dim=1)
        h, c = self.lstm(x, state)
        if self.value is None:
            return self.head(h), (h, c)
        z = self.head[:-1](h)
        adv = self.head[-1](z)
        return self.value(z) + adv - adv.mean(dim=1, keepdim=True), (h, c)


def linear_schedule(start: float, end: float, duration: int, t: int) -> float:
    return end if duration <= 0 else start + (end - start) * min(1.0, max(0.0, t / duration))


# ------------------------------------------------------------------ replay

class ReplayBuffer:
    """Preallocated: features in fp16, alpha and the likeness map in fp32, u_t, recurrent states before and after."""

    KEYS = ("feats", "alpha", "like", "u", "state", "action", "reward", "next_feats", "next_alpha", "next_like", "next_u",
            "next_state", "done", "cut")
    BYTES = 2 * 320 * 49 * 2 + 4 * 49 * 4 + 2 * 2 * 4 + 2 * 2 * 256 * 4 + 20  # a transition at the default sizes

    def __init__(self, size: int, feat_shape=(320, 7, 7), hidden: int = 256):
        self.size, self.n, self.pos = size, 0, 0
        c, h, w = feat_shape
        self.feats = torch.zeros(size, c, h, w, dtype=torch.float16)
        self.next_feats = torch.zeros_like(self.feats)
        self.alpha = torch.zeros(size, h, w)
        self.next_alpha = torch.zeros_like(self.alpha)
        self.like = torch.zeros(size, h, w)
        self.next_like = torch.zeros_like(self.like)
        self.u = torch.zeros(size, 2)
        self.next_u = torch.zeros_like(self.u)
        self.state = torch.zeros(size, 2, hidden)
        self.next_state = torch.zeros_like(self.state)
        self.action = torch.zeros(size, dtype=torch.long)
        self.reward = torch.zeros(size)
        self.done = torch.zeros(size)
        self.cut = torch.zeros(size)  # the stream's episode ended after this transition (the next one is another's)

    def add(self, feats, alpha, state, action, reward, next_feats, next_alpha, next_state, done,
            like=None, u=None, next_like=None, next_u=None, cut=None):
        """Each argument is a batch (one row per simulator, always the same number and order: a stream's next
        transition lies that many rows on); the likeness maps, u_t and the episode ends may be left out (zeros)."""
        for k in range(len(action)):
            i = self.pos
            self.feats[i], self.alpha[i], self.state[i] = feats[k], alpha[k], state[k]
            self.next_feats[i], self.next_alpha[i], self.next_state[i] = next_feats[k], next_alpha[k], next_state[k]
            for name, value in (("like", like), ("u", u), ("next_like", next_like), ("next_u", next_u)):
                getattr(self, name)[i] = 0 if value is None else value[k]
            self.action[i], self.reward[i], self.done[i] = int(action[k]), float(reward[k]), float(done[k])
            self.cut[i] = 0 if cut is None else float(cut[k])
            self.pos = (self.pos + 1) % self.size
            self.n = min(self.n + 1, self.size)

    def sample(self, n: int, rng: np.random.Generator) -> dict:
        idx = torch.from_numpy(rng.integers(0, self.n, size=n))
        return {k: getattr(self, k)[idx] for k in self.KEYS}

    def sample_sequences(self, n: int, length: int, stride: int, rng: np.random.Generator) -> dict | None:
        """``n`` runs of ``length`` consecutive transitions of one stream (rows ``stride`` apart: the number of
        simulators), none crossing an episode's end or the newest row; each value is n x length x ...
        None while the buffer holds too few."""
        span = (length - 1) * stride
        if self.n <= span:
            return None
        starts: list[int] = []
        for _ in range(50 * n):  # episodes are hundreds of steps long: few draws are refused
            age = int(rng.integers(span, self.n))  # rows newer than the start (0: the newest)
            first = (self.pos - 1 - age) % self.size
            rows = [(first + j * stride) % self.size for j in range(length)]
            if not any(self.cut[r] for r in rows[:-1]):
                starts.append(first)
                if len(starts) == n:
                    break
        if not starts:
            return None
        idx = (torch.as_tensor(starts).unsqueeze(1) + torch.arange(length) * stride) % self.size
        return {k: getattr(self, k)[idx] for k in self.KEYS}

    def state_dict(self) -> dict:
        keep = slice(0, self.n)
        d = {k: getattr(self, k)[keep].clone() for k in self.KEYS}
        d["pos"] = torch.tensor(self.pos)
        return d

    def load_state_dict(self, d: dict) -> None:
        n = len(d["action"])
        for k in self.KEYS:
            if k in d:  # a buffer saved before the likeness maps were kept: zeros
                getattr(self, k)[:n] = d[k]
        self.n, self.pos = n, int(d["pos"])


def learn_loss(cfg: DQNConfig, q_net: QNetwork, target_net: QNetwork, buffer: ReplayBuffer, rng) -> torch.Tensor | None:
    """One TD update's loss on a batch from ``buffer``: ``batch`` transitions, or (seq_len > 1) runs whose
    trained steps add up to about ``batch``; None while the buffer holds no whole run."""
    if cfg.seq_len == 1:
        return td_loss(q_net, target_net, buffer.sample(cfg.batch, rng), cfg.gamma)
    runs = max(1, cfg.batch // (cfg.seq_len - cfg.burn_in))
    b = buffer.sample_sequences(runs, cfg.seq_len, cfg.num_envs, rng)
    return None if b is None else td_loss_sequences(q_net, target_net, b, cfg.gamma, cfg.burn_in)


def td_loss(q_net: QNetwork, target_net: QNetwork, b: dict, gamma: float) -> torch.Tensor:
    """Eq. 3: (Q(s_t, a_t) - (r_t + gamma * max_a' Q_target(s_{t+1}, a')))^2, as a Huber loss."""
    with torch.no_grad():
        ns = (b["next_state"][:, 0], b["next_state"][:, 1])
        q_next, _ = target_net(b["next_feats"].float(), b["next_alpha"], ns, b.get("next_like"), b.get("next_u"))
        target = b["reward"] + gamma * (1 - b["done"]) * q_next.max(dim=1).values
    s = (b["state"][:, 0], b["state"][:, 1])
    q, _ = q_net(b["feats"].float(), b["alpha"], s, b.get("like"), b.get("u"))
    q_taken = q.gather(1, b["action"].unsqueeze(1)).squeeze(1)
    return F.smooth_l1_loss(q_taken, target)


def td_loss_sequences(q_net: QNetwork, target_net: QNetwork, b: dict, gamma: float, burn_in: int) -> torch.Tensor:
    """The same loss over runs of one stream (``ReplayBuffer.sample_sequences``): both networks unroll from the
    state stored with the run's first transition, the first ``burn_in`` steps without a gradient, and every
    later step is a TD term -- so the LSTM learns from what it carried, not from states an older network made."""
    n, length = b["action"].shape
    maps = {k: b.get(k) for k in ("like", "u", "next_like", "next_u")}

    def inputs(j, nxt=False):
        p = "next_" if nxt else ""
        like, u = maps[p + "like"], maps[p + "u"]
        return (b[p + "feats"][:, j].float(), b[p + "alpha"][:, j], None if like is None else like[:, j],
                None if u is None else u[:, j])

    first = (b["state"][:, 0, 0], b["state"][:, 0, 1])
    with torch.no_grad():  # targets: the target network over the run and the frame after its last step, once
        f, a, like, u = inputs(0)
        _, state = target_net(f, a, first, like, u)
        q_next = []
        for j in range(length):  # within a run step j's next frame is step j + 1's frame
            f, a, like, u = inputs(j + 1) if j + 1 < length else inputs(j, nxt=True)
            q, state = target_net(f, a, state, like, u)
            q_next.append(q.max(dim=1).values)
        target = b["reward"] + gamma * (1 - b["done"]) * torch.stack(q_next, 1)
    state, taken = first, []
    for j in range(length):
        f, a, like, u = inputs(j)
        if j < burn_in:
            with torch.no_grad():
                _, state = q_net(f, a, state, like, u)
            continue
        q, state = q_net(f, a, state, like, u)
        taken.append(q.gather(1, b["action"][:, j].unsqueeze(1)).squeeze(1))
    return F.smooth_l1_loss(torch.stack(taken, 1), target[:, burn_in:])


# ------------------------------------------------------------------ perception on N streams

class BatchPerception:
    """phi and one online predictor over N parallel simulators (shared weights, own hidden states)."""

    def __init__(self, perceiver: Perceiver):
        self.perceiver = perceiver
        self.online = perceiver.online_predictor()
        self.tau = perceiver.cfg.tau

    def __call__(self, images_rgb: list[np.ndarray], fresh: torch.Tensor):
        feats = self.perceiver.encoder([im[..., ::-1] for im in images_rgb])
        res = self.online.observe_batch(feats, fresh)
        if res is None:  # the very first frames: nothing predicted them yet
            alpha = torch.full((len(images_rgb), 7, 7), 1 / 49)
            return feats, alpha, torch.full((len(images_rgb),), float("nan"))
        loc = torch.nan_to_num(res[1], nan=0.0)
        alpha = uncertainty(loc, self.tau)
        return feats, alpha, res[0]

    def restart(self, streams, images_rgb: list[np.ndarray], feats: torch.Tensor, alpha: torch.Tensor):
        """Streams ``streams`` start a new episode with ``images_rgb``: only those frames are
        encoded, their past is forgotten, and nothing predicted them (alpha uniform)."""
        new = self.perceiver.encoder([im[..., ::-1] for im in images_rgb])
        feats, alpha = feats.clone(), alpha.clone()
        idx = torch.as_tensor(streams, dtype=torch.long)
        feats[idx] = new
        alpha[idx] = 1 / alpha[0].numel()
        self.online.restart_streams(idx, new)
        return feats, alpha


# ------------------------------------------------------------------ training

def locator_state(loc: Locator) -> tuple[torch.Tensor, torch.Tensor]:
    """The state's "u" part from a locator that has read the newest frame: (likeness map, u_t);
    the map is zeros for readings without one.  Training and acting both build it here."""
    like = loc.like if loc.like is not None else np.zeros((7, 7))
    return torch.as_tensor(like, dtype=torch.float32), torch.tensor(loc.u, dtype=torch.float32)


INIT_SHAPE = ("state", "hidden", "reduce", "follow", "dueling", "location", "size")  # what a run from --init shares with it


def load_init_file(init: str, encoder: str):
    """The (Q-network, settings, adapted predictor) of ``init``: a shipped policy's name or a policy file."""
    from .policies import policy_suffix
    from .policies.learned import SHIPPED, shipped_path

    if init in SHIPPED:
        path = shipped_path(init)
    else:
        path = Path(init)
        if path.is_file():  # a file that is no policy, refused in the words `ease track --policy` uses
            policy_suffix(path)
    return load_dqn(path, encoder=encoder, name=f"--init {init}")


def load_init(cfg: DQNConfig):
    """``cfg.init``'s (Q-network, adapted predictor), its network's settings (INIT_SHAPE) checked against ``cfg``'s
    (`ease track train` takes them from the file where no --set names them)."""
    net, init_cfg, predictor = load_init_file(cfg.init, cfg.encoder)
    differ = [k for k in INIT_SHAPE if getattr(init_cfg, k) != getattr(cfg, k)]
    if differ:
        theirs = ", ".join(f"{k}={_typed(getattr(init_cfg, k))}" for k in differ)
        ours = ", ".join(f"{k}={_typed(getattr(cfg, k))}" for k in differ)
        raise PolicyError(f"--init {cfg.init}: its network was trained with {theirs}, this run asks for {ours}; a run "
                          f"from it keeps its network's settings: drop those --set")
    return net, predictor


def _typed(v) -> str:
    """A setting as ``--set`` takes it (``true``, ``4000``, ``keep``)."""
    return str(v).lower() if isinstance(v, bool) else str(v)


def start_from(cfg: DQNConfig, init, n_actions: int, q_net: QNetwork, target_net: QNetwork, perception) -> None:
    """Load ``init`` (load_init's) into both networks and the predictor; the rest of the run is new."""
    net, predictor = init
    if net.head[-1].out_features != n_actions + int(cfg.follow):
        raise PolicyError(f"--init {cfg.init}: made for {net.head[-1].out_features - int(cfg.follow)} actions, "
                          f"this simulator has {n_actions}")
    try:
        perception.online.model.load_state_dict(predictor.state_dict())
    except RuntimeError:
        raise PolicyError(f"--init {cfg.init}: its predictor has another shape than this run's") from None
    q_net.load_state_dict(net.state_dict())
    target_net.load_state_dict(net.state_dict())


def _reward(cfg: DQNConfig, u: tuple[float, float], r_ext: float) -> tuple[float, float]:
    """(the mixed reward, r_int) for the frame an action led to, whose u_t is ``u``."""
    r_int = reward_at(u)
    mix = {"intrinsic": cfg.int_coef * r_int, "hybrid": cfg.int_coef * r_int + cfg.ext_coef * r_ext,
           "extrinsic": cfg.ext_coef * r_ext}[cfg.reward]
    return mix, r_int


def train_dqn(cfg: DQNConfig, output: str | Path, *, resume: bool = False, perceiver: Perceiver | None = None,
              on_step=None, log=print) -> dict:
    """Train and save the policy to ``output``; returns a summary.  ``on_step(step, stats)`` after each lock step."""
    output = Path(output)
    # -- seed
    rng = np.random.default_rng(cfg.seed)
    torch.manual_seed(cfg.seed)
    ck = _load_checkpoint(checkpoint_path(output), checkpoint=True) if resume else None
    if ck is not None:  # the run goes on from its checkpoint: where it started from is the checkpoint's to say
        cfg = replace(cfg, init=str(ck["config"].get("init", "")))
    init = load_init(cfg) if cfg.init and not resume else None  # a file that does not fit fails before anything is built
    # -- build
    perceiver = perceiver or Perceiver(PerceptionConfig(encoder=cfg.encoder))
    perception = BatchPerception(perceiver)
    envs = [make_env(cfg.envs[i % len(cfg.envs)], cfg.size) for i in range(cfg.num_envs)]
    n_actions = int(envs[0].action_space.n)
    choices = n_actions + int(cfg.follow)  # the Q-network's outputs: the camera's actions (+ "follow")
    # seeded here, after the simulators and the perception are built, so that the Q-network a --seed
    # starts from does not depend on what building them drew
    torch.manual_seed(cfg.seed)
    q_net = QNetwork.for_config(cfg, n_actions)
    target_net = copy.deepcopy(q_net)
    opt = torch.optim.Adam(q_net.parameters(), lr=cfg.lr)
    try:
        buffer = ReplayBuffer(cfg.buffer_size, hidden=cfg.hidden)
    except RuntimeError:  # the allocator's own message is a traceback's worth
        raise PolicyError(f"buffer_size {cfg.buffer_size:,}: a replay buffer that large (about "
                          f"{cfg.buffer_size * ReplayBuffer.BYTES / 1e9:.1f} GB) does not fit in memory; lower it") from None
    step, episodes, updates = 0, 0, 0
    log_rows: list[dict] = []
    streams = None
    if init is not None:
        start_from(cfg, init, n_actions, q_net, target_net, perception)
    if ck is None:  # a fresh run starts fresh files: no log row, curve or checkpoint of an earlier run under this name
        for stale in (_log_path(output), _curve_path(output), checkpoint_path(output), replay_path(output)):
            stale.unlink(missing_ok=True)
    # -- resume
    if ck is not None:
        if "optimizer" not in ck:
            raise PolicyError(f"{checkpoint_path(output)}: a policy file, not a training checkpoint")
        diff = [k for k, v in ck["config"].items() if k not in RESUMABLE and getattr(cfg, k, None) != v]
        if diff:
            raise PolicyError(f"{output}: saved with other settings ({', '.join(diff)}); resume with the same options")
        q_net.load_state_dict(ck["q_net"])
        target_net.load_state_dict(ck["target_net"])
        opt.load_state_dict(ck["optimizer"])
        perception.online.model.load_state_dict(ck["predictor"])
        perception.online.opt.load_state_dict(ck["predictor_optimizer"])
        step, episodes, updates = int(ck["step"]), int(ck["episodes"]), int(ck["updates"])
        torch.set_rng_state(ck["torch_rng"])
        rng.bit_generator.state = _np_state(ck["numpy_rng"])
        log_rows = _read_log(output)
        streams = ck.get("streams")  # the running episodes, when the run stopped between two steps (or ended)
        replay = replay_path(output)
        if replay.is_file():
            try:
                saved = torch.load(replay, weights_only=True)
                if int(saved.get("step", step)) != step:  # a save cut short: the replay is newer than the checkpoint
                    streams = None  # the running episodes would not match it: they restart
                    log(f"warning: {replay} is from step {int(saved['step']):,}, the checkpoint from step {step:,}: "
                        "resuming with it, not exactly")
                buffer.load_state_dict(saved)
            except Exception as e:  # truncated, or another file under its name
                raise PolicyError(f"{replay}: damaged replay buffer ({e.__class__.__name__}); delete it to resume "
                                  "with an empty one, not exactly") from None
        else:  # every save writes it beside the checkpoint: someone removed it
            log(f"warning: {replay} is missing: resuming with an empty replay buffer, not exactly")
        if streams is not None:  # a run that ended logged a row there that the longer run has not: it goes (its
            log_rows = log_rows[:int(streams.get("rows", len(log_rows)))]  # episodes and losses are counted anew)
        log(f"resumed {output} at step {step:,} ({buffer.n:,} transitions in the replay buffer)")

    ep_seeds = [0] * cfg.num_envs  # each stream's episode: its seed and the moves made since (what a resume replays)
    ep_moves: list[list[int]] = [[] for _ in range(cfg.num_envs)]

    def new_episode(k):
        nonlocal episodes
        ep_seeds[k], ep_moves[k] = cfg.seed * 1_000_003 + episodes, []
        obs, _ = envs[k].reset(seed=ep_seeds[k])
        episodes += 1
        return obs

    centred = cfg.train_likeness == "centred"
    guides = [GreedyPolicy(how=cfg.location, centred=centred) for _ in range(cfg.num_envs)]  # truth-free: steers onto u_t
    # u_t of each stream, read once per frame: the reward r_t, the guide's target and the state's "u"
    locators = [Locator(cfg.location, centred=centred) for _ in range(cfg.num_envs)]
    finished: list[tuple] = []  # (mixed return, intrinsic return, extrinsic return, length)
    losses: list[float] = []

    def locate(k, a, f):  # u_t (and the likeness map) of stream k's newest frame
        locators[k](a.numpy(), f)
        return locator_state(locators[k])

    if streams is None:
        obs = [new_episode(k) for k in range(cfg.num_envs)]
        fresh = torch.ones(cfg.num_envs, dtype=torch.bool)
        feats, alpha, _ = perception(obs, fresh)
        q_state = q_net.initial_state(cfg.num_envs)
        like_now, u_now = torch.zeros(cfg.num_envs, 7, 7), torch.zeros(cfg.num_envs, 2)
        for k in range(cfg.num_envs):  # the first frame: nothing predicted it (alpha uniform); the template is taken
            like_now[k], u_now[k] = locate(k, alpha[k], feats[k])
        returns = np.zeros((cfg.num_envs, 2))  # running (mixed, intrinsic) ... per simulator
        ext_returns = np.zeros(cfg.num_envs)
        lengths = np.zeros(cfg.num_envs, int)
        last_checkpoint = step
    else:  # the episodes that were running go on where they stopped
        feats, alpha, q_state, like_now, u_now, returns, ext_returns, lengths, last_checkpoint = _restore_streams(
            streams, envs, perception, guides, locators, ep_seeds, ep_moves, finished, losses)
    started, step0 = time.perf_counter(), step
    stage2 = max(1, cfg.total_steps - cfg.align_steps)
    # Ctrl-C asks the loop to stop after the step it is in, so that everything is saved at one
    # instant and --resume goes on exactly; a second Ctrl-C stops at once (the episodes then restart) --
    # unless it comes within SAME_SIGNAL_S of the first: `timeout` and a kill of the process group send one twice
    asked = {"stop": False, "at": 0.0, "word": "interrupted"}

    def on_sigint(signum, frame):  # also SIGTERM's, through cli.common (signum says which)
        now = time.monotonic()
        if asked["stop"]:
            if now - asked["at"] < SAME_SIGNAL_S:
                return
            raise KeyboardInterrupt
        asked["stop"], asked["at"] = True, now
        asked["word"] = "terminated" if signum == signal.SIGTERM else "interrupted"

    rows = len(log_rows)  # the log rows an uninterrupted run has here too (not the row a run's end adds)

    def running():  # the running episodes as they are now (read when called)
        return _streams_state(ep_seeds, ep_moves, perception, feats, alpha, q_state, like_now, u_now, guides, locators,
                              returns, ext_returns, lengths, finished, losses, last_checkpoint, rows)

    # only the main thread may set handlers; a SIGINT the caller ignores (a job started with &) stays ignored
    handle = threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGINT) is not signal.SIG_IGN
    previous = signal.signal(signal.SIGINT, on_sigint) if handle else None
    at_rest = True  # True between two steps (and before the first): what the streams hold is then one instant
    try:
        while step < cfg.total_steps:
            at_rest = False
            # -- act (epsilon-greedy; random during stage 1)
            eps = 1.0 if step < cfg.align_steps else linear_schedule(cfg.eps_start, cfg.eps_end, int(cfg.eps_fraction * stage2),
                                                                        step - cfg.align_steps)
            with torch.no_grad():
                q, new_q_state = q_net(feats, alpha, q_state, like_now, u_now)
            greedy = q.argmax(dim=1).numpy()
            guided = np.array([g.steer(locators[k].u) for k, g in enumerate(guides)])
            explore = rng.random(cfg.num_envs) < eps
            random_actions = rng.integers(0, choices, cfg.num_envs)
            guided_choice = np.full(cfg.num_envs, n_actions) if cfg.follow and cfg.follow_label else guided
            exploratory = np.where(rng.random(cfg.num_envs) < cfg.guide, guided_choice, random_actions)
            actions = np.where(explore, exploratory, greedy)  # what the buffer keeps: the choice made
            moves = np.where(actions == n_actions, guided, actions)  # what the camera does ("follow" -> greedy's move)
            # -- step
            next_obs, r_ext, cut = [], np.zeros(cfg.num_envs), np.zeros(cfg.num_envs, bool)
            terminal = np.zeros(cfg.num_envs, bool)
            for k, env in enumerate(envs):
                o, r, term, trunc, _ = env.step(int(moves[k]))
                ep_moves[k].append(int(moves[k]))
                next_obs.append(o)
                r_ext[k], cut[k] = r, term or trunc
                terminal[k] = term and cfg.reward != "intrinsic"  # EASE knows no "target lost"
            next_feats, next_alpha, _ = perception(next_obs, torch.zeros(cfg.num_envs, dtype=torch.bool))
            # -- store (rewards from alpha of the frame the action led to)
            rewards = np.zeros(cfg.num_envs)
            next_like, next_u = torch.zeros_like(like_now), torch.zeros_like(u_now)
            for k in range(cfg.num_envs):
                next_like[k], next_u[k] = locate(k, next_alpha[k], next_feats[k])
                rewards[k], r_int = _reward(cfg, locators[k].u, r_ext[k])
                returns[k] += (rewards[k], r_int)
                ext_returns[k] += r_ext[k]
                lengths[k] += 1
            buffer.add(feats.half(), alpha, torch.stack(q_state, 1), actions, rewards, next_feats.half(), next_alpha,
                       torch.stack(new_q_state, 1), terminal, like=like_now, u=u_now, next_like=next_like, next_u=next_u,
                       cut=cut)
            step += cfg.num_envs
            # -- episodes that ended start anew (the predictor forgets their past)
            q_state = tuple(s.clone() for s in new_q_state)
            if cut.any():
                for k in np.flatnonzero(cut):
                    finished.append((returns[k, 0], returns[k, 1], ext_returns[k], lengths[k]))
                    returns[k], ext_returns[k], lengths[k] = 0, 0, 0
                    next_obs[k] = new_episode(k)
                    q_state[0][k], q_state[1][k] = 0, 0
                    guides[k].reset(None)
                    locators[k].reset()
                next_feats, next_alpha = perception.restart(np.flatnonzero(cut), [next_obs[k] for k in np.flatnonzero(cut)],
                                                            next_feats, next_alpha)
                for k in np.flatnonzero(cut):
                    next_like[k], next_u[k] = locate(k, next_alpha[k], next_feats[k])
            feats, alpha, like_now, u_now = next_feats, next_alpha, next_like, next_u
            # -- learn
            n_updates = step // cfg.train_every - (step - cfg.num_envs) // cfg.train_every
            for _ in range(n_updates if step >= cfg.align_steps and buffer.n >= cfg.batch else 0):
                loss = learn_loss(cfg, q_net, target_net, buffer, rng)
                if loss is None:
                    break
                opt.zero_grad(set_to_none=True)
                loss.backward()
                nn.utils.clip_grad_norm_(q_net.parameters(), 10.0)
                opt.step()
                losses.append(float(loss.detach()))
                updates += 1
            # -- sync target
            if step // cfg.target_every != (step - cfg.num_envs) // cfg.target_every:
                target_net.load_state_dict(q_net.state_dict())
            # -- report (every log_every steps: the episodes that ended since the last row; and at the run's end)
            at_row = step // cfg.log_every != (step - cfg.num_envs) // cfg.log_every
            if at_row or step >= cfg.total_steps:
                f = np.array(finished) if finished else np.full((1, 4), np.nan)
                row = {"step": step, "episodes": episodes, "ended": len(finished), "epsilon": round(eps, 4),
                       "return": float(f[:, 0].mean()), "intrinsic_return": float(f[:, 1].mean()),
                       "extrinsic_return": float(f[:, 2].mean()), "length": float(f[:, 3].mean()),
                       "intrinsic_per_step": float((f[:, 1] / np.maximum(f[:, 3], 1)).mean()),
                       "td_loss": float(np.mean(losses)) if losses else float("nan"),
                       "steps_per_s": (step - step0) / max(1e-9, time.perf_counter() - started)}
                log_rows.append(row)
                if at_row:  # a row at the run's end only keeps them: a longer run (--resume --steps) counts them next
                    finished, losses, rows = [], [], len(log_rows)
            if on_step:
                on_step(step, log_rows[-1] if log_rows else {"epsilon": eps})
            # -- checkpoint
            at_rest = True
            if step - last_checkpoint >= cfg.checkpoint_every:
                last_checkpoint = step
                _save(output, cfg, q_net, target_net, opt, perception, step, episodes, updates, rng, buffer, log_rows, running())
            if asked["stop"] and step < cfg.total_steps:  # a Ctrl-C in the last step lets the run end as it would
                raise KeyboardInterrupt
    except KeyboardInterrupt:
        if handle:  # the save must not be cut short by another Ctrl-C: it would leave files of two different steps
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        # between two steps the running episodes are saved too; mid-step they are not (they restart)
        _save(output, cfg, q_net, target_net, opt, perception, step, episodes, updates, rng, buffer, log_rows,
              running() if at_rest else None)
        later = "" if log_rows else f" (no log row yet: {_next_row(cfg, step)})"
        # one line, the CLI prints it as the run's last word (a bare "interrupted" would follow otherwise)
        raise KeyboardInterrupt(f"ease: {asked['word']} at step {step:,}: checkpoint saved to {output}; "
                                f"continue with --resume{later}") from None
    finally:
        if handle:
            signal.signal(signal.SIGINT, previous if previous is not None else signal.SIG_DFL)  # None: set from C
    # the running episodes too, as at a Ctrl-C: --resume --steps N (a longer run) goes on with them
    _save(output, cfg, q_net, target_net, opt, perception, step, episodes, updates, rng, buffer, log_rows, running())
    for env in envs:
        env.close()
    return {"output": str(output), "steps": step, "episodes": episodes, "updates": updates, "log": log_rows,
            "seconds": time.perf_counter() - started}


def _next_row(cfg: DQNConfig, step: int) -> str:
    """When the training log's next row comes, said from ``step``: at the next multiple of log_every
    that a lock step reaches, or at the run's end (its last lock step) if that comes first."""
    n = cfg.num_envs
    at = -(-((step // cfg.log_every + 1) * cfg.log_every) // n) * n
    end = -(-cfg.total_steps // n) * n
    return f"the first comes at step {at:,}" if at < end else f"the first comes when the run ends, at step {end:,}"


def steps_said(step: int, cfg: DQNConfig) -> str:
    """``step`` environment steps, said with what was asked when the lock step went past it:
    "304 steps (300 asked; 8 simulators step together)"."""
    if step <= cfg.total_steps or cfg.num_envs == 1:
        return f"{step:,} steps"
    return f"{step:,} steps ({cfg.total_steps:,} asked; {cfg.num_envs} simulators step together)"


# ------------------------------------------------------------------ files

def _np_state(d):
    """numpy's generator state back from its saved form (128-bit integers travel as strings)."""
    return {k: (_np_state(v) if isinstance(v, dict) else (int(v[4:]) if isinstance(v, str) and v.startswith("int:") else v))
            for k, v in d.items()}


def _saved_np_state(d):
    return {k: (_saved_np_state(v) if isinstance(v, dict) else (f"int:{v}" if isinstance(v, int) else v)) for k, v in d.items()}


def checkpoint_path(output: str | Path) -> Path:
    """The training checkpoint beside a policy file: what ``--resume`` reads."""
    return Path(str(output) + ".ckpt")


def replay_path(output: str | Path) -> Path:
    return Path(str(output) + ".replay.pt")


def slim_policy(ck: dict) -> dict:
    """What acting needs, from a training checkpoint: config, Q-network and predictor (fp16 storage)."""
    return {"format": FORMAT, "config": ck["config"], "n_actions": ck["n_actions"], "step": ck["step"],
            "q_net": _half(ck["q_net"]), "predictor": _half(ck["predictor"]), "predictor_config": ck["predictor_config"]}


def _half(state: dict) -> dict:
    return {k: v.half() if v.is_floating_point() else v for k, v in state.items()}


def _float(state: dict) -> dict:
    return {k: v.float() if v.is_floating_point() else v for k, v in state.items()}


def _atomic_save(obj, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    tmp.replace(path)  # atomic: a crash mid-save never leaves a half-written file


def _save(output: Path, cfg, q_net, target_net, opt, perception, step, episodes, updates, rng, buffer, log_rows, streams=None):
    ck = {
        "format": FORMAT, "config": asdict(cfg), "n_actions": int(q_net.head[-1].out_features) - int(cfg.follow),
        "q_net": q_net.state_dict(), "target_net": target_net.state_dict(), "optimizer": opt.state_dict(),
        "predictor": perception.online.model.state_dict(), "predictor_config": asdict(perception.online.model.cfg),
        "predictor_optimizer": perception.online.opt.state_dict(),
        "step": step, "episodes": episodes, "updates": updates,
        "torch_rng": torch.get_rng_state(), "numpy_rng": _saved_np_state(rng.bit_generator.state),
    }
    if streams is not None:
        ck["streams"] = streams
    output.parent.mkdir(parents=True, exist_ok=True)
    # the replay first and the checkpoint last: a save cut short leaves an older checkpoint, never a newer one
    # beside an older replay; the replay carries its step, and a resume checks the two agree
    _atomic_save({**buffer.state_dict(), "step": step}, replay_path(output))
    _atomic_save(slim_policy(ck), output)
    _atomic_save(ck, checkpoint_path(output))
    _write_log(output, log_rows)


def _saved(x):
    """numpy arrays as tensors, inside dicts, lists and tuples: what weights_only loads."""
    if isinstance(x, np.ndarray):
        return torch.from_numpy(x.copy())
    if isinstance(x, dict):
        return {k: _saved(v) for k, v in x.items()}
    return type(x)(_saved(v) for v in x) if isinstance(x, (list, tuple)) else x


def _loaded(x):
    """``_saved`` undone: tensors back as numpy arrays."""
    if torch.is_tensor(x):
        return x.numpy()
    if isinstance(x, dict):
        return {k: _loaded(v) for k, v in x.items()}
    return type(x)(_loaded(v) for v in x) if isinstance(x, (list, tuple)) else x


def _streams_state(ep_seeds, ep_moves, perception, feats, alpha, q_state, like_now, u_now, guides, locators,
                   returns, ext_returns, lengths, finished, losses, last_checkpoint, rows) -> dict:
    """What the running episodes hold between two steps, as tensors and numbers (weights_only loads it)."""
    online = perception.online
    return {
        "ep_seeds": list(ep_seeds), "ep_moves": [torch.tensor(m, dtype=torch.int64) for m in ep_moves],
        "f_prev": online.f_prev, "predictor_state": online.state,
        "feats": feats, "alpha": alpha, "q_state": tuple(q_state), "like": like_now, "u": u_now,
        "locators": [_saved(loc.state_dict()) for loc in locators], "guides": [g.state_dict() for g in guides],
        "returns": torch.from_numpy(returns.copy()), "ext_returns": torch.from_numpy(ext_returns.copy()),
        "lengths": torch.from_numpy(lengths.copy()),
        "finished": torch.tensor(finished, dtype=torch.float64).reshape(-1, 4), "losses": torch.tensor(losses, dtype=torch.float64),
        "last_checkpoint": int(last_checkpoint), "rows": int(rows),
    }


def _restore_streams(st: dict, envs, perception, guides, locators, ep_seeds, ep_moves, finished, losses):
    """Put the running episodes back as ``_streams_state`` saved them: each simulator is reset with
    its episode's seed and replays its moves (the simulator is deterministic in both)."""
    for k, env in enumerate(envs):
        ep_seeds[k], ep_moves[k] = int(st["ep_seeds"][k]), [int(a) for a in st["ep_moves"][k]]
        env.reset(seed=ep_seeds[k])
        for a in ep_moves[k]:
            env.step(a)
    perception.online.f_prev, perception.online.state = st["f_prev"], st["predictor_state"]
    for loc, saved in zip(locators, st["locators"]):
        loc.load_state_dict(_loaded(saved))
    for g, saved in zip(guides, st["guides"]):
        g.load_state_dict(saved)
    finished[:] = [tuple(r) for r in st["finished"].tolist()]
    losses[:] = st["losses"].tolist()
    return (st["feats"], st["alpha"], tuple(st["q_state"]), st["like"], st["u"], st["returns"].numpy().copy(),
            st["ext_returns"].numpy().copy(), st["lengths"].numpy().copy(), int(st["last_checkpoint"]))


def saved_run(output: str | Path) -> tuple[DQNConfig, int]:
    """(the settings, the step) of the run whose training checkpoint is beside ``output``: what
    ``--resume`` goes on with when it is given no setting of its own."""
    path = checkpoint_path(output)
    ck = _load_checkpoint(path, checkpoint=True)
    if "optimizer" not in ck:
        raise PolicyError(f"{path}: a policy file, not a training checkpoint")
    names = {f.name for f in fields(DQNConfig)}
    try:
        return DQNConfig(**{k: v for k, v in ck["config"].items() if k in names}), int(ck["step"])
    except PolicyError as e:
        raise PolicyError(f"{path}: {e}") from None
    except Exception as e:  # noqa: BLE001  a checkpoint whose config or step is not what this version writes
        raise PolicyError(f"{path}: damaged training checkpoint ({e.__class__.__name__}: {e})") from None


def export_policy(checkpoint: str | Path, output: str | Path) -> Path:
    """Write the policy file (a few MB) from a training checkpoint."""
    _atomic_save(slim_policy(_load_checkpoint(Path(checkpoint))), Path(output))
    return Path(output)


def _log_path(output: Path) -> Path:
    return output.with_suffix(".log.csv")


def _curve_path(output: Path) -> Path:
    return output.with_suffix(".curve.png")


def _write_log(output: Path, rows: list[dict]) -> None:
    import csv

    path = _log_path(output)
    if not rows:  # none yet (a longer run resumed from an end whose row went): no file of a row it has not
        path.unlink(missing_ok=True)
        _curve_path(output).unlink(missing_ok=True)
        return
    tmp = path.with_suffix(".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    tmp.replace(path)


def write_learning_curve(output: str | Path) -> Path | None:
    """OUTPUT.curve.png from OUTPUT.log.csv; None when nothing was logged yet."""
    from ..io.outputs import plot_learning_curve

    rows = _read_log(Path(output))
    if not rows:
        return None
    png = _curve_path(Path(output))
    plot_learning_curve(rows, png, title=Path(output).name)
    return png


def _read_log(output: Path) -> list[dict]:
    import csv

    path = _log_path(output)
    if not path.is_file():
        return []
    with open(path, newline="") as fh:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(fh)]


def _load_checkpoint(path: Path, checkpoint: bool = False) -> dict:
    """A policy file, or (``checkpoint``) the training checkpoint beside one, as saved; refused in one line."""
    path = Path(path)
    if not path.is_file():
        raise PolicyError(f"{path}: no such {'checkpoint' if checkpoint else 'policy file'}" + (" (it is a folder)" if path.is_dir() else ""))
    not_one = "not a training checkpoint written by `ease track train`" if checkpoint else NOT_A_POLICY
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except Exception:  # a text file, another program's file, a truncated download: torch's own error says little
        raise PolicyError(f"{path}: {not_one} (torch cannot read it as saved "
                          "weights: is it the right file, and whole?)") from None
    if not isinstance(ck, dict) or ck.get("format") != FORMAT:
        if isinstance(ck, dict) and {"config", "state_dict"} <= set(ck):
            what = "it is an event predictor, as `ease train` writes: `ease track --predictor` takes those"
        else:
            what = "torch reads it, but it holds no ease policy"
        raise PolicyError(f"{path}: {not_one} ({what})")
    return ck


def load_dqn(path: str | Path, n_actions: int | None = None, encoder: str | None = None, name: str | None = None):
    """-> (QNetwork, DQNConfig, EventPredictor the policy was trained with).  ``name``: what messages call it (a
    shipped policy by its name, not by where the install put it)."""
    ck = _load_checkpoint(Path(path))
    said = name or path
    names = {f.name for f in fields(DQNConfig)}
    try:
        cfg = DQNConfig(**{k: v for k, v in ck["config"].items() if k in names})
        q_net = QNetwork.for_config(cfg, int(ck["n_actions"]))
        q_net.load_state_dict(_float(ck["q_net"]))
        predictor = EventPredictor(PredictorConfig(**ck["predictor_config"]))
        predictor.load_state_dict(_float(ck["predictor"]))
    except PolicyError as e:
        raise PolicyError(f"{said}: {e}") from None
    except Exception as e:
        raise PolicyError(f"{said}: damaged policy file ({e.__class__.__name__}: {e})") from None
    if n_actions is not None and int(ck["n_actions"]) != n_actions:
        raise PolicyError(f"{said}: made for {ck['n_actions']} actions, this camera has {n_actions}")
    if encoder is not None and cfg.encoder != encoder:
        raise PolicyError(f"{said}: trained on the {cfg.encoder} encoder, not {encoder}: run it with --encoder {cfg.encoder}")
    q_net.eval()
    return q_net, cfg, predictor

