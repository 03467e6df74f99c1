"""The still camera: never moves (always ``stay``) -- the floor any policy must clear."""

from __future__ import annotations

from .base import State


class StillPolicy:
    name = "still"
    needs_truth = False
    needs_perception = False

    def reset(self, state: State, seed: int | None = None) -> None:
        pass

    def act(self, state: State) -> int:
        return 0
