"""A pan/tilt head behind a codec and a transport, that is never left moving.

- ``__enter__`` opens the transport and sends STOP, so the head starts from a known state.
- ``move(m)`` hands the wanted move to a sender thread, which writes it at most ``rate_hz``
  times a second, skips a command equal to the last one sent (repeating it every
  ``keepalive_s`` for heads that stop unless refreshed), and keeps the soft limits.
- Watchdog: when no ``move`` arrives for ``watchdog_s`` (a stalled policy, a slow encoder),
  the sender sends STOP, at once (past the rate limit).
- ``stop()`` writes STOP at once (past the rate limit), and may be called any number of times.
- A write that fails (unplugged adapter, a line that stalls) closes the port and tries to open it again and send
  STOP, for ``reconnect_s``; then the sender sends the move wanted at that time.  After that the next ``move``
  raises ``DeviceLost``.
- ``__exit__`` stops, then closes, and never hides the exception already in flight.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from ...errors import DeviceError, DeviceLost
from ...interrupts import interrupts_held
from .commands import AXES, STOP, Move
from .profile import Mapping


class PanTiltHead:
    def __init__(self, codec, transport, *, address: int = 1, mapping: Mapping | None = None, rate_hz: float = 20.0,
                 watchdog_s: float = 0.5, keepalive_s: float = 1.0, reconnect_s: float = 5.0,
                 limits: dict | None = None, warn: Callable[[str], None] = lambda m: None, name: str = "head"):
        self.codec, self.transport, self.address = codec, transport, address
        self.mapping = mapping or Mapping()
        self.rate_hz, self.watchdog_s, self.keepalive_s, self.reconnect_s = rate_hz, watchdog_s, keepalive_s, reconnect_s
        self.limits = dict(limits or {})  # axis -> (low, high) in view sides from where the head started (dead reckoning)
        self.warn, self.name = warn, name
        self.position = {a: 0.0 for a in AXES}
        self._pos_at_send = dict(self.position)
        self.sent_count = 0
        self.watchdog_stops = 0
        self._lock = threading.Lock()  # one writer at a time
        self._cond = threading.Condition()
        self._wanted = STOP  # after the mapping
        self._sent, self._sent_at = None, 0.0
        self._last_move = time.monotonic()
        self._failed: DeviceError | None = None
        self._closing = False
        self._thread = None
        self._warned_limit = False

    # ------------------------------------------------------------------ lifetime
    def __enter__(self):
        self.transport.open()
        self._write(self.codec.encode(STOP, self.address), STOP)
        self._thread = threading.Thread(target=self._sender, name=f"{self.name}-sender", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, exc_type, exc, tb):
        try:
            with interrupts_held():  # a Ctrl-C while the stop waits for a reconnect must not keep it from going out
                self.stop()
        except DeviceError as e:
            if exc is None:
                raise
            self.warn(f"{self.name}: could not send the stop: {e}")
        finally:
            with self._cond:
                self._closing = True
                self._cond.notify_all()
            if self._thread is not None:
                self._thread.join(timeout=2.0)
            self.transport.close()
        return False

    # ------------------------------------------------------------------ commands
    def move(self, move: Move) -> None:
        if self._failed is not None:
            raise self._failed
        with self._cond:
            self._wanted = self.mapping(move)
            self._last_move = time.monotonic()
            self._cond.notify_all()

    def stop(self) -> None:
        """STOP now, past the rate limit; safe to call again and from any thread."""
        with self._cond:
            self._wanted = STOP
            self._last_move = time.monotonic()
        if self._failed is None:
            self._write(self.codec.encode(STOP, self.address), STOP, retries=3)

    # ------------------------------------------------------------------ the sender thread
    def _sender(self) -> None:
        while True:
            with self._cond:
                if self._closing:
                    return
                now = time.monotonic()
                wanted = self._wanted
                watchdog = not wanted.still and now - self._last_move > self.watchdog_s
                if watchdog:
                    self._wanted = wanted = STOP
                    self.watchdog_stops += 1
                    self.warn(f"{self.name}: no command for {self.watchdog_s:g} s: stopped the head (watchdog)")
                wanted = self._within_limits(wanted, now)
                gap = 1.0 / self.rate_hz - (now - self._sent_at)
                due = wanted != self._sent or now - self._sent_at >= self.keepalive_s
                # the watchdog's stop goes out at once, past the rate limit, as stop() does
                if self._failed is not None:  # lost: nothing more to send; wake only to see the run close
                    self._cond.wait(timeout=0.5)
                    continue
                if not (watchdog and wanted != self._sent or due and gap <= 0):
                    timeout = max(gap, 0.005) if due else min(self.keepalive_s, self.watchdog_s / 2)
                    if not wanted.still:  # and is not held back by it: wake when the watchdog is due
                        timeout = min(timeout, max(self.watchdog_s - (now - self._last_move), 0.005))
                    self._cond.wait(timeout=timeout)
                    continue
            try:
                self._write(self.codec.encode(wanted, self.address), wanted)
            except DeviceError as e:  # _write has already tried to reconnect
                self._failed = e
            except Exception as e:  # noqa: BLE001  never let the sender die silently
                self._failed = DeviceError(f"{self.name}: {e}")

    def _within_limits(self, move: Move, now: float) -> Move:
        """Dead-reckon where the head points from what was sent, and hold an axis at its soft limit."""
        if self._sent is not None and self._sent_at:
            dt = now - self._sent_at
            for axis, rate in zip(AXES, self._sent.rates()):
                self.position[axis] = self._pos_at_send[axis] + self.mapping.motion(axis, rate) * dt
        if not self.limits:
            return move
        rates = list(move.rates())
        for i, axis in enumerate(AXES):
            lim = self.limits.get(axis)
            if lim is None:
                continue
            travel = self.mapping.motion(axis, rates[i])
            if (travel > 0 and self.position[axis] >= lim[1]) or (travel < 0 and self.position[axis] <= lim[0]):
                rates[i] = 0.0
                if not self._warned_limit:
                    self.warn(f"{self.name}: {axis} at its soft limit ({lim[0]:g} .. {lim[1]:g} views): held there")
                    self._warned_limit = True
        return Move(*rates)

    @property
    def failure(self) -> DeviceError | None:
        """The error the head was lost with (no reconnect in time), or None while it answers."""
        return self._failed

    @property
    def stopped(self) -> bool:
        """True when the last command the head took was STOP: what a run may then say of it."""
        return self._failed is None and self._sent is not None and self._sent.still

    def _write(self, data: bytes, move: Move, retries: int = 0) -> None:
        with self._lock:
            if self._failed is not None:  # another thread has already tried to reconnect, and given up
                raise self._failed
            if not move.still and (self._wanted.still or self._closing):
                return  # a stop came while this move waited for the lock: the move is stale, the stop stands
            for attempt in range(retries + 1):
                try:
                    self.transport.write(data)
                    break
                except DeviceError as e:
                    if attempt < retries:
                        continue
                    self._reconnect(e)
                    move = STOP  # what the head got; the sender sends what is wanted now, if it still moves
                    break
            self._pos_at_send = dict(self.position)
            self._sent, self._sent_at = move, time.monotonic()
            self.sent_count += 1

    def _reconnect(self, error: DeviceError) -> None:
        """Open the port again and send STOP until that works or ``reconnect_s`` has passed: a port that opens again
        but still takes no write (a line that stalls) is not reconnected yet.  The move that failed is not sent again:
        it may be stale by now, and the sender sends what is wanted once the head is back."""
        self.warn(f"{error}; trying to reconnect for {self.reconnect_s:g} s")
        deadline = time.monotonic() + self.reconnect_s
        while True:
            self.transport.close()
            try:
                self.transport.open()
                self.transport.write(self.codec.encode(STOP, self.address))
                self.warn(f"{self.name}: reconnected")
                return
            except DeviceError:
                if time.monotonic() + 0.25 >= deadline:  # each try may block on a write timeout: none starts past it
                    break
                time.sleep(0.25)
        self._failed = DeviceLost(f"lost the head ({error}); no reconnect within {self.reconnect_s:g} s")
        raise self._failed
