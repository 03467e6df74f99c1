"""Defects from a third user trial of the CLI (tiny encoder, a few steps: fast): predictor files that do not fit
the encoders, a --predictor read only when used, -v in the tracking commands, a training -o over a file with no
run behind it, and --set values: a huge num_envs, a repeated field, the messages of size and lr."""

import pytest
import torch
from conftest import one_error_line, run_main

from ease_cli.cli.common import InputError
from ease_cli.core.predictor import CheckpointError, EventPredictor, PredictorConfig, load_predictor, save_predictor

TRAIN = ["track", "train", "--sim", "Room-L4", "--encoder", "tiny", "--steps", "8", "--set", "num_envs=2", "--set", "size=32",
         "--set", "hidden=8", "--set", "reduce=2", "--set", "buffer_size=64", "--set", "batch=8", "--set", "align_steps=8"]
EVAL = ["track", "eval", "--envs", "Room", "--episodes", "1", "--steps", "3", "--encoder", "tiny"]




@pytest.fixture
def predictors(tmp_path):
    """good.pt, one of 100-channel features, one whose weights do not fit its config, a text file, a policy file."""
    save_predictor(EventPredictor(), tmp_path / "good.pt")
    save_predictor(EventPredictor(PredictorConfig(channels=100)), tmp_path / "c100.pt")
    save_predictor(EventPredictor(), tmp_path / "lite0.pt", extra={"encoder": "lite0"})  # as `ease train` records it
    torch.save({"config": {"channels": 320, "hidden": 16, "kernel": 3}, "state_dict": EventPredictor().state_dict(), "extra": {}},
               tmp_path / "hidden16.pt")
    (tmp_path / "notes.pt").write_text("not weights")
    torch.save({"format": 1, "config": {}, "n_actions": 11}, tmp_path / "policy.pt")
    return tmp_path


def test_a_predictor_file_says_what_does_not_fit(predictors):
    said = {}
    for name in ("c100.pt", "hidden16.pt", "notes.pt", "policy.pt"):
        with pytest.raises(CheckpointError) as e:
            load_predictor(predictors / name)
        said[name] = str(e.value)
    assert "100-channel features" in said["c100.pt"] and "320" in said["c100.pt"]
    assert "size mismatch for inp.weight" in said["hidden16.pt"] and "hidden 16" in said["hidden16.pt"]
    assert "torch cannot read it as saved weights" in said["notes.pt"]
    assert "camera policy" in said["policy.pt"] and "--policy" in said["policy.pt"]
    load_predictor(predictors / "good.pt")  # and one that fits loads


def test_eval_and_segment_refuse_a_predictor_of_other_features_before_writing_anything(predictors, monkeypatch, capsys, clip):
    monkeypatch.chdir(predictors)
    code, _, err = run_main(monkeypatch, capsys, *EVAL, "--policy", "still,greedy", "--predictor", "c100.pt",
                            "--csv", "t.csv", "--episodes-out", "t.jsonl")
    one_error_line(code, err, "c100.pt", "100-channel")
    assert not (predictors / "t.jsonl").exists() and not (predictors / "t.csv").exists()
    code, _, err = run_main(monkeypatch, capsys, "segment", str(clip[0]), "--encoder", "tiny", "--predictor", "c100.pt")
    one_error_line(code, err, "100-channel")
    # features of the right shape from another encoder: refused the same way, by eval, track and segment
    for base in (EVAL + ["--policy", "greedy"], ["track", "--sim", "Room", "--steps", "3", "--encoder", "tiny", "--policy", "greedy"],
                 ["segment", str(clip[0]), "--encoder", "tiny"]):
        code, _, err = run_main(monkeypatch, capsys, *base, "--predictor", "lite0.pt")
        one_error_line(code, err, "lite0.pt: a predictor of the lite0 encoder's features; this run encodes with tiny")


@pytest.mark.parametrize("command", ["track", "eval"])
def test_a_predictor_is_read_even_where_unused_and_said_to_be_unused(command, predictors, monkeypatch, capsys):
    monkeypatch.chdir(predictors)
    base = (["track", "--sim", "Room", "--steps", "3", "--encoder", "tiny"] if command == "track" else EVAL) + \
        ["--policy", "still", "--no-events"]
    code, _, err = run_main(monkeypatch, capsys, *base, "--predictor", "notes.pt")
    one_error_line(code, err, "notes.pt")
    code, _, err = run_main(monkeypatch, capsys, *base, "--predictor", "good.pt")
    assert code == 0 and "--predictor good.pt: not used" in err, err


