"""The oracle: a PD controller on the simulator's truth -- the upper bound of every policy.

It reads ``state.info["target_box"]`` (needs_truth=True, so it is refused on real
hardware) and steers the view's centre onto the target's centre and its height towards
d* = 0.5 of the view, through the shared :class:`~.pid.BoxPID` / :func:`~.pid.to_action`.
When the target is not drawn at all it holds its last command for a few steps, then stays.
"""

from __future__ import annotations

from .base import State
from .pid import STAY, BoxPID, PIDConfig


class OraclePolicy:
    name = "oracle"
    needs_truth = True
    needs_perception = False

    def __init__(self, cfg: PIDConfig | None = None, hold: int = 5):
        self.cfg = cfg or PIDConfig()
        self.hold = hold  # steps to repeat the last command while the target is not drawn
        self.control = BoxPID(self.cfg, zoom=True)
        self.last, self.missing = STAY, 0

    def reset(self, state: State, seed: int | None = None) -> None:
        self.control.reset()
        self.last, self.missing = STAY, 0

    def act(self, state: State) -> int:
        box = state.info.get("target_box")
        if box is None or box[2] <= box[0]:  # not drawn: (-1, -1, -1, -1)
            self.missing += 1
            return self.last if self.missing <= self.hold else STAY
        self.missing = 0
        self.last = self.control.act(box, state.image.shape[1])
        return self.last
