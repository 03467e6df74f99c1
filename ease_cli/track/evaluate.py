"""Closed-loop episodes and their scores: the analogues of the paper's Tables I and II.

One episode = ``run_loop`` over a simulator, with the event pipeline reading the same
stream (Seg. Mode 1: boundaries from L_E, exactly as ``ease segment``).  For policies with
a recurrent controller, Seg. Mode 2 reads the change of its LSTM hidden state through the
same detector.  Tracking: AR (summed simulator reward), AL (length), success (reached the
step cap).  Events: boundary F1 at the strict and relaxed windows, MoF and IoU of the
target's true actions -- the simulator knows them exactly.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np
import torch

from ..core.pipeline import Perceiver, Segment
from ..io.annotations import SegmentLabel
from ..metrics import RELAXED, STRICT, boundary_counts, segment_scores
from .env import MAX_STEPS
from .loop import Perception, Step, run_loop
from .policies.base import Policy
from .recording import make_env

FPS = 25.0


@dataclass
class Episode:
    env: str
    policy: str
    seed: int
    reward: float  # AR
    length: int  # AL (steps taken)
    success: bool  # reached the step cap without losing the target
    segments: list[Segment] = field(default_factory=list)
    scores: dict = field(default_factory=dict)  # {"mode1": {...}, "mode2": {...}}
    mode2_boundaries: list[int] = field(default_factory=list)  # from the controller's hidden-state change
    seconds: float = 0.0

    @property
    def boundaries(self) -> list[int]:
        return [s.start_frame for s in self.segments[1:]]

    def record(self) -> dict:
        """One JSON object (``ease track --json``)."""
        out = {"env": self.env, "policy": self.policy, "seed": self.seed, "reward": round(self.reward, 4), "length": self.length,
               "success": self.success, "boundaries": self.boundaries if self.scores else None,  # null: not looked for (--no-events)
               "steps_per_s": round(self.length / max(self.seconds, 1e-9), 2)}
        if "mode2" in self.scores:  # a policy with a Seg. Mode 2 (the DQNs): its boundaries, also when there are none
            out["mode2_boundaries"] = self.mode2_boundaries
        for mode, sc in self.scores.items():
            out[mode] = {k: (round(v, 4) if isinstance(v, float) and math.isfinite(v) else v) for k, v in sc.items()}
        return out


def truth_of(env, length: int) -> tuple[list[int], list[SegmentLabel]]:
    """The target's true action boundaries and labelled spans within the first ``length`` frames."""
    bounds = [start for start, _ in env.target_boundaries(length)]
    spans = [SegmentLabel(s.start, min(s.end, length) - 1, s.action) for s in env.target_spans(length)]
    return bounds, spans


def event_scores(pred: list[int], truth: list[int], pred_segments: list[SegmentLabel], true_segments: list[SegmentLabel],
                 fps: float = FPS) -> dict:
    """Boundary F1 averaged over the paper's strict and relaxed windows, and MoF / IoU."""
    out = {}
    for name, windows in (("strict", STRICT), ("relaxed", RELAXED)):
        cs = [boundary_counts([p / fps for p in pred], [t / fps for t in truth], w) for w in windows]
        out[f"{name}_f1"] = float(np.mean([c.f1 for c in cs]))
    seg = segment_scores(pred_segments, true_segments)
    out.update(mof=float(seg["mof"]), iou=float(seg["iou"]), mof_label=float(seg["mof_label"]), iou_label=float(seg["iou_label"]),
               predicted=len(pred), true=len(truth))
    return out


def tiles(bounds: list[int], length: int) -> list[SegmentLabel]:
    """Segments that cover frames 0 .. length - 1, split at ``bounds``."""
    edges = [0] + sorted(b for b in set(bounds) if 0 < b < length) + [length]
    return [SegmentLabel(a, b - 1, str(k)) for k, (a, b) in enumerate(zip(edges, edges[1:]))]


