"""`ease track` CLI defects from a second user trial (tiny encoder, a few steps: fast): outputs that are one
file, a policy file named as typed, a --box the tracker cannot start from, a capped episode's partial line,
repeated policies and environments, outputs that are folders, files that are no policy, Mode 2 in the table."""

import json
import shutil
import subprocess
import sys

import pytest
from click.testing import CliRunner
from conftest import ease_ok, one_error_line, run_main

import ease_cli.track.evaluate as evaluate

SIM = ["track", "--sim", "Room", "--encoder", "tiny", "--steps", "5"]
EVAL = ["track", "eval", "--envs", "Room", "--episodes", "1", "--steps", "3", "--encoder", "tiny"]
TINY = ["--encoder", "tiny", "--set", "num_envs=2", "--set", "size=32", "--set", "hidden=8", "--set", "reduce=2",
        "--set", "buffer_size=64", "--set", "batch=8", "--set", "align_steps=8", "--set", "target_every=8"]
NOT_A_POLICY = "not a policy file written by `ease track train`"


@pytest.fixture(scope="module")
def policy_files(tmp_path_factory):
    """Two tiny DQN policy files of one name in two folders: (folder, "a/c.pt", "b/c.pt")."""
    root = tmp_path_factory.mktemp("policies")
    (root / "a").mkdir()
    (root / "b").mkdir()
    ease_ok("track", "train", "--sim", "Room-L4", "--steps", "8", *TINY, "-q", "-o", str(root / "a" / "c.pt"))
    shutil.copy(root / "a" / "c.pt", root / "b" / "c.pt")
    return root, "a/c.pt", "b/c.pt"




# ---------------------------------------------------------------- 1. no output is an input or another output

