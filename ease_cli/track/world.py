"""The 2-D world of the panning-crop simulator: a scene larger than the view, props, and
person-like actors with scripted actions.

Everything is drawn with OpenCV primitives directly at the observation's resolution,
so a step costs well under a millisecond at 84x84.  All randomness comes from the
``numpy.random.Generator`` handed in, so a seed reproduces a world bit for bit.

Coordinates: scene pixels, x to the right, y down.  The floor starts at the horizon
``horizon * H``; an actor standing at floor height y is drawn with height
``scale(y)`` — the perspective of a camera looking across a room or a street.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import cv2
import numpy as np

ACTIONS = ("walk", "stop", "turn", "sit", "stand_up", "wave", "bend", "carry")
# seconds each action lasts (min, max) at 25 steps per second
DURATION = {"walk": (2.0, 4.0), "stop": (1.0, 2.0), "turn": (0.6, 0.8), "sit": (0.8, 1.0), "stand_up": (0.8, 1.0),
            "wave": (1.5, 2.5), "bend": (1.0, 1.4), "carry": (2.0, 4.0)}
STEPS_PER_SECOND = 25


@dataclass
class Layout:
    """What one named environment looks like."""

    name: str
    outdoor: bool
    props: int  # furniture / street furniture
    distractors: int
    lookalikes: int  # distractors dressed like the target
    width: int = 1600
    height: int = 900


LAYOUTS = {
    "Room": Layout("Room", outdoor=False, props=6, distractors=1, lookalikes=0),
    "City": Layout("City", outdoor=True, props=14, distractors=3, lookalikes=1),
    "UrbanCity": Layout("UrbanCity", outdoor=True, props=26, distractors=6, lookalikes=2),
}


@dataclass
class Level:
    """Augmentation levels, after gym-unrealcv's v0-v4."""

    appearance: bool  # randomise clothing of target and distractors every episode
    lighting: bool  # brightness / colour cast drift during the episode
    textures: bool  # random background textures instead of the layout's own
    motion: float  # speed multiplier range of the target (and how erratic it is)
    noise: float  # sensor noise std (0-255 scale)


LEVELS = [
    Level(False, False, False, 1.0, 2.0),
    Level(True, False, False, 1.0, 3.0),
    Level(True, True, False, 1.2, 4.0),
    Level(True, True, True, 1.4, 5.0),
    Level(True, True, True, 1.8, 6.0),
]


