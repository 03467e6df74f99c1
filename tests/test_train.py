"""Offline training: the held-out loss beside the persistence predictor's, and the plain verdict."""

import numpy as np
import pytest

from ease_cli.core.train import TrainConfig, heldout_loss, train_predictor


def drift(n=120, c=8, step=0.5, seed=0):
    """Feature maps that move by a constant step each frame: persistence is always wrong by the step."""
    base = np.random.default_rng(seed).standard_normal((1, c, 3, 3)).astype(np.float32)
    return base + step * np.arange(n, dtype=np.float32)[:, None, None, None] * np.ones((1, c, 3, 3), np.float32)


def test_persistence_heldout_loss_by_hand():
    import torch

    x = torch.from_numpy(drift(n=10))
    # every location is off by 0.5 in every channel: e = 0.25 everywhere, alpha uniform -> Eq. 1 = e + lam * e
    assert heldout_loss(None, [x], TrainConfig(lam=1.0)) == pytest.approx(0.5, rel=1e-5)


def test_training_reports_whether_it_beats_persistence(tmp_path):
    cfg = TrainConfig(epochs=4, seq_len=8, batch=4, hidden=8, lr=1e-2, steps_per_epoch=40)
    seen = []
    res = train_predictor([drift(), drift(seed=1)], tmp_path / "p.pt", cfg,
                          on_epoch=lambda e, loss, held, pers: seen.append((e, held, pers)))
    assert [e for e, _, _ in seen] == [1, 2, 3, 4] and len(res["heldout"]) == 4
    assert res["persistence"] == pytest.approx(0.5, rel=1e-4)
    # a constant drift is learnable: the predictor ends well below persistence on frames it never trained on
    assert res["heldout"][-1] < 0.5 * res["persistence"]


def test_cli_says_plainly_whether_the_predictor_beats_persistence(tmp_path):
    from click.testing import CliRunner

    from ease_cli.cli import cli

    np.save(tmp_path / "a.npy", drift(n=80, c=320, step=0.2).repeat(3, axis=2).repeat(3, axis=3)[:, :, :7, :7])  # Lite0's shape
    r = CliRunner().invoke(cli, ["train", str(tmp_path / "a.npy"), "-o", str(tmp_path / "p.pt"), "--epochs", "3", "--seq-len", "8",
                                 "--batch", "4", "--hidden", "8", "--lr", "0.01"], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    assert "the predictor beats it by" in r.output
    rows = (tmp_path / "p.loss.csv").read_text().splitlines()
    assert rows[0] == "epoch,loss,heldout_loss,persistence_heldout_loss" and len(rows) == 4


def test_the_verdict_on_still_features_and_on_a_tie():
    from ease_cli.cli.train import _verdict

    still = _verdict([0.0], 0.0, 0.1)  # a still camera: persistence is exact, nothing to divide by
    assert "the features do not change" in still and "beat" not in still
    assert "level with it (within 0.1%)" in _verdict([2.8845], 2.885, 0.1)
    assert "beats it by 10.0%" in _verdict([0.9], 1.0, 0.1) and "NOT beat persistence (10.0% worse)" in _verdict([1.1], 1.0, 0.1)


def test_a_diverging_run_stops_and_keeps_the_last_good_epoch(tmp_path):
    import torch

    out = tmp_path / "p.pt"
    cfg = TrainConfig(epochs=1, seq_len=8, batch=4, hidden=8, lr=1e-2, steps_per_epoch=5)
    train_predictor([drift(), drift(seed=1)], out, cfg)
    good = out.read_bytes()
    cfg2 = TrainConfig(epochs=2, seq_len=8, batch=4, hidden=8, lr=1e-2, steps_per_epoch=5)
    real = torch.Tensor.backward

    def poisoned(self, *a, **kw):  # the loss goes NaN in the second run's epoch (as at a far too high rate)
        real(self * float("nan"), *a, **kw)

    import unittest.mock

    with unittest.mock.patch.object(torch.Tensor, "backward", poisoned), pytest.raises(ValueError, match="training diverged in epoch 2"):
        train_predictor([drift(), drift(seed=1)], out, cfg2, resume=True)
    assert out.read_bytes() == good  # the NaN predictor never replaced it
