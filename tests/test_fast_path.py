"""The fast path (some frames through the encoder, boundaries placed on their exact frame
from every frame's thumbnail change) against the exact path (every frame, fp32)."""

import subprocess
import sys

import pytest
import torch

from ease_cli import api
from ease_cli.core import pipeline, predictor
from ease_cli.core.boundaries import exact_frame
from ease_cli.core.encoder import Encoder, EncoderError, resolve_device
from ease_cli.core.pipeline import Perceiver, PerceptionConfig
from ease_cli.synthetic import make_video


def changes(values, start=0):
    return tuple((start + i, (start + i) / 25, float(v)) for i, v in enumerate(values))


def test_exact_frame_finds_where_the_change_level_moves():
    # motion, then a freeze from frame 3: the first still frame
    assert exact_frame([changes([2.4, 2.5, 2.3]), changes([0.0, 0.0, 0.1], 3)])[:1] == (3,)
    # a still picture, then motion from frame 4, over the codec's alternating small and large changes
    hit = exact_frame([changes([0.0, 0.0, 0.0]), changes([0.0, 2.4, 0.4, 2.6], 3)])
    assert hit[0] == 4 and hit[2] == 1  # frame 4, in the second interval
    # nothing moves by half a grey level: stays on the sample
    assert exact_frame([changes([1.0, 1.1, 0.9, 1.0])]) is None
    # but a small motion that stops dead is a change, however small (a ball of 2% of the picture: 0.37 levels)
    assert exact_frame([changes([0.37, 0.39, 0.36, 0.38]), changes([0.04, 0.0, 0.0, 0.0], 4)])[:1] == (4,)
    assert exact_frame([changes([0.0, 0.0, 0.0]), changes([0.0, 0.37, 0.38, 0.35], 3)])[:1] == (4,)
    assert exact_frame([changes([0.03, 0.04, 0.03, 0.04])]) is None  # a codec's flicker on a still picture
    # the best split decides, and only then the half grey level: here it moves the mean by 0.48, so no
    # placement, though the split before the lone last frame moves it by 0.83 (one noisy frame is no level change)
    assert exact_frame([changes([1.0] * 6, 1), changes([1.38] * 5 + [2.0], 7)]) is None
    # frame 0's change is made up (nothing before it): steady motion from frame 1 on is no change into it
    assert exact_frame([changes([0.0, 3.0, 3.0, 3.1])]) is None
    assert exact_frame([changes([0.0, 3.0, 3.0, 0.0, 0.0])])[0] == 3
    # the frame before the intervals counts for the change into the first one, and is never chosen
    assert exact_frame([changes([0.0, 0.0, 0.0], 6)], before=(5, 0.2, 3.0))[0] == 6
    assert exact_frame([changes([3.0, 3.0], 6)], before=(5, 0.2, 0.0))[0] == 6


@pytest.fixture(scope="module")
def freeze_clip(tmp_path_factory):
    path = tmp_path_factory.mktemp("fast") / "clip.mp4"
    truth = make_video(path, scenes=(30, 30, 30), freeze=(45, 15), size=(160, 120), seed=3)
    return path, truth


def _events(path, **options):
    res = api.segment(path, perceiver=Perceiver(PerceptionConfig(encoder="lite0", level="medium", **options)), keep_signals=False)
    return sorted(e["frame"] for e in res.events)


@pytest.mark.parametrize("fps", [12.5, 8.0])
def test_sampled_runs_find_the_exact_paths_boundaries_within_one_frame(freeze_clip, fps):
    """Two cuts and a freeze (start and end): every boundary of the exact path, on its frame or the next."""
    path, truth = freeze_clip
    exact = _events(path, fps=None, precision="fp32", runtime="torch")
    fast = _events(path, fps=fps)
    assert len(exact) == len(truth.boundaries)
    assert len(fast) == len(exact), (exact, fast)
    assert all(abs(a - b) <= 1 for a, b in zip(exact, fast)), (exact, fast)
    assert all(abs(a - b) <= 1 for a, b in zip(truth.boundaries, fast)), (truth.boundaries, fast)


def test_without_placement_sampled_boundaries_stay_on_the_samples(freeze_clip, monkeypatch):
    """What the placement adds: off, the freeze starts on a processed frame, not on 45."""
    path, _ = freeze_clip
    monkeypatch.setattr(pipeline, "PLACE_BETWEEN_SAMPLES", False)
    off = _events(path, fps=8.0)
    monkeypatch.setattr(pipeline, "PLACE_BETWEEN_SAMPLES", True)
    on = _events(path, fps=8.0)
    assert 45 in on and 45 not in off, (on, off)


