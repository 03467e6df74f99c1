"""What a policy sees and what it must do.

A policy turns one :class:`State` into one discrete action id of ``env.DISCRETE``
(11 actions: stay, pan left/right slow/fast, tilt up/down slow/fast, zoom in/out).
The closed loop (``track/loop.py``) builds the state each step; it runs the encoder and
the online predictor only when the policy (or the event detector) needs them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass
class State:
    """Everything the loop knows at step t, before acting."""

    step: int
    image: np.ndarray  # the view o_t, RGB uint8 H x W x 3
    features: object = None  # f_t, torch.Tensor (320, 7, 7), when perception runs
    alpha: np.ndarray | None = None  # alpha_t of Eq. 2, (7, 7), sums to 1 (None on the first step)
    error: float = float("nan")  # L_E of this frame (NaN on the first step)
    info: dict = field(default_factory=dict)  # the simulator's truth; empty on real hardware


@runtime_checkable
class Policy(Protocol):
    name: str
    needs_truth: bool  # reads State.info (the simulator's truth): refused on real hardware
    needs_perception: bool  # reads features / alpha: the loop must run the encoder and predictor

    def reset(self, state: State, seed: int | None = None) -> None:
        """Start an episode; ``state`` is the first observation (trackers initialise from it)."""

    def act(self, state: State) -> int:
        """The action id for this step."""
