"""OpenCV single-object trackers driving the camera through the shared PID.

A tracker is initialised on the first frame from the target's box -- ``init_box``
(x0, y0, x1, y1 in view pixels, for a real camera) or else the simulator's
``state.info["target_box"]`` at ``reset`` -- and from then on sees only the images
(acting never reads the truth).  Each step the tracked box goes through
:class:`~.pid.BoxPID`: pan/tilt onto its centre and, for the trackers whose box follows
the target's scale, zoom towards d* = 0.5.  When the tracker reports a failure (or
OpenCV raises) the policy holds its last command for ``hold`` steps, then stays.

``upsample``: the view is only 84 x 84, too few pixels for the trackers' features; the
frame is enlarged by this factor (bilinear) before tracking.  It matters: MIL's return on
City-L0 grows 2.7x from upsample 1 to 3 (table below).  Each tracker's default is its best
measured setting.

MIL (``cv2.TrackerMIL_create``) and CamShift (``cv2.CamShift`` on a hue histogram of the
initial box) come with opencv-python-headless.  KCF, CSRT, MOSSE and TLD live only in
opencv-contrib-python-headless; without it, building their policy raises PolicyError.

Measured on the 20 tuning seeds 1000-1019 of Room-L0 and City-L0 (500-step cap; SR = share
of episodes reaching the cap, AR = mean summed reward; simulator of commit 10d1869; KCF,
CSRT, MOSSE and TLD with opencv-contrib-python-headless 4.14.0.94 in a separate
environment).  **Bold**: the pinned default.

| tracker | upsample | zoom | Room SR | Room AR | City SR | City AR |
|---|---|---|---|---|---|---|
| mil | 1 | no | 0.55 | 153.3 | 0.30 | 80.5 |
| mil | 2 | no | 0.80 | 242.0 | 0.60 | 206.3 |
| mil | **3** | no | 0.85 | 228.8 | 0.75 | 220.3 |
| camshift | 1 | no | 0.20 | 47.0 | 0.40 | 101.6 |
| camshift | 2 | no | 0.10 | 42.4 | 0.45 | 141.0 |
| camshift | 3 | no | 0.15 | 48.5 | 0.45 | 146.2 |
| camshift | 1 | yes | 0.40 | 65.9 | 0.30 | 86.8 |
| camshift | **2** | **yes** | 0.45 | 86.7 | 0.50 | 127.5 |
| camshift | 3 | yes | 0.30 | 74.8 | 0.55 | 111.4 |
| kcf | 1 | no | 0.75 | 217.7 | 0.50 | 180.1 |
| kcf | 2 | no | 0.85 | 243.8 | 0.55 | 187.6 |
| kcf | **3** | no | 0.90 | 256.1 | 0.65 | 197.5 |
| mosse | 1 | no | 0.10 | 20.6 | 0.05 | 27.6 |
| mosse | 2 | no | 0.55 | 139.6 | 0.40 | 120.6 |
| mosse | **3** | no | 0.70 | 186.0 | 0.35 | 133.6 |
| csrt | 1 | yes | 0.95 | 223.3 | 0.75 | 213.4 |
| csrt | **2** | yes | 1.00 | 301.5 | 0.75 | 236.0 |
| tld | 1 | yes | 0.80 | 104.4 | 0.40 | 67.7 |
| tld | **2** | yes | 0.90 | 209.0 | 0.75 | 214.7 |

(CSRT and TLD at upsample 3 were not measured: 0.1-0.2 s a step on 2 cores.)  CamShift's
histogram (16 hue bins, S >= 60, V >= 32) was kept: 32 bins or S >= 100 moved SR by
<= 0.15 either way, within the noise of 20 seeds.  For scale, on the same seeds and
environments (Room / City, SR / AR; on a later simulator that differs from 10d1869 in rare
frames only): oracle 1.00 / 361.6, 1.00 / 366.0; greedy (real perception) 0.95 / 208.0,
0.55 / 160.8; still 0.10 / 20.5, 0.00 / 18.8; random 0.10 / 24.1, 0.00 / 22.6.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np

from ...errors import PolicyError
from .base import State
from .pid import STAY, BoxPID, PIDConfig

CONTRIB_HINT = "needs opencv-contrib-python-headless (which must not share an environment with opencv-python-headless)"


class CamShiftTracker:
    """CamShift on the back-projection of the initial box's hue histogram, with the
    ``init`` / ``update`` interface of OpenCV's trackers (boxes as x, y, w, h)."""

    def __init__(self, bins: int = 16, min_saturation: int = 60, min_value: int = 32):
        self.bins, self.lo = bins, np.array((0, min_saturation, min_value), np.uint8)
        self.hi = np.array((180, 255, 255), np.uint8)
        self.criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 10, 1)

    def _hsv(self, frame_bgr):
        hsv = cv2.cvtColor(frame_bgr, cv2.COLOR_BGR2HSV)
        return hsv, cv2.inRange(hsv, self.lo, self.hi)

    def init(self, frame_bgr, box) -> None:
        x, y, w, h = (int(v) for v in box)
        hsv, mask = self._hsv(frame_bgr)
        roi, roi_mask = hsv[y:y + h, x:x + w], mask[y:y + h, x:x + w]
        self.hist = cv2.calcHist([roi], [0], roi_mask, [self.bins], [0, 180])
        cv2.normalize(self.hist, self.hist, 0, 255, cv2.NORM_MINMAX)
        self.window = (x, y, max(w, 1), max(h, 1))

    def update(self, frame_bgr):
        hsv, mask = self._hsv(frame_bgr)
        back = cv2.calcBackProject([hsv], [0], self.hist, [0, 180], 1)
        back &= mask
        _rot, window = cv2.CamShift(back, self.window, self.criteria)
        if window[2] * window[3] <= 1:  # lost: search again from the last good window
            return False, self.window
        self.window = tuple(int(v) for v in window)
        return True, self.window


