import csv
import json
import math

import cv2
import gymnasium as gym
import numpy as np
import pytest
from click.testing import CliRunner
from gymnasium.utils.env_checker import check_env

import ease_cli.track  # noqa: F401  (registers the environments)
from ease_cli.cli import cli
from ease_cli.errors import EnvError
from ease_cli.track import ENV_IDS
from ease_cli.track.env import ACTION_NAMES, LOST_LIMIT, MAX_STEPS, PanCropEnv, tracking_reward


def make(env_id="ease/City-L2-v0", **kw):
    return gym.make(env_id, disable_env_checker=True, **kw).unwrapped


def test_all_ids_registered_and_make():
    assert len(ENV_IDS) == 15
    for env_id in ("ease/Room-L0-v0", "ease/City-L3-v0", "ease/UrbanCity-L4-v0"):
        obs, info = make(env_id).reset(seed=0)
        assert obs.shape == (84, 84, 3) and obs.dtype == np.uint8
        assert {"target_box", "target_center", "target_in_view", "actions", "target_action"} <= set(info)


@pytest.mark.parametrize("continuous", [False, True])
def test_passes_gymnasium_env_checker(continuous):
    check_env(PanCropEnv("UrbanCity", 4, size=64, continuous=continuous), skip_render_check=False)


def test_seeded_runs_are_bit_for_bit_reproducible():
    def run(seed):
        env = make(size=96)
        obs, _ = env.reset(seed=seed)
        frames, infos = [obs], []
        rng = np.random.default_rng(7)
        for _ in range(60):
            obs, r, term, trunc, info = env.step(int(rng.integers(0, 11)))
            frames.append(obs)
            infos.append((r, info["target_box"], info["actions"]))
        return np.stack(frames), infos

    a, ia = run(3)
    b, ib = run(3)
    c, _ = run(4)
    assert np.array_equal(a, b) and ia == ib
    assert not np.array_equal(a, c)


@pytest.mark.parametrize("env_id", ["ease/Room-L0-v0", "ease/UrbanCity-L1-v0"])
def test_truth_box_holds_the_target_pixels(env_id):
    env = make(env_id, size=128)
    _, info = env.reset(seed=11)
    checked = 0
    for t in range(120):
        _, _, term, trunc, info = env.step(ACTION_NAMES.index("stay") if t % 3 else 3)
        mask = env.target_mask()
        ys, xs = np.nonzero(mask)
        if len(xs) == 0:
            continue
        x0, y0, x1, y1 = info["target_box"]
        assert xs.min() >= math.floor(x0) - 1 and xs.max() <= math.ceil(x1) + 1
        assert ys.min() >= math.floor(y0) - 1 and ys.max() <= math.ceil(y1) + 1
        checked += 1
        if term or trunc:
            break
    assert checked > 50


def test_actions_are_labelled_and_scripted():
    env = make("ease/City-L0-v0")
    env.reset(seed=5)
    seen = set()
    for _ in range(400):
        *_, info = env.step(0)
        assert len(info["actions"]) == 1 + env.layout.distractors
        seen.add(info["target_action"])
    assert len(seen) >= 3
    bounds = env.target_boundaries(400)
    assert all(0 < f < 400 for f, _ in bounds) and len(bounds) >= 2


def test_reward_formula_hand_points():
    v = 100
    assert tracking_reward((50, 50), 50, v, True) == pytest.approx(1.0)  # centred, expected size
    assert tracking_reward((75, 50), 50, v, True) == pytest.approx(0.5)  # half-way to the edge: 22.5 degrees
    assert tracking_reward((50, 50), 100, v, True) == pytest.approx(0.0)  # twice the expected size
    assert tracking_reward((50, 50), 25, v, True) == pytest.approx(0.5)  # half the size
    assert tracking_reward((99, 99), 5, v, True) == -1.0  # clamped
    assert tracking_reward((50, 50), 50, v, False) == -1.0  # not in view


