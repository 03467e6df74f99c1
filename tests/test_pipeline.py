import numpy as np
import pytest

from ease_cli.core.pipeline import Perceiver, PerceptionConfig
from ease_cli.io.video import VideoSource
from ease_cli.metrics import boundary_counts


def _run(path, **kw):
    p = Perceiver(PerceptionConfig(encoder="tiny", **kw))
    src = VideoSource(str(path), fps=kw.get("fps"))
    sigs = []
    segs = list(p.run(src, "clip.mp4", kw.get("fps") or src.fps, keep_keyframes=True, on_signal=sigs.append))
    return segs, sigs


def test_segments_tile_the_video_and_find_the_events(clip):
    path, truth = clip
    segs, sigs = _run(path)
    assert segs[0].start_frame == 0 and segs[-1].end_frame == truth.frames - 1
    for a, b in zip(segs, segs[1:]):
        assert b.start_frame == a.end_frame + 1
    found = [s.start_frame for s in segs[1:]]
    assert boundary_counts(found, truth.boundaries, 2).f1 == 1.0, (found, truth.boundaries)
    assert len(sigs) == truth.frames and np.isnan(sigs[0].error)


def test_keyframe_is_the_lowest_error_frame_of_each_segment(clip):
    path, _ = clip
    segs, sigs = _run(path)
    err = {s.index: s.error for s in sigs}
    for s in segs:
        inside = [err[i] for i in range(s.start_frame, s.end_frame + 1) if np.isfinite(err[i])]
        assert err[s.keyframe] == min(inside)
        assert s.keyframe_image is not None and s.keyframe_image.shape == (120, 160, 3)


def test_seeded_runs_are_reproducible(clip):
    path, _ = clip
    a = [s.row() for s in _run(path)[0]]
    b = [s.row() for s in _run(path)[0]]
    assert a == b


def test_gate_mode_and_sampling(clip):
    path, truth = clip
    segs, _ = _run(path, mode="gate", window=8, threshold=4.0)  # a short clip: a short window
    assert boundary_counts([s.start_frame for s in segs[1:]], truth.boundaries, 2).recall >= 0.75
    segs, sigs = _run(path, fps=12.5)
    assert all(s.index % 2 == 0 for s in sigs)  # indices stay those of the original video
    assert boundary_counts([s.start_frame for s in segs[1:]], truth.boundaries, 3).recall >= 0.75


def test_replay_matches_the_streaming_pipeline(clip):
    from ease_cli.core.boundaries import replay

    path, _ = clip
    p = Perceiver(PerceptionConfig(encoder="tiny"))
    src = VideoSource(str(path))
    pairs = list(p.encode(src))
    sigs = []
    segs = list(p.run_encoded(pairs, "clip.mp4", src.fps, on_signal=sigs.append))
    pooled = np.stack([f.mean(dim=(1, 2)).numpy() for _, f in pairs])
    det = p._detector(src.fps)
    maps = np.stack([f.float().numpy() for _, f in pairs])
    pos = replay([s.error for s in sigs], pooled, det, p._glitch_filter(src.fps), maps)
    assert [sigs[q].index for q in pos] == [s.start_frame for s in segs[1:]]


def test_transient_filter_drops_a_flash_keeps_a_cut():
    from ease_cli.core.boundaries import TransientFilter

    rng = np.random.default_rng(0)
    a, b = rng.normal(size=32), rng.normal(size=32)
    seq = [a + 0.01 * rng.normal(size=32) for _ in range(20)]
    seq[10] = b  # one-frame flash
    seq += [b + 0.01 * rng.normal(size=32) for _ in range(20)]  # a cut at 20
    f = TransientFilter(lookahead=3)
    kept = []
    for t, v in enumerate(seq):
        kept += f.update(v, [t] if t in (10, 20) else [])
    kept += f.flush()
    assert kept == [20] and f.dropped == [10]


