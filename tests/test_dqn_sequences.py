"""Replaying runs of one stream (DQNConfig.seq_len > 1): what is sampled, and the loss on a hand case."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from ease_cli.errors import PolicyError
from ease_cli.track.dqn import DQNConfig, QNetwork, ReplayBuffer, td_loss, td_loss_sequences, train_dqn


def _buffer_of_two_streams(size, steps, cut_at):
    """Stream k's step t has reward 100 k + t; stream 0's episode ends after step ``cut_at``."""
    buf = ReplayBuffer(size, feat_shape=(4, 7, 7), hidden=8)
    z = torch.zeros(2, 4, 7, 7)
    for t in range(steps):
        buf.add(z, torch.zeros(2, 7, 7), torch.zeros(2, 2, 8), [0, 0], [t, 100 + t], z, torch.zeros(2, 7, 7),
                torch.zeros(2, 2, 8), [0, 0], cut=[t == cut_at, False])
    return buf


@pytest.mark.parametrize("size", [40, 37])  # 37: the rows wrap round at another place for each stream
def test_sequences_are_one_streams_consecutive_steps_within_one_episode(size):
    buf = _buffer_of_two_streams(size, steps=30, cut_at=22)
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(40):
        b = buf.sample_sequences(8, 4, 2, rng)
        for r in b["reward"].tolist():
            stream, t0 = divmod(int(r[0]), 100)
            assert r == [100 * stream + t0 + j for j in range(4)]  # one stream, consecutive steps
            assert t0 + 3 <= 29 and 2 * t0 + stream >= 60 - size  # neither past the newest row nor into overwritten ones
            if stream == 0:
                assert not t0 <= 22 < t0 + 3  # the episode's end only as a run's last step
            seen.add((stream, t0))
    assert (0, 19) in seen and (1, 26) in seen  # a run may end on an episode's last step, or on the newest row
    assert _buffer_of_two_streams(40, steps=2, cut_at=99).sample_sequences(4, 4, 2, rng) is None  # too few yet


def _run_of(net, steps=5, seed=0):
    """A stream made by ``net`` itself: the states stored are the ones its unroll gives."""
    g = torch.Generator().manual_seed(seed)
    feats = torch.randn(steps + 1, 320, 7, 7, generator=g).half()
    alpha = torch.softmax(torch.randn(steps + 1, 49, generator=g), 1).view(-1, 7, 7)
    states = [net.initial_state(1)]
    with torch.no_grad():
        for t in range(steps):
            states.append(net(feats[t:t + 1].float(), alpha[t:t + 1], states[-1])[1])
    st = torch.stack([torch.cat(s, 0) for s in states])  # (steps + 1) x 2 x hidden
    return {"feats": feats[:-1], "alpha": alpha[:-1], "state": st[:-1], "next_feats": feats[1:], "next_alpha": alpha[1:],
            "next_state": st[1:], "action": torch.randint(0, 12, (steps,), generator=g),
            "reward": torch.randn(steps, generator=g), "done": torch.tensor([0.0, 0, 1, 0, 0][:steps])}


def test_the_sequence_loss_is_the_one_step_loss_where_the_stored_states_are_the_networks_own():
    torch.manual_seed(0)
    net = QNetwork(12, hidden=16, reduce=4)
    run = _run_of(net)
    with torch.no_grad():
        one_step = [float(td_loss(net, net, {k: v[t:t + 1] for k, v in run.items()}, 0.9)) for t in range(5)]
    seq = {k: v.unsqueeze(0) for k, v in run.items()}
    assert float(td_loss_sequences(net, net, seq, 0.9, burn_in=0).detach()) == pytest.approx(np.mean(one_step), rel=1e-5)
    # burn-in: the first steps only carry the state; the loss is over the rest
    assert float(td_loss_sequences(net, net, seq, 0.9, burn_in=2).detach()) == pytest.approx(np.mean(one_step[2:]), rel=1e-5)
    # and it differs from the one-step loss where the stored states are not what the network carries
    stale = dict(seq, state=torch.zeros_like(seq["state"]) + 0.5)
    assert float(td_loss_sequences(net, net, stale, 0.9, burn_in=0).detach()) != pytest.approx(np.mean(one_step), rel=1e-3)


def test_the_gradient_reaches_the_recurrence_only_through_the_trained_steps():
    torch.manual_seed(1)
    net = QNetwork(12, hidden=16, reduce=4)
    seq = {k: v.unsqueeze(0) for k, v in _run_of(net).items()}
    td_loss_sequences(net, QNetwork(12, hidden=16, reduce=4), seq, 0.9, burn_in=3).backward()
    assert net.lstm.weight_hh.grad is not None and net.lstm.weight_hh.grad.abs().sum() > 0


def test_training_with_sequences_runs_and_its_settings_are_checked(tmp_path):
    from ease_cli.core.pipeline import Perceiver, PerceptionConfig

    tiny = Perceiver(PerceptionConfig(encoder="tiny"))
    cfg = DQNConfig(total_steps=96, num_envs=2, align_steps=32, buffer_size=128, encoder="tiny", checkpoint_every=10**9,
                    log_every=32, target_every=32, hidden=8, reduce=2, size=64, seq_len=4, burn_in=2, batch=4)
    res = train_dqn(cfg, tmp_path / "s.pt", perceiver=tiny, log=lambda m: None)
    assert res["updates"] > 0 and all(np.isfinite(r["td_loss"]) for r in res["log"] if r["step"] > 32)
    for bad in ({"seq_len": 0}, {"seq_len": 4, "burn_in": 4}, {"burn_in": -1}):
        with pytest.raises(PolicyError, match="seq_len"):
            DQNConfig(**bad)
