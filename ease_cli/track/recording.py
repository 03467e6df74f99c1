"""Recording the simulator: clips with exact event truth, and agent runs for people to watch."""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import gymnasium as gym
import numpy as np

from ..io.annotations import truth_rows
from . import ENV_IDS
from .env import ACTION_NAMES, PanCropEnv


def make_env(env_id: str, size: int, scene: str | None = None) -> PanCropEnv:
    if env_id not in ENV_IDS:
        raise ValueError(f"unknown environment {env_id!r}: see `ease sim list`")
    return gym.make(env_id, size=size, scene=scene, disable_env_checker=True).unwrapped


def follow_action(info: dict, size: int) -> int:
    """A simple oracle controller on the truth: pan/tilt towards the target, zoom to its expected size."""
    if not info["target_in_view"]:
        return 0
    cx, cy = info["target_center"]
    dx, dy = (cx - size / 2) / (size / 2), (cy - size / 2) / (size / 2)
    if abs(dx) >= abs(dy) and abs(dx) > 0.12:
        return ACTION_NAMES.index(("pan_right" if dx > 0 else "pan_left") + ("_fast" if abs(dx) > 0.45 else "_slow"))
    if abs(dy) > 0.15:
        return ACTION_NAMES.index(("tilt_down" if dy > 0 else "tilt_up") + ("_fast" if abs(dy) > 0.45 else "_slow"))
    h = (info["target_box"][3] - info["target_box"][1]) / size
    if h < 0.35:
        return ACTION_NAMES.index("zoom_in")
    if h > 0.7:
        return ACTION_NAMES.index("zoom_out")
    return 0


