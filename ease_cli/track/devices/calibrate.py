"""Calibration: how far and how soon a real head moves the view for each command rate.

For each axis and each rate, the head is driven one way for ``move_s`` and back, and the
image motion between consecutive frames is measured: the background's translation by
phase correlation for pan and tilt, its change of scale by phase correlation of log-polar
images for zoom.  The steady motion against the rate (the fastest stretch of a few frames
over the last 60% of each move, as displacement over time: acceleration and end stops only
ever slow a head, and a stretch cancels the jitter of when each frame arrived) is fitted
with one line per axis, motion = gain x (rate - dead_band), as PTZ auto-trackers do; the latency is the time from the first command to the first frame that shows motion.
Both directions are driven: at speed the faster one counts (an end stop only slows a
move), slowly half their difference (a bias both share, someone walking through the view,
cancels).  The result is a :class:`Profile`.

Units: pan and tilt in view sides per second (+ pan: the view moves right; + tilt: up),
zoom in log-scale per second (+: in) -- the units of ``profile.NOMINAL``.
Note: a real head's pan speed in view sides depends on the zoom; calibrate at the zoom you track at.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from ...errors import DeviceError
from .commands import AXES, STOP, Move, quantize
from .profile import AxisFit, Profile

MOVING = {"pan": 0.002, "tilt": 0.002, "zoom": 0.002}  # per-frame motion that counts as moving (view sides / log-scale)
WINDOW = 4  # frame intervals per stretch of a move read as its speed (measure)


@dataclass
class CalibrationConfig:
    rates: tuple = (0.1, 0.25, 0.5, 0.75, 1.0)  # fractions of the top speed to drive
    move_s: float = 0.5  # seconds per move (short: a head near an end stop has little room)
    settle_s: float = 0.3  # stopped this long between moves
    axes: tuple = AXES


def _gray(frame: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY).astype(np.float32)


def frame_motion(prev: np.ndarray, cur: np.ndarray, axis: str) -> float:
    """The view's motion from ``prev`` to ``cur`` (grey float32) along ``axis``, in profile units."""
    h, w = prev.shape
    if axis == "zoom":
        radius = min(h, w) / 2
        flags = cv2.WARP_POLAR_LOG | cv2.INTER_LINEAR
        a = cv2.warpPolar(prev, (w, h), (w / 2, h / 2), radius, flags)
        b = cv2.warpPolar(cur, (w, h), (w / 2, h / 2), radius, flags)
        (drho, _), _ = cv2.phaseCorrelate(a, b, cv2.createHanningWindow((w, h), cv2.CV_32F))
        return float(drho * np.log(radius) / w)  # content grows (rho up) when the camera zooms in
    (dx, dy), _ = cv2.phaseCorrelate(prev, cur, _window(w, h))
    return float(-dx / w) if axis == "pan" else float(dy / h)  # content moves against the view


_windows: dict = {}


def _window(w: int, h: int) -> np.ndarray:
    if (w, h) not in _windows:
        _windows[(w, h)] = cv2.createHanningWindow((w, h), cv2.CV_32F)
    return _windows[(w, h)]


def _drive(camera, head, move: Move | None, seconds: float, axis: str) -> list[tuple[float, float, float]]:
    """Hold ``move`` (None: stopped) for ``seconds``; -> [(seconds since the first command, displacement, interval)]
    per frame: the view's motion since the frame before and the seconds between the two."""
    out = []
    prev = _gray(_read(camera))
    prev_t = camera.last_time
    t0 = time.monotonic()
    if move is not None:
        head.move(move)
    while time.monotonic() - t0 < seconds:
        frame = _read(camera)
        if move is not None:
            head.move(move)  # keep the watchdog fed
        cur, t = _gray(frame), camera.last_time
        out.append((t - t0, frame_motion(prev, cur, axis), max(t - prev_t, 1e-3)))
        prev, prev_t = cur, t
    if move is None:
        return out
    head.stop()
    return out


def _read(camera) -> np.ndarray:
    frame = camera.read()
    if frame is None:
        raise DeviceError("calibration needs a live camera: the file ended")
    return frame


