"""The rig: the ports one job runs on, opened by one factory per kind and always closed.

A rig is what the loop, the recorder and calibration see of the world: a GNSS
byte source, the navigation controller's byte link, a clock, and, only when
the world is simulated, the truth for the log. The loop cannot tell a serial
rig from a simulated one; the factories are the only place that can.

Kinds: :func:`serial_rig` (here: real devices), :func:`file_rig` (a saved
receiver log, for ``record --from-file``), ``sim_teach_rig``,
``sim_repeat_rig`` (``teachrepeat.sim.rig``: the simulator, with the real
firmware on a simulated chip when asked for ``--hil``).
"""

from __future__ import annotations

from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

from teachrepeat.errors import InputFileError
from teachrepeat.geo import UtmZone
from teachrepeat.live.status import CorrectionsLink, corrections_source
from teachrepeat.runtime.options import DeviceOptions, NtripOptions
from teachrepeat.runtime.ports import ByteLink, ByteSource, Clock, MonotonicClock


@dataclass
class Rig:
    """The ports of one job.

    Attributes
    ----------
    gnss : the receiver's byte stream.
    clock : the run's time; every wait goes through it.
    controller : the navigation controller's link (None for a teach).
    kind : "serial", "file", "sim" or "hil", for headers and messages.
    truth_row : in simulation, the ``true_*`` run-log columns now; None on a real rover.
    done : for a simulated teach, True once the scripted person has finished and stopped.
    zone : the UTM zone the job is in when the rig knows it (a simulated route); None to take the first fix's.
    time_limit_s : a backstop for a simulated teach whose person never arrives, s.
    world : the simulated world, for tests and benchmarks that compare with the truth; the loop never looks.
    corrections_age_s : seconds since the last RTCM3 frame from the rig's NTRIP relay (None before one);
        None when corrections reach the receiver another way (the loop then takes GGA's age of differential).
    base : the base station of the corrections (``teachrepeat.devices.ntrip.BaseStation``) once known, or None.
    corrections : the NTRIP caster the rig relays corrections from, ``HOST:PORT/MOUNT`` (never the user or
        password), or None without ``--ntrip``.
    ntrip_link : the relay's link now (``teachrepeat.devices.ntrip.NtripLinkState``), None without ``--ntrip``.
    """

    gnss: ByteSource
    clock: Clock
    controller: ByteLink | None = None
    kind: str = "serial"
    truth_row: Callable[[], dict[str, Any]] | None = None
    done: Callable[[], bool] | None = None
    zone: UtmZone | None = None
    time_limit_s: float | None = None
    world: Any = None
    corrections_age_s: Callable[[], float | None] | None = None
    base: Callable[[], Any] | None = None
    corrections: str | None = None
    ntrip_link: Callable[[], Any] | None = None


def corrections_link(rig: Rig, gga_age_seen: bool) -> CorrectionsLink:
    """The rig's corrections for the live view and the headers: source (:func:`corrections_source`) and link.

    ``gga_age_seen``: a GGA has given an age of differential (corrections reach the receiver another way).
    """
    source = corrections_source(rig.kind, rig.corrections, gga_age_seen)
    if rig.ntrip_link is None:
        return CorrectionsLink(source)
    link = rig.ntrip_link()
    return CorrectionsLink(source, link.state, link.bytes_per_s)


class _TappedGnss:
    """The receiver's port as the job reads it, each read also shown to the NTRIP relay (for its GGA)."""

    def __init__(self, port, relay) -> None:
        self._port = port
        self._relay = relay

    def read(self) -> bytes:
        data = self._port.read()
        self._relay.saw_receiver_bytes(data)
        return data

    def write(self, data: bytes) -> int:
        return self._port.write(data)

    def close(self) -> None:
        self._port.close()


@contextmanager
def serial_rig(devices: DeviceOptions, gnss_baud: int, controller_baud: int | None = None,
               ntrip: NtripOptions | None = None) -> Iterator[Rig]:
    """The real rover: the receiver and (for a pass or a calibration) the controller on serial devices.

    With ``ntrip``, an :class:`~teachrepeat.devices.ntrip.NtripRelay` connects to the caster
    before the rig is handed over (a refusal ends the job before anything moves) and writes
    the RTCM3 stream unchanged to the receiver's port; the rig's ``corrections_age_s`` and
    ``base`` come from it. Whatever was opened is closed however the block ends, a device
    that fails to open included.
    """
    from teachrepeat.devices.serial import SerialPort  # pyserial only when a device is used

    with ExitStack() as stack:
        gnss = SerialPort(devices.gnss_port, devices.gnss_baud or gnss_baud, "GNSS receiver")
        stack.callback(gnss.close)
        clock = MonotonicClock()
        extra: dict[str, Any] = {}
        if ntrip is not None:
            from teachrepeat.devices.ntrip import NtripRelay
            from teachrepeat.logs import software_version

            relay = NtripRelay(ntrip.auth(), gnss, clock.now, software=software_version().replace(" ", "/"))
            relay.start()
            stack.callback(relay.close)  # closed before the port it writes to (callbacks run last-first)
            gnss = _TappedGnss(gnss, relay)
            url = relay.auth.url
            extra = dict(corrections_age_s=relay.corrections_age_s, base=lambda: relay.base,
                         corrections=f"{url.host}:{url.port}/{url.mountpoint}", ntrip_link=relay.link_state)
        ctrl = None
        if devices.controller_port is not None:
            ctrl = SerialPort(devices.controller_port, devices.controller_baud or controller_baud,
                              "navigation controller")
            stack.callback(ctrl.close)
        yield Rig(gnss=gnss, clock=clock, controller=ctrl, kind="serial", **extra)


#: Bytes handed to the reader per poll from a saved log: large, so that a file is read as fast as the disk allows.
FILE_CHUNK_BYTES = 1 << 16


class _LogFile:
    """A saved receiver log as a byte source: its bytes in order, then nothing, ``at_end`` set."""

    def __init__(self, path: Path) -> None:
        self.name = path.name
        self.at_end = False
        try:
            self._f = open(path, "rb")
        except FileNotFoundError:
            raise InputFileError(f"{path}: no such file") from None
        except OSError as exc:
            raise InputFileError(f"{path}: cannot read ({exc.strerror})") from None

    def read(self) -> bytes:
        data = self._f.read(FILE_CHUNK_BYTES)
        # The end of a file is the teach's normal end (the rig is "done"), not a receiver that went away.
        self.at_end = not data
        return data

    def close(self) -> None:
        self._f.close()


class InstantClock:
    """The run's time without waiting: ``sleep_until`` only moves it on, so a file is read at disk speed."""

    def __init__(self) -> None:
        self._t = 0.0

    def now(self) -> float:
        return self._t

    def sleep_until(self, t: float) -> None:
        self._t = max(self._t, t)


@contextmanager
def file_rig(path: str | Path) -> Iterator[Rig]:
    """A receiver log saved earlier (u-center, ``cat /dev/ttyACM0 > x.log``...) as the GNSS source of a teach.

    The bytes go through the same reader and gates as a live receiver's; the
    clock does not sleep, so the time the recorder sees is poll steps, not the
    receiver's epochs (``--duration`` counts those steps). The teach ends at
    the end of the file (the rig's ``done``), every accepted fix saved; the
    file is closed however the block ends.

    Raises
    ------
    InputFileError
        the file is missing or unreadable.
    """
    src = _LogFile(Path(path))
    try:
        yield Rig(gnss=src, clock=InstantClock(), kind="file", done=lambda: src.at_end)
    finally:
        src.close()