def _opencv(name: str, *paths: str) -> Callable[[], object]:
    """A factory for the OpenCV tracker found at the first of ``paths`` (e.g. "legacy.TrackerTLD_create")."""

    def make():
        for path in paths:
            obj = cv2
            for part in path.split("."):
                obj = getattr(obj, part, None)
                if obj is None:
                    break
            if obj is not None:
                return obj()
        raise PolicyError(f"tracker {name} {CONTRIB_HINT}")

    make.__name__ = f"make_{name}"
    return make


TRACKERS: dict[str, Callable[[], object]] = {
    "mil": _opencv("mil", "TrackerMIL_create"),
    "camshift": CamShiftTracker,
    "kcf": _opencv("kcf", "TrackerKCF_create", "legacy.TrackerKCF_create"),
    "csrt": _opencv("csrt", "TrackerCSRT_create", "legacy.TrackerCSRT_create"),
    "mosse": _opencv("mosse", "legacy.TrackerMOSSE_create"),
    "tld": _opencv("tld", "legacy.TrackerTLD_create"),
}

# Per tracker: (upsample, zoom), the best measured above.  Zoom only where the tracker's box
# follows the target's scale: MIL, KCF and MOSSE keep the initial size, so their box's height
# says nothing about the target's.
DEFAULTS = {"mil": (3, False), "camshift": (2, True), "kcf": (3, False), "csrt": (2, True), "mosse": (3, False),
            "tld": (2, True)}


class TrackerStartError(PolicyError):
    """A tracker that cannot start from the initial box it was given (OpenCV refused it)."""


# The smallest box side a tracker starts from, in its (upsampled) pixels.  OpenCV's MIL never returns from
# init on a smaller patch (4 x 4, 3 x 5, 2 x 9: its random Haar features find no valid place in it and it
# draws again forever); 6 x 6 and larger start.  A smaller box is grown about its centre to this.
MIN_SIDE = 6


