"""Real hardware for ``ease track --device``: a camera, and a pan/tilt head over serial.

``PROTOCOLS`` maps a protocol name to its codec module (``encode``/``decode``/``Decoder``,
``BAUD``, ``TOP`` speed steps, ``ADDRESSES``); codecs are pure and do no I/O.
``open_head`` builds a :class:`PanTiltHead` on a serial port, or on a log with ``dry_run``.
``server.py`` is the hardware-in-the-loop rig: the simulator posing as a camera and a head.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

from ...errors import DeviceError
from . import ascii, pelco_d, visca
from .commands import STOP, Move, from_action
from .head import PanTiltHead
from .profile import Mapping, Profile
from .transport import DryRunTransport, MemoryTransport, SerialTransport

PROTOCOLS = {pelco_d.NAME: pelco_d, visca.NAME: visca, ascii.NAME: ascii}


def codec_for(protocol: str):
    try:
        return PROTOCOLS[protocol]
    except KeyError:
        raise DeviceError(f"unknown protocol {protocol!r}: choose {', '.join(PROTOCOLS)}") from None


def check_address(protocol: str, address: int | None) -> None:
    """A DeviceError for an address the protocol cannot carry (None: the protocol's default; ascii takes any)."""
    codec = codec_for(protocol)
    if address is not None and address not in codec.ADDRESSES:
        raise DeviceError(f"{protocol} addresses are {codec.ADDRESSES.start}..{codec.ADDRESSES.stop - 1}, not {address}")


def head_address(protocol: str, address: int | None) -> int:
    """The address a head of ``protocol`` answers to (the protocol's default for None); one the
    protocol cannot carry is a DeviceError, and ascii, which has none, ignores it with a warning."""
    check_address(protocol, address)
    codec = codec_for(protocol)
    if codec is ascii and address is not None:
        logging.getLogger("ease").warning(f"the ascii protocol has no address: --address {address} is ignored")
        address = None
    return (0 if codec is ascii else 1) if address is None else address


def open_head(port: str, protocol: str = "pelco-d", *, baud: int | None = None, address: int | None = None,
              dry_run: bool = False, say: Callable[[str], None] = print, note: Callable[[str], None] | None = None,
              **kw) -> PanTiltHead:
    """A head on ``port`` (not opened yet: use it as ``with open_head(...) as head``).  ``dry_run``: ``say``
    gets the bytes, ``note`` (``say`` if None) the status line that says none go to the port."""
    codec = codec_for(protocol)
    address = head_address(protocol, address)
    transport = DryRunTransport(port, say, note, text=codec is ascii) if dry_run else SerialTransport(port, baud or codec.BAUD)
    kw.setdefault("keepalive_s", codec.KEEPALIVE_S)  # how often a head of this protocol needs a held move repeated
    return PanTiltHead(codec, transport, address=address, name=port, **kw)


__all__ = ["PROTOCOLS", "STOP", "DryRunTransport", "check_address", "head_address", "Mapping", "MemoryTransport", "Move", "PanTiltHead", "Profile",
           "SerialTransport", "codec_for", "from_action", "open_head"]
