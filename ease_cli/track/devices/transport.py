"""Where a head's bytes go: a serial port (pyserial), memory (tests) or a log (--dry-run).

A transport has ``open()``, ``write(data)``, ``close()``.  ``SerialTransport`` turns the
errors people meet into one clear line (no such port, permission, unplugged) and drains
what the head answers, so a chatty VISCA camera cannot fill the line.
"""

from __future__ import annotations

import errno
import os
from collections.abc import Callable

from ...errors import DeviceError


class SerialTransport:
    def __init__(self, port: str, baud: int):
        self.port, self.baud = port, int(baud)
        self.ser = None

    def open(self) -> None:
        import serial  # pyserial

        # exclusive (POSIX: an advisory lock): a second ease, or any program that locks the port, cannot drive
        # the same head at once; Windows opens serial ports exclusively by itself
        lock = {"exclusive": True} if os.name == "posix" else {}
        try:
            self.ser = serial.Serial(self.port, self.baud, bytesize=8, parity="N", stopbits=1, timeout=0, write_timeout=1.0,
                                     **lock)
        except (serial.SerialException, *_PORT_ERRORS) as e:
            raise DeviceError(explain_open_error(self.port, e)) from None

    def write(self, data: bytes) -> None:
        if self.ser is None:
            raise DeviceError(f"{self.port}: not open")
        import serial

        try:
            self.ser.write(data)
            self.ser.flush()
            waiting = self.ser.in_waiting
            if waiting:
                self.ser.read(waiting)  # ACKs and completions: not needed, not left to pile up
        except (serial.SerialException, *_PORT_ERRORS) as e:
            raise DeviceError(f"{self.port}: {_reason(e)}") from None

    def close(self) -> None:
        if self.ser is not None:
            try:
                self.ser.close()
            except Exception:  # noqa: BLE001  closing an unplugged port may fail; nothing is left to save
                pass
            self.ser = None


def _port_errors() -> tuple:
    """What a port's calls raise besides pyserial's own: OSError, and termios.error from the drain of a flush on
    an adapter that went away (POSIX; it is no OSError)."""
    try:
        import termios
    except ImportError:  # Windows
        return (OSError,)
    return (OSError, termios.error)


_PORT_ERRORS = _port_errors()


def _reason(e: Exception) -> str:
    pair = e.args[1] if len(e.args) == 2 and isinstance(e.args[1], str) else None  # termios.error(5, "Input/output error")
    return str(getattr(e, "strerror", None) or pair or e).splitlines()[0] if str(e) else type(e).__name__


LIST_PORTS = "`ls /dev/ttyUSB* /dev/ttyACM*` or `python -m serial.tools.list_ports`"


def check_port_exists(port: str) -> None:
    """A DeviceError, worded as opening it would word it, when ``port`` is a POSIX device path that names no file:
    said before the models load (seconds), not after.  A pyserial URL (socket://, rfc2217://) and a Windows port
    (COM3, \\\\.\\COM4: os.path.exists is False for them) are left to the opening."""
    if os.name == "posix" and port.startswith("/") and not os.path.exists(port):
        raise DeviceError(explain_open_error(port, FileNotFoundError(errno.ENOENT, "No such file or directory", port)))


def explain_open_error(port: str, e: Exception) -> str:
    code = getattr(e, "errno", None)
    if code is None and isinstance(e.__context__, OSError):
        code = e.__context__.errno
    text = str(e)
    if code == errno.ENOENT or "No such file" in text:
        return f"{port}: no such serial device (is the adapter plugged in? list ports with {LIST_PORTS})"
    if code == errno.EACCES or "Permission denied" in text:
        return (f"{port}: permission denied (add yourself to the dialout group: "
                f"`sudo usermod -aG dialout $USER`, then log out and in again)")
    if code in (errno.EBUSY, errno.EAGAIN) or "busy" in text.lower() or "Could not exclusively lock" in text:
        return f"{port}: busy (another program has the port open)"
    if code == errno.EISDIR or os.path.isdir(port):
        return (f"{port}: a folder, not a serial port; check that --device names the head's serial adapter, "
                f"e.g. /dev/ttyUSB0 (list them with {LIST_PORTS})")
    if code == errno.ENOTTY or "Inappropriate ioctl" in text or os.path.isfile(port):
        what = "a regular file" if os.path.isfile(port) else "a device that takes no serial settings"
        return (f"{port}: not a serial port ({what}); check that --device names the head's serial adapter, "
                f"e.g. /dev/ttyUSB0 (list them with {LIST_PORTS})")
    return f"{port}: cannot open: {_reason(e)}"


class MemoryTransport:
    """Keeps every write; ``fail_writes`` makes the next writes raise as an unplugged port does."""

    def __init__(self):
        self.writes: list[bytes] = []
        self.opened = 0
        self.is_open = False
        self.fail_writes = 0  # how many writes to fail from now on (-1: all)
        self.fail_opens = 0

    def open(self) -> None:
        if self.fail_opens:
            self.fail_opens -= 1 if self.fail_opens > 0 else 0
            raise DeviceError("memory: cannot open")
        self.opened += 1
        self.is_open = True

    def write(self, data: bytes) -> None:
        if not self.is_open:
            raise DeviceError("memory: not open")
        if self.fail_writes:
            self.fail_writes -= 1 if self.fail_writes > 0 else 0
            raise DeviceError("memory: device gone")
        self.writes.append(bytes(data))

    def close(self) -> None:
        self.is_open = False


class DryRunTransport:
    """``--dry-run``: says the bytes it would send, one line each, instead of opening a port (``text``: as text).

    ``say`` gets the bytes (the dry run's output); ``note`` (``say`` if None) the status line on opening,
    which a quiet run leaves out."""

    def __init__(self, port: str, say: Callable[[str], None], note: Callable[[str], None] | None = None, text: bool = False):
        self.port, self.say, self.note = port, say, note or say
        self.text = text  # a line protocol (ascii): said as the text it is, not as hex
        self.writes: list[bytes] = []

    def open(self) -> None:
        self.note(f"dry run: {self.port} is not opened; the bytes it would get follow")

    def write(self, data: bytes) -> None:
        self.writes.append(bytes(data))
        shown = data.decode("ascii", "backslashreplace").rstrip("\n") if self.text else data.hex(" ").upper()
        self.say(f"dry run -> {self.port}: {shown}")

    def close(self) -> None:
        pass