def test_transient_filter_drops_a_codec_keyframe_in_a_still_picture_keeps_a_cut_and_a_freeze():
    """A keyframe refresh surprises for one frame and changes nothing lasting; a cut changes the
    picture, a freeze the error's level: only the first is dropped (Room-L0's fixed camera made a
    "cut" every 12 frames before)."""
    from ease_cli.core.boundaries import TransientFilter

    rng = np.random.default_rng(0)
    still = rng.normal(size=(8, 7, 7))
    other = rng.normal(size=(8, 7, 7))

    def run(maps, errors, at):
        f = TransientFilter(lookahead=3, settle=12)
        kept = []
        for t, (m, e) in enumerate(zip(maps, errors)):
            kept += f.update(m.mean(axis=(1, 2)), [at] if t == at else [], e, m)
        return kept + f.flush(), f.dropped

    n, at = 60, 30
    noise = [0.01 * rng.normal(size=still.shape) for _ in range(n)]
    err = [0.01 * (1 + 0.2 * rng.random()) for _ in range(n)]
    err[at] = 0.2  # a one-frame surprise in each case
    # a keyframe: the same still picture before and after, the same error level
    assert run([still + z for z in noise], err, at) == ([], [at])
    # a cut: a new picture from ``at`` on, the error back at its level
    assert run([(still if t < at else other) + z for t, z in enumerate(noise)], err, at) == ([at], [])
    # a freeze: the same picture, the error collapses and stays low
    frozen = [e if t <= at else e / 100 for t, e in enumerate(err)]
    assert run([still + z for z in noise], frozen, at) == ([at], [])
    # settle 0: the rule is off
    f = TransientFilter(lookahead=3, settle=0)
    kept = []
    for t, (z, e) in enumerate(zip(noise, err)):
        kept += f.update((still + z).mean(axis=(1, 2)), [at] if t == at else [], e, still + z)
    assert kept + f.flush() == [at]


def test_segments_are_handed_out_within_the_declared_delay(clip):
    path, _ = clip
    p = Perceiver(PerceptionConfig(encoder="tiny"))
    src = VideoSource(str(path))
    seen = []  # the index of each frame through the encoder (decoding runs ahead on its own thread)
    encode = p.encoder.encode

    def counting(x):
        seen.append(len(seen))
        return encode(x)

    p.encoder.encode = counting
    p.cfg.batch = 1  # no encoder batching, so each call is one frame
    lags = []
    for seg in p.run(src, "clip.mp4", src.fps):
        if not seg.partial and seg.end_frame < seen[-1]:
            lags.append(seen[-1] - seg.end_frame)
    from ease_cli.core.boundaries import DEFAULTS

    window = DEFAULTS["entropy"]["window"]
    # the slower of the two detectors: Eq. 4-5's (N - 1) + the glitch filter's horizon (what lasted
    # is read over the action window), the action detector's (window - 1) + min_gap; then the
    # boundary frame itself and one more to leave the queue
    settle = round(p.cfg.action_window * src.fps)
    eq45 = (window - 1) + max(p.cfg.transient, settle)
    action = settle - 1 + round(p.cfg.action_gap * src.fps)
    # the cut test's frame, settle frames back, and a boundary within --min-gap before it that may give way to it
    cut = settle + min(round(p.cfg.min_gap * src.fps), settle) + 1  # (run_observed holds 2 frames more than it must)
    assert lags and max(lags) <= max(eq45, action, cut) + 2
    # the slower detector sets the pace
    assert max(lags) > min(eq45, action) + 2 or action == eq45


def test_boundary_kinds_on_the_clip(clip):
    path, truth = clip
    segs, _ = _run(path)
    assert segs[0].kind == "start"
    expected = {"cut": "cut", "freeze": "drop", "resume": "rise"}
    for b, k in zip(truth.boundaries, truth.kinds):
        near = [s for s in segs[1:] if abs(s.start_frame - b) <= 2]
        assert len(near) == 1 and near[0].kind == expected[k], (b, k, [(s.start_frame, s.kind) for s in segs])


