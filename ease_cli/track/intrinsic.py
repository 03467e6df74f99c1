"""The intrinsic reward of EASE (Sec. II.A.2): r_t = -||c_t - u_t||.

c_t is the view's centre and u_t the high-uncertainty location read off the uncertainty
map alpha_t of Eq. 2, both in view-normalised units: x and y in [-1, 1], the centre at
(0, 0), so ||c_t - u_t|| is at most sqrt(2).  Nothing here reads the simulator's truth.
"""

from __future__ import annotations

import numpy as np

LOCATIONS = ("centroid", "argmax", "peak")


def cell_centres(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """View-normalised (x, y) of the centre of every cell of an h x w map."""
    xs = (np.arange(w) + 0.5) / w * 2 - 1
    ys = (np.arange(h) + 0.5) / h * 2 - 1
    return np.meshgrid(xs, ys)


def uncertainty_location(alpha: np.ndarray, how: str = "peak") -> tuple[float, float]:
    """u_t from alpha (h x w, sums to 1), view-normalised (x, y).

    * ``centroid``: the alpha-weighted mean of the cell centres.
    * ``argmax``: the centre of the most uncertain cell.
    * ``peak``: the alpha-weighted mean over the most uncertain cell and its 8
      neighbours -- the arg-max's robustness to spread-out error, with sub-cell precision.
    """
    a = np.asarray(alpha, dtype=np.float64)
    h, w = a.shape
    gx, gy = cell_centres(h, w)
    if how == "centroid":
        s = a.sum()
        return (float((a * gx).sum() / s), float((a * gy).sum() / s)) if s > 0 else (0.0, 0.0)
    i, j = np.unravel_index(int(np.argmax(a)), a.shape)
    if how == "argmax":
        return float(gx[i, j]), float(gy[i, j])
    if how == "peak":
        sl = (slice(max(0, i - 1), i + 2), slice(max(0, j - 1), j + 2))
        wgt = a[sl]
        s = wgt.sum()
        return float((wgt * gx[sl]).sum() / s), float((wgt * gy[sl]).sum() / s)
    raise ValueError(f"unknown uncertainty location {how!r}: choose {', '.join(LOCATIONS)}")


def intrinsic_reward(alpha: np.ndarray, how: str = "peak") -> float:
    """r_t = -||c_t - u_t|| with c_t = (0, 0), the view's centre."""
    ux, uy = uncertainty_location(alpha, how)
    return -float(np.hypot(ux, uy))
