"""Holding Ctrl-C and SIGTERM for a block that must not be cut in two (no heavy imports: the core and the CLI use it)."""

from __future__ import annotations

import signal
from contextlib import contextmanager


@contextmanager
def interrupts_held(later: list | None = None):
    """Ctrl-C and SIGTERM wait for the end of the block, so that what it writes is written whole.  Then they
    act as if they came then -- or, with ``later``, their signal numbers go there, for ``deliver(later)`` at a
    point where an interrupt loses nothing (raised at the block's end, it would land in its caller)."""
    got: list = []
    try:
        old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
        for s, h in old.items():
            if h is not signal.SIG_IGN:
                signal.signal(s, lambda signum, frame: got.append(signum))
    except ValueError:  # not the main thread: nothing to hold
        yield
        return
    try:
        yield
    finally:
        for s, h in old.items():
            if h is not signal.SIG_IGN:
                signal.signal(s, h if h is not None else signal.SIG_DFL)
        if got:
            if later is None:
                signal.raise_signal(got[0])  # handled now by the handler it would have met
            elif not later:
                later.append(got[0])


def deliver(later: list) -> None:
    """Act on a signal ``interrupts_held(later)`` kept: as if it came now."""
    if later:
        signal.raise_signal(later.pop())
