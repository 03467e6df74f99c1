"""The no-learning camera policies: PID mapping, registry, still/random/oracle/greedy, OpenCV trackers."""

import cv2
import gymnasium
import numpy as np
import pytest

import ease_cli.track  # noqa: F401  (registers the environments)
from ease_cli.errors import PolicyError
from ease_cli.track.env import ACTION_NAMES
from ease_cli.track.policies import PID, POLICIES, TRACKERS, Policy, State, make_policy, to_action
from ease_cli.track.policies.pid import BoxPID

A = {name: i for i, name in enumerate(ACTION_NAMES)}


def run(policy, env_id="ease/Room-L0-v0", seed=0, steps=500):
    """(actions, infos, summed reward, truncated) of one episode of at most ``steps`` steps."""
    env = gymnasium.make(env_id, disable_env_checker=True).unwrapped
    obs, info = env.reset(seed=seed)
    state = State(0, obs, info=info)
    policy.reset(state, seed=seed)
    actions, infos, total = [], [info], 0.0
    for t in range(1, steps + 1):
        a = policy.act(state)
        obs, r, term, trunc, info = env.step(a)
        actions.append(a)
        infos.append(info)
        total += r
        state = State(t, obs, info=info)
        if term or trunc:
            break
    return actions, infos, total, trunc and not term


# ---------------------------------------------------------------- pid.py
@pytest.mark.parametrize("dx, dy, dsize, expected", [
    (0.3, 0.0, None, "pan_right_slow"),
    (0.8, 0.1, None, "pan_right_fast"),  # far -> fast
    (-0.3, 0.05, None, "pan_left_slow"),
    (-0.9, 0.0, 0.5, "pan_left_fast"),  # pan before zoom
    (0.2, -0.3, None, "tilt_up_slow"),  # the larger axis first
    (0.05, 0.7, None, "tilt_down_fast"),
    (0.0, 0.0, 0.0, "stay"),  # centred, right size
    (0.05, -0.05, None, "stay"),  # inside the dead zone
    (0.02, 0.03, 0.5, "zoom_in"),  # too small
    (0.0, 0.0, -0.6, "zoom_out"),  # too big
    (0.0, 0.0, 0.05, "stay"),  # size inside its dead zone
])
def test_to_action(dx, dy, dsize, expected):
    assert ACTION_NAMES[to_action(dx, dy, dsize)] == expected


def test_pid_terms_and_anti_windup():
    d = PID(kp=0.0, kd=1.0)
    assert d.update(0.0) == 0.0 and d.update(0.2) == pytest.approx(0.2)
    p = PID(kp=0.0, ki=1.0, i_limit=0.5)
    outs = [p.update(0.1) for _ in range(100)]
    assert outs[:3] == pytest.approx([0.1, 0.2, 0.3])
    assert outs[-1] == pytest.approx(0.5)  # the integral is clamped at 0.5, not 10
    assert p.update(-0.1) == pytest.approx(0.4)  # so it unwinds at once
    p.reset()
    assert p.update(0.1) == pytest.approx(0.1)


def test_box_pid():
    c = BoxPID()
    assert ACTION_NAMES[c.act((44, 21, 64, 63), 84)] == "pan_right_slow"  # centre 54: 0.29 right
    c.reset()
    assert ACTION_NAMES[c.act((60, 21, 80, 63), 84)] == "pan_right_fast"  # centre 70: 0.67 right
    c.reset()
    assert ACTION_NAMES[c.act((32, 21, 52, 63), 84)] == "stay"  # centred, height 0.5
    c.reset()
    assert ACTION_NAMES[c.act((37, 32, 47, 52), 84)] == "zoom_in"  # centred, height 0.24
    assert ACTION_NAMES[BoxPID(zoom=False).act((37, 32, 47, 52), 84)] == "stay"


# ---------------------------------------------------------------- registry
def test_registry_names():
    # the no-learning ones (learned policies register beside them)
    assert {"still", "random", "oracle", "greedy", "mil", "camshift", "kcf", "csrt", "mosse", "tld"} <= set(POLICIES)
    for name in ("still", "random", "oracle", "greedy", "mil", "camshift"):
        p = make_policy(name)
        assert isinstance(p, Policy) and p.name == name
        assert isinstance(p.needs_truth, bool) and isinstance(p.needs_perception, bool)
    assert make_policy("oracle").needs_truth and make_policy("greedy").needs_perception
    assert not make_policy("mil").needs_truth


def test_policy_names_match_in_any_case_but_file_paths_do_not(tmp_path, monkeypatch):
    from ease_cli.track.policies import policy_name

    assert make_policy("Greedy").name == "greedy" and make_policy("ORACLE").name == "oracle"
    assert policy_name("Still") == "still" and policy_name("EASE") == "ease"
    monkeypatch.chdir(tmp_path)
    (tmp_path / "Random").write_bytes(b"\0")  # a file of that name is the file, as typed
    assert policy_name("Random") == "Random" and policy_name("runs/Best.pt") == "runs/Best.pt"
    with pytest.raises(PolicyError, match="no policy given"):
        make_policy("  ")


def test_unknown_policy(tmp_path):
    with pytest.raises(PolicyError, match="unknown policy 'nope'.*still.*greedy.*camshift"):
        make_policy("nope")
    f = tmp_path / "policy.bin"
    f.write_bytes(b"\0")
    with pytest.raises(PolicyError, match="no loader"):  # an existing file goes to the (empty) loader hook
        make_policy(str(f))


@pytest.mark.skipif(hasattr(cv2, "TrackerCSRT_create"), reason="opencv-contrib is installed")
@pytest.mark.parametrize("name", ["kcf", "csrt", "mosse", "tld"])
def test_contrib_tracker_missing(name):
    with pytest.raises(PolicyError, match=f"tracker {name} needs opencv-contrib-python-headless \\(which must not"):
        make_policy(name)


