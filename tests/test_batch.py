"""Batches over folders: outputs identical to single runs, a bad file reported and the rest done,
resume after a kill, the manifest's skip rules, Ray, and the input rules."""

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from ease_cli.cli import cli
from ease_cli.io.inputs import InputsError, expand_inputs
from ease_cli.synthetic import make_video

TINY = ["--encoder", "tiny"]


@pytest.fixture(scope="module")
def archive(tmp_path_factory):
    d = tmp_path_factory.mktemp("archive")
    make_video(d / "a.mp4", scenes=(12, 14), size=(96, 72), seed=1)
    make_video(d / "b.avi", scenes=(10, 10, 10), size=(96, 72), seed=2)
    (d / "day2").mkdir()
    make_video(d / "day2" / "c.mp4", scenes=(16, 12), size=(96, 72), seed=3)
    (d / "broken.mp4").write_text("not a video\n")
    (d / "notes.txt").write_text("not a video either\n")
    return d


def rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def manifest(out):
    return [json.loads(ln) for ln in (Path(out) / "manifest.jsonl").read_text().splitlines()]


def test_inputs_folders_globs_lists_and_names(archive, tmp_path):
    flat = expand_inputs([str(archive)])
    assert sorted(v.name for v in flat.videos) == ["a", "b", "broken"] and flat.skipped == 1
    deep = expand_inputs([str(archive)], recursive=True)
    assert sorted(v.name for v in deep.videos) == ["a", "b", "broken", "day2/c"]
    globbed = expand_inputs([str(archive / "**" / "*.mp4")])
    assert sorted(v.name for v in globbed.videos) == ["a", "broken", "day2/c"]
    listing = archive / "list.txt"
    listing.write_text("# two of them\na.mp4\n\nday2/c.mp4\n")
    assert [v.name for v in expand_inputs([], from_list=str(listing)).videos] == ["a", "day2/c"]
    listing.write_text("a.mp4\nday2\n")  # a folder in a list: said so, not "does not exist"
    with pytest.raises(InputsError, match="lists 1 folder.*'day2'.*give a folder on the command line"):
        expand_inputs([], from_list=str(listing))
    listing.write_text("a.mp4  # the first\n")  # a comment only starts a line
    with pytest.raises(InputsError, match="do not exist.*only at the start of a line"):
        expand_inputs([], from_list=str(listing))
    listing.unlink()
    (tmp_path / "x").mkdir()
    (tmp_path / "y").mkdir()
    for sub in ("x", "y"):
        (tmp_path / sub / "same.mp4").write_bytes(b"")
    with pytest.raises(InputsError, match="same outputs"):
        expand_inputs([str(tmp_path / "x" / "same.mp4"), str(tmp_path / "y" / "same.mp4")])
    with pytest.raises(InputsError, match="no videos"):
        expand_inputs([str(_empty(tmp_path))])


def _empty(tmp_path):
    d = tmp_path / "empty"
    d.mkdir()
    return d


def test_segment_batch_matches_single_runs_and_reports_the_bad_file(archive, tmp_path):
    out = tmp_path / "out"
    res = CliRunner().invoke(cli, ["segment", str(archive), "-r", "-o", str(out), "--workers", "2", *TINY])
    assert res.exit_code == 1, res.output  # one video failed: the others are done
    assert "1 failed" in res.output and "1 non-video file skipped" in res.output
    recs = {Path(r["video"]).name: r for r in manifest(out)}
    assert recs["broken.mp4"]["status"] == "failed" and recs["broken.mp4"]["error"]
    assert {n for n, r in recs.items() if r["status"] == "done"} == {"a.mp4", "b.avi", "c.mp4"}
    assert os.getpid() not in {r["worker"] for r in recs.values()}  # done in the worker processes
    for video, name in ((archive / "a.mp4", "a"), (archive / "b.avi", "b"), (archive / "day2" / "c.mp4", "day2/c")):
        alone = tmp_path / f"{name.replace('/', '_')}.csv"
        single = CliRunner().invoke(cli, ["segment", str(video), "-o", str(alone), "--json", *TINY])
        assert single.exit_code == 0, single.output
        assert rows(out / f"{name}.csv") == rows(alone)  # same boundaries, same rows
        stored = json.loads((out / f"{name}.json").read_text())
        assert stored["boundaries"] == [int(r["start_frame"]) for r in rows(alone)][1:]
        # the --json object, "video" included (the file's name, as in its rows), and the batch name
        assert stored == json.loads(single.stdout) | {"name": name}
        assert stored["video"] == video.name == stored["segments"][0]["video"]
    assert not list(out.rglob(".*partial*"))  # nothing half-written left behind