def start_rect(box, shape) -> tuple[int, int, int, int]:
    """(x, y, w, h) in whole pixels of a frame of ``shape`` from a box (x, y, w, h) in its pixels: at least
    ``MIN_SIDE`` on a side (grown about its centre) and kept inside the frame."""
    x, y, bw, bh = box
    rows, cols = shape[:2]
    w, h = max(MIN_SIDE, int(bw)), max(MIN_SIDE, int(bh))
    w, h = min(w, cols), min(h, rows)
    left = int(x) if int(bw) >= MIN_SIDE else int(round(x + bw / 2 - w / 2))
    top = int(y) if int(bh) >= MIN_SIDE else int(round(y + bh / 2 - h / 2))
    return min(max(0, left), cols - w), min(max(0, top), rows - h), w, h


def _assertion(e: cv2.error) -> str:
    """The failed check of an OpenCV error (``!posSamples.empty()``), without its source path."""
    text = getattr(e, "err", "") or str(e)
    return text.strip().splitlines()[0] if text.strip() else "error"


class TrackerPolicy:
    needs_truth = False
    needs_perception = False

    def __init__(self, tracker: str, upsample: float | None = None, zoom: bool | None = None,
                 cfg: PIDConfig | None = None, init_box=None, hold: int = 3):
        if tracker not in TRACKERS:
            raise PolicyError(f"unknown tracker {tracker!r}: choose {', '.join(TRACKERS)}")
        self.name = tracker
        TRACKERS[tracker]()  # fail now, not at the first frame, when OpenCV lacks it
        up, zm = DEFAULTS[tracker]
        self.upsample = float(up if upsample is None else upsample)
        if self.upsample <= 0:
            raise ValueError("upsample must be positive")
        self.init_box = init_box
        self.hold = hold  # steps to repeat the last command after the tracker fails
        self.control = BoxPID(cfg, zoom=zm if zoom is None else zoom)
        self.tracker = None
        self.box = None  # the last tracked box, (x0, y0, x1, y1) in view pixels
        self.last, self.failed = STAY, 0

    def _frame(self, image: np.ndarray) -> np.ndarray:
        bgr = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2BGR)
        if self.upsample == 1:
            return bgr
        return cv2.resize(bgr, None, fx=self.upsample, fy=self.upsample, interpolation=cv2.INTER_LINEAR)

    def reset(self, state: State, seed: int | None = None) -> None:
        box = self.init_box if self.init_box is not None else state.info.get("target_box")
        if box is None or not box[2] > box[0] or not box[3] > box[1]:
            raise PolicyError(f"tracker {self.name} needs the target's box on the first frame (init_box, or the "
                              f"simulator's info['target_box'] with the target in view)")
        h, w = state.image.shape[:2]
        x0, y0 = max(0.0, float(box[0])), max(0.0, float(box[1]))
        x1, y1 = min(float(w), float(box[2])), min(float(h), float(box[3]))
        if x1 - x0 < 1 or y1 - y0 < 1:
            raise PolicyError(f"tracker {self.name}: the initial box {tuple(box)} is outside the {w}x{h} view")
        k = self.upsample
        frame = self._frame(state.image)
        rect = start_rect((x0 * k, y0 * k, (x1 - x0) * k, (y1 - y0) * k), frame.shape)
        self.tracker = TRACKERS[self.name]()
        try:
            self.tracker.init(frame, rect)
        except cv2.error as e:  # OpenCV's assertion, as a traceback, says nothing a user can act on
            raise TrackerStartError(
                f"tracker {self.name} cannot start from the box ({x0:g}, {y0:g})-({x1:g}, {y1:g}) of the {w}x{h} view: it "
                "learns the target against what is around the box, and this box leaves too little of the view around it "
                f"(OpenCV: {_assertion(e)}); give a box around the target alone, not (nearly) the whole view") from None
        self.control.reset()
        self.box = (x0, y0, x1, y1)
        self.last, self.failed = STAY, 0

    def act(self, state: State) -> int:
        try:
            ok, rect = self.tracker.update(self._frame(state.image))
        except cv2.error:
            ok = False
        if ok and rect[2] > 0 and rect[3] > 0:
            k = self.upsample
            x, y, w, h = (float(v) / k for v in rect)
            self.box = (x, y, x + w, y + h)
            self.failed = 0
            self.last = self.control.act(self.box, state.image.shape[1])
            return self.last
        self.failed += 1
        return self.last if self.failed <= self.hold else STAY
