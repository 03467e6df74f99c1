"""The greedy uncertainty follower: no learning, the baseline the learned EASE policy must beat.

Each step it reads u_t = ``uncertainty_location(state.alpha)`` (view-normalised, the
centre at (0, 0)) and steers the view's centre onto it with pan/tilt PIDs -- exactly the
move that maximises the next intrinsic reward r_t = -||c_t - u_t|| if the world held still.
Zoom is left alone.  ``state.alpha`` is None on the first step: stay.

``smooth`` < 1 smooths u_t by an exponential moving average (the weight of the newest
u_t).  Off by default: it did not measurably help.  Measured with the real perception
(Lite0, the shipped predictor adapting online, ``track/loop.py``), tuning seeds 1000-1019,
500-step cap (SR: share reaching the cap; AR: mean summed reward):

| smooth | Room-L0 SR | Room-L0 AR | City-L0 SR | City-L0 AR |
|---|---|---|---|---|
| 1.0 (default) | 0.95 | 208.0 | 0.55 | 160.8 |
| 0.5 | 0.95 | 222.8 | 0.55 | 147.6 |

and on synthetic alpha maps (a bump at the true target + per-cell noise + a spurious
peak on up to half the frames; seeds 1000-1009) the return moved < 1.5% between smooth
1.0, 0.7, 0.5 and 0.3: the dead zone and the head's inertia already filter one-frame jumps.
"""

from __future__ import annotations

from ..intrinsic import DEFAULT_LOCATION, Locator
from .base import State
from .pid import PID, STAY, PIDConfig, to_action


class GreedyPolicy:
    name = "greedy"
    needs_truth = False
    needs_perception = True

    def __init__(self, cfg: PIDConfig | None = None, how: str = DEFAULT_LOCATION, smooth: float = 1.0,
                 centred: bool | None = None):
        if not 0 < smooth <= 1:
            raise ValueError("smooth must be in (0, 1]")
        self.cfg = cfg or PIDConfig(kd=0.0)  # no derivative: u_t jumps between cells
        self.how, self.smooth = how, float(smooth)
        self.locate = Locator(how, centred=centred)
        c = self.cfg
        self.pan = PID(c.kp, c.ki, c.kd, c.i_limit)
        self.tilt = PID(c.kp, c.ki, c.kd, c.i_limit)
        self.u: tuple[float, float] | None = None

    @property
    def location(self) -> str:
        return self.how

    def reset(self, state: State, seed: int | None = None) -> None:
        self.pan.reset()
        self.tilt.reset()
        self.locate.reset()
        self.u = None

    def act(self, state: State) -> int:
        if state.alpha is None:
            return STAY
        return self.steer(self.locate(state.alpha, state.features))

    def state_dict(self) -> dict:
        """The controller's state between steps (its locator's is the locator's own)."""
        return {"pan": self.pan.state_dict(), "tilt": self.tilt.state_dict(), "u": self.u}

    def load_state_dict(self, d: dict) -> None:
        self.pan.load_state_dict(d["pan"])
        self.tilt.load_state_dict(d["tilt"])
        self.u = None if d["u"] is None else tuple(float(v) for v in d["u"])

    def steer(self, u: tuple[float, float]) -> int:
        """The move onto a given u_t (what ``act`` does after reading u_t itself)."""
        ux, uy = u
        if self.u is not None:
            k = self.smooth
            ux, uy = k * ux + (1 - k) * self.u[0], k * uy + (1 - k) * self.u[1]
        self.u = (ux, uy)
        c = self.cfg
        return to_action(self.pan.update(ux), self.tilt.update(uy), None, dead=c.dead, fast=c.fast)