def test_rerun_skips_done_retries_failed_and_redoes_changed(archive, tmp_path):
    out = tmp_path / "out"
    args = ["segment", str(archive), "-o", str(out), "--workers", "1", *TINY]
    first = CliRunner().invoke(cli, args)
    assert first.exit_code == 1
    second = CliRunner().invoke(cli, args)
    assert "2 of 3 videos already done" in second.output, second.output
    lines = manifest(out)
    assert [Path(r["video"]).name for r in lines].count("broken.mp4") == 2  # the failed one was tried again
    assert [Path(r["video"]).name for r in lines].count("a.mp4") == 1  # the done one was not
    os.utime(archive / "a.mp4", ns=(time.time_ns(), time.time_ns()))  # changed since
    (out / "b.csv").unlink()  # an output gone
    CliRunner().invoke(cli, args)
    names = [Path(r["video"]).name for r in manifest(out)]
    assert names.count("a.mp4") == 2 and names.count("b.avi") == 2
    forced = CliRunner().invoke(cli, [*args, "--force"])
    assert "already done" not in forced.output and len(manifest(out)) == len(lines) + 3 + 3



def test_a_predictor_file_replaced_in_place_makes_a_batch_redo_its_videos(archive, tmp_path):
    import shutil

    from ease_cli.batch import BatchSpec

    pred = tmp_path / "p.pt"
    shutil.copyfile(Path(__file__).resolve().parents[1] / "ease_cli" / "data" / "predictor.pt", pred)
    spec = BatchSpec("segment", {"predictor": str(pred), "threshold": 0.3}, str(tmp_path / "out"))
    before = spec.key()
    assert spec.key() == before  # the same file: the same key
    pred.write_bytes(pred.read_bytes() + b"\0")  # retrained into the same path
    assert spec.key() != before
    assert BatchSpec("segment", {"threshold": 0.3}, "o").key() == BatchSpec("segment", {"threshold": 0.3}, "o").key()


def test_a_resumed_json_batch_prints_only_json_and_every_video(archive, tmp_path):
    out = tmp_path / "out"
    args = ["segment", str(archive / "a.mp4"), str(archive / "b.avi"), "-o", str(out), "--workers", "1", "--json", *TINY]
    first = CliRunner().invoke(cli, args)
    assert first.exit_code == 0, first.output
    again = CliRunner().invoke(cli, args)
    assert again.exit_code == 0 and "already done" in again.stderr
    objects = [json.loads(line) for line in again.stdout.splitlines()]  # nothing but JSON on stdout
    assert sorted(Path(o["video"]).name for o in objects) == ["a.mp4", "b.avi"]
    assert objects == [json.loads(line) for line in first.stdout.splitlines()]


def test_kill_and_resume_keeps_what_was_done(tmp_path):
    src = tmp_path / "clips"
    src.mkdir()
    for k in range(4):
        make_video(src / f"v{k}.mp4", scenes=(60, 60), size=(160, 120), seed=k)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "ease_cli", "segment", str(src), "-o", str(out), "--workers", "1", *TINY]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and not ((out / "manifest.jsonl").is_file() and (out / "manifest.jsonl").read_text().count("\n") >= 1):
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # killed hard, half-way
    proc.wait()
    first = manifest(out)
    assert 1 <= len(first) < 4
    kept = {r["video"]: (out / r["outputs"][0]).read_bytes() for r in first}
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    final = manifest(out)
    assert len(final) == 4  # nothing redone, nothing lost
    assert {r["video"] for r in final} == {str(p.resolve()) for p in src.glob("*.mp4")}
    for video, data in kept.items():
        name = Path(video).stem
        assert (out / f"{name}.csv").read_bytes() == data


