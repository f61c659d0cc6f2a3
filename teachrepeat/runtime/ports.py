"""The ports the loop and the recorder see, and the real serial implementation.

The loop never imports pyserial or the simulator: it sees a byte source (the
GNSS receiver), a byte link (the navigation controller) and a clock. Serial
devices, the simulator and log replay all implement these.
"""

from __future__ import annotations

import time
from typing import Protocol

from teachrepeat.errors import DeviceError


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


class SerialPort:
    """A serial device (or pseudo-terminal) read without blocking.

    Parameters
    ----------
    device : path such as ``/dev/ttyACM0``.
    baud : bit rate.
    what : "GNSS receiver" or "controller", for the error messages.
    """

    def __init__(self, device: str, baud: int, what: str) -> None:
        import serial  # pyserial: imported here so --help stays fast

        self.what = what
        self.device = device
        self._serial_exc = serial.SerialException
        try:
            self._s = serial.Serial(device, baud, timeout=0, write_timeout=1.0)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise DeviceError(f"cannot open {what} at {device}: {exc}") from None

    def read(self) -> bytes:
        try:
            n = self._s.in_waiting
            return self._s.read(n if n else 1)
        except (self._serial_exc, OSError) as exc:
            raise DeviceError(f"{self.what} at {self.device} went away ({exc})") from None

    def write(self, data: bytes) -> int:
        try:
            return self._s.write(data) or 0
        except (self._serial_exc, OSError) as exc:
            raise DeviceError(f"{self.what} at {self.device} went away ({exc})") from None

    def close(self) -> None:
        try:
            self._s.close()
        except Exception:  # closing a device that vanished is not an error worth reporting
            pass
