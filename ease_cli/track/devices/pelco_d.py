"""Pelco-D, the common RS-485 PTZ protocol: 7-byte frames, 2400 baud 8N1 by default.

Frame: ``FF addr cmd1 cmd2 pan-speed tilt-speed checksum``; checksum = (bytes 2..6) mod 256.
cmd2 bits: right 0x02, left 0x04, up 0x08, down 0x10, zoom tele 0x20, wide 0x40; bit 0
set marks an extended command (presets, auxiliaries), which a pan/tilt decoder reads as no
motion.  Speeds 0x00-0x3F (pan 0xFF is "turbo"); stop is every command and speed bit zero.
Zoom has no speed in Pelco-D: on or off.  Pure functions, no I/O.
"""

from __future__ import annotations

from .commands import STOP, Move, quantize

NAME = "pelco-d"
BAUD = 2400
KEEPALIVE_S = 1.0  # a repeated move, at least this often (for heads that stop unless refreshed)
SYNC = 0xFF
TOP = {"pan": 0x3F, "tilt": 0x3F, "zoom": 1}  # speed steps per axis (zoom: on/off)
RIGHT, LEFT, UP, DOWN, TELE, WIDE = 0x02, 0x04, 0x08, 0x10, 0x20, 0x40
ADDRESSES = range(1, 256)


class FrameError(ValueError):
    """A frame a real head would reject (bad sync, checksum or command bits)."""


def checksum(body: bytes) -> int:
    return sum(body) % 256


def encode(move: Move, address: int = 1) -> bytes:
    if address not in ADDRESSES:
        raise ValueError(f"Pelco-D address must be 1..255, not {address}")
    pan, tilt, zoom = quantize(move.pan, TOP["pan"]), quantize(move.tilt, TOP["tilt"]), quantize(move.zoom, TOP["zoom"])
    cmd2 = (RIGHT if pan > 0 else LEFT if pan < 0 else 0) | (UP if tilt > 0 else DOWN if tilt < 0 else 0)
    cmd2 |= TELE if zoom > 0 else WIDE if zoom < 0 else 0
    body = bytes([address, 0x00, cmd2, abs(pan), abs(tilt)])
    return bytes([SYNC]) + body + bytes([checksum(body)])


def stop(address: int = 1) -> bytes:
    return encode(STOP, address)


def decode(frame: bytes) -> tuple[int, Move]:
    """(address, move) of one 7-byte frame; :class:`FrameError` for anything a head would reject."""
    if len(frame) != 7:
        raise FrameError(f"a Pelco-D frame is 7 bytes, not {len(frame)}")
    if frame[0] != SYNC:
        raise FrameError(f"sync byte {frame[0]:02X}, not FF")
    if checksum(frame[1:6]) != frame[6]:
        raise FrameError(f"checksum {frame[6]:02X}, expected {checksum(frame[1:6]):02X}")
    address, cmd1, cmd2, pan_speed, tilt_speed = frame[1:6]
    if address == 0:
        raise FrameError("address 00 is not a head's address")
    if cmd2 & 0x01:  # extended command (preset, auxiliary): well-formed, no motion
        return address, STOP
    if cmd1 & 0x70:
        raise FrameError(f"reserved bits set in cmd1 {cmd1:02X}")
    if cmd2 & 0x80:
        raise FrameError(f"focus-far bit set in cmd2 {cmd2:02X}: not a pan/tilt command")
    if (cmd2 & RIGHT and cmd2 & LEFT) or (cmd2 & UP and cmd2 & DOWN) or (cmd2 & TELE and cmd2 & WIDE):
        raise FrameError(f"opposite directions at once in cmd2 {cmd2:02X}")
    if pan_speed > TOP["pan"] and pan_speed != 0xFF or tilt_speed > TOP["tilt"]:
        raise FrameError(f"speed out of range: pan {pan_speed:02X}, tilt {tilt_speed:02X}")
    pan = min(pan_speed, TOP["pan"]) / TOP["pan"]
    tilt = tilt_speed / TOP["tilt"]
    return address, Move(pan if cmd2 & RIGHT else -pan if cmd2 & LEFT else 0.0,
                         tilt if cmd2 & UP else -tilt if cmd2 & DOWN else 0.0,
                         1.0 if cmd2 & TELE else -1.0 if cmd2 & WIDE else 0.0)


class Decoder:
    """Frames out of a byte stream: resynchronises on FF after a bad frame, as a head's UART loop does."""

    def __init__(self):
        self.buf = bytearray()

    def feed(self, data: bytes) -> list[tuple[bytes, tuple[int, Move] | None, str | None]]:
        """-> [(frame bytes, (address, move) or None, error or None)] for every complete frame."""
        self.buf += data
        out = []
        while self.buf:
            if self.buf[0] != SYNC:
                junk = bytes(self.buf[:1])
                del self.buf[:1]
                out.append((junk, None, f"byte {junk[0]:02X} outside a frame"))
                continue
            if len(self.buf) < 7:
                break
            frame = bytes(self.buf[:7])
            try:
                out.append((frame, decode(frame), None))
                del self.buf[:7]
            except FrameError as e:
                del self.buf[:1]  # drop the sync byte and look for the next one
                out.append((frame, None, str(e)))
        return out
