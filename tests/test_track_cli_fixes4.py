"""`ease track` defects from a third user trial (tiny encoder, a few steps: fast): a damaged or missing replay
buffer on --resume, a late Ctrl-C, --init's hint and names, seeds torch cannot take, messages that named the
install path, options given twice, what --no-events and a policy without boundaries print, comma lists."""

import json
import subprocess
import sys
import textwrap

import pytest
from conftest import ease_ok, one_error_line, pull_the_plug_after, run_main

TINY = ["--encoder", "tiny", "--set", "num_envs=2", "--set", "size=32", "--set", "hidden=8", "--set", "reduce=2",
        "--set", "buffer_size=64", "--set", "batch=8", "--set", "align_steps=8", "--set", "target_every=8"]
SIM = ["track", "--sim", "Room", "--encoder", "tiny", "--steps", "5"]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A stopped tiny training run (8 of 32 steps): the folder and the policy's name in it."""
    root = tmp_path_factory.mktemp("run")
    ease_ok("track", "train", "--sim", "Room-L4", "--steps", "8", *TINY, "-q", "-o", str(root / "p.pt"))
    return root, "p.pt"


def copy_run(run, to):
    import shutil

    root, name = run
    for f in root.iterdir():
        shutil.copy(f, to / f.name)
    return name