def measure(samples: list[tuple[float, float, float]], move_s: float) -> tuple[float, float | None]:
    """(steady motion per second, latency: the first time it moved).

    Steady: the fastest stretch of WINDOW frame intervals over the last 60% of the move,
    as displacement over time.  A head accelerates after its latency and one that reaches
    an end stop halts before the move ends: both only ever lower the speed seen, so the
    fastest stretch is the reading.  A stretch, not one frame: a frame that arrives late
    (a loaded machine, a busy network) carries its motion over to the next one, and only
    their sum is right."""
    late = [(m, dt) for t, m, dt in samples if t >= 0.4 * move_s]
    if not late:
        return 0.0, None
    direction = 1.0 if np.median([m for m, _ in late]) >= 0 else -1.0
    k = min(WINDOW, len(late))
    motion = direction * max(direction * sum(m for m, _ in late[i:i + k]) / sum(dt for _, dt in late[i:i + k])
                             for i in range(len(late) - k + 1))
    threshold = max(0.2 * abs(motion), 0.05)
    moved = [t for t, m, dt in samples if abs(m / dt) > threshold and np.sign(m) == np.sign(motion)]
    return motion, (moved[0] if moved and abs(motion) > 0.05 else None)


def calibrate(camera, head, codec, cfg: CalibrationConfig | None = None,
              on_move: Callable[[str, float, float], None] | None = None) -> Profile:
    """Drive ``head`` through ``cfg.rates`` on each axis, watching ``camera``; -> the fitted Profile."""
    cfg = cfg or CalibrationConfig()
    head.stop()
    _drive(camera, head, None, cfg.settle_s, "pan")
    axes, notes = {}, []
    for axis in cfg.axes:
        top = codec.TOP[axis]
        rates = (1.0,) if top == 1 else cfg.rates
        points, latencies, signs = [], [], []
        for rate in rates:
            sent = abs(quantize(rate, top)) / top  # what the protocol can really say
            if sent == 0:
                continue
            found = []
            for direction in (1, -1):
                samples = _drive(camera, head, Move(**{axis: direction * rate}), cfg.move_s, axis)
                motion, latency = measure(samples, cfg.move_s)
                found.append((abs(motion), direction * motion, latency))  # signed along the command
                _drive(camera, head, None, cfg.settle_s, axis)
            (m_fwd, s_fwd, lat_fwd), (m_back, s_back, lat_back) = found
            if max(m_fwd, m_back) > 0.5:  # fast: an end stop is the error, and it only slows: the faster direction counts
                speed, signed, latency = max(found)
            else:  # slow: someone walking through the view is the error; in half the difference it cancels
                speed, signed, latency = abs(s_fwd + s_back) / 2, s_fwd + s_back, lat_fwd if lat_fwd is not None else lat_back
            if latency is not None:
                latencies.append(latency)
                signs.append(np.sign(signed))
            points.append((round(sent, 4), round(speed, 5)))
            if on_move:
                on_move(axis, sent, speed)
        # the line is fitted where the head clearly moves: a point below the dead band (motion 0,
        # not the line's negative value) or one lost in noise would flatten it
        top_speed = max((m for _, m in points), default=0.0)
        moving = [(r, m) for r, m in points if m > max(MOVING[axis] * 25, 0.1 * top_speed)]
        if not moving:
            notes.append(f"{axis}: no motion seen at any rate; left at the nominal mapping")
            continue
        sign = -1 if sum(signs) < 0 else 1
        if len(moving) == 1 or top == 1:
            r, m = moving[-1]
            gain, dead = m / r, 0.0
        else:
            r, m = np.array(moving).T
            slope, intercept = np.polyfit(r, m, 1)
            if slope <= 0:
                notes.append(f"{axis}: motion does not grow with the rate; left at the nominal mapping")
                continue
            gain, dead = float(slope), float(np.clip(-intercept / slope, 0.0, 0.9))
        latency = float(np.median(latencies)) if latencies else 0.0
        axes[axis] = AxisFit(round(gain, 5), round(dead, 4), round(latency, 4), sign, steps=top, points=points)
        if sign < 0:
            notes.append(f"{axis}: the head moves against the command's direction; the profile turns it round")
    head.move(STOP)
    head.stop()
    if not axes:
        raise DeviceError("calibration saw no motion on any axis: is the head powered, wired and on the right address?")
    return Profile(codec.NAME, axes, camera.fps, notes)
