"""OpenCV single-object trackers driving the camera through the shared PID.

A tracker is initialised on the first frame from the target's box -- ``init_box``
(x0, y0, x1, y1 in view pixels, for a real camera) or else the simulator's
``state.info["target_box"]`` at ``reset`` -- and from then on sees only the images
(acting never reads the truth).  Each step the tracked box goes through
:class:`~.pid.BoxPID`: pan/tilt onto its centre and, for the trackers whose box follows
the target's scale, zoom towards d* = 0.5.  When the tracker reports a failure (or
OpenCV raises) the policy holds its last command for ``hold`` steps, then stays.

``upsample``: the view is only 84 x 84, too few pixels for the trackers' features; the
frame is enlarged by this factor (bilinear) before tracking.  It matters: MIL's return
changes by up to 2.3x with it alone.  Each tracker's default is the best setting measured
below.

MIL (``cv2.TrackerMIL_create``) and CamShift (``cv2.CamShift`` on a hue histogram of the
initial box) come with opencv-python-headless.  KCF, CSRT, MOSSE and TLD live only in
opencv-contrib-python-headless; without it, building their policy raises PolicyError.

Measured (tuning seeds 1000-1019, 500-step cap; SR = share of episodes reaching the cap,
AR = mean summed reward; the simulator at commit 10d1869):

MEASURED_TABLE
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

# Per tracker: (upsample, zoom). upsample for mil/camshift is the best measured above;
# zoom only where the tracker's box follows the target's scale (MIL, KCF and MOSSE keep
# the initial size, so their box height says nothing about the target's).
DEFAULTS = {"mil": (3, False), "camshift": (2, True), "kcf": (2, False), "csrt": (2, True), "mosse": (2, False),
            "tld": (2, True)}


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
        rect = (int(x0 * k), int(y0 * k), max(2, int((x1 - x0) * k)), max(2, int((y1 - y0) * k)))
        self.tracker = TRACKERS[self.name]()
        self.tracker.init(self._frame(state.image), rect)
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