# ---------------------------------------------------------------- still, random, oracle
def test_still_never_moves():
    actions, infos, _, _ = run(make_policy("still"), steps=40)
    assert set(actions) == {0}
    assert {i["camera"] for i in infos[1:]} == {infos[1]["camera"]}  # step 1 may clamp the start to the scene


def test_random_reproducible():
    def acts(seed):
        p, s = make_policy("random"), State(0, np.zeros((84, 84, 3), np.uint8))
        p.reset(s, seed=seed)
        return [p.act(s) for _ in range(50)]

    a = acts(3)
    assert a == acts(3) and a != acts(4)
    assert set(a) <= set(range(len(ACTION_NAMES))) and len(set(a)) > 5


def test_oracle_reaches_the_cap():
    # City-L0 seed 2: the still camera loses the target by step 82; measured, the oracle: 500 steps, return 411.6
    still, _, _, _ = run(make_policy("still"), "ease/City-L0-v0", seed=2)
    assert len(still) < 100
    actions, infos, total, success = run(make_policy("oracle"), "ease/City-L0-v0", seed=2)
    assert success and len(actions) == 500
    assert all(i["target_in_view"] for i in infos)
    assert total > 350  # of at most 500
    assert set(actions) & {A["zoom_in"], A["zoom_out"]}  # it steers the size too


# ---------------------------------------------------------------- greedy
def blob(i, j, n=7, sigma=0.8):
    y, x = np.mgrid[:n, :n]
    a = np.exp(-((y - i) ** 2 + (x - j) ** 2) / (2 * sigma**2))
    return a / a.sum()


@pytest.mark.parametrize("cell, expected", [
    ((3, 6), "pan_right_fast"), ((3, 0), "pan_left_fast"), ((0, 3), "tilt_up_fast"), ((6, 3), "tilt_down_fast"),
    ((3, 4), "pan_right_slow"), ((2, 3), "tilt_up_slow"), ((3, 3), "stay"),
])
def test_greedy_pans_toward_the_blob(cell, expected):
    p = make_policy("greedy", how="follow")  # alpha alone: the features-free reading
    img = np.zeros((84, 84, 3), np.uint8)
    p.reset(State(0, img))
    assert p.act(State(0, img)) == A["stay"]  # no alpha on the first step
    assert ACTION_NAMES[p.act(State(1, img, alpha=blob(*cell)))] == expected


def test_greedy_smooths_u():
    p = make_policy("greedy", how="follow", smooth=0.5)
    img = np.zeros((84, 84, 3), np.uint8)
    p.reset(State(0, img))
    for t in range(1, 6):  # settled on the centre
        assert p.act(State(t, img, alpha=blob(3, 3))) == A["stay"]
    # one frame's jump to the right edge moves u only half-way: slow, not fast
    assert ACTION_NAMES[p.act(State(6, img, alpha=blob(3, 6)))] == "pan_right_slow"
    assert ACTION_NAMES[make_policy("greedy", how="follow", smooth=1.0).act(State(6, img, alpha=blob(3, 6)))] == "pan_right_fast"


# ---------------------------------------------------------------- trackers
@pytest.mark.slow
def test_mil_keeps_the_target_in_view():
    # Room-L0 seed 1: the still camera loses the target (terminated at step 68); measured, MIL
    # (upsample 3) + PID keeps it in view on all 150 steps
    still, _, _, _ = run(make_policy("still"), seed=1, steps=150)
    assert len(still) < 100
    # MIL draws random samples that OpenCV does not let us seed (two runs in one process differ),
    # so one of three tries must hold the target for all 150 steps
    for _ in range(3):
        actions, infos, _, _ = run(make_policy("mil"), seed=1, steps=150)
        if len(actions) == 150:
            break
    assert len(actions) == 150
    assert np.mean([i["target_in_view"] for i in infos]) >= 0.9
    assert len(set(actions)) > 1  # it steers, it does not just sit there


def test_camshift_follows_a_coloured_square():
    def frame(x):
        img = np.full((84, 84, 3), 128, np.uint8)
        img[30:50, x:x + 12] = (220, 30, 30)  # RGB red
        return img

    p = make_policy("camshift", upsample=1)
    p.reset(State(0, frame(36), info={"target_box": (36, 30, 48, 50)}))
    acts = [p.act(State(t, frame(36 + 4 * t))) for t in range(1, 8)]
    assert ACTION_NAMES[acts[-1]].startswith("pan_right")
    assert p.box[0] == pytest.approx(36 + 4 * 7, abs=2)


def test_tracker_init_box_and_failure(monkeypatch):
    class Flaky:
        def init(self, frame, box):
            self.box, self.n = box, 0

        def update(self, frame):
            self.n += 1
            if self.n == 1:
                return True, (self.box[0] + 60, self.box[1], self.box[2], self.box[3])  # far right
            raise cv2.error("lost")

    monkeypatch.setitem(TRACKERS, "mil", Flaky)
    p = make_policy("mil", upsample=1, init_box=(10, 20, 24, 60), hold=2)
    img = np.zeros((84, 84, 3), np.uint8)
    p.reset(State(0, img))  # no info: the box comes from init_box
    assert p.act(State(1, img)) == A["pan_right_fast"]
    assert [p.act(State(t, img)) for t in range(2, 6)] == [A["pan_right_fast"]] * 2 + [A["stay"]] * 2
    with pytest.raises(PolicyError, match="needs the target's box"):
        make_policy("camshift").reset(State(0, img))
    with pytest.raises(PolicyError, match="outside the 84x84 view"):
        make_policy("camshift", init_box=(90, 10, 100, 40)).reset(State(0, img))