def camera_action(mode: str, t: int, info: dict, size: int) -> int:
    if mode == "fixed":
        return 0
    if mode == "scripted":  # slow sweeps left and right, four seconds each
        return ACTION_NAMES.index("pan_right_slow" if (t // 100) % 2 == 0 else "pan_left_slow")
    if mode == "follow":
        return follow_action(info, size)
    raise ValueError(f"unknown camera mode {mode!r}: choose fixed, scripted or follow")


def _writer(path: Path, size: tuple[int, int], fps: float):
    from ..io.outputs import OutputError

    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
    if not w.isOpened():
        raise OutputError(f"{path}: cannot write a video there (OpenCV's writer refused it)")
    return w


ABSENT = "absent"  # the label of the frames the target is not in view in


def visible_segments(spans, in_view) -> list[tuple[int, int, str]]:
    """The truth a viewer of the clip can see: (start_frame, end_frame inclusive, label) tiling its frames.

    ``in_view[t]`` is ``info["target_in_view"]`` at frame t (frame 0: what ``reset`` gave), so the
    clip has ``len(in_view)`` frames; ``spans`` are the target's scripted actions over them
    (``env.target_spans(len(in_view))``).  A frame the target is in view in is labelled with its
    action, any other ``absent``: the script goes on out of view (a fixed camera loses the target
    as it walks off), but actions nobody can see are not in the truth, and leaving and entering
    the view are boundaries.  The boundaries are the segments' starts after frame 0 (where the
    label changes), each of the kind of the segment it starts.  The benchmark's truth
    (benchmarks/event_clips.py, ``visible_truth``) is this function's."""
    seen = np.asarray(in_view, dtype=bool)
    n = len(seen)
    if not n:
        return []
    label = np.empty(n, object)
    for s in spans:
        label[s.start:min(s.end, n)] = s.action
    label[~seen] = ABSENT
    starts = [0] + [t for t in range(1, n) if label[t] != label[t - 1]]
    return [(a, b - 1, str(label[a])) for a, b in zip(starts, starts[1:] + [n])]


def render_clip(env_id: str, seed: int, steps: int, out: str | Path, camera: str = "follow", size: int = 224,
                scene: str | None = None, on_step=None, written: dict | None = None) -> Path:
    """Write OUT (mp4), OUT.gt.csv (the true boundaries of what the camera sees of the target:
    video,frame,kind; a clip with none has one row at frame 0, which is never a boundary) and OUT.segments.csv (the same as labelled segments: video,start_frame,end_frame,label).

    The truth is the visible one (``visible_segments``): the target's action in the frames it is in
    view in, ``absent`` in the others; a boundary wherever that label changes (``kind``: the new label).
    It covers the frames the clip holds: all ``steps`` of them, or, when a Ctrl-C (or an
    error) cuts the rendering short, the frames written until then.  ``written["frames"]`` (when
    given) counts them as they are written, for the caller to say what was kept."""
    out = Path(out)
    env = make_env(env_id, size, scene)
    obs, info = env.reset(seed=seed)
    writer = _writer(out, (size, size), env.metadata["render_fps"])
    truth = out.with_suffix(".gt.csv")
    written = {} if written is None else written
    written["frames"] = 0
    in_view = [info["target_in_view"]]  # frame t's, read before the frame is written: never shorter than the clip
    # Each frame is counted just before it is written: a Ctrl-C is raised between two Python steps, so one that
    # comes while the (C) write runs is raised after it returns -- counted after the write, that frame would be
    # in the file and not in its truth.
    try:
        written["frames"] = 1
        writer.write(obs[..., ::-1])
        if on_step:  # called once per frame written, the first included
            on_step(0)
        for t in range(1, steps):  # a clip is as long as asked, not an episode: truncation is ignored
            obs, _r, _term, _trunc, info = env.step(camera_action(camera, t, info, size))
            in_view.append(info["target_in_view"])
            written["frames"] = t + 1
            writer.write(obs[..., ::-1])
            if on_step:
                on_step(t)
    finally:
        writer.release()
        env.close()  # a scene video's capture; the truth below needs only the scripts and in_view
        n = written["frames"]  # the frames in the file: the truth says nothing of frames it does not hold
        segments = visible_segments(env.target_spans(n), in_view[:n]) if n else []
        with open(truth, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["video", "frame", "kind"])
            w.writerows(truth_rows(out.name, [(start, label) for start, _end, label in segments[1:]]))
        with open(out.with_suffix(".segments.csv"), "w", newline="") as fh:  # labelled, for MoF / IoU
            w = csv.writer(fh)
            w.writerow(["video", "start_frame", "end_frame", "label"])
            for start, end, label in segments:
                w.writerow([out.name, start, end, label])
    return truth


def play(env_id: str, policy: str, out: str | Path, seed: int = 0, steps: int = 500, size: int = 224,
         scene: str | None = None, on_step=None) -> dict:
    """Record what the agent sees beside an overview of the scene; returns episode statistics."""
    out = Path(out)
    env = make_env(env_id, size, scene)
    env.max_steps = steps  # the step cap is the one asked for, not the simulator's default 500
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    policy = policy.lower()
    over = env.overview()
    scale = size / over.shape[0]
    ow = int(over.shape[1] * scale)
    writer = _writer(out, (size + ow, size), env.metadata["render_fps"])
    total, n = 0.0, 0
    try:
        for t in range(steps):
            if policy == "random":
                action = int(rng.integers(0, env.action_space.n))
            elif policy == "follow":
                action = follow_action(info, size)
            else:
                raise ValueError(f"unknown policy {policy!r}: choose random or follow")
            obs, r, term, trunc, info = env.step(action)
            total += r
            n += 1
            panel = cv2.resize(env.overview(), (ow, size), interpolation=cv2.INTER_AREA)
            frame = np.concatenate([obs, panel], axis=1)[..., ::-1].copy()
            cv2.putText(frame, f"t={env.t} r={r:+.2f} sum={total:+.1f} {ACTION_NAMES[action]}", (4, 14),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
            writer.write(frame)
            if on_step:
                on_step(t)
            if term or trunc:
                break
    finally:
        writer.release()
        env.close()
    return {"steps": n, "return": total, "terminated": bool(term), "truncated": bool(trunc)}