def test_terminates_after_lost_limit_and_truncates_at_500():
    env = make("ease/Room-L0-v0")
    env.reset(seed=0)
    env.actors[0].x = -10_000.0  # the target leaves the scene
    env.actors[0].speed = 0.0
    for k in range(1, LOST_LIMIT + 2):
        _, r, term, trunc, info = env.step(0)
        assert r == -1.0 and not info["target_in_view"]
        assert term == (k > LOST_LIMIT)
    env = make("ease/Room-L0-v0")
    env.reset(seed=0)
    env.lost = -(10**9)  # never lost: only the step limit can end it
    for t in range(1, MAX_STEPS + 1):
        _, _, term, trunc, _ = env.step(0)
        env.lost = -(10**9)
        assert not term
        assert trunc == (t == MAX_STEPS)


def test_user_scene_is_the_backdrop(tmp_path):
    img = np.zeros((300, 500, 3), np.uint8)
    img[:] = (0, 0, 255)  # pure red (BGR)
    cv2.imwrite(str(tmp_path / "red.png"), img)
    env = PanCropEnv("Room", 0, size=64, scene=str(tmp_path / "red.png"))
    obs, _ = env.reset(seed=0)
    red = (obs[..., 0] > 200) & (obs[..., 1] < 60) & (obs[..., 2] < 60)
    assert red.mean() > 0.3


def test_sim_render_round_trips_through_score(tmp_path):
    clip = tmp_path / "clip.mp4"
    r = CliRunner().invoke(cli, ["sim", "render", "City-L1", "--seed", "2", "--steps", "200", "-o", str(clip), "--size", "96"])
    assert r.exit_code == 0, r.output
    cap = cv2.VideoCapture(str(clip))
    n = 0
    while cap.read()[0]:
        n += 1
    assert n == 200
    gt = tmp_path / "clip.gt.csv"
    rows = gt.read_text().splitlines()
    assert rows[0] == "video,frame,kind" and len(rows) >= 3
    r = CliRunner().invoke(cli, ["score", str(gt), "--gt", str(gt), "--json"])
    rep = json.loads(r.stdout)
    assert rep["strict"]["micro"]["f1"] == 1.0 and rep["relaxed"]["micro"]["f1"] == 1.0
    segs = tmp_path / "clip.segments.csv"
    r = CliRunner().invoke(cli, ["score", str(gt), "--gt", str(segs), "--json"])
    assert json.loads(r.stdout)["strict"]["micro"]["f1"] == 1.0  # both truth files tell the same story
    r = CliRunner().invoke(cli, ["segment", str(clip), "-o", str(tmp_path / "s.csv"), "--encoder", "tiny"])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(cli, ["score", str(tmp_path / "s.csv"), "--gt", str(segs), "--json"])
    seg_scores = json.loads(r.stdout)["segments"]
    # what `ease score` reports is the metric of the two files, computed here from the rows themselves
    from types import SimpleNamespace

    from ease_cli.metrics import segment_scores

    def segs_of(path, label):
        return [SimpleNamespace(start=int(x["start_frame"]), end=int(x["end_frame"]), label=x.get(label) or x["segment"])
                for x in csv.DictReader(open(path))]

    direct = segment_scores(segs_of(tmp_path / "s.csv", "segment"), segs_of(segs, "label"))
    assert seg_scores["mof"] == pytest.approx(direct["mof"], abs=1e-4) and seg_scores["iou"] == pytest.approx(direct["iou"], abs=1e-4)
    r = CliRunner().invoke(cli, ["score", str(tmp_path / "s.csv"), "--gt", str(gt), "--json"])
    rep = json.loads(r.stdout)
    assert r.exit_code == 0 and rep["videos"][0]["true"] == len(rows) - 1  # every true boundary of the clip was scored