def test_sampled_action_threshold_keeps_the_full_rate_false_alarm_rate():
    assert pipeline.sampled_scale(12, 0.48, 25.0) == 1.0  # every frame of a 25 fps video
    assert pipeline.sampled_scale(4, 0.48, 25.0) == pytest.approx(3 ** 0.5)  # 8 fps: a third of the samples
    assert pipeline.sampled_scale(4, 0.48, None) == 1.0  # no native rate known: as configured


def test_fused_adam_takes_the_same_steps():
    fs = torch.randn(40, 1, 320, 7, 7)
    runs = []
    for fused in (False, True):
        predictor.FUSED_ADAM = fused
        try:
            torch.manual_seed(0)
            online = predictor.OnlinePredictor(predictor.EventPredictor())
            assert bool(online.opt.defaults.get("fused")) is fused  # the kernel asked for is the one used
            runs.append(torch.tensor([r[0] for r in (online.observe(f) for f in fs) if r is not None]))
        finally:
            predictor.FUSED_ADAM = True
    assert torch.allclose(runs[0], runs[1], rtol=1e-5, atol=1e-8)


def test_online_adam_is_torchs_fused_adam_to_the_bit():
    fs = torch.randn(30, 1, 320, 7, 7)
    runs = []
    for make in (lambda p: torch.optim.Adam(p, lr=1e-3, fused=True), lambda p: predictor.OnlineAdam(p, 1e-3)):
        torch.manual_seed(0)
        model = predictor.EventPredictor()
        torch.nn.init.normal_(model.out.weight, std=0.01)  # not the persistence start: every weight gets a gradient
        online = predictor.OnlinePredictor(model)
        online.opt = make(list(model.parameters()))
        errors = [r[0] for r in (online.observe(f) for f in fs) if r is not None]
        runs.append((errors, [p.detach().clone() for p in model.parameters()], online.opt.state_dict()))
    assert runs[0][0] == runs[1][0]
    assert all(torch.equal(a, b) for a, b in zip(runs[0][1], runs[1][1]))
    # the state moves between the two: a checkpoint of either resumes in the other
    theirs, ours = runs[0][2], runs[1][2]
    assert set(theirs["state"]) == set(ours["state"])
    for i, s in theirs["state"].items():
        assert all(torch.equal(s[k], ours["state"][i][k]) for k in ("step", "exp_avg", "exp_avg_sq"))
    model = predictor.EventPredictor()
    resumed = predictor.OnlineAdam(list(model.parameters()), 1e-3)
    resumed.load_state_dict(theirs)
    assert torch.equal(resumed.exp_avg_sq[2], theirs["state"][2]["exp_avg_sq"]) and float(resumed.steps[0]) == 29
    torch.optim.Adam(list(model.parameters()), lr=1e-3, fused=True).load_state_dict(ours)
    # and steps taken after the exchange stay the same: a checkpoint resumed in either goes on alike
    after = []
    for make in (lambda p: torch.optim.Adam(p, lr=1e-3, fused=True), lambda p: predictor.OnlineAdam(p, 1e-3)):
        torch.manual_seed(1)
        m = predictor.EventPredictor()
        opt = make(list(m.parameters()))
        opt.load_state_dict(ours if isinstance(opt, torch.optim.Adam) else theirs)
        for f in fs[:5]:
            opt.zero_grad(set_to_none=True)
            m(f)[0].pow(2).mean().backward()
            opt.step()
        after.append([p.detach().clone() for p in m.parameters()])
    assert all(torch.equal(a, b) for a, b in zip(*after))
    with pytest.raises(ValueError, match="another set of parameters"):
        resumed.load_state_dict({"state": {}, "param_groups": [{"lr": 1e-3, "params": [0]}]})