@pytest.mark.parametrize("fps", [None, 12.5, 5.0])
def test_segments_tile_every_frame_of_the_video_whatever_the_sampling(clip, fps):
    path, truth = clip
    p = Perceiver(PerceptionConfig(encoder="tiny", fps=fps))
    src = VideoSource(str(path), fps=fps)
    segs = list(p.run(src, "clip.mp4", min(fps or src.fps, src.fps)))
    assert segs[0].start_frame == 0 and segs[-1].end_frame == truth.frames - 1
    assert all(b.start_frame == a.end_frame + 1 for a, b in zip(segs, segs[1:]))
    assert all(a.start_frame <= a.keyframe <= a.end_frame for a in segs)
    if fps:  # a sampled run's segment ends one native frame before the next one starts
        assert all(b.start_time - a.end_time == pytest.approx(1 / src.fps, abs=1e-3) for a, b in zip(segs, segs[1:]))


def test_timecodes():
    from ease_cli.core.pipeline import timecode

    assert timecode(0) == "00:00:00.000" and timecode(61.2345) == "00:01:01.234" and timecode(3725.5) == "01:02:05.500"


def test_a_sampled_run_places_a_cut_on_its_exact_frame(tmp_path):
    from ease_cli.synthetic import make_video

    path = tmp_path / "cuts.mp4"
    truth = make_video(path, scenes=(33, 29, 28), size=(160, 120), seed=4)
    assert truth.boundaries == [33, 62]
    src = VideoSource(str(path), fps=5.0)  # every 5th frame of 25: 0, 5, ..., 35, ...: 33 is never processed
    frames = list(src)
    # every original frame up to the last processed one is in exactly one processed frame's changes
    assert [c[0] for f in frames for c in f.changes] == list(range(frames[-1].index + 1))
    at_35 = next(f for f in frames if f.index == 35)
    assert [c[0] for c in at_35.changes] == [31, 32, 33, 34, 35] and max(at_35.changes, key=lambda c: c[2])[0] == 33
    for fps in (5.0, 2.0):  # at 2 fps, 62 lies between the processed frames 50 and 62.5 -> 75
        segs = list(Perceiver(PerceptionConfig(encoder="tiny", fps=fps)).run(VideoSource(str(path), fps=fps), "cuts.mp4", fps))
        assert [(s.start_frame, s.kind) for s in segs] == [(0, "start"), (33, "cut"), (62, "cut")], fps
        assert segs[0].end_frame == 32 and segs[1].end_frame == 61 and segs[2].end_frame == truth.frames - 1
        assert segs[1].start_time == pytest.approx(33 / 25, abs=1e-3)


def test_thumbnail_cuts_find_one_frame_spikes_and_skip_glitches_and_motion():
    from ease_cli.core.boundaries import ThumbnailCuts

    def run(changes):
        d = ThumbnailCuts()
        return [k for i, c in enumerate(changes) for k in d.update(i, c)] + d.flush()

    steady = [3.0] * 40
    assert run(steady) == []
    cut = steady.copy()
    cut[17] = 60.0
    assert run(cut) == [17]
    glitch = steady.copy()
    glitch[17] = glitch[18] = 60.0  # a frame that appears and is undone: two spikes
    assert run(glitch) == []
    fast = [16.0] * 40  # fast motion: a cut must stand 2.5x above it
    fast[20] = 35.0
    assert run(fast) == []
    fast[20] = 48.0
    assert run(fast) == [20]
    small = steady.copy()
    small[10] = 15.0  # 5x its neighbours but under 20 grey levels: a sudden small motion, not a cut
    assert run(small) == []
    end = steady[:12] + [60.0] + [3.0] * 2  # decided at the end of the stream too
    assert run(end) == [12]


