"""Prediction error L_E, uncertainty map alpha (Eq. 2) and the free-energy loss (Eq. 1).

Shapes: feature maps are (B, C, H, W).  Errors are means over channels rather than sums,
so that their scale (and tau) does not depend on the encoder's width; this only rescales
the paper's quantities by 1/C.
"""

from __future__ import annotations

import torch


def location_error(f: torch.Tensor, f_hat: torch.Tensor) -> torch.Tensor:
    """Per-location squared error ||f_ij - f_hat_ij||^2 / C, shape (B, H, W)."""
    return (f - f_hat).pow(2).mean(dim=1)


def frame_error(f: torch.Tensor, f_hat: torch.Tensor) -> torch.Tensor:
    """L_E per frame: mean of the per-location errors, shape (B,)."""
    return location_error(f, f_hat).flatten(1).mean(dim=1)


def uncertainty(loc_err: torch.Tensor, tau: float) -> torch.Tensor:
    """Eq. 2: alpha_ij = softmax over locations of e_ij / tau; (B, H, W), sums to 1 per frame."""
    if tau <= 0:
        raise ValueError("tau must be positive")
    b, h, w = loc_err.shape
    return torch.softmax(loc_err.reshape(b, h * w) / tau, dim=1).reshape(b, h, w)


def free_energy_loss(f: torch.Tensor, f_hat: torch.Tensor, lam: float, tau: float) -> torch.Tensor:
    """Eq. 1 for the perception module: global error + lam * sum_ij alpha_ij e_ij, mean over batch.

    alpha is treated as a fixed attention weight (detached): the predictor is pushed to
    reduce error where surprise is high, not to flatten the surprise map itself.
    """
    e = location_error(f, f_hat)
    alpha = uncertainty(e.detach(), tau)
    global_term = e.flatten(1).mean(dim=1)
    focus_term = (alpha * e).flatten(1).sum(dim=1)
    return (global_term + lam * focus_term).mean()
