"""A head's measured motion (from ``ease track calibrate``) and the mapping it gives.

A policy learned in the simulator expects each action to move the view by a known share
per step: at the top rate, pan and tilt move 3 x SLOW of the view's side per step
(0.9 view/s at 25 steps/s) and zoom changes the scale by ZOOM_RATE per step.  A real head
moves at its own speed per command, after its own latency, and not at all below its dead
band.  Calibration fits one line per axis, motion = gain x (rate - dead_band) above the
dead band, and the profile inverts it: the rate that reproduces the simulator's motion.
A profile is a small JSON file.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

from ...errors import DeviceError
from .. import world as W
from ..env import SLOW, ZOOM_RATE
from .commands import AXES, Move

VERSION = 1
# the simulator's motion at the top rate, per second: view sides for pan and tilt, log-scale for zoom
NOMINAL = {"pan": 3 * SLOW * W.STEPS_PER_SECOND, "tilt": 3 * SLOW * W.STEPS_PER_SECOND,
           "zoom": math.log1p(ZOOM_RATE) * W.STEPS_PER_SECOND}


@dataclass
class AxisFit:
    gain: float  # motion per second per unit of rate above the dead band (NOMINAL's units)
    dead_band: float = 0.0  # rates below this do not move the head
    latency_s: float = 0.0  # from the command to the first frame that shows the motion
    sign: int = 1  # -1: the head turns the other way from what the command names (swapped wires, a mirrored mount)
    steps: int = 0  # the protocol's speed steps on this axis; 1: on or off (Pelco-D zoom)
    points: list = field(default_factory=list)  # the measured (rate, motion per second) pairs

    def motion(self, rate: float) -> float:
        """Signed motion per second the head makes at command ``rate`` (the fitted line)."""
        return self.sign * math.copysign(max(0.0, abs(rate) - self.dead_band) * self.gain, rate)

    def rate_for(self, motion: float) -> float:
        """The command rate that makes signed ``motion`` per second (clipped to the top rate)."""
        if motion == 0 or self.gain <= 0:
            return 0.0
        if self.steps == 1:  # on or off: on is the nearest the head can do
            return self.sign * math.copysign(1.0, motion)
        return self.sign * math.copysign(min(1.0, self.dead_band + abs(motion) / self.gain), motion)


@dataclass
class Profile:
    protocol: str
    axes: dict  # axis -> AxisFit; an axis not calibrated keeps the nominal mapping
    fps: float = 0.0  # the camera's frame rate during calibration
    notes: list = field(default_factory=list)

    def apply(self, move: Move) -> Move:
        """The command that makes the motion the simulator makes for ``move``."""
        out = []
        for axis, rate in zip(AXES, move.rates()):
            fit = self.axes.get(axis)
            out.append(rate if fit is None else fit.rate_for(rate * NOMINAL[axis]))
        return Move(*out)

    def motion(self, axis: str, rate: float) -> float:
        """Motion per second at command ``rate`` (nominal where not calibrated)."""
        fit = self.axes.get(axis)
        return rate * NOMINAL[axis] if fit is None else fit.motion(rate)

    def save(self, path: str | Path) -> None:
        data = {"version": VERSION, "protocol": self.protocol, "fps": self.fps, "notes": self.notes,
                "axes": {k: asdict(v) for k, v in self.axes.items()}}
        tmp = Path(str(path) + ".tmp")
        tmp.write_text(json.dumps(data, indent=1) + "\n")
        tmp.replace(path)

    @classmethod
    def load(cls, path: str | Path) -> Profile:
        try:
            data = json.loads(Path(path).read_text())
            if data.get("version") != VERSION:
                raise ValueError(f"version {data.get('version')!r}, expected {VERSION}")
            axes = {}
            for k, v in data["axes"].items():
                if k not in AXES:
                    raise ValueError(f"unknown axis {k!r}")
                fit = AxisFit(**v)
                if not (fit.gain > 0 and 0 <= fit.dead_band < 1 and fit.sign in (-1, 1)):
                    raise ValueError(f"{k}: gain {fit.gain}, dead band {fit.dead_band}, sign {fit.sign}")
                axes[k] = fit
            return cls(str(data["protocol"]), axes, float(data.get("fps", 0.0)), list(data.get("notes", [])))
        except FileNotFoundError:
            raise DeviceError(f"{path}: no such profile (make one with `ease track calibrate`)") from None
        except KeyError as e:  # its str() is the bare key: 'protocol'
            raise DeviceError(f"{path}: not a device profile from `ease track calibrate` (no {e.args[0]!r} key)") from None
        except (OSError, ValueError, TypeError) as e:
            raise DeviceError(f"{path}: not a device profile from `ease track calibrate` ({e})") from None


class Mapping:
    """From the policy's move to the command sent: the profile, then --speed-scale, then --invert-*."""

    def __init__(self, profile: Profile | None = None, speed_scale: float = 1.0, invert_pan: bool = False, invert_tilt: bool = False):
        self.profile, self.speed_scale = profile, float(speed_scale)
        self.invert = (-1.0 if invert_pan else 1.0, -1.0 if invert_tilt else 1.0)

    def __call__(self, move: Move) -> Move:
        if self.profile is not None:
            move = self.profile.apply(move)
        s = self.speed_scale
        return Move(move.pan * s * self.invert[0], move.tilt * s * self.invert[1], move.zoom * s)

    def motion(self, axis: str, rate: float) -> float:
        """Motion per second of a sent command rate, to dead-reckon where the head points (soft limits)."""
        if axis in ("pan", "tilt"):
            rate *= self.invert[AXES.index(axis)]
        return self.profile.motion(axis, rate) if self.profile is not None else rate * NOMINAL[axis]