def test_a_sampled_run_finds_a_cut_between_two_colours_of_one_brightness(tmp_path):
    """Slides and title cards: two flat pictures of one grey level and other colours.  The grey thumbnail the
    check read before hardly changes at this cut (far under ThumbnailCuts' floor of 20); the colour one moves by
    about 97 levels, so every original frame's change puts the cut on its frame between samples."""
    import cv2

    from ease_cli.core.boundaries import ThumbnailCuts

    path = tmp_path / "slides.mp4"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 25, (160, 120))
    first, second = (190, 120, 40), (30, 95, 150)  # BGR: both grey level 104
    assert np.ptp(cv2.cvtColor(np.uint8([[first, second]]), cv2.COLOR_BGR2GRAY).astype(int)) < 4
    for back in (first, second):
        for i in range(40):
            f = np.full((120, 160, 3), back, np.uint8)
            cv2.circle(f, (30 + i, 60), 8, (20, 20, 20), -1)  # a disc that moves: the frames are not all alike
            w.write(f)
    w.release()
    d, cuts, changes = ThumbnailCuts(), [], {}
    for frame in VideoSource(str(path), fps=5):
        for index, _time, change in frame.changes:
            changes[index] = change
            cuts += d.update(index, change)
    cuts += d.flush()
    assert len(changes) == 80  # every original frame, not only the samples
    assert changes[40] > 50 and max(c for k, c in changes.items() if k != 40) < 10
    assert cuts == [40]


def test_a_long_run_keeps_no_per_frame_signals_unless_a_plot_asks(tmp_path, monkeypatch):
    """Memory flat in length: the live FrameSignal objects do not grow with the frames seen
    (a camera stream never ends).  Counted, not timed."""
    import gc

    from click.testing import CliRunner

    import ease_cli.core.pipeline as pipeline
    from ease_cli.cli import cli
    from ease_cli.synthetic import make_video

    video = tmp_path / "long.mp4"
    make_video(video, scenes=(300, 300, 300), size=(64, 48))
    counts = {}
    real = pipeline.encode_batches

    def counting(encoder, frames, batch):
        for b, feats in real(encoder, frames, batch):
            index = b[0].index
            if index in (200, 840):
                counts[index] = sum(isinstance(o, pipeline.FrameSignal) for o in gc.get_objects())
            yield b, feats

    monkeypatch.setattr(pipeline, "encode_batches", counting)
    res = CliRunner().invoke(cli, ["segment", str(video), "-o", str(tmp_path / "s.csv"), "--curve", str(tmp_path / "c.csv"),
                                   "--encoder", "tiny"])
    assert res.exit_code == 0, res.output
    assert set(counts) == {200, 840}
    assert counts[840] - counts[200] < 50, counts  # 640 more frames seen, no more signals kept
    assert sum(1 for _ in open(tmp_path / "c.csv")) == 901  # every frame's signals went to disk instead


def test_a_camera_lost_mid_run_closes_the_open_segment_first(clip):
    from ease_cli.errors import DeviceLost

    path, truth = clip

    class LostAt:  # a live source whose stream goes away at frame 70 (the camera's error reaches the pipeline)
        fps, name = 25.0, "cam"

        def __init__(self):
            self.src = VideoSource(str(path))

        def __iter__(self):
            for f in self.src:
                if f.index == 70:
                    raise DeviceLost("camera cam: no frame for 5 s: stream lost")
                yield f

        def close(self):
            self.src.close()

    segs = []
    with pytest.raises(DeviceLost, match="stream lost"):
        for seg in Perceiver(PerceptionConfig(encoder="tiny")).run(LostAt(), "cam", 25.0):
            segs.append(seg)
    # the open segment is closed and handed out too (up to the last frame processed; frames read ahead in the
    # encoder's batch are not), as on Ctrl-C
    assert segs[0].start_frame == 0 and segs[-1].partial and 64 <= segs[-1].end_frame <= 69, segs[-1]
    assert all(b.start_frame == a.end_frame + 1 for a, b in zip(segs, segs[1:]))


