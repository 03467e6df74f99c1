"""Defects found after the round of 2026-12-24: each test builds the case that showed it."""

import subprocess
import sys

import pytest


@pytest.mark.parametrize("level, expected", [("logging.WARNING", "warning: a worker's warning\n"), ("logging.ERROR", "")])
def test_a_batch_worker_words_its_warnings_as_the_cli_does(level, expected):
    # a spawned worker starts with no handler on the "ease" logger: Python's last-resort handler printed the bare message
    code = ("import logging; from ease_cli import batch; "
            f"batch._init_worker(1, None, {level}); logging.getLogger('ease').warning(\"a worker's warning\")")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stderr == expected


def test_render_counts_every_frame_it_writes(tmp_path):
    # the bar of `ease sim render --steps 100` ended at 99/99 under "100 frames": the first frame was not counted
    from ease_cli.track.recording import render_clip

    seen = []
    render_clip("ease/Room-L0-v0", 0, 6, tmp_path / "r.mp4", size=32, on_step=seen.append)
    assert seen == [0, 1, 2, 3, 4, 5]


@pytest.mark.parametrize("argv, said", [
    (["-q", "segment", "v.mp4"], "-q goes after the command's name: `ease segment -q ...` (see `ease segment --help`)"),
    (["--threads", "2", "track", "--sim", "Room"], "--threads goes after the command's name: `ease track --threads ...` (see `ease track --help`)"),
    (["--bogus", "segment"], "No such option '--bogus'. (see `"),  # any other option: click's words, as before
])
def test_an_every_command_option_before_the_command_says_where_it_goes(argv, said):
    # `ease -q segment v.mp4` said "No such option '-q'", though every command has -q
    done = subprocess.run([sys.executable, "-m", "ease_cli", *argv], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert done.stderr.startswith(f"ease: error: {said}") and done.stderr.count("\n") == 1