@pytest.mark.parametrize("given, said", [
    (["--csv", "clash.csv", "--episodes-out", "clash.csv"], "--episodes-out clash.csv: the same file as the output --csv"),
    (["--csv", "a.csv", "-o", "a.csv"], "-o a.csv: the same file as the output --csv"),
    (["-o", "t.json", "--episodes-out", "./t.json"], "--episodes-out ./t.json: the same file as the output -o"),
])
def test_eval_refuses_two_outputs_in_one_file(given, said, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, out, err = run_main(monkeypatch, capsys, *EVAL, "--policy", "greedy", *given)
    one_error_line(code, err, said)
    assert out == "" and list(tmp_path.iterdir()) == []  # refused before anything ran or was written


def test_eval_refuses_an_output_over_a_policy_file_and_writes_both_csvs(policy_files, tmp_path, monkeypatch, capsys):
    root, a, _ = policy_files
    monkeypatch.chdir(root)
    before = (root / a).read_bytes()
    code, _, err = run_main(monkeypatch, capsys, *EVAL, "--policy", f"greedy,{a}", "--csv", a)
    one_error_line(code, err, f"--csv {a}: the same file as the input --policy")
    assert (root / a).read_bytes() == before
    # -o T.csv and --csv U.csv: both are written (neither is dropped)
    code, _, err = run_main(monkeypatch, capsys, *EVAL, "--policy", "greedy", "--csv", str(tmp_path / "u.csv"),
                            "-o", str(tmp_path / "t.csv"), "-q")
    assert code == 0, err
    assert (tmp_path / "u.csv").read_text() == (tmp_path / "t.csv").read_text() != ""


def test_track_refuses_out_and_record_in_one_place_and_train_its_init_as_output(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, out, err = run_main(monkeypatch, capsys, *SIM, "--policy", "greedy", "--out", "x.mp4", "--record", "x.mp4")
    one_error_line(code, err, "--record x.mp4: the same file as the output --out")
    assert list(tmp_path.iterdir()) == []  # no folder made, no episode run
    (tmp_path / "p.pt").write_bytes(b"weights")
    code, _, err = run_main(monkeypatch, capsys, "track", "train", "-o", "p.pt", "--init", "p.pt", "--overwrite", *TINY)
    one_error_line(code, err, "-o p.pt: the same file as the input --init")
    assert (tmp_path / "p.pt").read_bytes() == b"weights"


def test_device_run_refuses_record_into_the_out_folder(tmp_path, monkeypatch, capsys):
    from ease_cli.synthetic import make_video

    video = tmp_path / "cam.mp4"
    make_video(video, scenes=(10,), size=(112, 112), fps=10.0)
    code, _, err = run_main(monkeypatch, capsys, "track", "--device", "/dev/ttyUSB7", "--dry-run", "--camera", str(video),
                            "--policy", "still", "--encoder", "tiny", "--out", str(tmp_path / "r.mp4"),
                            "--record", str(tmp_path / "r.mp4"))
    one_error_line(code, err, "the same file as the output --out")
    code, _, err = run_main(monkeypatch, capsys, "track", "--device", "/dev/ttyUSB7", "--dry-run", "--camera", str(video),
                            "--policy", "still", "--encoder", "tiny", "--record", str(video))
    one_error_line(code, err, "the same file as the input --camera")


# ---------------------------------------------------------------- 2. a policy file is named by its path as typed

def test_a_policy_file_is_named_as_typed_in_rows_episode_lines_tables_and_track_json(policy_files, monkeypatch, capsys):
    root, a, b = policy_files
    monkeypatch.chdir(root)
    code, out, err = run_main(monkeypatch, capsys, *EVAL, "--policy", f"{a},{b}", "--episodes-out", "fe.jsonl", "--json")
    assert code == 0, err
    assert [json.loads(line)["policy"] for line in out.splitlines()] == [a, b]
    assert [json.loads(line)["policy"] for line in open("fe.jsonl")] == [a, b]
    code, out, err = run_main(monkeypatch, capsys, *EVAL, "--policy", f"{a},{b}")
    assert code == 0, err
    rows = [ln.split() for ln in out.splitlines() if "Room-L0" in ln]
    assert [r[0] for r in rows] == [a, b], out
    code, out, err = run_main(monkeypatch, capsys, *SIM, "--policy", a, "--json")
    assert code == 0, err
    assert json.loads(out.splitlines()[0])["policy"] == a
    code, out, err = run_main(monkeypatch, capsys, *SIM, "--policy", b)
    assert code == 0, err
    assert f"1 episode(s) of {b}" in out.splitlines()[0], out  # the run's one policy: in the title, as typed


def test_a_registered_name_keeps_its_own_case_and_a_dqn_policy_is_named_once():
    from ease_cli.cli.track import build_policy
    from ease_cli.track.policies import make_policy

    assert build_policy("Greedy", "tiny").name == "greedy" and make_policy("MIL").name == "mil"


# ---------------------------------------------------------------- 3. a --box the tracker cannot start from

@pytest.fixture(scope="module")
def city_video(tmp_path_factory):
    from ease_cli.synthetic import make_video

    path = tmp_path_factory.mktemp("cam") / "city.mp4"
    make_video(path, scenes=(12,), size=(112, 112), fps=10.0, seed=4)
    return path


def device(camera, box, *extra):
    return CliRunner().invoke(__import__("ease_cli.cli", fromlist=["cli"]).cli,
                              ["track", "--device", "/dev/ttyUSB0", "--camera", str(camera), "--dry-run", "--box", box,
                               "--policy", "mil", "--steps", "3", "--encoder", "tiny", *extra])


@pytest.mark.parametrize("box, opencv", [("0,0,112,112", "posSamples"), ("0,0,111,111", "negSamples")])
def test_a_box_the_tracker_cannot_start_from_is_one_line_and_exit_2(city_video, box, opencv):
    res = device(city_video, box)
    assert res.exit_code == 2, res.output
    errors = [ln for ln in res.output.splitlines() if ln.startswith("ease: error:")]
    assert len(errors) == 1 and errors[0].startswith(f"ease: error: --box {box}: tracker mil cannot start from the box"), res.output
    assert "too little of the view around it" in errors[0] and opencv in errors[0]
    assert "Traceback" not in res.output and "cv2.error" not in res.output


def test_a_box_under_one_view_pixel_is_called_too_small_not_outside(city_video):
    from ease_cli.cli.hardware import check_box
    from ease_cli.errors import EaseError

    # a 112 x 112 camera: the policy's 84 x 84 view pixels are 1.33 camera pixels; X,Y,W,H = 10,10,1,1 is inside
    with pytest.raises(EaseError, match=r"--box 10,10,1,1 is 1x1 camera pixels \(X,Y,W,H\), smaller than one pixel of "
                                        r"the policy's 84x84 view.*1\.33 camera pixels.*at least 1\.34") as e:
        check_box((10, 10, 1, 1), (112, 112))
    assert "outside" not in str(e.value)
    assert check_box((10, 10, 2, 2), (112, 112)) == (10, 10, 2, 2)
    with pytest.raises(EaseError, match="is outside what the policy sees"):  # the overlap is what counts there
        check_box((111, 10, 20, 20), (112, 112))
    res = device(city_video, "10,10,1,1")
    assert res.exit_code == 2 and "too small to track" in res.output and "outside" not in res.output, res.output
    res = device(city_video, "10,10,2,2")  # 1.5 view pixels: the tracker starts (and does not hang)
    assert res.exit_code == 0, res.output


def test_a_tiny_start_box_is_grown_so_mil_starts_instead_of_hanging():
    from ease_cli.track.policies.trackers import MIN_SIDE, start_rect

    assert start_rect((30, 30, 60, 60), (252, 252)) == (30, 30, 60, 60)  # as before for any box of MIN_SIDE or more
    assert start_rect((30, 30, 3, 3), (252, 252)) == (28, 28, MIN_SIDE, MIN_SIDE)  # grown about its centre
    assert start_rect((250, 0, 3, 3), (252, 252)) == (246, 0, MIN_SIDE, MIN_SIDE)  # and kept in the frame
    # OpenCV's MIL never returns from init on a 4 x 4 patch: in a subprocess, so a hang fails the test instead
    code = ("import numpy as np\n"
            "from ease_cli.track.policies.base import State\n"
            "from ease_cli.track.policies.trackers import TrackerPolicy\n"
            "img = (np.random.default_rng(0).random((84, 84, 3)) * 255).astype(np.uint8)\n"
            "for box in [(10, 10, 11, 11), (40, 40, 41.5, 41.5), (0, 0, 1, 1), (83, 83, 84, 84)]:\n"
            "    p = TrackerPolicy('mil', init_box=box)\n"
            "    p.reset(State(0, img))\n"
            "    p.act(State(1, img))\n"
            "print('started')\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and "started" in res.stdout, res.stderr


# ---------------------------------------------------------------- 4. a capped episode's partial line succeeded

def test_an_episode_interrupted_after_its_last_step_is_a_success_and_one_cut_short_is_not(monkeypatch, capsys):
    def ctrl_c(*a, **kw):  # a Ctrl-C while the finished episode's events are scored
        raise KeyboardInterrupt

    monkeypatch.setattr(evaluate, "event_scores", ctrl_c)
    code, out, err = run_main(monkeypatch, capsys, *SIM, "--policy", "greedy", "--episodes", "2", "--json")
    assert code == 130, err
    line = json.loads(out.splitlines()[-1])
    assert line["partial"] and line["length"] == 5 and line["success"] is True, line
    monkeypatch.undo()

    real = evaluate.run_loop

    def cut_short(*a, **kw):  # a Ctrl-C at step 3 of 5
        for step in real(*a, **kw):
            if step.t == 3:
                raise KeyboardInterrupt
            yield step

    monkeypatch.setattr(evaluate, "run_loop", cut_short)
    code, out, err = run_main(monkeypatch, capsys, *SIM, "--policy", "greedy", "--json")
    assert code == 130, err
    line = json.loads(out.splitlines()[-1])
    assert line["partial"] and line["length"] == 2 and line["success"] is False, line


# ---------------------------------------------------------------- 5. repeated policies and environments run once

def test_repeated_policies_and_environments_run_once_with_a_warning(policy_files, monkeypatch, capsys):
    root, a, _ = policy_files
    monkeypatch.chdir(root)
    code, out, err = run_main(monkeypatch, capsys, *EVAL[:2], *EVAL[4:], "--policy", f"greedy,Greedy,{a},./{a}", "--envs",
                              "Room,room,ROOM-L0", "--json")
    assert code == 0, err
    assert [(r["policy"], r["env"]) for r in map(json.loads, out.splitlines())] == \
        [("greedy", "ease/Room-L0-v0"), (a, "ease/Room-L0-v0")]
    warnings = [ln for ln in err.splitlines() if ln.startswith("warning:")]
    assert any(ln.startswith("warning: --policy: dropped the repeats Greedy (= greedy)") and f"./{a} (= {a})" in ln
               for ln in warnings), err
    assert any(ln.startswith("warning: --envs: dropped the repeats room (= Room, ease/Room-L0-v0), ROOM-L0 (= Room")
               for ln in warnings), err
    code, out, err = run_main(monkeypatch, capsys, *EVAL[:2], *EVAL[4:], "--policy", "greedy,still", "--envs", "Room,City",
                              "--json")
    assert code == 0 and len(out.splitlines()) == 4 and "warning" not in err, err  # nothing repeated: nothing said


# ---------------------------------------------------------------- 6. a file output that is a folder

@pytest.mark.parametrize("args, example", [
    (["track", "train", "--steps", "8", "--encoder", "tiny", "-o", "tr"], "tr/policy.pt"),
    ([*EVAL, "--policy", "greedy", "--csv", "tr"], "tr/table.csv"),
    ([*EVAL, "--policy", "greedy", "-o", "tr"], "tr/table.csv"),
    ([*EVAL, "--policy", "greedy", "--episodes-out", "tr"], "tr/episodes.jsonl"),
    ([*SIM, "--policy", "greedy", "--record", "tr"], "tr/run.mp4"),
])
def test_a_file_output_that_is_a_folder_says_so_and_suggests_a_file_in_it(args, example, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "tr").mkdir()
    code, _, err = run_main(monkeypatch, capsys, *args)
    one_error_line(code, err, f"tr: is a folder; give a file name, e.g. {example}")
    assert "is a directory" not in err and list((tmp_path / "tr").iterdir()) == []


# ---------------------------------------------------------------- 7. a file that is no policy: one wording

def test_files_that_are_no_policy_are_refused_in_one_wording(tmp_path, monkeypatch, capsys):
    from ease_cli.core.predictor import EventPredictor, save_predictor

    monkeypatch.chdir(tmp_path)
    (tmp_path / "talk.gt.csv").write_text("video,frame\nclip.mp4,30\n")
    (tmp_path / "notes.pt").write_text("not a checkpoint")
    save_predictor(EventPredictor(), tmp_path / "predictor.pt")
    said = {}
    for name in ("talk.gt.csv", "notes.pt", "predictor.pt"):
        code, _, err = run_main(monkeypatch, capsys, *SIM, "--policy", name)
        said[name] = one_error_line(code, err, f"ease: error: {name}: {NOT_A_POLICY} (")
    assert "no loader for .csv policy files" in said["talk.gt.csv"]
    assert "torch cannot read it" in said["notes.pt"]
    assert "event predictor" in said["predictor.pt"] and "not an ease policy file" not in said["predictor.pt"]
    code, _, err = run_main(monkeypatch, capsys, *EVAL, "--policy", "predictor.pt")  # eval says it the same way
    one_error_line(code, err, f"predictor.pt: {NOT_A_POLICY} (it is an event predictor")


def test_tracking_md_quotes_the_wording_the_cli_gives():
    from pathlib import Path

    text = " ".join((Path(__file__).parents[1] / "docs" / "tracking.md").read_text().split())
    assert f'"talk.gt.csv: {NOT_A_POLICY} (no loader for .csv policy files; known: .pt, .pth)"' in text


# ---------------------------------------------------------------- 8. the episode table labels Mode 1 and Mode 2

def test_the_episode_table_labels_mode_1_and_shows_mode_2_for_a_dqn(policy_files, monkeypatch, capsys):
    root, a, _ = policy_files
    monkeypatch.chdir(root)
    code, out, err = run_main(monkeypatch, capsys, *SIM, "--policy", a)
    assert code == 0, err
    lines = out.splitlines()
    first = next(i for i, ln in enumerate(lines) if "Room-L0" in ln)
    assert "Mode 1" in lines[first] and lines[first + 1].split()[:2] == ["Mode", "2"], out
    assert len(lines[first + 1].split()) == 7, out  # Mode 2, its boundaries, F1, F1 rel, MoF, IoU
    assert "Mode 2 from the DQN's hidden state" in " ".join(out.split())
    assert max(len(ln) for ln in lines) <= 80
    code, out, err = run_main(monkeypatch, capsys, *SIM, "--policy", "greedy")  # no controller: Mode 1 alone
    assert code == 0, err
    assert "Mode 1" in out and "Mode 2 " not in out.split("events:")[0]


def test_eval_starts_every_episode_from_the_predictor_given(tmp_path, monkeypatch, capsys):
    """`ease track eval --predictor FILE`, as `ease track --predictor`: greedy (which brings no predictor of its
    own) then watches through that predictor instead of the shipped one."""
    import importlib

    import torch

    from ease_cli.core.predictor import EventPredictor, save_predictor

    cli_track = importlib.import_module("ease_cli.cli.track")  # the module, not the click group the package exports
    model = EventPredictor()
    with torch.no_grad():  # far from persistence, so that it cannot be mistaken for the default start
        for p in model.out.parameters():
            p.normal_(0, 0.5, generator=torch.Generator().manual_seed(3))
    save_predictor(model, tmp_path / "pred.pt")
    built = []
    build = cli_track.build_perceiver
    monkeypatch.setattr(cli_track, "build_perceiver", lambda enc, pred=None: built.append(build(enc, pred)) or built[-1])
    starts = []
    perception = evaluate.Perception
    monkeypatch.setattr(evaluate, "Perception", lambda perceiver, predictor=None: starts.append(predictor) or perception(perceiver, predictor))
    monkeypatch.chdir(tmp_path)
    for extra in ([], ["--predictor", "pred.pt"]):
        code, _, err = run_main(monkeypatch, capsys, "track", "eval", "--envs", "Room", "--episodes", "2", "--steps", "5",
                                "--encoder", "tiny", "--policy", "greedy", "--no-events", *extra)
        assert code == 0, err
    default, given = (b.initial_predictor.out.weight for b in built)
    assert len(built) == 2 and not torch.equal(default, model.out.weight) and torch.equal(given, model.out.weight)
    assert starts == [None] * 4  # each episode starts from its perceiver's predictor (greedy has none of its own)
