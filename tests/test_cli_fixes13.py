"""Defects found by a user trial of 2026-12-25 (the last round): each test builds the case."""

import csv
import json
import warnings

import numpy as np
import pytest
from click.testing import CliRunner

import ease_cli.core.encoder as encoder_module
from ease_cli.cli import cli
from ease_cli.io.features import load_training_features
from ease_cli.synthetic import make_video

TINY = ["--encoder", "tiny"]


def test_train_encodes_a_video_as_segment_and_features_do(tmp_path, monkeypatch):
    # `ease train VIDEO` asked the encoder for "auto" precision: bf16 on a CPU with AVX512-BF16 or AMX, while
    # `ease segment` and `ease features` encode in fp32 -- the predictor learned other features than it runs on
    monkeypatch.setattr(encoder_module, "bf16_is_fast", lambda: True)  # as on such a CPU, wherever the test runs
    video = tmp_path / "v.mp4"
    make_video(video, scenes=(20,), size=(96, 72), seed=4)
    assert CliRunner().invoke(cli, ["features", str(video), "-o", str(tmp_path / "f.npy"), *TINY]).exit_code == 0
    stored = np.load(tmp_path / "f.npy").astype(np.float32)
    (trained,) = load_training_features([str(video)], "tiny")
    assert trained.dtype == np.float16  # kept in half precision: equal to the stored features to its rounding
    np.testing.assert_allclose(trained.astype(np.float32), stored, rtol=2e-3, atol=2e-3)
    bf16 = encoder_module.Encoder("tiny", None, "bf16")  # what it was: farther from them than the rounding
    frames = [f.image for f in __import__("ease_cli.io.video", fromlist=["VideoSource"]).VideoSource(str(video))]
    assert np.abs(bf16(frames).numpy() - stored).max() > 5e-3


def test_train_verbose_says_how_it_encodes_and_trains(tmp_path):
    video = tmp_path / "v.mp4"
    make_video(video, scenes=(24,), size=(96, 72), seed=5)
    res = CliRunner().invoke(cli, ["train", str(video), "-o", str(tmp_path / "p.pt"), "--epochs", "1", "--seq-len", "4",
                                   "-v", *TINY])
    assert res.exit_code == 0, res.output
    said = res.output
    assert "encoder tiny in fp32" in said and "v.mp4: 24 frames encoded in" in said
    assert "1 input, 24 frames; epochs 1, seq-len 4" in said and "1 epoch trained in" in said


def test_a_plot_titled_in_a_script_the_font_lacks_warns_nothing(tmp_path):
    from ease_cli.io.outputs import pyplot, save_figure

    plt = pyplot()
    fig, ax = plt.subplots()
    ax.set_title("日本の動画.mp4")
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        save_figure(fig, tmp_path / "p.png")
    assert (tmp_path / "p.png").stat().st_size > 0
    assert not [w for w in seen if "Glyph" in str(w.message)]
    fig, ax = plt.subplots()
    ax.set_title("日本")
    with warnings.catch_warnings(record=True) as seen:  # the warning that save_figure keeps from the user
        warnings.simplefilter("always")
        fig.savefig(tmp_path / "q.png")
    plt.close(fig)
    assert [w for w in seen if "Glyph" in str(w.message)]

    def warns(path, **kw):  # matplotlib 3.7 words it "missing from current font", later ones "missing from font(s) X"
        warnings.warn("Glyph 26085 (\\N{CJK UNIFIED IDEOGRAPH-65E5}) missing from current font.", UserWarning, stacklevel=2)
        warnings.warn("Glyph 26085 (\\N{CJK UNIFIED IDEOGRAPH-65E5}) missing from font(s) DejaVu Sans.", UserWarning, stacklevel=2)

    fig = plt.figure()
    fig.savefig = warns
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        save_figure(fig, tmp_path / "r.png")
    assert not seen


def test_a_whole_runs_exports_remove_the_partial_ones_an_interrupted_run_left(tmp_path):
    video = tmp_path / "v.mp4"
    make_video(video, scenes=(20, 20), size=(96, 72), seed=6)
    for suffix in (".partial.edl", ".partial.cuts.txt"):
        (tmp_path / f"v{suffix}").write_text("left by an interrupted run\n")
    (tmp_path / "other.partial.edl").write_text("another video's\n")
    res = CliRunner().invoke(cli, ["segment", str(video), "-o", str(tmp_path / "v.csv"), "--export", "edl,ffmpeg-cuts", *TINY])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "v.edl").is_file() and (tmp_path / "v.cuts.txt").is_file()
    assert not (tmp_path / "v.partial.edl").exists() and not (tmp_path / "v.partial.cuts.txt").exists()
    assert (tmp_path / "other.partial.edl").is_file()


