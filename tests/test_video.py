import cv2
import numpy as np
import pytest

from ease_cli.io.video import VideoError, VideoSource


def test_streams_all_frames_with_indices_and_times(clip):
    path, truth = clip
    src = VideoSource(str(path))
    frames = list(src)
    assert [f.index for f in frames] == list(range(truth.frames))
    times = [f.time for f in frames]
    assert times[0] == 0.0 and all(b > a for a, b in zip(times, times[1:]))
    assert abs(times[-1] - (truth.frames - 1) / truth.fps) < 0.05
    assert frames[0].image.shape == (120, 160, 3)


def test_fps_sampling_keeps_original_indices(clip):
    path, truth = clip
    frames = list(VideoSource(str(path), fps=5))  # 25 fps source: every 5th frame
    idx = [f.index for f in frames]
    assert idx[:4] == [0, 5, 10, 15]
    assert abs(len(idx) - truth.frames / 5) <= 1


def test_lying_metadata_decodes_what_is_there(tmp_path, capsys):
    # An AVI with a truncated tail: the header still claims every frame.
    path = tmp_path / "cut.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 48))
    for i in range(40):
        w.write(np.full((48, 64, 3), i * 6, np.uint8))
    w.release()
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    src = VideoSource(str(path))
    n = len(list(src))
    assert 5 < n < 40
    assert src.total_frames == n


@pytest.mark.parametrize("kind", ["missing", "empty", "text", "folder"])
def test_bad_inputs_raise_clear_errors(tmp_path, kind):
    p = tmp_path / "x.mp4"
    if kind == "empty":
        p.write_bytes(b"")
    elif kind == "text":
        p.write_text("hello, I am not a video\n" * 100)
    elif kind == "folder":
        p.mkdir()
    with pytest.raises(VideoError) as e:
        src = VideoSource(str(p))
        list(src)
    assert str(p) in str(e.value)


def test_timestamps_fall_back_to_the_nominal_rate_when_missing_or_backwards(clip, monkeypatch):
    path, _ = clip
    src = VideoSource(str(path))
    stamps = iter([0.0, 40.0, 40.0, 30.0, 200.0] + [None] * 1000)  # ms: a repeat, a step back, a jump (VFR)

    def fake_get(prop, real=src.cap.get):
        if prop == cv2.CAP_PROP_POS_MSEC:
            v = next(stamps)
            return float("nan") if v is None else v
        return real(prop)

    monkeypatch.setattr(src, "cap", _Proxy(src.cap, fake_get))
    times = [f.time for f, _ in zip(src, range(6))]
    dt = 1 / src.fps
    assert times[:5] == pytest.approx([0.0, 0.04, 0.04 + dt, 0.04 + 2 * dt, 0.2])  # the jump is kept: variable frame rate
    assert times[5] == pytest.approx(0.2 + dt)


class _Proxy:
    def __init__(self, cap, get):
        self._cap, self.get = cap, get

    def __getattr__(self, name):
        return getattr(self._cap, name)


def test_frames_lost_mid_stream_keep_the_original_numbers(clip, monkeypatch):
    """Frames the decoder loses in the middle (a damaged stretch) still count: the next good frame's number comes
    from its timestamp, so frame N stays at N / fps and truth in frames scores against it (a user trial found
    every frame after the gap numbered by the count decoded)."""
    path, truth = clip
    src = VideoSource(str(path))
    calls = {"n": 0}
    real_grab = src.cap.grab

    def grab():  # frames 30-32 are demuxed but fail to decode
        k = calls["n"]
        calls["n"] += 1
        ok = real_grab()
        return ok and not 30 <= k <= 32

    proxy = _Proxy(src.cap, src.cap.get)
    proxy.grab = grab
    monkeypatch.setattr(src, "cap", proxy)
    frames = list(src)
    idx = [f.index for f in frames]
    assert idx[:30] == list(range(30)) and idx[30:33] == [33, 34, 35]
    assert all(f.index == round(f.time * src.fps) for f in frames)
    assert src.total_frames == truth.frames and len(frames) == truth.frames - 3


def test_a_frame_lost_in_a_variable_rate_stream_counts_once_whatever_the_time_gap(clip, monkeypatch):
    """A phone or screen recording may hold a picture for a second: a frame lost there is one frame, not a
    second's worth, and a later loss is not taken for the end of the stream."""
    path, truth = clip
    src = VideoSource(str(path))
    calls = {"grab": 0}
    real_grab, real_get = src.cap.grab, src.cap.get

    def grab():  # the 30th and the 70th frame fail to decode
        k = calls["grab"]
        calls["grab"] += 1
        return real_grab() and k not in (29, 69)

    def get(prop):  # 40 ms apart, and a 1 s hold before frame 30
        if prop == cv2.CAP_PROP_POS_MSEC:
            k = calls["grab"] - 1
            return 40.0 * k + (1000.0 if k >= 30 else 0.0)
        return real_get(prop)

    proxy = _Proxy(src.cap, get)
    proxy.grab = grab
    monkeypatch.setattr(src, "cap", proxy)
    idx = [f.index for f in src]
    assert idx[28:31] == [28, 30, 31] and 69 not in idx and 70 in idx, idx
    assert len(idx) == truth.frames - 2 and src.total_frames == truth.frames