def _texture(rng, h, w, cell, base, spread):
    small = np.clip(base + rng.normal(0, spread, size=(max(2, h // cell), max(2, w // cell), 3)), 0, 255).astype(np.uint8)
    return cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)


def make_background(rng, layout: Layout, random_textures: bool) -> tuple[np.ndarray, float]:
    """The static far part of the scene; returns (image BGR uint8, horizon as a fraction of height)."""
    W, H = layout.width, layout.height
    horizon = 0.42 if layout.outdoor else 0.38
    hy = int(horizon * H)
    img = np.zeros((H, W, 3), np.uint8)
    if random_textures:
        img[:] = _texture(rng, H, W, int(rng.integers(6, 40)), rng.uniform(40, 220, 3), 40)
        return img, horizon
    if layout.outdoor:
        img[:hy] = _texture(rng, hy, W, 60, np.array([220, 190, 150]), 8)  # sky (BGR)
        x = 0
        while x < W:  # facades
            bw = int(rng.integers(120, 260))
            top = int(rng.integers(int(0.05 * H), hy - 40))
            color = rng.uniform(60, 200, 3)
            img[top:hy, x:x + bw] = _texture(rng, hy - top, min(bw, W - x), 10, color, 12)
            for wy in range(top + 20, hy - 30, 45):  # windows
                for wx in range(x + 15, x + bw - 30, 40):
                    cv2.rectangle(img, (wx, wy), (wx + 20, wy + 26), tuple(int(c) for c in rng.uniform(30, 90, 3)), -1)
            x += bw
        img[hy:] = _texture(rng, H - hy, W, 8, np.array([110, 110, 115]), 10)  # asphalt
        for sx in range(0, W, 160):  # lane marks
            cv2.rectangle(img, (sx, int(0.8 * H)), (sx + 80, int(0.8 * H) + 8), (220, 220, 220), -1)
    else:
        wall = rng.uniform(120, 220, 3)
        img[:hy] = _texture(rng, hy, W, 30, wall, 6)
        for x in range(0, W, int(rng.integers(40, 90))):  # wallpaper stripes
            cv2.line(img, (x, 0), (x, hy), tuple(int(c) for c in wall * 0.85), 2)
        floor = rng.uniform(60, 160, 3)
        img[hy:] = _texture(rng, H - hy, W, 12, floor, 10)
        for y in range(hy, H, 40):  # floor boards
            cv2.line(img, (0, y), (W, y), tuple(int(c) for c in floor * 0.8), 1)
        for _ in range(3):  # pictures and windows on the wall
            x0, y0 = int(rng.integers(0, W - 200)), int(rng.integers(40, hy - 160))
            cv2.rectangle(img, (x0, y0), (x0 + int(rng.integers(90, 200)), y0 + int(rng.integers(70, 150))),
                          tuple(int(c) for c in rng.uniform(20, 250, 3)), -1)
    return img, horizon


@dataclass
class Prop:
    kind: str  # table, plant, box, bench, lamp, car, bin
    x: float
    y: float  # floor contact point (scene px)
    w: float
    h: float
    color: tuple


def make_props(rng, layout: Layout, horizon: float) -> list[Prop]:
    W, H = layout.width, layout.height
    kinds = ("car", "bench", "bin", "lamp", "box") if layout.outdoor else ("table", "plant", "box", "chair", "cabinet")
    props = []
    for _ in range(layout.props):
        y = float(rng.uniform(horizon * H + 40, H - 10))
        s = scale_at(y, horizon, H) / 160.0  # props shrink with distance like actors
        kind = str(rng.choice(kinds))
        w, h = {"car": (260, 110), "bench": (150, 55), "bin": (40, 70), "lamp": (14, 260), "box": (70, 60),
                "table": (170, 80), "plant": (50, 120), "chair": (60, 95), "cabinet": (90, 150)}[kind]
        props.append(Prop(kind, float(rng.uniform(0, W)), y, w * s, h * s, tuple(int(c) for c in rng.uniform(30, 230, 3))))
    return props


def scale_at(y_floor: float, horizon: float, H: int) -> float:
    """Actor height in scene px for feet at floor height y: grows linearly from the horizon."""
    t = (y_floor - horizon * H) / ((1 - horizon) * H)
    return 60.0 + 260.0 * max(0.0, t)


@dataclass
class Outfit:
    skin: tuple
    shirt: tuple
    pants: tuple
    stripes: bool
    hair: tuple


def random_outfit(rng) -> Outfit:
    skin = tuple(int(c) for c in rng.choice([(140, 180, 230), (100, 140, 200), (60, 90, 140), (40, 60, 100)]))
    return Outfit(skin, tuple(int(c) for c in rng.uniform(20, 240, 3)), tuple(int(c) for c in rng.uniform(20, 200, 3)),
                  bool(rng.integers(0, 2)), tuple(int(c) for c in rng.uniform(10, 90, 3)))


@dataclass
class ActionSpan:
    """One action of an actor's script: steps start .. end - 1."""

    action: str
    start: int  # step
    end: int  # exclusive


FOLLOWS = {"walk": ["stop", "turn", "wave", "bend"], "stop": ["walk", "wave", "sit", "bend", "turn"],
           "turn": ["walk", "stop"], "sit": ["stand_up"], "stand_up": ["walk", "stop", "wave"],
           "wave": ["walk", "stop"], "bend": ["carry", "stop"], "carry": ["stop", "walk", "turn"]}


def _span(rng, action: str, start: int, motion: float) -> ActionSpan:
    lo, hi = DURATION[action]
    n = int(rng.uniform(lo, hi) * STEPS_PER_SECOND / (motion if action in ("walk", "carry") else 1.0))
    return ActionSpan(action, start, start + max(8, n))


def make_script(rng, steps: int, motion: float) -> tuple[list[ActionSpan], str]:
    """A plausible sequence of actions covering ``steps`` steps, and the action that comes next."""
    seq, a = [], "walk"
    while not seq or seq[-1].end < steps:
        seq.append(_span(rng, a, seq[-1].end if seq else 0, motion))
        a = str(rng.choice(FOLLOWS[a]))
    return seq, a


@dataclass
class Actor:
    x: float
    y: float  # feet on the floor
    outfit: Outfit
    facing: int  # +1 right, -1 left
    speed: float  # scene px per step while walking, before perspective
    script: list[ActionSpan] = field(default_factory=list)
    carrying: bool = False
    motion: float = 1.0  # speed multiplier (the target's, from the level)
    horizon: float = 0.4  # of the scene the actor stands in (for perspective)
    scene_h: int = 900
    turned: bool = False
    # the script goes on for as long as anyone asks: past its end, ``rng`` draws the next spans,
    # starting with ``next_action`` (without an rng the last action repeats)
    rng: np.random.Generator | None = field(default=None, repr=False, compare=False)
    next_action: str = "walk"

    def extend_to(self, steps: int) -> None:
        """Make the script cover steps 0 .. steps - 1 (a no-op without an rng)."""
        while self.rng is not None and (not self.script or self.script[-1].end < steps):
            s = _span(self.rng, self.next_action, self.script[-1].end if self.script else 0, self.motion)
            self.script.append(s)
            self.next_action = str(self.rng.choice(FOLLOWS[s.action]))

    def spans(self, steps: int) -> list[ActionSpan]:
        """The spans that begin before ``steps`` (the last one may run past it)."""
        self.extend_to(steps)
        return self.script[:bisect.bisect_left(self.script, steps, key=_start)]

    def action_at(self, t: int) -> tuple[str, float]:
        """(action, phase in [0, 1)) at step t, drawing the script on as far as t if need be."""
        self.extend_to(t + 1)
        i = bisect.bisect_right(self.script, t, key=_start) - 1
        if i >= 0 and t < self.script[i].end:
            s = self.script[i]
            return s.action, (t - s.start) / max(1, s.end - s.start)
        return self.script[-1].action, 0.0  # past the end of a script without an rng: its last action


def _start(span: ActionSpan) -> int:
    return span.start


def advance(actor: Actor, t: int, W: int):
    """Move an actor by one step of its script."""
    action, phase = actor.action_at(t)
    if action in ("walk", "carry"):
        actor.x += actor.facing * actor.speed * actor.motion
        if actor.x < 40 or actor.x > W - 40:  # the script's walls: turn around at the scene's edge
            actor.facing *= -1
            actor.x = float(np.clip(actor.x, 40, W - 40))
    if action == "turn" and phase >= 0.5 and not actor.turned:
        actor.facing *= -1
        actor.turned = True
    if action != "turn":
        actor.turned = False
    if action == "bend" and phase > 0.6:
        actor.carrying = True  # picked something up
    if action == "stop" and phase > 0.9:  # and put it down
        actor.carrying = False


def pose(action: str, phase: float, t: int) -> dict:
    """Joint angles (radians) and body offsets for an action at a phase."""
    swing = math.sin(t * 0.45)
    p = {"leg_l": 0.0, "leg_r": 0.0, "knee": 0.0, "arm_l": 0.15, "arm_r": -0.15, "lift_r": 0.0, "bend": 0.0, "drop": 0.0,
         "squash": 1.0}
    if action in ("walk", "carry"):
        p["leg_l"], p["leg_r"] = 0.45 * swing, -0.45 * swing
        p["arm_l"], p["arm_r"] = -0.4 * swing, 0.4 * swing
        if action == "carry":
            p["arm_l"] = p["arm_r"] = -1.2
    elif action == "turn":
        p["squash"] = 0.35 + 0.65 * abs(math.cos(math.pi * phase))
    elif action in ("sit", "stand_up"):
        k = phase if action == "sit" else 1 - phase
        p["drop"], p["knee"] = 0.3 * k, 1.4 * k
    elif action == "wave":
        p["lift_r"] = 2.6 + 0.5 * math.sin(t * 0.8)
    elif action == "bend":
        p["bend"] = 1.1 * math.sin(math.pi * min(1.0, phase * 1.2))
        p["arm_r"] = -0.2 - 0.9 * math.sin(math.pi * phase)
    return p


def draw_actor(img, actor: Actor, t: int, to_view, zoom: float, mask=None) -> tuple[float, float, float, float] | None:
    """Draw one actor into the view image; returns its bounding box (x0, y0, x1, y1) in view px, or None if not visible.

    ``to_view(x, y)`` maps scene px to view px; ``zoom`` is view px per scene px.
    ``mask`` (optional, uint8 HxW) receives 255 on every pixel this actor paints.
    """
    action, phase = actor.action_at(t)
    P = pose(action, phase, t)
    h = scale_at(actor.y, actor.horizon, actor.scene_h) * zoom
    if h < 2:
        return None
    fx, fy = to_view(actor.x, actor.y)
    fy -= P["drop"] * h
    leg, torso, head_r = 0.46 * h, 0.34 * h, 0.09 * h
    thick = max(1, int(0.07 * h))
    hip = np.array([fx, fy - leg])
    bend = P["bend"] * actor.facing
    neck = hip + torso * np.array([math.sin(bend) * P["squash"], -math.cos(bend)])
    head = neck + head_r * 1.2 * np.array([math.sin(bend), -math.cos(bend)])
    o = actor.outfit
    pts = []

    def seg(a, b, color, th):
        ia, ib = (int(round(a[0])), int(round(a[1]))), (int(round(b[0])), int(round(b[1])))
        cv2.line(img, ia, ib, color, th, cv2.LINE_AA)
        if mask is not None:
            cv2.line(mask, ia, ib, 255, th)
        pts.extend([a, b])

    for side, key in ((-1, "leg_l"), (1, "leg_r")):  # legs: thigh then shin
        ang = P[key]
        knee = hip + 0.5 * leg * np.array([math.sin(ang) * P["squash"] + 0.05 * side, math.cos(ang)])
        if P["knee"]:
            knee = hip + 0.5 * leg * np.array([actor.facing * math.sin(P["knee"]), math.cos(P["knee"])])
        foot = knee + 0.5 * leg * np.array([math.sin(ang) * P["squash"], 1.0])
        seg(hip, knee, o.pants, thick)
        seg(knee, foot, o.pants, thick)
    shoulder = neck + 0.1 * torso * np.array([math.sin(bend), math.cos(bend)])
    # torso: a filled trapezoid, shoulders wider than hips, narrower when turning side-on
    axis = (neck - hip) / max(1e-6, float(np.linalg.norm(neck - hip)))
    across = np.array([-axis[1], axis[0]]) * P["squash"]
    quad = np.array([hip - across * 1.1 * thick, hip + across * 1.1 * thick,
                     neck + across * 1.6 * thick, neck - across * 1.6 * thick])
    q = np.round(quad).astype(np.int32)
    cv2.fillConvexPoly(img, q, o.shirt, cv2.LINE_AA)
    if mask is not None:
        cv2.fillConvexPoly(mask, q, 255)
    pts.extend(list(quad))
    if action == "bend" and phase < 0.6:  # the thing about to be picked up, on the floor
        obj = np.array([fx + actor.facing * 0.25 * h, fy])
        o0 = (int(obj[0] - 0.09 * h), int(obj[1] - 0.12 * h))
        o1 = (int(obj[0] + 0.09 * h), int(obj[1]))
        cv2.rectangle(img, o0, o1, (40, 110, 170), -1)
    if o.stripes:
        for k in (0.3, 0.55, 0.8):
            a = hip + k * (neck - hip)
            seg(a - np.array([thick * P["squash"], 0]), a + np.array([thick * P["squash"], 0]), tuple(255 - c for c in o.shirt), 1)
    arm = 0.36 * h
    for key in ("arm_l", "arm_r"):
        ang = P[key] + (P["lift_r"] if key == "arm_r" else 0.0)
        hand = shoulder + arm * np.array([actor.facing * math.sin(ang) * P["squash"], math.cos(ang)])
        seg(shoulder, hand, o.shirt, max(1, int(thick * 0.8)))
        seg(hand, hand, o.skin, max(1, int(thick * 0.9)))
    if actor.carrying:
        box = shoulder + arm * np.array([actor.facing * 0.5, 0.6])
        b0 = (int(box[0] - 0.09 * h), int(box[1] - 0.07 * h))
        b1 = (int(box[0] + 0.09 * h), int(box[1] + 0.07 * h))
        cv2.rectangle(img, b0, b1, (40, 110, 170), -1)
        if mask is not None:
            cv2.rectangle(mask, b0, b1, 255, -1)
        pts.extend([np.array(b0, float), np.array(b1, float)])
    c = (int(round(head[0])), int(round(head[1])))
    r = max(1, int(round(head_r)))
    cv2.circle(img, c, r, o.skin, -1, cv2.LINE_AA)
    cv2.ellipse(img, c, (r, max(1, r // 2)), 0, 180, 360, o.hair, -1)
    if mask is not None:
        cv2.circle(mask, c, r, 255, -1)
    pts.extend([head - head_r, head + head_r])
    a = np.array(pts)
    pad = thick / 2 + 1
    return (float(a[:, 0].min() - pad), float(a[:, 1].min() - pad), float(a[:, 0].max() + pad), float(a[:, 1].max() + pad))


def prop_extent(p: Prop) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1) in scene px holding every pixel ``draw_prop`` paints, but for a
    view pixel or two of rounding: a lamp's globe and a plant's leaves reach past w/2 and
    above h, a box's outline reaches past its sides."""
    if p.kind == "lamp":
        return p.x - 1.5 * p.w, p.y - p.h - 1.5 * p.w, p.x + 1.5 * p.w, p.y
    if p.kind == "plant":
        return p.x - 0.6 * p.w, p.y - 0.6 * p.h - 0.6 * p.w, p.x + 0.6 * p.w, p.y
    border = 0.0 if p.kind in ("table", "bench", "car") else 0.02 * p.w
    return p.x - 0.5 * p.w - border, p.y - p.h - border, p.x + 0.5 * p.w + border, p.y + border


def actor_extent(a: Actor) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1) in scene px holding every pixel ``draw_actor`` paints, in any pose, but
    for a view pixel or two of rounding: an arm raised to wave reaches above the head, a bent
    torso and a stretched arm reach well to the side."""
    h = scale_at(a.y, a.horizon, a.scene_h)
    return a.x - 0.9 * h, a.y - 1.3 * h, a.x + 0.9 * h, a.y + 0.1 * h


def draw_prop(img, p: Prop, to_view, zoom: float):
    x, y = to_view(p.x, p.y)
    w, h = p.w * zoom, p.h * zoom
    if w < 1 or h < 1:
        return
    x0, y0, x1, y1 = int(x - w / 2), int(y - h), int(x + w / 2), int(y)
    dark = tuple(int(c * 0.6) for c in p.color)
    if p.kind in ("table", "bench"):
        cv2.rectangle(img, (x0, y0), (x1, y0 + max(1, int(h * 0.2))), p.color, -1)
        for lx in (x0 + int(w * 0.08), x1 - int(w * 0.12)):
            cv2.rectangle(img, (lx, y0), (lx + max(1, int(w * 0.05)), y1), dark, -1)
    elif p.kind == "plant":
        cv2.rectangle(img, (x0 + int(w * 0.25), y1 - int(h * 0.3)), (x1 - int(w * 0.25), y1), (40, 70, 140), -1)
        cv2.circle(img, (int(x), y1 - int(h * 0.6)), max(1, int(w * 0.6)), (40, 140, 50), -1)
    elif p.kind == "lamp":
        cv2.rectangle(img, (x0, y0), (x1, y1), (60, 60, 60), -1)
        cv2.circle(img, (int(x), y0), max(1, int(w * 1.5)), (150, 230, 250), -1)
    elif p.kind == "car":
        cv2.rectangle(img, (x0, y0 + int(h * 0.35)), (x1, y1 - int(h * 0.15)), p.color, -1)
        cv2.rectangle(img, (x0 + int(w * 0.2), y0), (x1 - int(w * 0.25), y0 + int(h * 0.4)), dark, -1)
        for wx in (x0 + int(w * 0.2), x1 - int(w * 0.2)):
            cv2.circle(img, (wx, y1 - int(h * 0.15)), max(1, int(h * 0.15)), (20, 20, 20), -1)
    else:  # box, bin, chair, cabinet
        cv2.rectangle(img, (x0, y0), (x1, y1), p.color, -1)
        cv2.rectangle(img, (x0, y0), (x1, y1), dark, max(1, int(w * 0.04)))
