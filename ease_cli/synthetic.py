"""Small synthetic videos with known event boundaries, for tests and the bundled demo.

Each scene is a smooth random texture with a few shapes moving on it, seen by a
slowly panning camera.  Scenes are joined by hard cuts; optionally the picture freezes
for a while and then resumes.  The truth lists the first frame of every new event.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from .io.annotations import truth_rows


@dataclass
class Truth:
    boundaries: list[int]  # first frame of each event after the first
    kinds: list[str]  # "cut" | "freeze" | "resume"
    frames: int
    fps: float


def _texture(rng, h, w):
    small = rng.integers(0, 255, size=(max(2, h // 24), max(2, w // 24), 3), dtype=np.uint8)
    tex = cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC)
    return cv2.GaussianBlur(tex, (0, 0), 3)


def _scene_frames(rng, n, h, w):
    bg = _texture(rng, h * 2, w * 2)
    shapes = []
    for _ in range(rng.integers(2, 5)):
        shapes.append(dict(
            pos=rng.uniform([0.2 * w, 0.2 * h], [0.8 * w, 0.8 * h]),
            vel=rng.uniform(-3, 3, size=2) * (w / 320),
            r=int(rng.uniform(0.06, 0.14) * min(h, w)),
            color=tuple(int(c) for c in rng.integers(0, 255, 3)),
            square=bool(rng.integers(0, 2)),
        ))
    pan = rng.uniform(-1.5, 1.5, size=2) * (w / 320)
    ox, oy = rng.uniform(0, w / 2), rng.uniform(0, h / 2)
    for t in range(n):
        x0 = int(np.clip(ox + pan[0] * t, 0, w - 1))
        y0 = int(np.clip(oy + pan[1] * t, 0, h - 1))
        img = bg[y0:y0 + h, x0:x0 + w].copy()
        for s in shapes:
            s["pos"] = s["pos"] + s["vel"]
            for k, lim in ((0, w), (1, h)):
                if not 0 < s["pos"][k] < lim:
                    s["vel"][k] *= -1
            cx, cy = int(s["pos"][0]), int(s["pos"][1])
            if s["square"]:
                cv2.rectangle(img, (cx - s["r"], cy - s["r"]), (cx + s["r"], cy + s["r"]), s["color"], -1)
            else:
                cv2.circle(img, (cx, cy), s["r"], s["color"], -1)
        yield img


def fade_gains(n: int, fade: int, fade_in: bool = True, fade_out: bool = True) -> np.ndarray:
    """Per-frame brightness of an ``n``-frame shot that fades in from black over its first ``fade`` frames (0 on
    the first) and out to black over its last ``fade`` (a shot shorter than its fades is dimmer throughout)."""
    gain = np.ones(n)
    k = np.arange(n)
    if fade_in:
        gain = np.minimum(gain, k / fade)
    if fade_out:
        gain = np.minimum(gain, (n - k) / (fade + 1))
    return gain


def make_video(path: str | Path, scenes=(40, 40, 40), freeze: tuple[int, int] | None = None, size=(320, 240),
               fps: float = 25.0, seed: int = 0, fade: int = 0) -> Truth:
    """Write an mp4 (mp4v) and return its truth.

    ``scenes``: frame counts of consecutive shots joined by cuts, or, with ``fade`` > 0, by a fade through black:
    the last ``fade`` frames of a shot darken to black and the first ``fade`` of the next brighten from it (the
    boundary is the next shot's first frame, black).
    ``freeze``: (start, length): from frame ``start`` the previous frame is repeated ``length`` times.
    """
    rng = np.random.default_rng(seed)
    w, h = size
    frames = []
    boundaries, kinds = [], []
    for i, n in enumerate(scenes):
        if i:
            boundaries.append(len(frames))
            kinds.append("cut")
        shot = list(_scene_frames(rng, n, h, w))
        if fade:
            gain = fade_gains(n, fade, fade_in=i > 0, fade_out=i < len(scenes) - 1)
            shot = [(f * g).astype(np.uint8) if g < 1 else f for f, g in zip(shot, gain)]
        frames.extend(shot)
    if freeze:
        start, length = freeze
        held = frames[start - 1]
        frames = frames[:start] + [held] * length + frames[start:]
        boundaries = [b if b < start else b + length for b in boundaries]
        boundaries += [start, start + length]
        kinds += ["freeze", "resume"]
        order = np.argsort(boundaries)
        boundaries = [boundaries[i] for i in order]
        kinds = [kinds[i] for i in order]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    if not writer.isOpened():
        raise RuntimeError(f"cannot write {path}")
    for f in frames:
        writer.write(f)
    writer.release()
    return Truth([int(b) for b in boundaries], kinds, len(frames), fps)


def write_truth_csv(truth: Truth, path: str | Path, video: str) -> None:
    with open(path, "w") as fh:
        fh.write("video,frame,kind\n")
        for row in truth_rows(video, zip(truth.boundaries, truth.kinds)):
            fh.write(",".join(map(str, row)) + "\n")


def make_action_video(path: str | Path, phases=(("move", 40), ("still", 40), ("move", 40), ("turn", 40)),
                      size=(160, 120), fps: float = 25.0, seed: int = 0, speed: float = 1.0, pan: float = 0.0) -> Truth:
    """One continuous shot: a background, and a small square that acts in one part of the view.

    ``phases``: (what, frames) in order.  ``move`` goes right at ``speed`` px per frame,
    ``turn`` goes the other way, ``still`` stands.  ``pan``: the background slides left at
    that many px per frame all through the clip, as under a camera that pans steadily (0: a
    still background).  No cut, no freeze: the only events are the square's changes of
    motion, at the first frame of each phase after the first.
    """
    rng = np.random.default_rng(seed)
    w, h = size
    total = sum(n for _, n in phases)
    bg = _texture(rng, h, w + int(np.ceil(abs(pan) * total)) + 2) if pan else _texture(rng, h, w)
    r = max(4, int(0.07 * min(w, h)))
    x, y = 0.3 * w, 0.5 * h
    color = tuple(int(c) for c in rng.integers(0, 255, 3))
    boundaries, kinds, t = [], [], 0
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    if not writer.isOpened():
        raise RuntimeError(f"cannot write {path}")
    for i, (what, n) in enumerate(phases):
        if i:
            boundaries.append(t)
            kinds.append(what)
        for _ in range(n):
            x += {"move": speed, "turn": -speed, "still": 0.0}[what]
            if pan:  # sub-pixel: a steady slide, not a jump every few frames
                img = cv2.warpAffine(bg, np.float32([[1, 0, -abs(pan) * t], [0, 1, 0]]), (w, h), flags=cv2.INTER_LINEAR)
            else:
                img = bg.copy()
            cv2.rectangle(img, (int(x) - r, int(y) - r), (int(x) + r, int(y) + r), color, -1)
            writer.write(img)
            t += 1
    writer.release()
    return Truth(boundaries, kinds, t, fps)


def make_still_video(path: str | Path, frames: int = 150, size=(160, 120), fps: float = 25.0, seed: int = 0) -> Truth:
    """A frozen picture (one image repeated), compressed: the codec's periodic keyframes are its only change."""
    rng = np.random.default_rng(seed)
    w, h = size
    img = _texture(rng, h, w)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    if not writer.isOpened():
        raise RuntimeError(f"cannot write {path}")
    for _ in range(frames):
        writer.write(img)
    writer.release()
    return Truth([], [], frames, fps)


def retime_mp4(path: str | Path, out: str | Path, seconds_apart: list[float]) -> None:
    """Copy an mp4 of one video track (as OpenCV writes them: moov after mdat) with its frames shown
    ``seconds_apart[i]`` after frame i: a pause in the recording, or a rate that varies, without ffmpeg.
    Rewrites the track's sample durations (``stts``) and the durations that sum them."""
    import struct

    buf = bytearray(Path(path).read_bytes())

    def boxes(start, end):
        i = start
        while i < end:
            size, kind = struct.unpack(">I4s", buf[i:i + 8])
            yield i, size, kind.decode("latin1")
            i += size

    def find(names, start=0, end=None):
        chain, end = [], len(buf) if end is None else end
        for name in names:
            off, size = next((o, s) for o, s, k in boxes(start, end) if k == name)
            chain.append((off, size))
            start, end = off + 8, off + size
        return chain

    mdhd = find(["moov", "trak", "mdia", "mdhd"])[-1][0]
    if buf[mdhd + 8] != 0:
        raise ValueError(f"{path}: a version-1 mdhd; only OpenCV's version-0 files are handled")
    timescale = struct.unpack(">I", buf[mdhd + 20:mdhd + 24])[0]
    deltas = [max(1, round(s * timescale)) for s in seconds_apart]
    chain = find(["moov", "trak", "mdia", "minf", "stbl", "stts"])
    off, size = chain[-1]
    entries = struct.unpack(">I", buf[off + 12:off + 16])[0]
    counts = struct.unpack(f">{2 * entries}I", buf[off + 16:off + 16 + 8 * entries])[0::2]
    if sum(counts) != len(deltas):
        raise ValueError(f"{path}: {sum(counts)} frames, {len(deltas)} durations given")
    runs: list[list[int]] = []
    for d in deltas:
        if runs and runs[-1][1] == d:
            runs[-1][0] += 1
        else:
            runs.append([1, d])
    body = buf[off + 8:off + 12] + struct.pack(">I", len(runs)) + b"".join(struct.pack(">II", c, d) for c, d in runs)
    new = struct.pack(">I4s", 8 + len(body), b"stts") + body
    buf[off:off + size] = new
    for o, s in chain[:-1]:  # the boxes that hold it grow or shrink with it
        buf[o:o + 4] = struct.pack(">I", s + len(new) - size)
    total = sum(deltas)
    mdhd = find(["moov", "trak", "mdia", "mdhd"])[-1][0]
    buf[mdhd + 24:mdhd + 28] = struct.pack(">I", total)
    mvhd = find(["moov", "mvhd"])[-1][0]
    movie = total * struct.unpack(">I", buf[mvhd + 20:mvhd + 24])[0] // timescale
    buf[mvhd + 24:mvhd + 28] = struct.pack(">I", movie)
    tkhd = find(["moov", "trak", "tkhd"])[-1][0]
    buf[tkhd + 28:tkhd + 32] = struct.pack(">I", movie)
    try:
        elst = find(["moov", "trak", "edts", "elst"])[-1][0]
        buf[elst + 16:elst + 20] = struct.pack(">I", movie)
    except StopIteration:  # no edit list
        pass
    Path(out).write_bytes(bytes(buf))