def test_sim_play_and_list(tmp_path):
    out = tmp_path / "run.mp4"
    r = CliRunner().invoke(cli, ["sim", "play", "UrbanCity-L2", "--policy", "follow", "-o", str(out), "--steps", "40", "--size", "96"])
    assert r.exit_code == 0, r.output
    cap = cv2.VideoCapture(str(out))
    ok, frame = cap.read()
    assert ok and frame.shape[0] == 96 and frame.shape[1] > 96  # the view beside the overview
    r = CliRunner().invoke(cli, ["sim", "list"])
    assert "UrbanCity" in r.stdout and "L4" in r.stdout
    r = CliRunner().invoke(cli, ["sim", "render", "Nowhere", "-o", str(tmp_path / "x.mp4")])
    assert r.exit_code == 2


@pytest.mark.parametrize("env_id, seed", [("ease/City-L0-v0", 1), ("ease/UrbanCity-L0-v0", 2)])
def test_culling_never_changes_a_frame(env_id, seed):
    """Props and actors are culled by their whole extent, so wide cars and benches at high zoom
    never pop in or out of a view they overlap: every render equals the unculled one."""
    env = make(env_id, size=96)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    zoom_in = ACTION_NAMES.index("zoom_in")
    action = 0
    for t in range(240):
        if t < 30 or t % 25 == 0:
            action = zoom_in  # zoom all the way in, then hold it there
        elif t % 8 == 0:
            action = int(rng.integers(1, 9))  # and sweep about: pan and tilt, slow and fast
        env.step(action)
        env.cull = True
        culled = env._render()[0], env.target_mask()
        env.cull = False
        full = env._render()[0], env.target_mask()
        env.cull = True
        assert np.array_equal(culled[0], full[0]), f"step {t}: the culled frame differs"
        assert np.array_equal(culled[1], full[1]), f"step {t}: the culled target mask differs"
    assert env.zoom > 2.0


def test_scripts_run_on_past_the_episode_length(tmp_path):
    env = make("ease/City-L0-v0", max_steps=1200)
    env.reset(seed=5)
    seen = [env.actors[0].action_at(0)[0]]
    for _ in range(1199):
        *_, info = env.step(0)
        seen.append(info["target_action"])
    bounds = [f for f, _ in env.target_boundaries(1200)]
    assert bounds == sorted(bounds) and bounds[0] > 0 and bounds[-1] > 1000
    assert np.diff([0] + bounds + [1200]).max() <= 4 * 25  # no action lasts longer than 4 s: spread over the whole clip
    spans = env.target_spans(1200)
    assert spans[0].start == 0 and spans[-1].start < 1200 <= spans[-1].end
    assert all(a.end == b.start for a, b in zip(spans, spans[1:]))  # they tile the clip
    assert seen == [s.action for s in spans for _ in range(s.start, min(s.end, 1200))]  # and say what info says
    assert len(set(seen[1000:])) >= 2  # not the last action repeated for ever

    # the same seed, the same long script, whatever the episode length and however far it was stepped
    short = make("ease/City-L0-v0")
    short.reset(seed=5)
    assert [(s.start, s.action) for s in short.target_spans(1200)] == [(s.start, s.action) for s in spans]

    # and a 1200-frame clip's truth files cover all of it
    clip = tmp_path / "long.mp4"
    r = CliRunner().invoke(cli, ["sim", "render", "City-L0", "--seed", "5", "--steps", "1200", "--camera", "fixed",
                                 "-o", str(clip), "--size", "48"])
    assert r.exit_code == 0, r.output
    gt = [int(row.split(",")[1]) for row in (tmp_path / "long.gt.csv").read_text().splitlines()[1:]]
    assert gt[-1] > 1000
    rows = [row.split(",") for row in (tmp_path / "long.segments.csv").read_text().splitlines()[1:]]
    starts, ends = [int(r[1]) for r in rows], [int(r[2]) for r in rows]
    assert starts[0] == 0 and ends[-1] == 1199 and all(e + 1 == s for e, s in zip(ends, starts[1:]))
    assert starts[1:] == gt