@pytest.mark.parametrize("stop", [50, 80])
def test_an_interrupted_run_keeps_what_a_video_ending_there_gives(clip, stop):
    """Ctrl-C decides the boundaries the detectors still hold from the frames seen: the kept
    segments are those of the video cut at that frame, never one that hides a pending boundary."""
    path, _ = clip
    p = Perceiver(PerceptionConfig(encoder="tiny"))
    src = VideoSource(str(path))
    pairs = list(p.encode(src))

    def interrupted():
        yield from pairs[:stop]
        raise KeyboardInterrupt

    kept = []
    with pytest.raises(KeyboardInterrupt):
        for seg in p.run_encoded(interrupted(), "clip.mp4", src.fps):
            kept.append(seg)
    cut = list(p.run_encoded(pairs[:stop], "clip.mp4", src.fps))
    assert kept[-1].partial and kept[-1].end_frame == stop - 1
    assert [(s.start_frame, s.end_frame, s.kind) for s in kept] == [(s.start_frame, s.end_frame, s.kind) for s in cut]
    assert len(kept) >= 2


def test_an_interrupt_inside_a_frames_detector_step_keeps_only_boundaries_on_their_frames(clip, monkeypatch):
    """Ctrl-C inside the detectors' work on one frame leaves them half-updated: the run then keeps
    what was decided, and nothing lands on another frame (it used to be one frame early)."""
    import ease_cli.core.pipeline as pipeline

    path, _ = clip
    p = Perceiver(PerceptionConfig(encoder="tiny"))
    src = VideoSource(str(path))
    pairs = list(p.encode(src))
    full = {s.start_frame for s in p.run_encoded(pairs, "clip.mp4", src.fps)}
    real = pipeline.spatial_spread
    for stop in range(60, 95, 3):
        calls = {"n": 0}

        def spread(x, stop=stop, calls=calls):
            calls["n"] += 1
            if calls["n"] == stop:
                raise KeyboardInterrupt
            return real(x)

        monkeypatch.setattr(pipeline, "spatial_spread", spread)
        kept = []
        with pytest.raises(KeyboardInterrupt):
            for seg in p.run_encoded(iter(pairs), "clip.mp4", src.fps):
                kept.append(seg)
        assert kept and kept[-1].partial
        assert {s.start_frame for s in kept} <= full, (stop, [s.start_frame for s in kept], sorted(full))
        assert all(b.start_frame == a.end_frame + 1 for a, b in zip(kept, kept[1:]))


def test_an_interrupt_while_a_boundary_is_reported_keeps_the_segment_it_closes(clip):
    """Ctrl-C inside ``on_signal`` at a boundary frame (device mode prints the boundary's JSON line
    there) used to drop the segment that boundary had just closed; it is kept now."""
    path, _ = clip
    p = Perceiver(PerceptionConfig(encoder="tiny"))
    src = VideoSource(str(path))
    pairs = list(p.encode(src))
    full = list(p.run_encoded(pairs, "clip.mp4", src.fps))
    assert len(full) >= 2
    first = full[1].start_frame

    def on_signal(sig):
        if sig.is_boundary and sig.index == first:
            raise KeyboardInterrupt

    kept = []
    with pytest.raises(KeyboardInterrupt):
        for seg in p.run_encoded(iter(pairs), "clip.mp4", src.fps, on_signal=on_signal):
            kept.append(seg)
    assert (kept[0].start_frame, kept[0].end_frame) == (full[0].start_frame, full[0].end_frame)  # the closed one
    assert kept[1].start_frame == first and kept[-1].partial  # then the frames seen, as for any Ctrl-C between frames
    assert all(b.start_frame == a.end_frame + 1 for a, b in zip(kept, kept[1:]))


