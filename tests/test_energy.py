import math

import torch

from ease_cli.core.energy import frame_error, free_energy_loss, location_error, uncertainty


def _maps():
    # B=1, C=2, H=1, W=2: location (0,0) error (1^2 + 1^2)/2 = 1, location (0,1) error (2^2 + 0)/2 = 2
    f = torch.tensor([[[[1.0, 2.0]], [[1.0, 0.0]]]])
    f_hat = torch.zeros_like(f)
    return f, f_hat


def test_location_and_frame_error():
    f, f_hat = _maps()
    assert torch.allclose(location_error(f, f_hat), torch.tensor([[[1.0, 2.0]]]))
    assert torch.allclose(frame_error(f, f_hat), torch.tensor([1.5]))


def test_uncertainty_is_eq2_softmax():
    e = torch.tensor([[[1.0, 2.0]]])
    a = uncertainty(e, tau=0.5)
    z = math.exp(2.0) + math.exp(4.0)
    assert torch.allclose(a, torch.tensor([[[math.exp(2.0) / z, math.exp(4.0) / z]]]))
    assert torch.allclose(uncertainty(e, tau=1e6), torch.full((1, 1, 2), 0.5), atol=1e-5)  # large tau: uniform


def test_free_energy_loss_hand_value():
    f, f_hat = _maps()
    lam, tau = 2.0, 1.0
    a0 = math.exp(1) / (math.exp(1) + math.exp(2))
    expected = 1.5 + lam * (a0 * 1.0 + (1 - a0) * 2.0)
    assert math.isclose(float(free_energy_loss(f, f_hat, lam, tau)), expected, rel_tol=1e-6)
    assert math.isclose(float(free_energy_loss(f, f_hat, 0.0, tau)), 1.5, rel_tol=1e-6)


def test_alpha_is_not_differentiated():
    f, _ = _maps()
    f_hat = torch.zeros_like(f, requires_grad=True)
    free_energy_loss(f, f_hat, 1.0, 1.0).backward()
    # d/df_hat of (e_mean + sum alpha_ij e_ij) with alpha fixed: -(f - f_hat) * (1/HW + alpha_ij) * 2/C
    a = uncertainty(location_error(f, f_hat.detach()), 1.0)[0, 0]
    w = torch.stack([0.5 + a[0], 0.5 + a[1]])
    expected = -(f[0, :, 0, :]) * w * (2 / 2)
    assert torch.allclose(f_hat.grad[0, :, 0, :], expected, atol=1e-6)
