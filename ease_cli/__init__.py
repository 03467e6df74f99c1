"""ease: self-supervised event perception in video (EASE)."""

import os

# FFmpeg's own decoder chatter ("moov atom not found", "non-intra slice") would reach
# the user's terminal raw; ease reports decode problems itself, once, in plain words.
# Set before OpenCV is first imported; a user's own setting wins.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
# OpenCV's own "[ WARN:0@0.1] global cap_v4l.cpp ..." lines likewise: errors reach the user as one line of ours.
os.environ.setdefault("OPENCV_LOG_LEVEL", "OFF")

# torch's OpenMP threads spin while they wait for work; beside another busy process on a
# small machine they then steal each other's cores (benchmarks/threads.py: 2.5x slower
# beside a second job without this, 5% slower alone with it).  Set before torch loads.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

__version__ = "0.1.0"


def __getattr__(name):
    """``ease_cli.segment`` and ``ease_cli.config`` (ease_cli/api.py), imported on first use: the CLI starts fast."""
    if name in ("segment", "config", "Result"):
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module 'ease_cli' has no attribute {name!r}")
