"""A trained DQN policy file (``ease track train``) acting greedily, with its LSTM-QVal memory.

``report["hidden_change"]`` is ||h_t - h_{t-1}|| of the controller's LSTM: the perception
signal of the paper's Seg. Mode 2 ("Predictability Assessment"), read by the evaluation.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ..dqn import load_dqn, locator_state
from .base import State
from .greedy import GreedyPolicy

# the policies that ship in the package, trained by the command in docs/tracking.md
SHIPPED = {"ease": "policy_ease.pt", "hybrid": "policy_hybrid.pt", "supervised": "policy_supervised.pt"}


def shipped_path(name: str) -> Path:
    return Path(__file__).resolve().parents[2] / "data" / SHIPPED[name]


class DQNPolicy:
    needs_truth = False
    needs_perception = True

    def __init__(self, path: str | Path, name: str | None = None, n_actions: int = 11, encoder: str | None = None):
        self.path = Path(path)
        self.q_net, self.cfg, self.predictor = load_dqn(self.path, n_actions=n_actions, encoder=encoder,
                                                        name=f"the shipped {name} policy" if name in SHIPPED else None)
        self.n_actions = n_actions
        # a policy trained with the "follow" choice resolves it with the same controller as in training;
        # a state with u_t reads it off the same controller's locator
        uses_u = self.cfg.state != "features"
        self.guide = GreedyPolicy(how=self.cfg.location) if self.cfg.follow or uses_u else None
        self.name = name or str(path)  # a file is named by its path as given (two policy.pt in two folders are two names)
        self.location = self.cfg.location  # how it reads u_t (its reward and its guide): what --record draws
        self.report: dict = {}
        self.state = None

    def reset(self, state: State, seed: int | None = None) -> None:
        self.state = self.q_net.initial_state(1)
        self.report = {}
        if self.guide is not None:
            self.guide.reset(state, seed)

    @torch.no_grad()
    def act(self, state: State) -> int:
        q, follow = self.values(state)
        choice = int(q.argmax())
        return follow if choice == self.n_actions and self.cfg.follow else choice

    @torch.no_grad()
    def values(self, state: State) -> tuple[torch.Tensor, int | None]:
        """One step of the Q-network (its memory moves on): its Q-values, and the move the "follow" choice
        would make (None without a guide)."""
        alpha = state.alpha if state.alpha is not None else np.full((7, 7), 1 / 49, np.float32)
        feats = state.features.unsqueeze(0).float()
        # the controller runs every step, as in training, so its PID and u_t memory stay the same
        follow, like, u = None, None, None
        if self.guide is not None:
            follow = self.guide.act(State(state.step, None, state.features, alpha))
            like, u = (x.unsqueeze(0) for x in locator_state(self.guide.locate))
        q, new = self.q_net(feats, torch.as_tensor(alpha, dtype=torch.float32).unsqueeze(0), self.state, like, u)
        self.report = {"hidden_change": float((new[0] - self.state[0]).norm()), "q_max": float(q.max())}
        self.state = new
        return q[0], follow


def load_learned(spec: str | Path, **kw) -> DQNPolicy:
    """``ease`` / ``hybrid`` / ``supervised`` (the shipped files) or a path to a policy file (named as given)."""
    from ...errors import PolicyError

    if isinstance(spec, str) and spec in SHIPPED:
        path = shipped_path(spec)
        if not path.is_file():
            raise PolicyError(f"no shipped {spec} policy in this install ({path.name}); train one with `ease track train`")
        return DQNPolicy(path, name=spec, **kw)
    return DQNPolicy(spec, **kw)