def test_summarize_and_features_batches(archive, tmp_path):
    out = tmp_path / "sum"
    res = CliRunner().invoke(cli, ["summarize", str(archive / "a.mp4"), str(archive / "b.avi"), "--workers", "2", "-o", str(out), *TINY])
    assert res.exit_code == 0, res.output
    assert (out / "a" / "index.html").is_file() and (out / "b" / "index.html").is_file()
    index = (out / "index.html").read_text()
    assert "a/index.html" in index and "b/index.html" in index
    feats = tmp_path / "feats"
    res = CliRunner().invoke(cli, ["features", str(archive / "a.mp4"), str(archive / "day2" / "c.mp4"), "-o", str(feats), *TINY])
    assert res.exit_code == 0, res.output
    alone = tmp_path / "a.npy"
    assert CliRunner().invoke(cli, ["features", str(archive / "a.mp4"), "-o", str(alone), *TINY]).exit_code == 0
    np.testing.assert_allclose(np.load(feats / "a.npy"), np.load(alone), atol=1e-5)
    assert np.load(feats / "c.npy").shape[0] == 28


def test_nested_summaries_link_back_to_the_index_over_all_videos(archive, tmp_path):
    import re

    src = tmp_path / "src"
    (src / "day1" / "cam a").mkdir(parents=True)
    shutil.copy(archive / "a.mp4", src / "day1" / "cam a" / "v.mp4")
    shutil.copy(archive / "b.avi", src / "top.avi")
    out = tmp_path / "sums"
    res = CliRunner().invoke(cli, ["summarize", str(src), "-r", "-o", str(out), "--workers", "1", *TINY])
    assert res.exit_code == 0, res.output
    pages = sorted(p for p in out.rglob("index.html") if p != out / "index.html")
    assert len(pages) == 2
    for page in pages:
        (href,) = re.findall(r'<a href="([^"]+)">&larr; all videos</a>', page.read_text())
        assert (page.parent / href).resolve() == (out / "index.html").resolve(), (page, href)


def test_ray_batch_on_a_local_instance(archive, tmp_path):
    ray = pytest.importorskip("ray", reason="Ray is an optional extra (pip install -e '.[ray]')")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, _node_ip_address="127.0.0.1")
    try:
        out = tmp_path / "ray"
        res = CliRunner().invoke(cli, ["segment", str(archive / "a.mp4"), str(archive / "b.avi"), "--ray", "-o", str(out), *TINY])
        assert res.exit_code == 0, res.output
        alone = tmp_path / "a.csv"
        assert CliRunner().invoke(cli, ["segment", str(archive / "a.mp4"), "-o", str(alone), *TINY]).exit_code == 0
        assert rows(out / "a.csv") == rows(alone)
        assert {r["status"] for r in manifest(out)} == {"done"}
    finally:
        ray.shutdown()


def test_ctrl_c_marks_the_video_in_flight_partial_and_a_rerun_finishes(archive, tmp_path, monkeypatch, interrupt_on_call):
    import ease_cli.batch as batch

    real = batch.RUNNERS["segment"]
    monkeypatch.setitem(batch.RUNNERS, "segment", interrupt_on_call(real, 2))  # Ctrl-C in the second video
    out = tmp_path / "out"
    res = CliRunner().invoke(cli, ["segment", str(archive / "a.mp4"), str(archive / "b.avi"), "--workers", "1", "-o", str(out), *TINY])
    assert res.exit_code == 130 and "run the same command again" in res.output
    assert [r["status"] for r in manifest(out)] == ["done", "partial"]
    monkeypatch.setitem(batch.RUNNERS, "segment", real)
    again = CliRunner().invoke(cli, ["segment", str(archive / "a.mp4"), str(archive / "b.avi"), "--workers", "1", "-o", str(out), *TINY])
    assert again.exit_code == 0 and "1 of 2 videos already done" in again.output
    assert [r["status"] for r in manifest(out)] == ["done", "partial", "done"]