def test_the_online_step_does_not_load_torch_compiler():
    # torch.optim's first call imports torch._dynamo: 1.5 s of every run's start-up
    code = ("import sys, torch; from ease_cli.core import predictor; "
            "on = predictor.OnlinePredictor(predictor.EventPredictor()); "
            "[on.observe(torch.rand(1, 320, 7, 7)) for _ in range(3)]; "
            "print(type(on.opt).__name__, 'torch._dynamo' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.split() == ["OnlineAdam", "False"], done.stdout + done.stderr


def test_device_names():
    assert resolve_device("cpu").type == "cpu"
    assert resolve_device("auto").type in ("cpu", "cuda", "mps")
    with pytest.raises(EncoderError, match="unknown device"):
        resolve_device("gpu")
    with pytest.raises(ValueError, match="device 'tpu'"):
        PerceptionConfig(device="tpu")
    if not torch.cuda.is_available():
        with pytest.raises(EncoderError, match="no CUDA GPU"):
            resolve_device("cuda")


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_the_encoder_on_a_gpu_gives_the_cpus_features():
    x = torch.rand(4, 3, 224, 224)
    cpu = Encoder("lite0", precision="fp32", device="cpu").encode(x)
    gpu = Encoder("lite0", precision="fp32", device="cuda").encode(x)
    assert gpu.device.type == "cpu"  # features come back for the online predictor
    cos = torch.nn.functional.cosine_similarity(cpu.flatten(1), gpu.flatten(1)).min()
    assert cos > 0.999


@pytest.fixture(scope="module")
def frames():
    import numpy as np

    rng = np.random.default_rng(0)
    base = rng.integers(0, 255, (90, 120, 3), dtype=np.uint8)
    return [np.roll(base, 3 * k, axis=1) for k in range(4)]


def test_openvino_runtime_gives_torchs_features(frames, tmp_path, monkeypatch):
    pytest.importorskip("openvino")
    monkeypatch.setenv("EASE_CACHE", str(tmp_path))
    ov = Encoder("lite0", precision="fp32")
    assert ov.runtime == "openvino"
    assert list(tmp_path.glob("lite0-*.xml")), "the converted model is kept for the next run"
    ref = Encoder("lite0", precision="fp32", runtime="torch")
    assert ref.runtime == "torch"
    a, b = ov(frames), ref(frames)
    assert a.shape == b.shape == (4, 320, 7, 7) and a.dtype == torch.float32
    assert torch.nn.functional.cosine_similarity(a.flatten(1), b.flatten(1)).min() > 0.9999
    import openvino

    def no_conversion(*a, **k):
        raise AssertionError("converted again: the cache was not read")

    monkeypatch.setattr(openvino, "convert_model", no_conversion)
    again = Encoder("lite0", precision="fp32")  # read from the cache this time
    assert again.runtime == "openvino"
    assert torch.allclose(again(frames), a, rtol=1e-4, atol=1e-4)
    # a damaged cache entry is dropped and converted again
    monkeypatch.undo()
    monkeypatch.setenv("EASE_CACHE", str(tmp_path))
    next(tmp_path.glob("lite0-*.bin")).write_bytes(b"broken")
    repaired = Encoder("lite0", precision="fp32")
    assert repaired.runtime == "openvino" and torch.allclose(repaired(frames), a, rtol=1e-4, atol=1e-4)
    assert next(tmp_path.glob("lite0-*.bin")).stat().st_size > 1000


def test_without_openvino_the_encoder_is_eager_torch(frames, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "openvino", None)  # import openvino now raises ImportError
    assert Encoder("lite0").runtime == "torch"
    with pytest.raises(EncoderError, match="OpenVINO is not installed"):
        Encoder("lite0", runtime="openvino")


@pytest.mark.parametrize("folder", ["/proc/ease-cache", "/proc/sys"])  # cannot be made; exists but takes no file
def test_an_unwritable_cache_still_compiles(frames, monkeypatch, folder):
    pytest.importorskip("openvino")
    if not __import__("os").path.isdir("/proc/sys"):
        pytest.skip("needs Linux's /proc")
    monkeypatch.setenv("EASE_CACHE", folder)
    enc = Encoder("lite0")
    assert enc.runtime == "openvino" and enc(frames[:1]).shape == (1, 320, 7, 7)
    assert enc.model.blocks[0].depthwise[0].weight.is_contiguous(memory_format=torch.channels_last)  # torch's copy untouched


def test_overlapped_encoding_gives_the_same_features_in_order(freeze_clip, monkeypatch):
    """The compiled encoder works on the next batch while the consumer reads this one: same features, same order."""
    pytest.importorskip("openvino")
    from ease_cli.io.video import VideoSource

    path, _ = freeze_clip
    enc = Encoder("lite0")
    runs = {}
    for overlap in (True, False):
        monkeypatch.setattr(pipeline, "OVERLAP", overlap)
        with VideoSource(str(path)) as src:
            runs[overlap] = [(f.index, feat) for batch, feats in pipeline.encode_batches(enc, src, 4) for f, feat in zip(batch, feats)]
    assert [i for i, _ in runs[True]] == [i for i, _ in runs[False]] == list(range(105))
    assert all(torch.allclose(a, b, atol=1e-5) for (_, a), (_, b) in zip(runs[True], runs[False]))
