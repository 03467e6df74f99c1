"""PanCrop: a Gymnasium environment where a pan/tilt/zoom camera sees a crop of a larger scene.

The 2-D stand-in for the paper's UnrealCV-Gym environments (Random Room, City, Urban
City).  Registered as ``ease/Room-L0-v0`` ... ``ease/UrbanCity-L4-v0``: the name picks the
layout (clutter, distractors), L0-L4 the augmentation level (like gym-unrealcv's v0-v4:
L0 plain ... L4 random appearance, lighting, textures, faster target, more noise).

Observation: the view, ``size`` x ``size`` x 3, uint8 RGB.
Actions (discrete, 11):

| id | action | id | action |
|---|---|---|---|
| 0 | stay | 6 | tilt up, fast |
| 1 | pan left, slow | 7 | tilt down, slow |
| 2 | pan left, fast | 8 | tilt down, fast |
| 3 | pan right, slow | 9 | zoom in |
| 4 | pan right, fast | 10 | zoom out |
| 5 | tilt up, slow | | |

``continuous=True``: Box(-1, 1, (3,)): pan, tilt and zoom rates as fractions of the fast speed.

Reward (the 2-D analogue of gym-unrealcv's ``max(1 - |θ|/45 - |d - d*|/d*, -1)``):
θ = (FOV/2) · |offset| in degrees, with offset the target's centre from the view's
centre in half-view units and FOV = 90°; d = the target's height as a fraction of the
view, d* = 0.5.  −1 whenever the target's centre is out of view.
An episode ends after 500 steps (truncated), or when the target has been out of view
for more than 10 consecutive steps (terminated) — the Random Room rule.
"""

from __future__ import annotations

import math
import os

import cv2
import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..errors import EnvError
from . import world as W

DISCRETE = [
    ("stay", 0, 0, 0), ("pan_left_slow", -1, 0, 0), ("pan_left_fast", -3, 0, 0), ("pan_right_slow", 1, 0, 0),
    ("pan_right_fast", 3, 0, 0), ("tilt_up_slow", 0, -1, 0), ("tilt_up_fast", 0, -3, 0), ("tilt_down_slow", 0, 1, 0),
    ("tilt_down_fast", 0, 3, 0), ("zoom_in", 0, 0, 1), ("zoom_out", 0, 0, -1),
]
ACTION_NAMES = [d[0] for d in DISCRETE]
FOV = 90.0
EXPECTED_SIZE = 0.5
MAX_STEPS = 500
LOST_LIMIT = 10
SLOW = 0.012  # of the view's side per step
INERTIA = 0.35  # share of the gap to the commanded velocity closed each step
ZOOM_RATE = 0.03
ZOOM_RANGE = (0.6, 2.2)
CULL_PAD = 3  # view px of rounding and line width beyond an object's extent that culling allows for


def tracking_reward(center, box_height: float, view: int, visible: bool, expected: float = EXPECTED_SIZE, fov: float = FOV) -> float:
    """max(1 - |θ|/45 - |d - d*|/d*, -1); -1 when the target is not in view."""
    if not visible:
        return -1.0
    ox = (center[0] - view / 2) / (view / 2)
    oy = (center[1] - view / 2) / (view / 2)
    theta = fov / 2 * math.hypot(ox, oy)
    d = box_height / view
    return max(1.0 - abs(theta) / 45.0 - abs(d - expected) / expected, -1.0)


class PanCropEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": W.STEPS_PER_SECOND}

    def __init__(self, layout: str = "Room", level: int = 0, size: int = 84, continuous: bool = False,
                 max_steps: int = MAX_STEPS, scene: str | None = None, render_mode: str | None = "rgb_array"):
        if layout not in W.LAYOUTS:
            raise ValueError(f"unknown layout {layout!r}: choose {', '.join(W.LAYOUTS)}")
        if not 0 <= level < len(W.LEVELS):
            raise ValueError(f"level must be 0..{len(W.LEVELS) - 1}")
        self.layout, self.level, self.size = W.LAYOUTS[layout], W.LEVELS[level], int(size)
        self.level_index = level
        self.max_steps = max_steps
        self.render_mode = render_mode
        self.continuous = continuous
        self.scene_source = _SceneSource(scene, self.layout) if scene else None
        self.observation_space = spaces.Box(0, 255, (self.size, self.size, 3), np.uint8)
        self.action_space = spaces.Box(-1.0, 1.0, (3,), np.float32) if continuous else spaces.Discrete(len(DISCRETE))
        self._obs = None
        self.rate_limit = 1.0  # continuous: the top rate; the HIL rig's faster heads raise it
        self.cull = True  # False draws every prop and actor, seen or not (to check that culling changes no frame)

    # ------------------------------------------------------------------ episode
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        lay, lev = self.layout, self.level
        self.t = 0
        self.lost = 0
        if self.scene_source is not None:
            self.background, self.horizon = self.scene_source.first(), 0.45
        else:
            self.background, self.horizon = W.make_background(rng, lay, lev.textures)
        self._pyramid = _pyramid(self.background)
        self.props = W.make_props(rng, lay, self.horizon)
        target_outfit = W.random_outfit(rng) if lev.appearance else W.Outfit((140, 180, 230), (40, 40, 200), (90, 60, 30), False, (30, 30, 40))
        self.actors = []
        n = 1 + lay.distractors
        for i in range(n):
            outfit = target_outfit if (0 < i <= lay.lookalikes) else (target_outfit if i == 0 else W.random_outfit(rng))
            y = float(rng.uniform(self.horizon * lay.height + 120, lay.height - 20))
            motion = float(rng.uniform(1.0, lev.motion)) if i == 0 else 1.0
            x, facing, speed = float(rng.uniform(200, lay.width - 200)), int(rng.choice([-1, 1])), float(rng.uniform(2.0, 4.0))
            script, next_action = W.make_script(rng, MAX_STEPS + 1, motion)
            self.actors.append(W.Actor(x, y, outfit, facing, speed, script, horizon=self.horizon, scene_h=lay.height,
                                       motion=motion, next_action=next_action))
        # scripts never run out: the first MAX_STEPS + 1 steps come from the episode's stream (as they
        # always have, whatever max_steps is), the rest from each actor's own stream, spawned here,
        # as far as anyone asks (action_at, target_boundaries)
        for a, stream in zip(self.actors, rng.spawn(n)):
            a.rng = stream
        tgt = self.actors[0]
        self.view_side = 0.5 * lay.height  # scene px seen at zoom 1
        self.cam = np.array([tgt.x, tgt.y - 0.4 * W.scale_at(tgt.y, self.horizon, lay.height)], float)
        self.vel = np.zeros(2)
        self.zoom, self.zoom_vel = 1.0, 0.0
        self.light_phase = float(rng.uniform(0, 2 * math.pi))
        self.cast = rng.uniform(0.85, 1.15, 3) if lev.lighting else np.ones(3)
        k = 2 * self.size
        noise = rng.normal(0, lev.noise, size=(k, k, 3))
        self._noise_pos = np.clip(noise, 0, 255).astype(np.uint8)
        self._noise_neg = np.clip(-noise, 0, 255).astype(np.uint8)
        self._obs, info = self._render_and_info()
        return self._obs, info

    def step(self, action):
        lay = self.layout
        if self.continuous:
            a = np.clip(np.asarray(action, dtype=np.float64), -self.rate_limit, self.rate_limit)
            cmd_v, cmd_z = np.array([a[0], a[1]]) * 3 * SLOW, float(a[2]) * ZOOM_RATE
        else:
            _, px, py, z = DISCRETE[int(action)]
            cmd_v, cmd_z = np.array([px, py], float) * SLOW, z * ZOOM_RATE
        side = self.view_side / self.zoom
        self.vel += INERTIA * (cmd_v * side - self.vel)  # inertia: the head accelerates, it does not jump
        self.zoom_vel += INERTIA * (cmd_z - self.zoom_vel)
        self.zoom = float(np.clip(self.zoom * (1 + self.zoom_vel), *ZOOM_RANGE))
        self.cam += self.vel
        half = self.view_side / self.zoom / 2
        self.cam[0] = np.clip(self.cam[0], half, lay.width - half)
        self.cam[1] = np.clip(self.cam[1], half, lay.height - half)
        self.t += 1
        for a in self.actors:
            W.advance(a, self.t, lay.width)
        if self.scene_source is not None and self.scene_source.moving:
            self.background = self.scene_source.next()
            self._pyramid = _pyramid(self.background)
        self._obs, info = self._render_and_info()
        self.lost = 0 if info["target_in_view"] else self.lost + 1
        reward = tracking_reward(info["target_center"], info["target_box"][3] - info["target_box"][1], self.size, info["target_in_view"])
        terminated = self.lost > LOST_LIMIT
        truncated = self.t >= self.max_steps
        return self._obs, reward, terminated, truncated, info

    def render(self):
        return None if self._obs is None else self._obs.copy()

    def close(self):
        """Release a ``scene`` video's capture (a later reset opens it again)."""
        if self.scene_source is not None:
            self.scene_source.close()
        super().close()

    # ------------------------------------------------------------------ drawing
    def _to_view(self):
        side = self.view_side / self.zoom
        x0, y0 = self.cam[0] - side / 2, self.cam[1] - side / 2
        s = self.size / side
        return (lambda x, y: ((x - x0) * s, (y - y0) * s)), s

    def _render(self, mask_for: int | None = None):
        to_view, s = self._to_view()
        img = _crop(self._pyramid, self.cam, self.view_side / self.zoom, self.size)
        mask = np.zeros((self.size, self.size), np.uint8) if mask_for is not None else None
        boxes = {}
        # culling: skip what paints no pixel of the view -- judged by the object's whole extent
        # (W.prop_extent / W.actor_extent, plus a few view px of rounding), so it never changes a frame
        side = self.view_side / self.zoom
        pad = CULL_PAD / s
        vx0, vy0 = self.cam[0] - side / 2 - pad, self.cam[1] - side / 2 - pad
        vx1, vy1 = self.cam[0] + side / 2 + pad, self.cam[1] + side / 2 + pad

        def seen(e):
            return e[2] > vx0 and e[0] < vx1 and e[3] > vy0 and e[1] < vy1

        cull = self.cull
        items = [(p.y, "prop", p) for p in self.props if not cull or seen(W.prop_extent(p))]
        for i, a in enumerate(self.actors):
            # the target also within a view's side of the centre, drawn or not: its truth box for
            # controllers steering back to it (info["target_box"]), as before culling went by extent
            if not cull or seen(W.actor_extent(a)) or (i == 0 and abs(a.x - self.cam[0]) <= side):
                items.append((a.y, "actor", i))
        for _, kind, obj in sorted(items, key=lambda it: it[0]):  # painter's algorithm: far to near
            if kind == "prop":
                W.draw_prop(img, obj, to_view, s)
                if mask is not None:  # a prop in front hides what it covers
                    _erase_prop(mask, obj, to_view, s)
            elif mask is not None and obj != mask_for and mask.any():
                # an actor in front of the target hides it too: paint it, then take its pixels out of the mask
                occluder = np.zeros_like(mask)
                boxes[obj] = W.draw_actor(img, self.actors[obj], self.t, to_view, s, occluder)
                mask[occluder > 0] = 0
            else:
                boxes[obj] = W.draw_actor(img, self.actors[obj], self.t, to_view, s, mask if obj == mask_for else None)
        return img, boxes, mask

    def _render_and_info(self):
        img, boxes, _ = self._render()
        lev = self.level
        if lev.lighting:
            g = 1.0 + 0.25 * math.sin(self.light_phase + self.t / 60.0)
            img = cv2.multiply(img, tuple(float(c) * g for c in self.cast) + (0.0,))
        speed = float(np.hypot(*self.vel)) * self.size / (self.view_side / self.zoom)  # view px per step
        k = int(speed)
        if k >= 2:  # motion blur along the pan
            kx, ky = (k, 1) if abs(self.vel[0]) >= abs(self.vel[1]) else (1, k)
            img = cv2.blur(img, (kx, ky))
        ox, oy = self.np_random.integers(0, self.size, size=2)
        img = cv2.subtract(cv2.add(img, self._noise_pos[oy:oy + self.size, ox:ox + self.size]),
                           self._noise_neg[oy:oy + self.size, ox:ox + self.size])
        obs = np.ascontiguousarray(img[..., ::-1])  # BGR drawing -> RGB observation
        box = boxes.get(0) or (-1.0, -1.0, -1.0, -1.0)
        center = ((box[0] + box[2]) / 2, (box[1] + box[3]) / 2)
        in_view = boxes.get(0) is not None and 0 <= center[0] < self.size and 0 <= center[1] < self.size
        info = {
            "step": self.t,
            "target_box": tuple(float(v) for v in box),
            "target_center": tuple(float(v) for v in center),
            "target_in_view": bool(in_view),
            "target_action": self.actors[0].action_at(self.t)[0],
            "actions": [a.action_at(self.t)[0] for a in self.actors],
            "camera": (float(self.cam[0]), float(self.cam[1]), float(self.zoom)),
        }
        return obs, info

    def target_mask(self) -> np.ndarray:
        """255 where the target's own pixels are visible in the current view, after props and
        actors in front of it have hidden their share (for checking the truth)."""
        return self._render(mask_for=0)[2]

    def target_boundaries(self, steps: int) -> list[tuple[int, str]]:
        """(first step, action) of every new action of the target within ``steps`` steps, after step 0."""
        return [(s.start, s.action) for s in self.target_spans(steps) if s.start > 0]

    def target_spans(self, steps: int) -> list[W.ActionSpan]:
        """The target's actions that begin within ``steps`` steps, in order; they tile steps 0 .. steps - 1
        (the last one may run on past it)."""
        return self.actors[0].spans(steps)

    def overview(self, width: int = 480) -> np.ndarray:
        """The whole scene with the view rectangle and the target's box, RGB, for people to watch."""
        lay = self.layout
        s = width / lay.width
        img = cv2.resize(self.background, (width, int(lay.height * s)), interpolation=cv2.INTER_AREA)
        to_scene = lambda x, y: (x * s, y * s)  # noqa: E731
        items = [(p.y, "prop", p) for p in self.props] + [(a.y, "actor", i) for i, a in enumerate(self.actors)]
        box = None
        for _, kind, obj in sorted(items, key=lambda it: it[0]):
            if kind == "prop":
                W.draw_prop(img, obj, to_scene, s)
            else:
                b = W.draw_actor(img, self.actors[obj], self.t, to_scene, s)
                if obj == 0:
                    box = b
        side = self.view_side / self.zoom
        x0, y0 = (self.cam - side / 2) * s
        cv2.rectangle(img, (int(x0), int(y0)), (int(x0 + side * s), int(y0 + side * s)), (0, 255, 255), 2)
        if box:
            cv2.rectangle(img, (int(box[0]), int(box[1])), (int(box[2]), int(box[3])), (0, 0, 255), 1)
        return img[..., ::-1].copy()


