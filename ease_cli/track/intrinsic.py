"""The intrinsic reward of EASE (Sec. II.A.2): r_t = -||c_t - u_t||.

c_t is the view's centre and u_t the high-uncertainty location read off the uncertainty
map alpha_t of Eq. 2, both in view-normalised units: x and y in [-1, 1], the centre at
(0, 0), so ||c_t - u_t|| is at most sqrt(2).  Nothing here reads the simulator's truth.
"""

from __future__ import annotations

import numpy as np

LOCATIONS = ("centroid", "argmax", "peak", "follow", "keep")
# the reading used by greedy, the intrinsic reward of new policies and the recordings
# (chosen with the greedy controller on tuning seeds; docs/tracking.md)
DEFAULT_LOCATION = "keep"
# ``follow``: how far from u_{t-1} a surprise may lie and still be the one followed
# (view-normalised).  Chosen on tuning seeds 1000-1007 with the greedy controller (docs/tracking.md).
FOLLOW_SIGMA = 0.3
# ``keep``: the weight, in units of log alpha, of a cell's likeness (cosine of its feature
# vector) to what the camera looked at when the episode began.
KEEP_WEIGHT = 40.0
# ``keep``: liken cells after taking away each frame's mean cell -- what the whole view shares
# (light, ground) makes every raw cosine near 1 and hides what tells the target from the rest.
# Chosen on tuning seeds 1000-1015 with the greedy controller (docs/tracking.md).
KEEP_CENTRED = True
# how ``keep``'s likeness may be read: "centred" (KEEP_CENTRED) or "raw" (the cosines as they are: the reading the
# shipped ease policy was trained with, before centring became the default; `ease track train --set train_likeness=raw`)
LIKENESS = ("centred", "raw")


def reward_at(u: tuple[float, float]) -> float:
    """r_t = -||c_t - u_t|| (Eq. 3) with c_t = (0, 0), the view's centre."""
    return -float(np.hypot(*u))


