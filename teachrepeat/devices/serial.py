"""Serial devices (pyserial) as the loop's byte ports: a receiver, the navigation controller."""

from __future__ import annotations

from teachrepeat.errors import DeviceError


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
