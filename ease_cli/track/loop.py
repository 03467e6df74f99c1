"""The closed loop of EASE, one module for the simulator and for real hardware.

Each step: the view o_t -> the encoder phi (f_t, 320x7x7) -> the online LSTM-Event
predictor (L_E, alpha_t of Eq. 2, adapting as it watches) -> the policy picks a_t from
s_t = {f_t, alpha_t} -> the camera moves -> o_{t+1}.

Where frames come from and where actions go is one object with Gymnasium's
``reset(seed=)`` / ``step(action)`` shape: a ``PanCropEnv`` today, a camera and a serial
pan/tilt head tomorrow.  ``run_loop`` yields one :class:`Step` per frame; each carries
the (frame, features, prediction result) triple that ``Perceiver.run_observed`` reads,
so the same encoder pass and the same prediction serve the policy and the event detector.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from ..core.energy import uncertainty
from ..core.pipeline import Perceiver
from ..io.video import Frame
from .policies.base import Policy, State


class Perception:
    """phi and the online predictor on one live stream; a fresh predictor per episode,
    so that an episode's events do not depend on the episodes before it."""

    def __init__(self, perceiver: Perceiver, predictor=None):
        self.perceiver = perceiver
        self.predictor = predictor  # the initial predictor; None: the perceiver's (a policy file brings its own)
        self.online = perceiver.online_predictor(predictor)

    def restart(self) -> None:
        self.online = self.perceiver.online_predictor(self.predictor)

    def __call__(self, image_rgb: np.ndarray):
        """-> (f_t (320, 7, 7), observe result (L_E, per-location error) or None, alpha_t or None)."""
        feat = self.perceiver.encoder([image_rgb[..., ::-1]])[0]
        res = self.online.observe(feat.unsqueeze(0))
        alpha = None
        if res is not None:
            alpha = uncertainty(res[1].unsqueeze(0), self.perceiver.cfg.tau)[0].numpy()
        return feat, res, alpha


@dataclass
class Step:
    t: int
    frame: Frame  # index t, time t / fps, BGR image: what the event pipeline reads
    state: State  # what the policy saw
    result: tuple | None  # OnlinePredictor.observe of this frame
    action: int | None  # the action taken after this frame (None on the last)
    reward: float = 0.0  # the environment's reward for arriving at this frame (0 at reset)
    terminated: bool = False
    truncated: bool = False
    extra: dict = field(default_factory=dict)  # what the policy reports (e.g. its hidden-state change)

    @property
    def triple(self):
        return self.frame, self.state.features, self.result


def _action(a):
    """A discrete action as an int; a continuous one (pan, tilt, zoom rates) as a float array."""
    return int(a) if np.ndim(a) == 0 else np.asarray(a, dtype=np.float64)


def run_loop(env, policy: Policy, perception: Perception | None, *, seed: int | None = None, steps: int | None = None,
             fps: float = 25.0, stop: threading.Event | None = None, truth: bool = True) -> Iterator[Step]:
    """Run one episode, yielding each step as it happens.

    ``perception`` may be None when neither the policy nor the caller needs features.
    ``truth=False`` hides the environment's ``info`` from the policy (real hardware has none).
    Ends when the environment terminates or truncates, after ``steps`` steps, when ``stop`` is set, or when
    ``env.step`` raises ``EOFError``: a source that has no next frame (a camera's video file ended), so that
    every step yielded is a frame the source gave -- never one repeated.
    """
    if policy.needs_perception and perception is None:
        raise ValueError(f"policy {policy.name} needs the encoder and predictor")
    if perception is not None:
        perception.restart()
    obs, info = env.reset(seed=seed)
    t, reward, terminated, truncated = 0, 0.0, False, False
    while True:
        feat, res, alpha = perception(obs) if perception is not None else (None, None, None)
        state = State(t, obs, feat, alpha, res[0] if res is not None else float("nan"), info if truth else {})
        if t == 0:
            policy.reset(state, seed=seed)
        last = terminated or truncated or (steps is not None and t + 1 >= steps) or (stop is not None and stop.is_set())
        action = None if last else _action(policy.act(state))
        step = Step(t, Frame(t, t / fps, np.ascontiguousarray(obs[..., ::-1])), state, res, action, reward, terminated, truncated,
                    dict(getattr(policy, "report", {}) or {}))
        yield step
        if last:
            return
        try:
            obs, reward, terminated, truncated, info = env.step(action)
        except EOFError:  # a source with no next frame (a camera's file ended): the step before was the last
            return
        reward = float(reward)
        t += 1