def test_a_damaged_replay_buffer_is_one_line_and_a_missing_one_a_warning(run, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    name = copy_run(run, tmp_path)
    replay = tmp_path / f"{name}.replay.pt"
    whole = replay.read_bytes()
    for damaged in (whole[: len(whole) // 2], b"a text file\n"):
        replay.write_bytes(damaged)
        code, _, err = run_main(monkeypatch, capsys, "track", "train", "-o", name, "--resume", "--steps", "16")
        one_error_line(code, err, f"{name}.replay.pt: damaged replay buffer", "delete it to resume with an empty one")
    replay.unlink()
    code, _, err = run_main(monkeypatch, capsys, "track", "train", "-o", name, "--resume", "--steps", "16")
    assert code == 0, err
    assert f"warning: {name}.replay.pt is missing: resuming with an empty replay buffer, not exactly" in err
    assert "resumed p.pt at step 8 (" in err and replay.is_file()  # saved anew at the end


def test_a_damaged_checkpoint_is_called_a_checkpoint(run, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    name = copy_run(run, tmp_path)
    ck = tmp_path / f"{name}.ckpt"
    ck.write_bytes(ck.read_bytes()[:1000])
    code, _, err = run_main(monkeypatch, capsys, "track", "train", "-o", name, "--resume", "--steps", "16")
    one_error_line(code, err, f"{name}.ckpt: not a training checkpoint written by `ease track train`")


def test_init_names_the_settings_to_pass_and_takes_names_in_any_case(run, tmp_path, monkeypatch, capsys):
    root, name = run
    monkeypatch.chdir(tmp_path)
    code, _, err = run_main(monkeypatch, capsys, "track", "train", "-o", "h.pt", "--policy", "HYBRID", "--init",
                            str(root / name), "--steps", "8", *TINY, "--set", "follow=true")
    one_error_line(code, err, "its network was trained with follow=false, this run asks for follow=true; a run from it keeps "
                              "its network's settings: drop those --set")
    # EASE is the shipped ease (a lite0 policy): the hint names the encoder, and the policy by its name
    code, _, err = run_main(monkeypatch, capsys, "track", "train", "-o", "h.pt", "--policy", "Hybrid", "--init", "EASE",
                            "--steps", "8", *TINY)
    one_error_line(code, err, "--init ease: trained on the lite0 encoder, not tiny: run it with --encoder lite0")
    code, _, err = run_main(monkeypatch, capsys, "track", "train", "-o", "h.pt", "--init", "Greedy", "--steps", "8", *TINY)
    one_error_line(code, err, "--init Greedy: greedy learns nothing to start from")
    (tmp_path / "talk.txt").write_text("hello\n")
    code, _, err = run_main(monkeypatch, capsys, "track", "train", "-o", "h.pt", "--init", "talk.txt", "--steps", "8", *TINY)
    said = one_error_line(code, err, "talk.txt: not a policy file written by `ease track train` (no loader for .txt")
    code, _, err = run_main(monkeypatch, capsys, *SIM, "--policy", "talk.txt")
    assert one_error_line(code, err) == said  # one wording for --init and --policy
    assert list(p.name for p in tmp_path.iterdir()) == ["talk.txt"]


def test_the_shipped_policy_is_named_by_its_name_with_the_encoder_to_use(monkeypatch, capsys):
    code, _, err = run_main(monkeypatch, capsys, *SIM, "--policy", "ease")
    line = one_error_line(code, err, "the shipped ease policy: trained on the lite0 encoder, not tiny: run it with --encoder lite0")
    assert "ease_cli/data" not in line


def test_a_seed_torch_cannot_take_is_refused_in_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, _, err = run_main(monkeypatch, capsys, "track", "train", "-o", "s.pt", "--steps", "8", *TINY,
                            "--seed", str(2**64))
    one_error_line(code, err, "--seed")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args, said", [
    (SIM + ["--sim", "City"], "--sim given twice: give it once"),
    (["track", "eval", "--policy", "still", "--envs", "Room", "--csv", "a.csv", "--csv", "b.csv"], "--csv given twice"),
    (["segment", "v.mp4", "--plot", "a.png", "--plot", "b.png"], "--plot given twice"),
    (["segment", "v.mp4", "-q", "-v"], "-q and -v contradict each other"),
])
def test_an_option_given_twice_is_refused(args, said, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, _, err = run_main(monkeypatch, capsys, *args)
    one_error_line(code, err, said)
    assert list(tmp_path.iterdir()) == []


def test_repeatable_options_and_flags_may_still_repeat(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, out, err = run_main(monkeypatch, capsys, *SIM, "--policy", "still", "--no-events", "--no-events", "-vv", "--json")
    assert code == 0, err
    assert "seed 10000," in err and "seeds 10000-10000" not in err  # -v: one seed is not a range


def test_no_events_prints_not_looked_for_and_mode2_is_always_in_a_dqns_lines(run, monkeypatch, capsys):
    root, name = run
    code, out, err = run_main(monkeypatch, capsys, *SIM, "--policy", "still", "--no-events", "--json")
    assert code == 0, err
    rec = json.loads(out)
    assert rec["boundaries"] is None and "mode1" not in rec and "mode2_boundaries" not in rec
    code, out, err = run_main(monkeypatch, capsys, *SIM, "--policy", "still", "--no-events")
    row = next(ln for ln in out.splitlines() if ln.lstrip().startswith("Room"))
    assert row.split()[5] == "–", row  # env seed AR AL SR bounds: not 0, which would read "none found"
    code, out, err = run_main(monkeypatch, capsys, *SIM, "--policy", str(root / name), "--json")
    assert code == 0, err
    rec = json.loads(out)
    assert rec["boundaries"] == [] and rec["mode2_boundaries"] == [] and "mode2" in rec


@pytest.mark.parametrize("option, value, what", [("--sim", "Room,City", "environment"), ("--policy", "ease,greedy", "policy")])
def test_a_list_on_plain_track_points_to_track_eval(option, value, what, monkeypatch, capsys):
    args = ["track", "--sim", "Room", "--encoder", "tiny", "--steps", "3"] if option == "--policy" else \
           ["track", "--encoder", "tiny", "--steps", "3"]
    code, _, err = run_main(monkeypatch, capsys, *args, option, value)
    one_error_line(code, err, f"{option} {value}: one {what} at a time here", "ease track eval")


def test_a_ctrl_c_after_the_last_line_exits_quietly(tmp_path):
    """A second Ctrl-C that lands while the interpreter shuts down (here: while it waits for a thread) ends the
    process at once with 130; Python's own handler would print a traceback from its threading module."""
    script = textwrap.dedent("""
        import os, signal, sys, threading, time
        from ease_cli.cli import main
        signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal
        def late():
            time.sleep(0.5)
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(5)
        sys.argv = ["ease", "--version"]
        threading.Thread(target=late).start()  # not a daemon: the shutdown waits for it
        main()
    """)
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert r.returncode == 130 and "Traceback" not in r.stderr and "KeyboardInterrupt" not in r.stderr, r.stderr
    assert "ease, version" in r.stdout


# ---------------------------------------------------------------- the hardware path (a user trial on the rig)

def test_calibration_refuses_a_video_file_before_the_head_moves(tmp_path, monkeypatch, capsys):
    from ease_cli.synthetic import make_video

    video = tmp_path / "cam.mp4"
    make_video(video, scenes=(5,), size=(64, 64), fps=10.0)
    # the port does not exist: the file is refused first, so nothing was opened, let alone moved
    code, _, err = run_main(monkeypatch, capsys, "track", "calibrate", "--device", "/dev/ttyUSB9", "--camera", str(video),
                            "-o", str(tmp_path / "head.json"))
    one_error_line(code, err, f"--camera {video}: calibration needs a live camera")
    assert not (tmp_path / "head.json").exists()


def test_a_calibration_whose_rig_dies_names_the_lost_head_first_and_the_missing_profile(rig, tmp_path, monkeypatch):
    from click.testing import CliRunner

    import ease_cli.track.devices as devices
    from ease_cli.cli import cli

    real_open_head = devices.open_head
    monkeypatch.setattr(devices, "open_head", lambda *a, **kw: real_open_head(*a, **kw, reconnect_s=0.5))  # give up soon
    srv, thread, result = rig("pelco-d", steps=100_000)
    pull_the_plug_after(srv, 20)
    out = tmp_path / "head.json"
    res = CliRunner().invoke(cli, ["track", "calibrate", "--device", srv.pty_path, "--camera", srv.url, "-o", str(out),
                                   "--axes", "pan", "--rates", "1", "--move-seconds", "2", "--camera-timeout", "1"])
    assert res.exit_code == 1, res.output
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith("ease: error: lost the head (") and "THE HEAD MAY STILL BE MOVING" in last, res.stderr
    assert f"no profile written to {out}" in last and not out.exists()


def test_the_json_of_a_run_whose_rig_dies_names_the_lost_head_as_its_error(rig, monkeypatch):
    from click.testing import CliRunner

    import ease_cli.track.devices as devices
    from ease_cli.cli import cli

    real_open_head = devices.open_head
    monkeypatch.setattr(devices, "open_head", lambda *a, **kw: real_open_head(*a, **kw, reconnect_s=0.5))
    srv, thread, result = rig("pelco-d", steps=100_000)
    pull_the_plug_after(srv, 10)
    res = CliRunner().invoke(cli, ["track", "--device", srv.pty_path, "--camera", srv.url, "--policy", "random", "--no-events",
                                   "--camera-timeout", "1", "--json"])
    assert res.exit_code == 1, res.output
    rec = json.loads(res.stdout.strip().splitlines()[-1])
    assert rec["head_lost"] and rec["error"].startswith("lost the head ("), rec
    assert res.stderr.strip().splitlines()[-1].startswith("ease: error: " + rec["error"].split(":")[0])


def test_a_ctrl_c_while_the_models_load_still_gives_the_json_object(tmp_path, monkeypatch, capsys):
    import importlib

    from ease_cli.synthetic import make_video

    track_cli = importlib.import_module("ease_cli.cli.track")  # the module (the package's `track` is its click group)

    video = tmp_path / "cam.mp4"
    make_video(video, scenes=(5,), size=(64, 64), fps=10.0)

    def interrupted(*a, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(track_cli, "build_perceiver", interrupted)
    code, out, err = run_main(monkeypatch, capsys, "track", "--device", "/dev/ttyUSB0", "--dry-run", "--camera", str(video),
                              "--policy", "still", "--encoder", "tiny", "--json")
    assert code == 130, err
    rec = json.loads(out)
    assert rec["ended_by"] == "interrupted" and rec["steps"] == 0 and rec["commands"] == 0, rec


def test_a_few_frames_dropped_while_the_loop_starts_are_counted_not_warned_of(tmp_path):
    import time

    from ease_cli.synthetic import make_video
    from ease_cli.track.devices.camera import Camera

    path = tmp_path / "cam.mp4"
    make_video(path, scenes=(30, 30), size=(64, 48), fps=50.0)
    warnings = []
    with Camera(str(path), timeout_s=2, warn=warnings.append) as cam:
        cam.read()
        time.sleep(0.12)  # the first step is slow (the models warm up): a few frames go by
        while cam.read() is not None:
            pass  # then the loop keeps pace
    st = cam.stats()
    assert 1 <= st["dropped"] < 10, st
    assert not [w for w in warnings if "dropped" in w], warnings


@pytest.mark.parametrize("extra, said", [
    (["--baud", "abc"], "'abc' is not a baud rate (a whole number, e.g. 9600)"),
    (["--speed-scale", "0"], "--speed-scale"),
])
def test_a_baud_rate_that_is_no_number_and_a_speed_scale_of_0_are_refused(extra, said, tmp_path, monkeypatch, capsys):
    code, _, err = run_main(monkeypatch, capsys, "track", "--device", "/dev/ttyUSB0", "--dry-run", "--camera", "0",
                            "--policy", "still", "--encoder", "tiny", *extra)
    one_error_line(code, err, said)


def test_an_unusual_baud_rate_is_warned_of(tmp_path, monkeypatch, capsys):
    from ease_cli.synthetic import make_video

    video = tmp_path / "cam.mp4"
    make_video(video, scenes=(5,), size=(64, 64), fps=10.0)
    code, _, err = run_main(monkeypatch, capsys, "track", "--device", "/dev/ttyUSB0", "--dry-run", "--camera", str(video),
                            "--policy", "still", "--encoder", "tiny", "--no-events", "--steps", "2", "--baud", "9601")
    assert code == 0, err
    assert "warning: --baud 9601 is not a standard rate" in err


def test_a_line_that_asks_for_help_gets_it_whatever_else_it_repeats(monkeypatch, capsys):
    code, out, err = run_main(monkeypatch, capsys, "segment", "v.mp4", "--plot", "a.png", "--plot", "b.png", "--help")
    assert code == 0 and out.startswith("Usage: ") and err == "", err


def test_a_policy_saved_as_pth_runs_and_starts_a_run(run, tmp_path, monkeypatch, capsys):
    import shutil

    root, name = run
    monkeypatch.chdir(tmp_path)
    shutil.copy(root / name, tmp_path / "p.pth")  # `ease track train -o p.pth` writes this suffix too
    code, out, err = run_main(monkeypatch, capsys, *SIM, "--policy", "p.pth", "--json")
    assert code == 0 and json.loads(out)["policy"] == "p.pth", err
    code, _, err = run_main(monkeypatch, capsys, "track", "train", "-o", "q.pt", "--init", "p.pth", "--steps", "8", *TINY, "-q")
    assert code == 0, err


def test_a_policy_file_brings_its_encoder_unless_one_is_typed(run, tmp_path, monkeypatch, capsys):
    root, name = run
    policy = str(root / name)  # trained with --encoder tiny
    code, out, err = run_main(monkeypatch, capsys, "track", "--sim", "Room", "--steps", "5", "--no-events", "--json",
                              "--policy", policy, "-v")
    assert code == 0, err
    assert f"encoder tiny: the one {policy} was trained on" in err
    assert json.loads(out.splitlines()[0])["length"] == 5
    code, out, err = run_main(monkeypatch, capsys, "track", "eval", "--policy", f"{policy},still", "--envs", "Room",
                              "--episodes", "1", "--steps", "5", "--no-events", "--json")
    assert code == 0, err
    assert [json.loads(ln)["policy"] for ln in out.splitlines()] == [policy, "still"]
    code, _, err = run_main(monkeypatch, capsys, "track", "--sim", "Room", "--steps", "5", "--policy", policy,
                            "--encoder", "lite0")
    one_error_line(code, err, "trained on the tiny encoder, not lite0: run it with --encoder tiny")


def test_a_shipped_policy_beside_a_tiny_file_keeps_the_default_and_the_refusal_names_the_file(run, monkeypatch, capsys):
    root, name = run
    policy = str(root / name)  # trained with --encoder tiny; the shipped ease runs on lite0: they cannot run together
    code, _, err = run_main(monkeypatch, capsys, "track", "eval", "--policy", f"ease,{policy}", "--envs", "Room",
                            "--episodes", "1", "--steps", "5", "--no-events")
    one_error_line(code, err, f"the policies were trained on different encoders (ease on lite0, {policy} on tiny): one run "
                              "uses one encoder; give them to separate runs")
