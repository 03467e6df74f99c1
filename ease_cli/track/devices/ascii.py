"""A one-line-per-command protocol for hobby rigs (two servos on a microcontroller).

Each command is one line of ASCII ending in ``\\n`` (115200 baud 8N1 by default):

    M <pan> <tilt> <zoom>     move at these speeds, whole percent of top speed, -100..100
                              (pan + right, tilt + up, zoom + in; a rig without zoom ignores it)
    S                         stop every axis

``M 40 -10 0`` pans right at 40% while tilting down at 10%.  The board keeps moving at the
last speeds until the next line; it should stop on its own when no line arrives for half
a second (examples/pan_tilt_ascii/ does both).  An address is not used.
Pure functions, no I/O.
"""

from __future__ import annotations

import re

from .commands import STOP, Move, quantize

NAME = "ascii"
BAUD = 115200
KEEPALIVE_S = 0.2  # a repeated move, at least this often: the shipped sketch stops after 500 ms without a line
TOP = {"pan": 100, "tilt": 100, "zoom": 100}
ADDRESSES = range(0, 256)  # accepted and ignored
_MOVE = re.compile(rb"M (-?\d{1,3}) (-?\d{1,3}) (-?\d{1,3})")


class FrameError(ValueError):
    """A line the board would refuse."""


def encode(move: Move, address: int = 0) -> bytes:
    if move == STOP or all(quantize(v, 100) == 0 for v in move.rates()):
        return b"S\n"
    p, t, z = (quantize(v, TOP[a]) for v, a in zip(move.rates(), TOP))
    return f"M {p} {t} {z}\n".encode()


def stop(address: int = 0) -> bytes:
    return b"S\n"


def decode(line: bytes) -> tuple[int, Move]:
    body = line.rstrip(b"\r\n") if line.endswith(b"\n") else None
    if body is None:
        raise FrameError("a command ends with a newline")
    if body == b"S":
        return 0, STOP
    m = _MOVE.fullmatch(body)
    if not m:
        raise FrameError(f"not a command: {body[:40]!r}")
    values = [int(g) for g in m.groups()]
    if any(abs(v) > 100 for v in values):
        raise FrameError(f"speed out of -100..100: {body.decode()}")
    return 0, Move(*(v / 100 for v in values))


class Decoder:
    def __init__(self):
        self.buf = bytearray()

    def feed(self, data: bytes) -> list[tuple[bytes, tuple[int, Move] | None, str | None]]:
        self.buf += data
        out = []
        while b"\n" in self.buf:
            end = self.buf.index(b"\n") + 1
            line = bytes(self.buf[:end])
            del self.buf[:end]
            try:
                out.append((line, decode(line), None))
            except FrameError as e:
                out.append((line, None, str(e)))
        if len(self.buf) > 64:  # no newline in sight: a real board's line buffer overflows too
            junk = bytes(self.buf)
            self.buf.clear()
            out.append((junk, None, "line longer than 64 bytes"))
        return out
