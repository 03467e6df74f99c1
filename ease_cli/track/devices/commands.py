"""What a pan/tilt head is asked to do, apart from how any protocol spells it.

A :class:`Move` holds three signed rates in [-1, 1], each a fraction of that axis's top
speed: pan (+ right), tilt (+ up), zoom (+ in, tele).  ``STOP`` is all zero.  The
simulator's discrete actions map onto moves one to one (``from_action``): slow is a third
of fast, as in ``env.DISCRETE``, and fast is the top speed -- unless a device profile
(``profile.py``) says which rates reproduce the simulator's motion on a given head.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..env import DISCRETE

AXES = ("pan", "tilt", "zoom")


@dataclass(frozen=True)
class Move:
    pan: float = 0.0  # + right
    tilt: float = 0.0  # + up
    zoom: float = 0.0  # + in (tele)

    def __post_init__(self):
        for axis in AXES:
            v = float(getattr(self, axis))
            object.__setattr__(self, axis, min(1.0, max(-1.0, v)))

    @property
    def still(self) -> bool:
        return self.pan == 0 and self.tilt == 0 and self.zoom == 0

    def rates(self) -> tuple[float, float, float]:
        return self.pan, self.tilt, self.zoom


STOP = Move()


def from_action(action: int) -> Move:
    """The move of discrete action ``action`` of ``env.DISCRETE`` (the simulator's tilt +1 is down; here + is up)."""
    _, px, py, z = DISCRETE[int(action)]
    return Move(px / 3, -py / 3, float(z))


def quantize(value: float, top: int) -> int:
    """A signed rate in [-1, 1] as a whole speed step in -top .. top (0: that axis stands still).  An axis with no
    speeds (top 1: on or off, as Pelco-D's zoom) is on for any rate but 0: rounded, --speed-scale 0.5 made every
    zoom a stop."""
    v = max(-1.0, min(1.0, value))
    if top == 1:
        return (v > 0) - (v < 0)
    return int(round(v * top))