def _scene_video(path, n=30, size=(160, 90)):
    """n frames: red for the first half, blue for the second."""
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 25, size)
    for k in range(n):
        w.write(np.full((size[1], size[0], 3), (0, 0, 255) if k < n // 2 else (255, 0, 0), np.uint8))
    w.release()
    return path


def test_scene_video_is_streamed_looping_and_released(tmp_path):
    path = _scene_video(tmp_path / "scene.mp4")
    env = PanCropEnv("Room", 0, size=64, scene=str(path))
    obs, _ = env.reset(seed=0)
    src = env.scene_source

    def red(obs):  # RGB
        return float(((obs[..., 0] > 150) & (obs[..., 2] < 100)).mean()) > 0.3

    assert red(obs)
    for t in range(1, 100):  # past the video's 30 frames, three times over
        obs, *_ = env.step(0)
        assert red(obs) == (t % 30 < 15), t
        # one frame held: no list of frames, no array but the current frame
        assert not any(isinstance(v, (list, dict)) for v in vars(src).values())
        assert sum(v.nbytes for v in vars(src).values() if isinstance(v, np.ndarray)) == 900 * 1600 * 3
    assert src.cap is not None and src.cap.isOpened()
    cap = src.cap
    env.close()
    assert src.cap is None and not cap.isOpened()
    obs, _ = env.reset(seed=0)  # a later episode opens it again, from its first frame
    assert red(obs) and src.cap.isOpened()
    env.close()


@pytest.mark.parametrize("content", [b"not a video\n", b""])
def test_unreadable_scene_is_an_env_error(tmp_path, content):
    bad = tmp_path / "scene.mp4"
    bad.write_bytes(content)
    with pytest.raises(EnvError) as e:
        PanCropEnv("Room", 0, size=64, scene=str(bad))
    assert str(bad) in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(EnvError, match="no such file"):
        PanCropEnv("Room", 0, size=64, scene=str(tmp_path / "missing.mp4"))


def test_environment_names_match_case_insensitively_and_a_wrong_one_lists_the_choices():
    from ease_cli.cli.common import InputError, env_id

    assert env_id("room-l2") == "ease/Room-L2-v0" and env_id("URBANCITY") == "ease/UrbanCity-L0-v0"
    assert env_id("ease/City-L1-v0") == "ease/City-L1-v0"
    with pytest.raises(InputError, match="choose City, Room, UrbanCity"):
        env_id("Moon")


def test_sim_render_interrupted_keeps_the_frames_written_and_truth_cut_to_them(tmp_path, monkeypatch, interrupt_on_call):
    clip = tmp_path / "intr.mp4"
    monkeypatch.setattr(PanCropEnv, "step", interrupt_on_call(PanCropEnv.step, 60))  # Ctrl-C in the 60th step
    r = CliRunner().invoke(cli, ["sim", "render", "City-L1", "--seed", "2", "--steps", "400", "-o", str(clip), "--size", "64"])
    assert r.exit_code == 130, r.output
    assert f"ease: interrupted; kept {clip} (60 of 400 frames) and its truth cut to those frames" in r.output, r.output
    cap = cv2.VideoCapture(str(clip))
    n = 0
    while cap.read()[0]:
        n += 1
    assert n == 60
    rows = list(csv.DictReader(open(tmp_path / "intr.gt.csv")))
    bounds = [int(x["frame"]) for x in rows if int(x["frame"]) > 0]  # a clip with none has one row at frame 0
    assert bounds or [(x["frame"], x["kind"]) for x in rows] == [("0", "start")], rows
    spans = list(csv.DictReader(open(tmp_path / "intr.segments.csv")))
    assert all(0 < b < n for b in bounds)
    assert int(spans[0]["start_frame"]) == 0 and int(spans[-1]["end_frame"]) == n - 1  # they tile the clip, no further
    whole = make("ease/City-L1-v0")
    whole.reset(seed=2)
    assert bounds == [f for f, _ in whole.target_boundaries(400) if f < n]  # the same truth, cut where the clip ends