def cell_centres(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """View-normalised (x, y) of the centre of every cell of an h x w map."""
    xs = (np.arange(w) + 0.5) / w * 2 - 1
    ys = (np.arange(h) + 0.5) / h * 2 - 1
    return np.meshgrid(xs, ys)


def _around(a: np.ndarray, gx: np.ndarray, gy: np.ndarray, i: int, j: int) -> tuple[float, float]:
    """The alpha-weighted mean position over cell (i, j) and its 8 neighbours."""
    sl = (slice(max(0, i - 1), i + 2), slice(max(0, j - 1), j + 2))
    wgt = a[sl]
    s = float(wgt.sum())
    if s <= 0:
        return float(gx[i, j]), float(gy[i, j])
    return float((wgt * gx[sl]).sum() / s), float((wgt * gy[sl]).sum() / s)


def likeness(features: np.ndarray, template: np.ndarray) -> np.ndarray:
    """Cosine of every cell's feature vector (C x h x w) to ``template`` (C,): an h x w map."""
    f = np.asarray(features, dtype=np.float32)
    norms = np.linalg.norm(f, axis=0) * np.linalg.norm(template) + 1e-6
    return np.einsum("c,chw->hw", template.astype(np.float32), f) / norms


def uncertainty_location(alpha: np.ndarray, how: str = "peak", prev: tuple[float, float] = (0.0, 0.0),
                         like: np.ndarray | None = None) -> tuple[float, float]:
    """u_t from alpha (h x w, sums to 1), view-normalised (x, y).

    * ``centroid``: the alpha-weighted mean of the cell centres.
    * ``argmax``: the centre of the most uncertain cell.
    * ``peak``: the alpha-weighted mean over the most uncertain cell and its 8
      neighbours -- the arg-max's robustness to spread-out error, with sub-cell precision.
    * ``follow``: ``peak`` around the cell that maximises alpha times a Gaussian
      (``FOLLOW_SIGMA``) of its distance to ``prev`` = u_{t-1}: the surprise the camera has
      been following, not one that flares up elsewhere (another walker) unless it is far
      stronger.  Use :class:`Locator` to carry ``prev`` from step to step.
    * ``keep``: ``follow`` with the likeness map ``like`` (h x w, cosines) added to log
      alpha with weight ``KEEP_WEIGHT``: the surprise on the thing the camera has been
      following.  :class:`Locator` keeps the feature vector it likens cells to (each
      frame's mean cell taken away first, ``KEEP_CENTRED``).
    """
    a = np.asarray(alpha, dtype=np.float64)
    h, w = a.shape
    gx, gy = cell_centres(h, w)
    if how == "centroid":
        s = a.sum()
        return (float((a * gx).sum() / s), float((a * gy).sum() / s)) if s > 0 else (0.0, 0.0)
    if how in ("follow", "keep"):
        log_a = np.log(a + 1e-30)
        if how == "keep":
            if like is None:
                raise ValueError("u_t 'keep' needs the likeness map of the features")
            boost = KEEP_WEIGHT * (np.asarray(like, dtype=np.float64) - np.max(like))
            log_a = log_a + boost
            a = a * np.exp(boost)  # the sub-cell mean, too, over the cells that look like the followed thing
        score = log_a - ((gx - prev[0]) ** 2 + (gy - prev[1]) ** 2) / (2 * FOLLOW_SIGMA**2)
        i, j = np.unravel_index(int(np.argmax(score)), a.shape)
        return _around(a, gx, gy, i, j)
    i, j = np.unravel_index(int(np.argmax(a)), a.shape)
    if how == "argmax":
        return float(gx[i, j]), float(gy[i, j])
    if how == "peak":
        return _around(a, gx, gy, i, j)
    raise ValueError(f"unknown uncertainty location {how!r}: choose {', '.join(LOCATIONS)}")


class Locator:
    """u_t step by step over one episode: carries u_{t-1} for ``follow`` and ``keep``, and
    for ``keep`` the feature vector of the centre cell of the first frame it is given
    (less that frame's mean cell).

    An episode starts with u = c_t = (0, 0): the camera starts on what it is to follow.
    """

    def __init__(self, how: str = DEFAULT_LOCATION, centred: bool | None = None):
        if how not in LOCATIONS:
            raise ValueError(f"unknown uncertainty location {how!r}: choose {', '.join(LOCATIONS)}")
        self.how = how
        self.centred = KEEP_CENTRED if centred is None else bool(centred)  # None: the default reading
        self.reset()

    @property
    def needs_features(self) -> bool:
        return self.how == "keep"

    def reset(self) -> None:
        self.u = (0.0, 0.0)
        self.template: np.ndarray | None = None
        self.like: np.ndarray | None = None  # ``keep``: the likeness map of the last frame (h x w cosines)

    def state_dict(self) -> dict:
        """What it carries from step to step (u_{t-1}, the template, the last likeness map)."""
        return {"u": tuple(self.u), "template": self.template, "like": self.like}

    def load_state_dict(self, d: dict) -> None:
        self.u = tuple(float(v) for v in d["u"])
        self.template, self.like = d["template"], d["like"]

    def __call__(self, alpha: np.ndarray, features=None) -> tuple[float, float]:
        like = None
        if self.how == "keep":
            if features is None:
                raise ValueError("u_t 'keep' needs the features f_t")
            f = np.asarray(features, dtype=np.float32)
            if self.centred:
                f = f - f.mean(axis=(1, 2), keepdims=True)
            if self.template is None:
                self.template = f[:, f.shape[1] // 2, f.shape[2] // 2].copy()
            like = likeness(f, self.template)
        self.like = like
        self.u = uncertainty_location(alpha, self.how, self.u, like)
        return self.u

    def reward(self, alpha: np.ndarray, features=None) -> float:
        """r_t = -||c_t - u_t|| for this step's alpha (and moves u on)."""
        return reward_at(self(alpha, features))


def reading_of(policy) -> str:
    """How ``policy`` reads u_t (its ``location``), or the default for policies that read none."""
    how = getattr(policy, "location", None)
    return how if how in LOCATIONS else DEFAULT_LOCATION


def intrinsic_reward(alpha: np.ndarray, how: str = "peak", prev: tuple[float, float] = (0.0, 0.0)) -> float:
    """r_t = -||c_t - u_t|| with c_t = (0, 0), the view's centre."""
    return reward_at(uncertainty_location(alpha, how, prev))