def test_a_perceiver_is_seeded_without_touching_the_callers_torch_rng():
    import torch

    torch.manual_seed(123)
    before = torch.get_rng_state()
    p = Perceiver(PerceptionConfig(encoder="tiny"))
    p.online_predictor()
    assert torch.equal(torch.get_rng_state(), before)
    torch.rand(5)  # the caller's draws do not change what the next perceiver starts from
    q = Perceiver(PerceptionConfig(encoder="tiny"))
    r = Perceiver(PerceptionConfig(encoder="tiny", seed=1))
    same = [torch.equal(a, b) for a, b in zip(p.initial_predictor.state_dict().values(), q.initial_predictor.state_dict().values())]
    other = [torch.equal(a, b) for a, b in zip(p.initial_predictor.state_dict().values(), r.initial_predictor.state_dict().values())]
    assert all(same) and not all(other)


def test_a_codec_keyframe_where_the_level_changes_is_no_cut_and_a_new_picture_is():
    """On the simulator's test clips every false "cut" was a codec keyframe (every 12th frame) at which the
    error's level also changed, so the glitch filter kept it: the picture after it is the one before."""
    from types import SimpleNamespace

    import torch

    rng = np.random.default_rng(1)
    still, other = rng.normal(size=(320, 7, 7)), rng.normal(size=(320, 7, 7))
    n, at = 90, 48

    def kinds(new_picture: bool):
        err = [0.01 * (1 + 0.1 * rng.random()) * (1 if t < at else 4) for t in range(n)]  # the level rises at ``at``
        err[at] = 0.5  # with a one-frame surprise over the whole picture
        triples = []
        for t in range(n):
            m = (other if new_picture and t >= at else still) + 0.01 * rng.normal(size=still.shape)
            res = None if t == 0 else (err[t], torch.full((7, 7), err[t]))
            triples.append((SimpleNamespace(index=t, time=t / 25, image=None), torch.from_numpy(m).float(), res))
        p = Perceiver(PerceptionConfig(encoder="tiny"), encoder=object())
        segs = list(p.run_observed(iter(triples), "v.mp4", 25.0))
        return {s.start_frame: s.kind for s in segs[1:]} | {e["frame"]: e["kind"] for s in segs for e in s.inner}

    keyframe, cut = kinds(new_picture=False), kinds(new_picture=True)
    assert keyframe.get(at) == "rise", keyframe
    assert cut.get(at) == "cut", cut