def test_summary_and_segment_tables_give_one_time_to_the_same_digits(tmp_path):
    video = tmp_path / "v.mp4"
    make_video(video, scenes=(13, 17), size=(96, 72), fps=24.0, seed=7)
    runner = CliRunner()
    assert runner.invoke(cli, ["segment", str(video), "-o", str(tmp_path / "s.csv"), *TINY]).exit_code == 0
    assert runner.invoke(cli, ["summarize", str(video), "--out", str(tmp_path / "sum"), *TINY]).exit_code == 0
    with open(tmp_path / "s.csv") as fh:
        seg = {r["segment"]: r["start_time"] for r in csv.DictReader(fh)}
    with open(tmp_path / "sum" / "summary.csv") as fh:
        summ = {r["segment"]: r["start_time"] for r in csv.DictReader(fh)}
    assert len(seg) >= 2 and seg == summ
    assert seg["1"] == "0.5417"  # frame 13 at 24 fps, to 4 decimals in both


@pytest.mark.parametrize("name", ["clips/x.mp4", "out.csv"])
def test_an_output_folder_named_like_a_file_is_refused(tmp_path, name):
    video = tmp_path / "v.mp4"
    make_video(video, scenes=(12,), size=(96, 72), seed=8)
    res = CliRunner().invoke(cli, ["split", str(video), "-o", str(tmp_path / name), *TINY])
    assert res.exit_code == 2
    assert "names a" in res.output and "give a folder" in res.output
    assert not (tmp_path / name).exists()
    (tmp_path / "old.mp4").mkdir()  # a folder that exists is the user's own: taken as it is
    assert CliRunner().invoke(cli, ["split", str(video), "-o", str(tmp_path / "old.mp4"), *TINY]).exit_code == 0


def test_a_summary_of_several_videos_names_their_folders_whatever_their_names(tmp_path):
    # clip.avi.mp4's folder is DIR/clip.avi: the program named it, so the "named like a file" refusal is not for it
    for name, seed in (("clip.avi.mp4", 1), ("b.mp4", 2)):
        make_video(tmp_path / name, scenes=(12,), size=(96, 72), seed=seed)
    res = CliRunner().invoke(cli, ["summarize", str(tmp_path / "clip.avi.mp4"), str(tmp_path / "b.mp4"), "--out",
                                   str(tmp_path / "sums"), *TINY])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "sums" / "clip.avi" / "index.html").is_file() and (tmp_path / "sums" / "b" / "index.html").is_file()
    res = CliRunner().invoke(cli, ["summarize", str(tmp_path / "b.mp4"), "--out", str(tmp_path / "s.html"), *TINY])
    assert res.exit_code == 2 and "give a folder" in res.output and not (tmp_path / "s.html").exists()


def test_a_still_image_is_not_taken_for_a_one_frame_video(tmp_path):
    import cv2

    cv2.imwrite(str(tmp_path / "0000.jpg"), np.full((72, 96, 3), 128, np.uint8))
    res = CliRunner().invoke(cli, ["segment", str(tmp_path / "0000.jpg"), *TINY])
    assert res.exit_code == 2 and "a still image, not a video" in res.output


def test_footage_at_a_few_frames_a_second_is_told_its_fine_level_is_noisy(tmp_path, monkeypatch):
    import ease_cli.api as api

    monkeypatch.setattr(api, "_told_of_few_frames", False)  # once a process: this test's process is pytest's
    slow, usual = tmp_path / "slow.mp4", tmp_path / "usual.mp4"
    make_video(slow, scenes=(30,), size=(96, 72), fps=5.0, seed=9)
    make_video(usual, scenes=(30,), size=(96, 72), fps=25.0, seed=9)
    said = []
    for args in ([str(usual)], [str(slow), "--level", "medium"], [str(slow), "-q"], [str(slow)], [str(slow)]):
        res = CliRunner().invoke(cli, ["segment", *args, *TINY])
        assert res.exit_code == 0, res.output
        said += [ln for ln in res.output.splitlines() if "frames a side" in ln]
    assert said == ["warning: slow.mp4: at 5 fps the action level reads 2 frames a side of each change (0.48 s), and its fine "
                    "boundaries come often on noise: --level medium keeps the shot changes, freezes and large changes alone "
                    "(said of the first such video only)"]  # not at 25 fps, nor at --level medium, nor with -q, nor twice