def _erase_prop(mask, prop, to_view, s):
    x, y = to_view(prop.x, prop.y)
    w, h = prop.w * s, prop.h * s
    cv2.rectangle(mask, (int(x - w / 2), int(y - h)), (int(x + w / 2), int(y)), 0, -1)


def _pyramid(img, levels: int = 5):
    out = [img]
    for _ in range(levels - 1):
        out.append(cv2.pyrDown(out[-1]))
    return out


def _crop(pyramid, center, side: float, size: int) -> np.ndarray:
    """The square region of ``side`` scene px around ``center``, resampled to size x size."""
    scale = size / side
    level = 0
    while level + 1 < len(pyramid) and scale * 2 ** (level + 1) <= 1.0:
        level += 1  # pick the pyramid level nearest to the output scale: no aliasing, little work
    f = 2 ** level
    s = scale * f
    x0, y0 = (center[0] - side / 2) / f, (center[1] - side / 2) / f
    m = np.array([[s, 0, -x0 * s], [0, s, -y0 * s]], np.float32)
    return cv2.warpAffine(pyramid[level], m, (size, size), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


class _SceneSource:
    """A user's image or video as the backdrop.  A video is streamed, looping: it holds the open
    capture and the current frame only, and reading on past the end starts it again."""

    def __init__(self, path: str, layout: W.Layout):
        self.path, self.size = str(path), (layout.width, layout.height)
        if not os.path.isfile(self.path):
            raise EnvError(f"{self.path}: no such file (--scene takes an image or a video)")
        if os.path.getsize(self.path) == 0:
            raise EnvError(f"{self.path}: file is empty (--scene takes an image or a video)")
        img = cv2.imread(self.path)
        self.cap, self.index = None, 0  # the capture and the index of the current frame in the video
        self.moving = img is None
        if img is not None:
            self.current = cv2.resize(img, self.size, interpolation=cv2.INTER_AREA)
        else:
            self.current = self._open()

    def _open(self) -> np.ndarray:
        """(Re)open the video at its first frame and return that frame."""
        self.close()
        self.cap = cv2.VideoCapture(self.path)
        ok, f = self.cap.read() if self.cap.isOpened() else (False, None)
        if not ok:
            self.close()
            raise EnvError(f"{self.path}: not an image or a video OpenCV can read")
        self.index = 0
        return cv2.resize(f, self.size, interpolation=cv2.INTER_AREA)

    def first(self) -> np.ndarray:
        """The backdrop at the start of an episode: a video's first frame."""
        if self.moving and (self.cap is None or self.index != 0):
            self.current = self._open()
        return self.current.copy()

    def next(self) -> np.ndarray:
        """The backdrop one step on: a video's next frame, its first after its last."""
        if self.moving:
            ok, f = self.cap.read() if self.cap is not None else (False, None)
            if ok:
                self.index += 1
                self.current = cv2.resize(f, self.size, interpolation=cv2.INTER_AREA)
            elif self.index == 0 and self.cap is not None:  # a video of one frame: a still
                self.moving = False
                self.close()
            else:
                self.current = self._open()
        return self.current.copy()

    def close(self) -> None:
        if self.cap is not None:
            self.cap.release()
            self.cap = None
