import torch

from ease_cli.core.predictor import EventPredictor, OnlinePredictor, load_default_predictor, load_predictor, save_predictor


def test_untrained_predictor_is_persistence():
    m = EventPredictor()
    f = torch.randn(2, 320, 7, 7)
    f_hat, (h, c) = m(f)
    assert torch.equal(f_hat, f)
    assert h.shape == (2, 64, 7, 7)


def test_checkpoint_round_trip(tmp_path):
    m = EventPredictor()
    with torch.no_grad():
        m.out.weight.normal_()
    save_predictor(m, tmp_path / "p.pt", extra={"note": "x"})
    m2, extra = load_predictor(tmp_path / "p.pt")
    f = torch.randn(1, 320, 7, 7)
    assert torch.equal(m(f)[0], m2(f)[0])
    assert extra == {"note": "x"}


def test_shipped_predictor_is_small_and_loads():
    from ease_cli.core.predictor import default_predictor_path

    p = default_predictor_path()
    assert p.is_file(), "the package ships an initial predictor"
    assert p.stat().st_size < 5_000_000
    assert isinstance(load_default_predictor(), EventPredictor)


def test_online_learning_reduces_error_on_a_predictable_stream():
    torch.manual_seed(0)
    base = torch.randn(1, 320, 7, 7)
    drift = torch.randn(1, 320, 7, 7) * 0.3
    online = OnlinePredictor(EventPredictor(), lr=3e-3)
    errs = []
    for t in range(120):
        r = online.observe(base + drift * (t % 2))  # alternating: persistence is always wrong
        if r is not None:
            errs.append(r[0])
    assert errs[-1] < 0.25 * errs[0]