def test_verbose_says_what_the_tracking_commands_run(predictors, monkeypatch, capsys):
    monkeypatch.chdir(predictors)
    code, _, err = run_main(monkeypatch, capsys, *EVAL, "--policy", "greedy", "--predictor", "good.pt", "--no-events", "-v")
    assert code == 0 and "predictor good.pt" in err and "1 episode, 3 steps in" in err, err
    code, _, err = run_main(monkeypatch, capsys, "track", "--sim", "Room", "--steps", "3", "--encoder", "tiny", "--policy",
                            "greedy", "--no-events", "-v")
    assert code == 0 and "policy greedy on ease/Room-L0-v0" in err and "steps/s" in err, err
    code, _, err = run_main(monkeypatch, capsys, *TRAIN, "-o", "v.pt", "-v", "--set", "lr=2e-4")
    assert code == 0 and "training ease on ease/Room-L4-v0: 8 steps, seed 0, encoder tiny" in err and "lr=0.0002" in err, err


def test_train_does_not_write_over_a_file_with_no_run_behind_it(predictors, monkeypatch, capsys):
    monkeypatch.chdir(predictors)
    before = (predictors / "good.pt").read_bytes()
    code, _, err = run_main(monkeypatch, capsys, *TRAIN, "-o", "good.pt")
    one_error_line(code, err, "good.pt: a file is saved there", "--overwrite")
    assert (predictors / "good.pt").read_bytes() == before
    code, _, err = run_main(monkeypatch, capsys, *TRAIN, "-o", "good.pt", "--overwrite", "-q")
    assert code == 0, err
    assert (predictors / "good.pt").read_bytes() != before and (predictors / "good.pt.ckpt").is_file()


@pytest.mark.parametrize("setting, said", [
    ("num_envs=1000000", "num_envs must be at most 64"),
    ("lr=nan", "lr must be a positive finite number, not nan"),
    ("align_steps=-1", "align_steps must be at least 0, not -1"),
    ("size=0", "size must be at least 32 px, not 0"),
])
def test_set_values_are_refused_in_one_line_that_names_them(setting, said, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, _, err = run_main(monkeypatch, capsys, "track", "train", "--sim", "Room-L4", "--encoder", "tiny", "--set", setting,
                            "-o", "p.pt")
    one_error_line(code, err, said)
    assert not (tmp_path / "p.pt").exists()


def test_a_setting_given_twice_is_refused_not_overwritten(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, _, err = run_main(monkeypatch, capsys, *TRAIN, "--set", "hidden=16", "-o", "p.pt")
    one_error_line(code, err, "--set hidden given twice ('8', '16'): give it once")
    assert not (tmp_path / "p.pt").exists()


def test_sim_lists_read_as_eval_reads_them():
    import importlib

    train_env_ids = importlib.import_module("ease_cli.cli.track").train_env_ids
    assert train_env_ids(" Room-L4 , ,city-l4,") == "ease/Room-L4-v0,ease/City-L4-v0"
    assert train_env_ids("Room-L4,Room-L4") == "ease/Room-L4-v0,ease/Room-L4-v0"  # a repeat is a second share
    with pytest.raises(InputError, match="name at least one environment"):
        train_env_ids(" , ")


def test_eval_csv_into_a_json_name_is_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, _, err = run_main(monkeypatch, capsys, *EVAL, "--policy", "still", "--no-events", "--csv", "t.json")
    one_error_line(code, err, "--csv t.json: --csv writes CSV", "-o t.json")
    assert not (tmp_path / "t.json").exists()


def test_level_names_match_in_any_case(clip, monkeypatch, capsys):
    code, out, err = run_main(monkeypatch, capsys, "segment", str(clip[0]), "--encoder", "tiny", "--level", "COARSE", "--json")
    assert code == 0, err
    code, out2, err = run_main(monkeypatch, capsys, "segment", str(clip[0]), "--encoder", "tiny", "--level", "coarse", "--json")
    assert code == 0 and out == out2