def test_ray_missing_says_how_to_install(archive, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray fails, as where it is not installed
    res = CliRunner().invoke(cli, ["segment", str(archive / "a.mp4"), "--ray", "-o", str(tmp_path / "o"), *TINY])
    assert res.exit_code == 2 and "pip install" in res.output


def test_a_ray_address_nobody_answers_is_one_line_at_once(archive, tmp_path, monkeypatch):
    import socket
    import types

    def init(**kw):  # Ray itself would retry for minutes, printing its log
        raise AssertionError("ray.init was reached")

    monkeypatch.setitem(sys.modules, "ray", types.SimpleNamespace(is_initialized=lambda: False, init=init))
    with socket.socket() as s:  # a port that was free a moment ago: nothing listens there
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "o"
    res = CliRunner().invoke(cli, ["segment", str(archive / "a.mp4"), "--ray", f"127.0.0.1:{port}", "-o", str(out), *TINY])
    assert res.exit_code == 2 and res.output.strip().splitlines() == [
        f"ease: error: --ray 127.0.0.1:{port}: no Ray cluster answers there (Connection refused); start one with "
        "`ray start --head`, or give --ray alone for a local instance"], res.output


def test_several_videos_into_a_folder_are_a_batch(archive, tmp_path):
    out = tmp_path / "res"
    r = CliRunner().invoke(cli, ["segment", str(archive / "a.mp4"), str(archive / "b.avi"), "-o", f"{out}/", *TINY])
    assert r.exit_code == 0, r.output
    assert (out / "a.csv").is_file() and (out / "b.csv").is_file()


@pytest.mark.parametrize("names, how", [(("c.mp4", "c.avi"), "in their extension"),
                                        (("Clip.mp4", "clip.mp4"), "in the case of their letters")])
def test_two_videos_of_one_folder_whose_outputs_clash_are_told_how(archive, tmp_path, names, how):
    from ease_cli.io.inputs import InputsError, expand_inputs

    folder = tmp_path / "clash"
    folder.mkdir()
    for name in names:
        (folder / name).write_bytes((archive / "a.mp4").read_bytes())
    with pytest.raises(InputsError, match=f"differ only {how}"):
        expand_inputs([str(folder)])


def test_a_list_with_a_byte_order_mark(archive, tmp_path):
    from ease_cli.io.inputs import expand_inputs

    listing = tmp_path / "todo.txt"
    listing.write_text(f"\ufeff{archive / 'a.mp4'}\n", encoding="utf-8")
    assert [v.path for v in expand_inputs([], from_list=str(listing)).videos] == [(archive / "a.mp4").resolve()]


def test_one_video_into_a_folder_with_a_plot_says_why(archive, tmp_path):
    r = CliRunner().invoke(cli, ["segment", str(archive / "a.mp4"), "-o", f"{tmp_path}/res/", "--plot", str(tmp_path / "p.png"), *TINY])
    assert r.exit_code == 2 and "is a folder, which makes a batch; give -o FILE.csv" in r.output, r.output
    r = CliRunner().invoke(cli, ["segment", str(archive), "-o", f"{tmp_path}/res/", "--export", "edl", *TINY])  # a folder in
    assert r.exit_code == 2 and "--export: not written by a batch" in r.output and "FILE.csv" not in r.output, r.output


@pytest.mark.parametrize("task, args", [("features", ["features"]), ("summarize", ["summarize"])])
def test_ctrl_c_inside_a_video_leaves_no_half_written_files(archive, tmp_path, monkeypatch, task, args):
    import ease_cli.batch as batch

    seen = {"n": 0}

    def interrupt_after_some_frames(n):  # the video's own progress callback: Ctrl-C while it is written
        seen["n"] += n
        if seen["n"] >= 8:
            raise KeyboardInterrupt

    real = batch.RUNNERS[task]
    monkeypatch.setitem(batch.RUNNERS, task, lambda spec, video, on_frames: real(spec, video, interrupt_after_some_frames))
    out = tmp_path / "out"
    res = CliRunner().invoke(cli, [*args, str(archive / "a.mp4"), str(archive / "b.avi"), "--workers", "1", "-o", f"{out}/", *TINY])
    assert res.exit_code == 130, res.output
    left = [p.name for p in out.iterdir() if p.name != "manifest.jsonl"]
    assert not [n for n in left if "partial" in n], left
    assert [r["status"] for r in manifest(out)] == ["partial"]


def test_workers_take_the_runs_verbosity(archive, tmp_path, monkeypatch):
    import concurrent.futures
    import logging

    import ease_cli.batch as batch

    seen = {}

    class Captured(Exception):
        pass

    def pool(**kw):
        seen.update(kw)
        raise Captured

    monkeypatch.setattr(concurrent.futures, "ProcessPoolExecutor", pool)
    import cv2
    import torch

    log = logging.getLogger("ease")
    before, threads, cv_threads = log.level, torch.get_num_threads(), cv2.getNumThreads()
    try:
        with pytest.raises(Captured):
            CliRunner().invoke(cli, ["segment", str(archive), "-o", str(tmp_path / "o"), "--workers", "2", "-q", *TINY],
                               catch_exceptions=False)
        log.setLevel(logging.WARNING)
        batch._init_worker(*seen["initargs"])  # what each worker runs first: -q's level, so no warnings
        assert seen["initializer"] is batch._init_worker and log.level == logging.ERROR
    finally:
        log.setLevel(before)
        torch.set_num_threads(threads)
        cv2.setNumThreads(cv_threads)
        import signal

        signal.signal(signal.SIGINT, signal.default_int_handler)  # _init_worker ignores SIGINT, as a worker must


@pytest.mark.parametrize("task, leftovers", [
    ("summarize", [".b.partial"]),  # the names the tasks write while a video is under way
    ("features", [".b.partial.npy", ".b.frames.partial.csv"]),
    ("segment", [".b.partial.csv", ".b.partial.json"]),
])
def test_ctrl_c_with_workers_removes_what_a_stopped_worker_left(archive, tmp_path, monkeypatch, task, leftovers):
    import ease_cli.batch as batch

    out = tmp_path / "out"
    real = batch.process_video

    def pool(spec, todo, workers, on_frames, address, inflight):  # as the process pool: a, then Ctrl-C while b is half-written
        yield real(spec, todo[0])
        inflight.add(todo[1])
        for name in leftovers:
            (out / name).mkdir() if not Path(name).suffix else (out / name).write_text("half")
        raise KeyboardInterrupt

    monkeypatch.setitem(batch.EXECUTORS, "process", pool)
    args = {"summarize": ["summarize"], "features": ["features"], "segment": ["segment"]}[task]
    res = CliRunner().invoke(cli, [*args, str(archive / "a.mp4"), str(archive / "b.avi"), "--workers", "2", "-o", str(out), *TINY])
    assert res.exit_code == 130, res.output
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]  # nothing half-written is left
    assert [r["status"] for r in manifest(out)] == ["done", "partial"]
    if task == "summarize":  # the index covers the video that finished
        assert (out / "index.html").is_file() and "index.html" in res.output and "a/index.html" in (out / "index.html").read_text()


