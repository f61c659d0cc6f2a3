"""The ports the loop and the recorder see, and the wall clock.

The loop never imports pyserial or the simulator: it sees a byte source (the
GNSS receiver), a byte link (the navigation controller) and a clock. Serial
devices (:mod:`teachrepeat.devices.serial`), the simulator and log replay all
implement these.
"""

from __future__ import annotations

import time
from typing import Protocol


class ByteSource(Protocol):
    """Bytes as they arrive; ``b""`` when nothing has. Raises DeviceError when gone."""

    def read(self) -> bytes: ...

    def close(self) -> None: ...


class ByteLink(ByteSource, Protocol):
    """A byte source that can also be written to (the navigation controller)."""

    def write(self, data: bytes) -> int: ...


class Clock(Protocol):
    """Seconds since the start of the run; ``sleep_until`` waits (or simulates) to a time."""

    def now(self) -> float: ...

    def sleep_until(self, t: float) -> None: ...


class MonotonicClock:
    """The wall clock, for real devices."""

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self._t0

    def sleep_until(self, t: float) -> None:
        delay = t - self.now()
        if delay > 0:
            time.sleep(delay)


def step(clock: Clock, t: float, dt_s: float) -> float:
    """Advance the run's time by ``dt_s`` and wait (or simulate) until then; returns the new time.

    Every loop here is "step the clock, then drain the ports": this is the first half.
    """
    t += dt_s
    clock.sleep_until(t)
    return t