def run_episode(env_id: str, policy: Policy, perceiver: Perceiver | None, seed: int, *, size: int = 84,
                max_steps: int = MAX_STEPS, events: bool = True, keep_keyframes: bool = False,
                on_step: Callable[[Step, object], None] | None = None, on_segment: Callable[[Segment], None] | None = None,
                on_signal: Callable | None = None, predictor=None) -> Episode:
    """One closed-loop episode; ``events=False`` skips the event pipeline (and the encoder when the policy needs none).
    ``on_segment`` gets each segment of what the camera saw as it closes, ``on_signal`` each frame's signals."""
    env = make_env(env_id, size)
    env.max_steps = max_steps
    perception = Perception(perceiver, predictor) if perceiver is not None and (events or policy.needs_perception) else None
    total, n, last = 0.0, 0, None
    hidden: list[float] = []
    started = time.perf_counter()

    def steps():
        nonlocal total, n, last
        for step in run_loop(env, policy, perception, seed=seed):
            total += step.reward
            n = step.t
            last = step
            hidden.append(step.extra.get("hidden_change", float("nan")))
            if on_step:
                on_step(step, env)
            yield step

    segments: list[Segment] = []
    try:
        if events and perception is not None:
            triples = (s.triple for s in steps())
            name = f"{env_id.split('/')[-1]}-seed{seed}"
            for seg in perceiver.run_observed(triples, name, FPS, keep_keyframes=keep_keyframes, on_signal=on_signal):
                segments.append(seg)
                if on_segment:
                    on_segment(seg)
        else:
            for _ in steps():
                pass
    finally:
        env.close()
    length = n  # steps taken: frames seen - 1
    ep = Episode(env_id, policy.name, seed, total, length, bool(last is not None and last.truncated and not last.terminated),
                 segments, seconds=time.perf_counter() - started)
    if events and segments:
        true_b, true_s = truth_of(env, length + 1)
        ep.scores["mode1"] = event_scores(ep.boundaries, true_b, tiles(ep.boundaries, length + 1), true_s)
        if np.isfinite(hidden[1:]).any():
            # Seg. Mode 2: the controller's hidden-state change, read by the same pipeline as L_E
            # (every level of the hierarchy), in place of the prediction error
            blank, flat = torch.zeros(1, 1, 1), torch.ones(7, 7)
            triples2 = ((SimpleNamespace(index=t, time=t / FPS, image=None), blank,
                         (h, flat) if t > 0 and math.isfinite(h) else None) for t, h in enumerate(hidden))
            b2 = [seg.start_frame for seg in perceiver.run_observed(triples2, "mode2", FPS)][1:]
            ep.mode2_boundaries = b2
            ep.scores["mode2"] = event_scores(b2, true_b, tiles(b2, length + 1), true_s)
    return ep


SCORES = ("strict_f1", "relaxed_f1", "mof", "iou", "mof_label", "iou_label")  # each mode's means in a table row
# a table row of `ease track eval`, every field in this order: the CSV's columns (a row without the
# event scores, or without Mode 2, leaves those cells empty; its JSON object lacks those keys)
TABLE_COLUMNS = ("policy", "env", "episodes", "reward_mean", "reward_std", "length_mean", "length_std", "success_rate",
                 *(f"{mode}_{k}" for mode in ("mode1", "mode2") for k in SCORES))


def summarize(episodes: list[Episode]) -> dict:
    """Mean and std of AR and AL, success rate and the mean event scores of a set of episodes."""
    r = np.array([e.reward for e in episodes])
    ln = np.array([e.length for e in episodes])
    out = {"episodes": len(episodes), "reward_mean": float(r.mean()), "reward_std": float(r.std()),
           "length_mean": float(ln.mean()), "length_std": float(ln.std()),
           "success_rate": float(np.mean([e.success for e in episodes]))}
    for mode in ("mode1", "mode2"):
        rows = [e.scores[mode] for e in episodes if mode in e.scores]
        if rows:
            for k in SCORES:
                out[f"{mode}_{k}"] = float(np.nanmean([row[k] for row in rows]))
    return out