def test_partial_outputs_of_a_video_in_a_subfolder_lie_beside_its_outputs(tmp_path):
    from ease_cli.batch import BatchSpec, VideoInput, partial_outputs

    video = VideoInput(tmp_path / "in" / "day2" / "c.mp4", "day2/c")
    out = tmp_path / "out"
    assert partial_outputs(BatchSpec("summarize", {}, str(out)), video) == [out / "day2" / ".c.partial"]
    assert partial_outputs(BatchSpec("features", {}, str(out)), video) == [out / "day2" / ".c.partial.npy",
                                                                            out / "day2" / ".c.frames.partial.csv",
                                                                            out / "day2" / ".c.thumbs.partial.npy",
                                                                            out / "day2" / ".c.changes.partial.csv"]


@pytest.mark.parametrize("task", ["segment", "summarize"])
def test_a_listed_video_outside_the_lists_folder_writes_inside_o_and_nowhere_else(archive, tmp_path, monkeypatch, task):
    home = tmp_path / "ow"
    (home / "lists").mkdir(parents=True)
    (home / "talk.mp4").write_bytes((archive / "a.mp4").read_bytes())
    (home / "talk.csv").write_text("video,frame\ntalk.mp4,10\n")  # the user's own file beside the video
    (home / "lists" / "todo.txt").write_text("../talk.mp4\n")
    before = {p: p.read_bytes() for p in home.rglob("*") if p.is_file()}
    monkeypatch.chdir(home)
    r = CliRunner().invoke(cli, [task, "--from-list", "lists/todo.txt", "-o", "results/", "--workers", "1", *TINY])
    assert r.exit_code == 0, r.output
    assert {p: p.read_bytes() for p in before} == before  # nothing of the user's overwritten
    outside = [p for p in home.rglob("*") if p.is_file() and p not in before and "results" not in p.relative_to(home).parts]
    assert outside == []  # nothing new outside -o
    (rec,) = manifest(home / "results")
    assert rec["name"] == "talk" and rec["status"] == "done"  # named by its file name, as on the command line
    assert all((home / "results" / o).resolve().is_relative_to((home / "results").resolve()) for o in rec["outputs"])
    assert (home / "results" / ("talk.csv" if task == "segment" else "talk/summary.csv")).is_file()


