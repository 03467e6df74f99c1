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


# ---------------------------------------------------------------- --resume and --overwrite

def _lite0_feats(path, n=40, seed=0):
    np.save(path, drift(n=n, c=320, step=0.2, seed=seed).repeat(3, axis=2).repeat(3, axis=3)[:, :, :7, :7])  # Lite0's shape
    return str(path)


SMALL = ["--seq-len", "8", "--batch", "2", "--hidden", "4", "--lr", "0.01"]


def _train(*args):
    from click.testing import CliRunner

    from ease_cli.cli import cli

    return CliRunner().invoke(cli, ["train", *map(str, args)], catch_exceptions=False)


def test_resume_with_other_inputs_or_loss_settings_is_refused_and_keeps_the_run(tmp_path):
    a, b = _lite0_feats(tmp_path / "a.npy"), _lite0_feats(tmp_path / "b.npy", seed=1)
    out = tmp_path / "p.pt"
    r = _train(a, b, "-o", out, "--epochs", "1", *SMALL)
    assert r.exit_code == 0, r.output
    before = {p.name: p.read_bytes() for p in (out, tmp_path / "p.pt.state", tmp_path / "p.loss.csv")}
    r = _train(a, "-o", out, "--epochs", "3", "--resume", *SMALL)  # b.npy left out: other held-out frames
    assert r.exit_code == 2 and len(r.output.strip().splitlines()) == 1, r.output
    assert "saved with other settings (inputs: saved with b.npy, not given now)" in r.output
    r = _train(a, b, "-o", out, "--epochs", "3", "--resume", *SMALL[:-2], "--lr", "0.01", "--lam", "0.5")
    assert r.exit_code == 2 and "saved with other settings (--lam 1 then, 0.5 now)" in r.output, r.output
    np.save(tmp_path / "b.npy", np.load(b) + 1)  # the same name, other contents
    r = _train(a, b, "-o", out, "--epochs", "3", "--resume", *SMALL)
    assert r.exit_code == 2 and "b.npy not as when saved" in r.output, r.output
    assert {p.name: p.read_bytes() for p in (out, tmp_path / "p.pt.state", tmp_path / "p.loss.csv")} == before


def test_resume_keeps_the_rows_of_the_epochs_done_and_may_change_the_rate(tmp_path):
    a, b = _lite0_feats(tmp_path / "a.npy"), _lite0_feats(tmp_path / "b.npy", seed=1)
    out = tmp_path / "p.pt"
    assert _train(a, b, "-o", out, "--epochs", "2", *SMALL).exit_code == 0
    rows = (tmp_path / "p.loss.csv").read_text().splitlines()
    r = _train(b, a, "-o", out, "--epochs", "3", "--resume", *SMALL[:-2], "--lr", "0.005")  # order does not matter
    assert r.exit_code == 0, r.output
    assert "resuming after epoch 2 (--lr 0.01 -> 0.005)" in r.output
    after = (tmp_path / "p.loss.csv").read_text().splitlines()
    assert after[:3] == rows and len(after) == 4


def test_a_resumed_run_is_the_unbroken_run_and_a_finished_one_touches_nothing(tmp_path):
    a, b = _lite0_feats(tmp_path / "a.npy"), _lite0_feats(tmp_path / "b.npy", seed=1)
    (tmp_path / "whole").mkdir()
    (tmp_path / "split").mkdir()
    assert _train(a, b, "-o", tmp_path / "whole" / "p.pt", "--epochs", "3", *SMALL).exit_code == 0
    assert _train(a, b, "-o", tmp_path / "split" / "p.pt", "--epochs", "1", *SMALL).exit_code == 0
    assert _train(a, b, "-o", tmp_path / "split" / "p.pt", "--epochs", "3", "--resume", *SMALL).exit_code == 0
    # the same windows are drawn after the break as without it: the same losses, to the last digit
    assert (tmp_path / "split" / "p.loss.csv").read_text() == (tmp_path / "whole" / "p.loss.csv").read_text()
    files = [tmp_path / "split" / n for n in ("p.pt", "p.pt.state", "p.loss.csv", "p.loss.png")]
    before = {f: (f.read_bytes(), f.stat().st_mtime_ns) for f in files}
    r = _train(a, b, "-o", tmp_path / "split" / "p.pt", "--epochs", "3", "--resume", *SMALL)
    assert r.exit_code == 0 and "nothing to train: " in r.output and "already holds 3 epochs" in r.output, r.output
    assert "saved" not in r.output
    assert {f: (f.read_bytes(), f.stat().st_mtime_ns) for f in files} == before


def test_a_batch_beyond_the_inputs_windows_is_one_line(tmp_path):
    a = _lite0_feats(tmp_path / "a.npy")  # 40 frames: 36 trained, 28 windows of 8
    r = _train(a, "-o", tmp_path / "p.pt", "--epochs", "1", *SMALL[:2], "--batch", "100000")
    assert r.exit_code == 2 and r.output.strip().splitlines() == [
        "ease: error: --batch 100000: the inputs hold 28 distinct windows of 8 frames; use --batch 28 or less "
        "(or a shorter --seq-len)"], r.output
    assert not (tmp_path / "p.pt").exists()


def test_an_existing_run_is_not_overwritten_without_overwrite(tmp_path):
    a = _lite0_feats(tmp_path / "a.npy")
    out = tmp_path / "p.pt"
    assert _train(a, "-o", out, "--epochs", "1", *SMALL).exit_code == 0
    saved = out.read_bytes()
    r = _train(a, "-o", out, "--epochs", "1", *SMALL)
    assert r.exit_code == 2 and "a training run is saved there" in r.output and "--overwrite" in r.output, r.output
    r = _train(a, "-o", out, "--resume", "--overwrite", *SMALL)
    assert r.exit_code == 2 and "give one" in r.output
    assert out.read_bytes() == saved
    (tmp_path / "p.pt.state").unlink()  # a predictor alone (no checkpoint): nothing to resume, still not replaced
    for extra in ([], ["--resume"]):
        r = _train(a, "-o", out, "--epochs", "1", *SMALL, *extra)
        assert r.exit_code == 2 and "a predictor is saved there" in r.output, r.output
    r = _train(a, "-o", out, "--epochs", "1", "--overwrite", *SMALL, "--seed", "3")
    assert r.exit_code == 0 and out.read_bytes() != saved, r.output
    assert len((tmp_path / "p.loss.csv").read_text().splitlines()) == 2


def test_train_predictor_refuses_to_resume_on_other_arrays(tmp_path):
    cfg = TrainConfig(epochs=1, seq_len=8, batch=2, hidden=4, steps_per_epoch=2)
    train_predictor([drift(n=40)], tmp_path / "p.pt", cfg)
    with pytest.raises(ValueError, match=r"saved with other settings \(inputs: sequence 1 not as when saved \(other contents\)\)"):
        train_predictor([drift(n=40, seed=5)], tmp_path / "p.pt", TrainConfig(epochs=2, seq_len=8, batch=2, hidden=4), resume=True)
