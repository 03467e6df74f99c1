"""Sony VISCA over RS-232/RS-422: 9600 baud 8N1 by default; messages end with FF.

Pan-tiltDrive: ``8x 01 06 01 VV WW PP TT FF`` -- x the camera's address (1..7), VV pan speed
01-18, WW tilt speed 01-14, PP 01 left / 02 right / 03 stop, TT 01 up / 02 down / 03 stop.
Zoom: ``8x 01 04 07 2p FF`` tele, ``3p`` wide at speed p (0-7), ``00`` stop.  Each move is
both messages, so a stop stops pan, tilt and zoom alike.  A camera answers ACK
(``y0 4z FF``) and completion (``y0 5z FF``), y = x + 8; nothing here waits for them.
Pure functions, no I/O.
"""

from __future__ import annotations

from .commands import STOP, Move, quantize

NAME = "visca"
BAUD = 9600
KEEPALIVE_S = 1.0  # a repeated move, at least this often (for heads that stop unless refreshed)
TOP = {"pan": 0x18, "tilt": 0x14, "zoom": 8}  # zoom: 8 steps, speeds p = 0..7
ADDRESSES = range(1, 8)
LEFT, RIGHT, UP, DOWN, HOLD = 0x01, 0x02, 0x01, 0x02, 0x03


class FrameError(ValueError):
    """A message a camera would reject (syntax error)."""


def encode(move: Move, address: int = 1) -> bytes:
    if address not in ADDRESSES:
        raise ValueError(f"VISCA address must be 1..7, not {address}")
    head = 0x80 + address
    pan, tilt, zoom = quantize(move.pan, TOP["pan"]), quantize(move.tilt, TOP["tilt"]), quantize(move.zoom, TOP["zoom"])
    pp = RIGHT if pan > 0 else LEFT if pan < 0 else HOLD
    tt = UP if tilt > 0 else DOWN if tilt < 0 else HOLD
    drive = bytes([head, 0x01, 0x06, 0x01, max(1, abs(pan)), max(1, abs(tilt)), pp, tt, 0xFF])
    zz = 0x00 if zoom == 0 else (0x20 if zoom > 0 else 0x30) | (abs(zoom) - 1)
    return drive + bytes([head, 0x01, 0x04, 0x07, zz, 0xFF])


def stop(address: int = 1) -> bytes:
    return encode(STOP, address)


def decode(message: bytes) -> tuple[int, dict]:
    """(address, {axis: rate}) of one message ending in FF: pan-tilt drive sets pan and tilt, zoom sets zoom."""
    if len(message) < 3 or message[-1] != 0xFF:
        raise FrameError("a VISCA message ends with FF")
    if not 0x81 <= message[0] <= 0x88:
        raise FrameError(f"header {message[0]:02X}: not a controller-to-camera message (81..88)")
    address = message[0] - 0x80
    body = message[1:-1]
    if len(body) == 7 and body[:3] == bytes([0x01, 0x06, 0x01]):
        vv, ww, pp, tt = body[3:]
        if not (1 <= vv <= TOP["pan"] and 1 <= ww <= TOP["tilt"]) or pp not in (1, 2, 3) or tt not in (1, 2, 3):
            raise FrameError(f"pan-tilt drive out of range: {vv:02X} {ww:02X} {pp:02X} {tt:02X}")
        pan = 0.0 if pp == HOLD else (vv / TOP["pan"]) * (1 if pp == RIGHT else -1)
        tilt = 0.0 if tt == HOLD else (ww / TOP["tilt"]) * (1 if tt == UP else -1)
        return address, {"pan": pan, "tilt": tilt}
    if len(body) == 4 and body[:3] == bytes([0x01, 0x04, 0x07]):
        zz = body[3]
        if zz == 0x00:
            return address, {"zoom": 0.0}
        if zz >> 4 in (2, 3) and zz & 0x0F <= 7:
            rate = ((zz & 0x0F) + 1) / TOP["zoom"]
            return address, {"zoom": rate if zz >> 4 == 2 else -rate}
        raise FrameError(f"zoom byte {zz:02X}: neither 00, 2p nor 3p")
    raise FrameError(f"unknown command {body.hex(' ')}")


class Decoder:
    """Messages out of a byte stream (split at FF), folded into the camera's current motion."""

    def __init__(self):
        self.buf = bytearray()
        self.motion = {"pan": 0.0, "tilt": 0.0, "zoom": 0.0}

    def feed(self, data: bytes) -> list[tuple[bytes, tuple[int, Move] | None, str | None]]:
        self.buf += data
        out = []
        while 0xFF in self.buf:
            end = self.buf.index(0xFF) + 1
            msg = bytes(self.buf[:end])
            del self.buf[:end]
            try:
                address, change = decode(msg)
            except FrameError as e:
                out.append((msg, None, str(e)))
                continue
            self.motion.update(change)
            out.append((msg, (address, Move(**self.motion)), None))
        return out


def ack(address: int, socket: int = 1) -> bytes:
    """What the camera answers to an accepted command: ACK then completion."""
    y = (address + 8) << 4
    return bytes([y, 0x40 | socket, 0xFF, y, 0x50 | socket, 0xFF])
