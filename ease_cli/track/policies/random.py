"""Uniformly random actions, reproducible under the seed given to ``reset``."""

from __future__ import annotations

import numpy as np

from ..env import DISCRETE
from .base import State


class RandomPolicy:
    name = "random"
    needs_truth = False
    needs_perception = False

    def __init__(self, seed: int | None = None):
        self.rng = np.random.default_rng(seed)

    def reset(self, state: State, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def act(self, state: State) -> int:
        return int(self.rng.integers(0, len(DISCRETE)))
