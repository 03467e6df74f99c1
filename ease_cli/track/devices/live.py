"""A camera and a head with the simulator's ``reset`` / ``step`` shape, so ``run_loop`` drives either.

The policy sees what it saw in training: a square view of ``size`` px, RGB -- the camera's
centre square, resized.  Each ``step(action)`` sends the action's move to the head -- a
discrete action of ``env.DISCRETE``, or a continuous (pan, tilt, zoom) rate triple as the
simulator's ``continuous=True`` takes it -- and returns the next camera frame, or raises ``EOFError`` when a video-file camera has none left (``run_loop``
then ends on the last frame it had).  There is no reward and no truth: ``info`` is empty.
"""

from __future__ import annotations

import cv2
import numpy as np
from gymnasium import spaces

from ..env import DISCRETE
from .camera import Camera
from .commands import Move, from_action
from .head import PanTiltHead


def centre_square(shape: tuple[int, int]) -> tuple[int, int, int]:
    """(x0, y0, side) of the largest centred square of an image of ``shape`` (h, w)."""
    h, w = shape[:2]
    side = min(h, w)
    return (w - side) // 2, (h - side) // 2, side


def box_to_view(box: tuple[float, float, float, float], shape: tuple[int, int], size: int) -> tuple[float, float, float, float]:
    """A box (x, y, w, h) in camera pixels as (x0, y0, x1, y1) in the policy's view."""
    x0, y0, side = centre_square(shape)
    s = size / side
    x, y, w, h = box
    return ((x - x0) * s, (y - y0) * s, (x + w - x0) * s, (y + h - y0) * s)


class LiveEnv:
    def __init__(self, camera: Camera, head: PanTiltHead, size: int = 84):
        self.camera, self.head, self.size = camera, head, int(size)
        self.observation_space = spaces.Box(0, 255, (self.size, self.size, 3), np.uint8)
        self.action_space = spaces.Discrete(len(DISCRETE))
        self.frame = None  # the last camera frame, BGR, full size
        self.t = 0

    def _view(self, frame: np.ndarray) -> np.ndarray:
        x0, y0, side = centre_square(frame.shape)
        crop = frame[y0:y0 + side, x0:x0 + side]
        interp = cv2.INTER_AREA if side > self.size else cv2.INTER_LINEAR
        return np.ascontiguousarray(cv2.resize(crop, (self.size, self.size), interpolation=interp)[..., ::-1])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self.head.stop()
        self.t = 0
        self.frame = self.camera.read()
        if self.frame is None:
            raise EOFError("the camera gave no frame")
        return self._view(self.frame), {}

    def step(self, action):
        if np.ndim(action) == 0:
            move = from_action(int(action))
        else:  # continuous: the simulator's Box(-1, 1, (3,)) of pan, tilt (+ down) and zoom rates
            pan, tilt, zoom = np.asarray(action, dtype=np.float64)
            move = Move(pan, -tilt, zoom)
        self.head.move(move)
        frame = self.camera.read()
        if frame is None:  # a FILE camera ended: no next frame to step to (run_loop ends on the last one it had)
            raise EOFError("the camera's file ended")
        self.t += 1
        self.frame = frame
        return self._view(frame), 0.0, False, False, {}

    def close(self) -> None:
        pass