def test_list_entries_are_named_below_the_lists_folder_else_by_their_file_name(archive, tmp_path):
    listing = archive / "day2" / "list.txt"
    listing.write_text(f"c.mp4\n../a.mp4\n{archive / 'b.avi'}\n{archive / 'day2' / 'c.mp4'}\n")
    try:
        names = [v.name for v in expand_inputs([], from_list=str(listing)).videos]
    finally:
        listing.unlink()
    assert names == ["c", "a", "b"]  # c.mp4 twice (once absolute) is one video


def test_list_entries_through_linked_folders_are_named_by_the_path_as_listed(archive, tmp_path):
    """day1/ and day2/ are symbolic links to folders elsewhere: their videos keep the names day1/cam
    and day2/cam, not two clashing "cam"s."""
    import shutil

    store = tmp_path / "store"
    listed = tmp_path / "listed"
    listed.mkdir()
    for day in ("d1", "d2"):
        (store / day).mkdir(parents=True)
        shutil.copy(archive / "a.mp4", store / day / "cam.mp4")
        (listed / ("day" + day[1])).symlink_to(store / day, target_is_directory=True)
    (listed / "list.txt").write_text("day1/cam.mp4\nday2/cam.mp4\n")
    names = [v.name for v in expand_inputs([], from_list=str(listed / "list.txt")).videos]
    assert names == ["day1/cam", "day2/cam"]


def test_a_batch_refuses_a_name_that_leads_out_of_its_folder(archive, tmp_path):
    from ease_cli.batch import BatchSpec, run_batch
    from ease_cli.errors import EaseError
    from ease_cli.io.inputs import VideoInput

    with pytest.raises(EaseError, match="outside"):
        run_batch(BatchSpec("segment", {}, str(tmp_path / "o")), [VideoInput((archive / "a.mp4").resolve(), "../a")], executor="serial")
    assert not (tmp_path / "a.csv").exists()


@pytest.mark.parametrize("task", ["segment", "summarize"])
def test_a_failed_video_in_a_subfolder_leaves_no_empty_folder_and_keeps_the_users(tmp_path, task):
    src = tmp_path / "in"
    (src / "day3").mkdir(parents=True)
    (src / "day3" / "bad.mp4").write_text("not a video\n")
    (src / "day4").mkdir()
    (src / "day4" / "bad.mp4").write_text("not a video\n")
    out = tmp_path / "out"
    (out / "day4").mkdir(parents=True)  # there before the run: not the run's to remove
    r = CliRunner().invoke(cli, [task, str(src), "-r", "-o", str(out), "--workers", "1", *TINY])
    assert r.exit_code == 1, r.output
    assert [x["status"] for x in manifest(out)] == ["failed", "failed"]
    assert not (out / "day3").exists()  # made for the failed video's outputs, and pruned
    assert (out / "day4").is_dir()