# ---------------------------------------------------------------- ease track (a user trial of the same day)

def test_a_device_run_stopped_while_it_starts_up_still_prints_its_json_object(tmp_path, monkeypatch):
    # a Ctrl-C in the first second or two -- the policy file read for its encoder, torch imported -- printed nothing
    import importlib

    track_cli = importlib.import_module("ease_cli.cli.track")  # the module; `ease_cli.cli.track` is the command group

    def interrupted(*a, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(track_cli, "adopted_encoder", interrupted)
    video = tmp_path / "cam.mp4"
    make_video(video, scenes=(10,), size=(112, 112), fps=10.0)
    res = CliRunner().invoke(cli, ["track", "--device", "/dev/ttyUSB7", "--dry-run", "--camera", str(video), "--policy", "still",
                                   "--json", *TINY])
    assert res.exit_code == 130
    (line,) = [ln for ln in res.output.splitlines() if ln.startswith("{")]
    run = json.loads(line)
    assert run["ended_by"] == "interrupted" and run["steps"] == 0 and run["commands"] == 0 and run["policy"] == "still"


def test_the_track_bar_counts_steps_to_its_total(monkeypatch):
    # it counted frames (the reset's too) against a total of steps: 0/100 ... 102/102
    import contextlib
    import importlib

    track_cli = importlib.import_module("ease_cli.cli.track")
    bars = []

    @contextlib.contextmanager
    def recording(description, total, enabled, completed=0):
        bar = {"total": total, "done": completed}
        bars.append(bar)
        yield lambda n=1, **fields: bar.__setitem__("done", bar["done"] + n)

    monkeypatch.setattr(track_cli, "progress", recording)
    res = CliRunner().invoke(cli, ["track", "--sim", "Room", "--policy", "still", "--episodes", "2", "--steps", "30",
                                   "--no-events", *TINY])
    assert res.exit_code == 0, res.output
    assert bars == [{"total": 60, "done": 60}]
    res = CliRunner().invoke(cli, ["track", "--sim", "Room", "--policy", "random", "--episodes", "2", "--steps", "300",
                                   "--no-events", "--json", *TINY])
    assert res.exit_code == 0, res.output
    lengths = [json.loads(ln)["length"] for ln in res.output.splitlines() if ln.startswith("{")]
    assert min(lengths) < 300 and bars[-1] == {"total": 600, "done": 600}  # one lost its target early: the bar went on


def test_a_cameras_frames_are_those_taken_and_those_dropped(tmp_path):
    # the newest frame, never taken when the run ended, was counted as neither: 116 frames, 93 steps + 1, 21 dropped
    import time

    from ease_cli.track.devices.camera import Camera

    path = tmp_path / "c.mp4"
    make_video(path, scenes=(12,), size=(64, 48), fps=50.0)
    with Camera(str(path), timeout_s=2) as cam:
        taken = sum(cam.read() is not None for _ in range(3))
        deadline = time.monotonic() + 5
        while not cam._ended and time.monotonic() < deadline:  # the file plays on to its end, untaken
            time.sleep(0.02)
    st = cam.stats()  # the run's last word on it, once closed
    assert taken == 3 and st["frames"] >= 11
    assert st["frames"] == taken + st["dropped"]


def test_a_learning_curve_with_no_episode_ended_says_so(tmp_path, monkeypatch):
    import ease_cli.io.outputs as outputs

    drawn = []
    monkeypatch.setattr(outputs, "save_figure", lambda fig, path: drawn.append(fig))
    nan = float("nan")
    rows = [{"step": s, "extrinsic_return": nan, "intrinsic_per_step": nan, "length": nan, "td_loss": 0.01}
            for s in (96.0, 192.0)]  # as dqn._read_log reads the log: every cell a float
    outputs.plot_learning_curve(rows, tmp_path / "c.png")
    said = [t.get_text() for t in drawn[0].axes[0].texts]
    assert said and said[0].startswith("no episode has ended by step 192:") and "TD loss" in said[0]
    rows[1]["length"], rows[1]["extrinsic_return"] = 300.0, 12.0
    outputs.plot_learning_curve(rows, tmp_path / "c.png")
    assert not drawn[1].axes[0].texts  # one episode ended: the curve speaks for itself


def test_a_calibration_at_one_rate_warns_that_it_cannot_fit_the_dead_band(tmp_path):
    args = ["track", "calibrate", "--device", str(tmp_path / "ttyUSB9"), "--camera", "http://127.0.0.1:9/x.mjpg",
            "-o", str(tmp_path / "h.json"), "--camera-timeout", "1"]
    one = CliRunner().invoke(cli, [*args, "--rates", "0.5"])
    two = CliRunner().invoke(cli, [*args, "--rates", "0.5,1"])
    assert one.exit_code == two.exit_code == 2  # no such port: nothing moved either way
    assert "one rate cannot tell the head's gain from its dead band" in one.stderr
    assert "dead band" not in two.stderr


def test_track_eval_told_sim_names_the_option_it_takes_and_track_without_a_target_names_both():
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-m", "ease_cli", "track", "eval", "--sim", "Room"], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 2 and "`ease track eval` takes --envs Room,City,UrbanCity" in done.stderr, done.stderr
    done = subprocess.run([sys.executable, "-m", "ease_cli", "track", "--steps", "10"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "--sim ENV" in done.stderr and "--device PORT --camera SRC" in done.stderr, done.stderr


def test_an_interrupted_track_eval_prints_the_table_so_far(monkeypatch):
    import ease_cli.track.evaluate as evaluate

    real, calls = evaluate.run_episode, []

    def stopping(*a, **kw):
        calls.append(a)
        if len(calls) == 4:  # the second policy's second episode: Ctrl-C
            raise KeyboardInterrupt
        return real(*a, **kw)

    monkeypatch.setattr(evaluate, "run_episode", stopping)
    res = CliRunner().invoke(cli, ["track", "eval", "--policy", "still,random", "--envs", "Room", "--episodes", "2",
                                   "--steps", "20", "--no-events", *TINY])
    assert res.exit_code == 130
    table = res.stdout
    assert "closed-loop evaluation" in table and "still" in table and "Room-L0 (so far)" in table
    (row,) = [ln for ln in table.splitlines() if "(so far)" in ln]
    assert "random" in row and " 1 " in row  # the open row over the one episode it finished
    assert "the table above (1 finished row, the open row over its finished episodes)" in res.stderr


def test_a_rig_that_no_controller_opens_gives_up_after_its_wait(rig):
    # a script whose `ease track` failed on bad input left `ease sim serve` waiting for ever
    import time

    srv, thread, result = rig("pelco-d", wait_s=0.5)
    started = time.monotonic()
    thread.join(timeout=10)
    assert not thread.is_alive() and time.monotonic() - started < 5
    assert result["ended_by"] == "no controller within 0.5 s" and result["steps"] == 0 and result["last_is_stop"] is False


def test_a_missing_serial_port_is_said_before_the_models_load(tmp_path, monkeypatch):
    import importlib

    track_cli = importlib.import_module("ease_cli.cli.track")

    def never(*a, **kw):
        raise AssertionError("the models were loaded for a port that does not exist")

    monkeypatch.setattr(track_cli, "build_perceiver", never)
    video = tmp_path / "cam.mp4"
    make_video(video, scenes=(10,), size=(112, 112), fps=10.0)
    res = CliRunner().invoke(cli, ["track", "--device", str(tmp_path / "ttyUSB9"), "--camera", str(video), "--policy", "still",
                                   "--json", *TINY])
    assert res.exit_code == 2, res.output
    (line,) = [ln for ln in res.stdout.splitlines() if ln.startswith("{")]
    run = json.loads(line)
    assert run["ended_by"] == "error" and "no such serial device" in run["error"]


def test_sim_serve_that_no_controller_opened_exits_1_after_its_report(monkeypatch):
    import ease_cli.track.devices.server as server

    class NoController:
        pty_path = "/dev/pts/9"

        def __init__(self, *a, **kw):
            pass

        def start(self):
            pass

        def banner(self):
            return {"pty": self.pty_path}

        def run(self):
            return {"ended_by": "no controller within 2 s", "steps": 0}

    monkeypatch.setattr(server, "HilServer", NoController)
    res = CliRunner().invoke(cli, ["sim", "serve", "Room", "--wait", "2"])
    assert res.exit_code == 1 and '"ended_by": "no controller within 2 s"' in res.stdout
    assert "no controller opened /dev/pts/9 within 2 s (--wait)" in res.stderr


def test_the_early_port_check_leaves_urls_and_windows_ports_to_the_opening(tmp_path):
    from ease_cli.errors import DeviceError
    from ease_cli.track.devices.transport import check_port_exists

    for port in ("COM3", r"\\.\COM4", "socket://127.0.0.1:4001", "rfc2217://host:2217"):
        check_port_exists(port)  # os.path.exists says False for all of them: not ours to judge
    with pytest.raises(DeviceError, match="no such serial device"):
        check_port_exists(str(tmp_path / "ttyUSB9"))


def test_the_demo_runs_its_steps_as_printed_whatever_ease_toml_says(tmp_path, monkeypatch):
    # with [segment] level = "coarse" in ./ease.toml the demo's segment step split at cuts only, and its score
    # differed from a clean run's, while the commands it printed said nothing of it
    monkeypatch.chdir(tmp_path)
    runs = {}
    for name, config in (("clean", None), ("configured", '[segment]\nlevel = "coarse"\nkinds = "cut"\n')):
        (tmp_path / "ease.toml").unlink(missing_ok=True)
        if config:
            (tmp_path / "ease.toml").write_text(config)
        res = CliRunner().invoke(cli, ["demo", "--out", str(tmp_path / name), *TINY])
        assert res.exit_code == 0, res.output
        with open(tmp_path / name / "segments.csv") as fh:
            runs[name] = [(r["start_frame"], r["level"]) for r in csv.DictReader(fh)]
    assert any(level == "fine" for _, level in runs["clean"])
    assert runs["configured"] == runs["clean"]


@pytest.mark.parametrize("option", [["--export", "edl"], ["--plot", "p.png"]])
def test_two_videos_of_one_stem_are_refused_where_their_files_would_be_one(tmp_path, option, monkeypatch):
    # same.mp4 and same.avi: one same.edl (the .avi's), one p_same.png, the other's lost without a word
    monkeypatch.chdir(tmp_path)
    make_video(tmp_path / "same.mp4", scenes=(12, 12), size=(96, 72), seed=1)
    make_video(tmp_path / "same.avi", scenes=(12, 12), size=(96, 72), seed=2)
    res = CliRunner().invoke(cli, ["segment", "same.mp4", "same.avi", "-o", "s.csv", *option, *TINY])
    assert res.exit_code == 2 and "same.mp4 and same.avi differ only in their extension" in res.output
    assert not (tmp_path / "s.csv").exists() and not list(tmp_path.glob("*.edl")) and not list(tmp_path.glob("*.png"))
    assert CliRunner().invoke(cli, ["segment", "same.mp4", "same.avi", "-o", "s.csv", *TINY]).exit_code == 0  # rows differ by name


def test_the_api_refuses_arguments_of_the_wrong_kind_before_any_work(tmp_path):
    from ease_cli import api

    video = tmp_path / "v.mp4"
    make_video(video, scenes=(12,), size=(96, 72), seed=3)
    cases = [({"perceiver": "x"}, "perceiver= takes an ease_cli.core.pipeline.Perceiver"),
             ({"on_segment": 5}, "on_segment= takes a function, not int"),
             ({"on_signal": "print"}, "on_signal= takes a function, not str")]
    for kw, said in cases:
        with pytest.raises(TypeError, match=said):
            api.segment(str(video), **kw)
    with pytest.raises(TypeError, match="segment\\(\\) segments one video: call it once per path \\(got a list of 2 paths\\)"):
        api.segment([str(video), str(video)])
    assert api.segment(str(video), encoder="tiny", on_segment=lambda seg: None).frames == 12  # a function is taken


def test_a_config_folder_is_refused_naming_where_it_was_given(tmp_path):
    import os
    import subprocess
    import sys

    (tmp_path / "dd").mkdir()
    env = {**os.environ, "EASE_CONFIG": "dd"}
    done = subprocess.run([sys.executable, "-m", "ease_cli", "segment", "x.mp4"], capture_output=True, text=True, timeout=60,
                          cwd=tmp_path, env=env)
    assert done.returncode == 2 and "ease: error: $EASE_CONFIG dd: a folder, not a TOML file" in done.stderr, done.stderr
    done = subprocess.run([sys.executable, "-m", "ease_cli", "--config", "dd", "segment", "x.mp4"], capture_output=True,
                          text=True, timeout=60, cwd=tmp_path)
    assert done.returncode == 2 and "ease: error: --config dd: a folder, not a TOML file" in done.stderr, done.stderr
    done = subprocess.run([sys.executable, "-m", "ease_cli", "segment", "x.mp4", "--config", "e.toml"], capture_output=True,
                          text=True, timeout=60, cwd=tmp_path)
    assert done.returncode == 2 and "--config goes before the command's name: `ease --config FILE segment ...`" in done.stderr