def test_a_cut_between_look_alike_pictures_is_a_cut_even_where_eq_4_5_do_not_fire():
    """Two views of one kind of world share most of their (non-negative) features, so in raw cosine they lie near:
    the demo's synthetic cuts measured 0.28-0.30, below the raw test's 0.3.  And where the new shot stays surprising
    for a few frames, a 6x spike does not dominate Eq. 4-5's window, so no boundary was marked at all (cuts between
    two simulator layouts).  The centred picture test and the cut test on its own find it; the same spike over the
    same picture (a codec keyframe) stays no cut."""
    from types import SimpleNamespace

    import torch

    from ease_cli.core.boundaries import picture_change, replay

    rng = np.random.default_rng(2)
    common = rng.uniform(2.0, 4.0, size=(320, 1, 1)) * np.ones((320, 7, 7))  # what every view of the world shares
    view_a = common + 0.5 * rng.random((320, 7, 7))
    view_b = common + 0.5 * rng.random((320, 7, 7))
    n, at = 100, 50
    err = [0.01 * (1 + 0.1 * rng.random()) for _ in range(n)]
    err[at] = 0.06  # 6x the level before, spread over the whole picture
    for k in range(1, 12):  # the new shot's first frames stay surprising as the predictor adapts
        err[at + k] = 0.01 * (1 + 1.2 * 0.8 ** k)
    maps = [(view_b if t >= at else view_a) + 0.01 * rng.normal(size=view_a.shape) for t in range(n)]
    flat = [m.ravel() for m in maps]
    assert picture_change(flat[at - 12:at], flat[at + 1:at + 13]) < 0.3  # the raw test would call it no new picture
    assert picture_change(flat[at - 12:at], flat[at + 1:at + 13], centred=True) > 0.5
    pooled = [m.mean(axis=(1, 2)) for m in maps]
    p = Perceiver(PerceptionConfig(encoder="tiny"), encoder=object())
    eq45 = replay(err, pooled, p._detector(25.0), p._glitch_filter(25.0), flat)  # the first frame's error is unused
    assert not any(abs(b - at) <= 2 for b in eq45), eq45  # Eq. 4-5 alone mark nothing at the cut

    def events(same_picture: bool):
        triples = []
        for t in range(n):
            m = maps[t] if not same_picture else view_a + 0.01 * rng.normal(size=view_a.shape)
            res = None if t == 0 else (err[t], torch.full((7, 7), err[t]))
            triples.append((SimpleNamespace(index=t, time=t / 25, image=None), torch.from_numpy(m).float(), res))
        p = Perceiver(PerceptionConfig(encoder="tiny"), encoder=object())
        segs = list(p.run_observed(iter(triples), "v.mp4", 25.0))
        return {s.start_frame: (s.kind, s.level) for s in segs[1:]} | {e["frame"]: (e["kind"], e["level"]) for s in segs for e in s.inner}

    cut = events(same_picture=False)
    assert cut.get(at) == ("cut", "coarse"), cut
    assert [f for f, (k, _lv) in cut.items() if k == "cut"] == [at], cut
    keyframe = events(same_picture=True)
    assert all(k != "cut" for k, _lv in keyframe.values()), keyframe


@pytest.mark.parametrize("g", [3, 5, 6, 7])
def test_a_rise_just_before_a_cut_neither_takes_its_label_nor_keeps_it_out(g):
    """A review's case: a surprise that raises the level g frames before a cut.  Read across it, the picture
    after it is the cut's new one, so it once took the cut's label (the shot change placed g frames early), or,
    marked first, kept the cut test's cut out within the boundary gap (no coarse boundary at all)."""
    from types import SimpleNamespace

    import torch

    rng = np.random.default_rng(g)
    view_a, view_b = rng.normal(size=(320, 7, 7)), rng.normal(size=(320, 7, 7))
    n, cut = 120, 70
    err = []
    for t in range(n):
        level = 0.01 if t < cut - g else 0.04 if t < cut else 0.012
        err.append(level * (1 + 0.1 * rng.random()))
    err[cut - g] = 0.2  # the surprise that raises the level
    err[cut] = 1.0  # the cut
    triples = []
    for t in range(n):
        m = (view_b if t >= cut else view_a) + 0.01 * rng.normal(size=view_a.shape)
        res = None if t == 0 else (err[t], torch.full((7, 7), err[t]))
        triples.append((SimpleNamespace(index=t, time=t / 25, image=None), torch.from_numpy(m).float(), res))
    p = Perceiver(PerceptionConfig(encoder="tiny"), encoder=object())
    segs = list(p.run_observed(iter(triples), "v.mp4", 25.0))
    events = {s.start_frame: (s.kind, s.level) for s in segs[1:]} | {e["frame"]: (e["kind"], e["level"]) for s in segs for e in s.inner}
    assert [f for f, (k, _lv) in events.items() if k == "cut"] == [cut], events
    assert events[cut] == ("cut", "coarse"), events


