"""Drawing a tracking run for people to watch: the agent's view with alpha and u_t, beside the scene."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..errors import EaseError
from .env import ACTION_NAMES
from .intrinsic import DEFAULT_LOCATION, Locator


def agent_view(obs_rgb: np.ndarray, alpha: np.ndarray | None, u: tuple[float, float] | None, side: int = 336) -> np.ndarray:
    """The view (BGR, ``side`` px) with alpha as a heat overlay and u_t as a blue circle, the centre c_t as a cross."""
    img = cv2.resize(obs_rgb[..., ::-1], (side, side), interpolation=cv2.INTER_NEAREST)
    if alpha is not None:
        a = np.asarray(alpha, np.float32)
        heat = cv2.resize((a / max(float(a.max()), 1e-12) * 255).astype(np.uint8), (side, side), interpolation=cv2.INTER_LINEAR)
        img = cv2.addWeighted(img, 0.7, cv2.applyColorMap(heat, cv2.COLORMAP_INFERNO), 0.3, 0)
    if u is not None:
        ux, uy = u
        cv2.circle(img, (int((ux + 1) / 2 * side), int((uy + 1) / 2 * side)), side // 14, (255, 80, 0), 2, cv2.LINE_AA)
    c = side // 2
    cv2.line(img, (c - 8, c), (c + 8, c), (255, 255, 255), 1)
    cv2.line(img, (c, c - 8), (c, c + 8), (255, 255, 255), 1)
    return img


class RunRecorder:
    """Writes ``path`` (mp4): agent view | the whole scene with the view rectangle and the target
    (on real hardware, ``env`` is None: the agent's view alone).  u_t is drawn as ``location``
    reads it: pass the policy's own reading (``reading_of``) so the picture shows what it steers by."""

    def __init__(self, path: str | Path, side: int = 336, fps: float = 25.0, location: str = DEFAULT_LOCATION):
        self.path, self.side, self.fps = Path(path), side, fps
        self.locate = Locator(location)
        self.writer = None
        self.total = 0.0

    def add(self, step, env, episode: str = "") -> None:
        if step.t == 0:
            self.locate.reset()
        u = self.locate(step.state.alpha, step.state.features) if step.state.alpha is not None else None
        view = agent_view(step.state.image, step.state.alpha, u, self.side)
        if env is not None:  # the simulator: the whole scene beside the view
            over = env.overview()[..., ::-1]
            over = cv2.resize(over, (int(over.shape[1] * self.side / over.shape[0]), self.side), interpolation=cv2.INTER_AREA)
            view = np.concatenate([view, over], axis=1)
        frame = np.ascontiguousarray(view)
        self.total = step.reward if step.t == 0 else self.total + step.reward
        act = ACTION_NAMES[step.action] if step.action is not None else "-"
        cv2.putText(frame, f"{episode} t={step.t} r={step.reward:+.2f} sum={self.total:+.1f} {act}", (6, 18),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
        if self.writer is None:
            h, w = frame.shape[:2]
            self.writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, (w, h))
            if not self.writer.isOpened():
                raise EaseError(f"cannot write video {self.path}")
        self.writer.write(frame)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.release()