def test_a_cut_between_flat_pictures_is_found_by_its_pixels_and_a_keyframe_on_one_is_not():
    """A flat or graded picture carries few features: a cut between two slides that share a fixed part (a logo)
    moved the centred feature map by 0.16-0.47, under CUT_MOVED, so 12 of the 14 such test cuts were not found
    (benchmarks/kind_rule.py).  At full rate the colour thumbnails tell: the same spike over a new colour is a
    cut, over the same picture (a codec keyframe) it is not, and without the frames (image None) the feature
    test alone decides, as before."""
    from types import SimpleNamespace

    import torch

    from ease_cli.core.boundaries import CUT_MOVED, CUT_PIXELS, colour_thumbnail, picture_change, pixel_change

    rng = np.random.default_rng(3)
    slide = rng.uniform(0, 1, size=(320, 7, 7))  # what the encoder sees of either slide: their shared part
    n, at = 100, 50
    err = [0.01 * (1 + 0.1 * rng.random()) for _ in range(n)]
    err[at] = 0.5
    red, green = np.zeros((48, 64, 3), np.uint8), np.zeros((48, 64, 3), np.uint8)
    red[..., 2], green[..., 1] = 200, 180
    maps = [slide + 0.01 * rng.normal(size=slide.shape) for _ in range(n)]
    flat = [m.ravel() for m in maps]
    assert picture_change(flat[at - 12:at], flat[at:at + 12], centred=True) < CUT_MOVED
    assert pixel_change([colour_thumbnail(red)], [colour_thumbnail(green)]) >= CUT_PIXELS

    def kinds(images):
        triples = [(SimpleNamespace(index=t, time=t / 25, image=images(t)), torch.from_numpy(maps[t]).float(),
                    None if t == 0 else (err[t], torch.full((7, 7), err[t]))) for t in range(n)]
        p = Perceiver(PerceptionConfig(encoder="tiny"), encoder=object())
        segs = list(p.run_observed(iter(triples), "v.mp4", 25.0))
        return {s.start_frame: (s.kind, s.level) for s in segs[1:]} | {e["frame"]: (e["kind"], e["level"]) for s in segs for e in s.inner}

    cut = kinds(lambda t: red if t < at else green)
    assert cut.get(at) == ("cut", "coarse"), cut
    assert [f for f, (k, _lv) in cut.items() if k == "cut"] == [at], cut
    for same in (lambda t: red, lambda t: None):  # a keyframe on one slide; no frames at hand
        assert all(k != "cut" for k, _lv in kinds(same).values())

    # A part of the picture that stays is not surprised: the spike covers 30 of the 49 cells (spread 0.87), under the
    # feature branch's CUT_SPREAD (0.9) and above the pixel branch's CUT_PIXELS_SPREAD (0.85).
    from ease_cli.core.boundaries import CUT_PIXELS_SPREAD, CUT_SPREAD, spatial_spread

    partial = torch.zeros(7, 7)
    partial.view(-1)[:30] = err[at]
    assert CUT_PIXELS_SPREAD <= spatial_spread(partial.numpy()) < CUT_SPREAD

    def kinds_partial(images, maps_at):
        triples = [(SimpleNamespace(index=t, time=t / 25, image=images(t)), torch.from_numpy(maps_at(t)).float(),
                    None if t == 0 else (err[t], partial if t == at else torch.full((7, 7), err[t]))) for t in range(n)]
        p = Perceiver(PerceptionConfig(encoder="tiny"), encoder=object())
        segs = list(p.run_observed(iter(triples), "v.mp4", 25.0))
        return {s.start_frame: s.kind for s in segs[1:]} | {e["frame"]: e["kind"] for s in segs for e in s.inner}

    # camera footage: every frame's map moves by 5-60% of its size (a still picture's by none, and a still picture
    # replaced by another in one frame is a cut whatever its spread: test_cli_fixes8)
    maps = [slide + 0.04 * rng.normal(size=slide.shape) for _ in range(n)]
    other = rng.uniform(0, 1, size=(320, 7, 7))
    moved_maps = lambda t: (maps[t] if t < at else other + 0.04 * rng.normal(size=other.shape))  # noqa: E731
    assert kinds_partial(lambda t: red if t < at else green, lambda t: maps[t]).get(at) == "cut"
    assert kinds_partial(lambda t: None, moved_maps).get(at) != "cut"  # the feature branch wants the whole map
