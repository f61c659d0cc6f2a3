"""RTK corrections from an NTRIP caster, relayed unchanged to the receiver (issue 14).

An NTRIP client is an HTTP client that keeps its response open: ``GET
/MOUNTPOINT`` with Basic authentication, then the caster streams RTCM3 bytes.
NTRIP 1 casters answer ``ICY 200 OK`` and send the bytes raw; NTRIP 2 casters
answer ``HTTP/1.1 200 OK`` and (usually) send them in chunked transfer coding.
The request here is an NTRIP 2 request, which NTRIP 1 casters accept too, and
either answer is understood.

Why a small client of our own rather than pygnssutils' ``GNSSNTRIPClient``:
that one runs its own thread with its own reconnect policy, logging and
output queue, so neither "the password is never written anywhere" nor "the
age of the corrections on the run's clock" could be promised from outside it.
RTCM3 frames are checked and decoded with pyrtcm (CRC-24Q, messages 1005/1006
for the base station's antenna reference point).

The relay writes every byte the caster sends to the receiver's port as it
arrives, in order and unchanged; it only *watches* the stream for complete
frames to know how old the corrections are and which base sends them. It
sends the receiver's latest GGA back every :data:`GGA_PERIOD_S` (network/VRS
mountpoints need it; single-base ones ignore it), and reconnects with back-off
when the caster or the link drops. The product never listens on a socket.

The password lives only in :class:`NtripAuth` (kept out of ``repr``) and in the
one request line that carries it; no message, header or log here includes it.
"""

from __future__ import annotations

import base64
import math
import re
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

from teachrepeat.errors import DeviceError, InputFileError, ValueRefused

#: The IANA port of NTRIP casters.
DEFAULT_PORT = 2101
#: Period of the GGA sent back to the caster, s (VRS mountpoints place the virtual base from it).
GGA_PERIOD_S = 10.0
#: Waits between reconnection attempts, s: quick for a blip, then no faster than every 30 s.
BACKOFF_S = (1.0, 2.0, 4.0, 8.0, 16.0, 30.0)
#: Time to connect and to get the caster's answer, s.
CONNECT_TIMEOUT_S = 5.0
#: A stream that sends nothing for this long is a dead link (casters send at 1 Hz): reconnect, s.
STALE_STREAM_S = 15.0
#: Largest answer header accepted from a caster, bytes.
MAX_HEADER_BYTES = 16384
#: RTCM3 frame preamble.
RTCM_PREAMBLE = 0xD3
#: Environment variable the password is read from.
PASSWORD_ENV = "TEACHREPEAT_NTRIP_PASSWORD"

_URL = re.compile(r"ntrip://(?P<user>[^@/:\s]+)(?P<colon>:[^@]*)?@(?P<host>[^:/\s]+)(?::(?P<port>\d+))?/(?P<mount>[^/\s?#]+)")


class NtripError(DeviceError):
    """The caster could not be used: unreachable, wrong credentials, unknown mountpoint (exit 3)."""


class NtripRefused(NtripError):
    """The caster answered, and not with a stream: wrong credentials, unknown mountpoint, another answer."""


#: Seconds of the wall clock the relay's bytes-per-second figure is averaged over.
RATE_WINDOW_S = 2.0


@dataclass(frozen=True)
class NtripLinkState:
    """The relay's link now, for the live view: never the password.

    Attributes
    ----------
    caster : ``HOST:PORT/MOUNTPOINT``.
    state : ``connected``, ``reconnecting in N s``, ``refused, retry in N s`` or ``closed``.
    bytes_per_s : bytes received from the caster per second over the last :data:`RATE_WINDOW_S`.
    """

    caster: str
    state: str
    bytes_per_s: float


@dataclass(frozen=True)
class NtripUrl:
    """Where the corrections come from; ``str()`` is ``ntrip://USER@HOST:PORT/MOUNT`` (never a password)."""

    user: str
    host: str
    port: int
    mountpoint: str

    def __str__(self) -> str:
        return f"ntrip://{self.user}@{self.host}:{self.port}/{self.mountpoint}"


def parse_ntrip_url(text: str) -> NtripUrl:
    """``ntrip://USER@HOST[:PORT]/MOUNTPOINT`` to an :class:`NtripUrl` (port 2101 when not given).

    Raises
    ------
    ValueRefused
        not of that form, or with a password in it (which would end up in the shell's history
        and the process list): the message never repeats what was given after the user name.
    """
    m = _URL.fullmatch(text.strip())
    if m is None:
        head = text.split("@")[-1] if "@" in text else text
        raise ValueRefused(f"the URL must look like ntrip://USER@HOST:PORT/MOUNTPOINT, got ...@{head[:60]}"
                           if "@" in text else
                           f"the URL must look like ntrip://USER@HOST:PORT/MOUNTPOINT, got {text[:60]!r}")
    if m.group("colon"):
        raise ValueRefused(f"the URL must not hold the password; give it in {PASSWORD_ENV} or a password file")
    port = int(m.group("port") or DEFAULT_PORT)
    if not 1 <= port <= 65535:
        raise ValueRefused(f"the URL's port must be 1-65535, got {port}")
    return NtripUrl(m.group("user"), m.group("host"), port, m.group("mount"))


@dataclass(frozen=True)
class NtripAuth:
    """A caster and the credentials for it; the password is left out of ``repr`` and ``str``."""

    url: NtripUrl
    password: str = field(repr=False)

    def __str__(self) -> str:
        return str(self.url)

    def request(self, software: str, gga: bytes | None = None) -> bytes:
        """The NTRIP 2 request for the mountpoint (NTRIP 1 casters accept it as well)."""
        token = base64.b64encode(f"{self.url.user}:{self.password}".encode()).decode()
        lines = [f"GET /{self.url.mountpoint} HTTP/1.1", f"Host: {self.url.host}:{self.url.port}",
                 "Ntrip-Version: Ntrip/2.0", f"User-Agent: NTRIP {software}", f"Authorization: Basic {token}"]
        if gga:
            lines.append("Ntrip-GGA: " + gga.strip().decode("ascii", "replace"))
        lines.append("Connection: close")
        return ("\r\n".join(lines) + "\r\n\r\n").encode()


# -- RTCM3 ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class BaseStation:
    """The reference station corrections come from: its RTCM id and antenna reference point (ECEF, m).

    ``ecef_m`` is None when only the id is known (GGA's reference station field).
    """

    station_id: int
    ecef_m: tuple[float, float, float] | None = None
    height_m: float | None = None

    def distance_m(self, other: "BaseStation") -> float | None:
        """Straight-line distance between the two antenna reference points, m; None when one is unknown."""
        if self.ecef_m is None or other.ecef_m is None:
            return None
        return math.dist(self.ecef_m, other.ecef_m)

    def header_text(self) -> str:
        """``id 2301, ECEF 1113194.9075 -4842853.7034 3985355.3476 m`` for file headers."""
        if self.ecef_m is None:
            return f"id {self.station_id}"
        x, y, z = self.ecef_m
        return f"id {self.station_id}, ECEF {x:.4f} {y:.4f} {z:.4f} m"


def parse_base_header(text: str) -> BaseStation | None:
    """The inverse of :meth:`BaseStation.header_text`; None for an empty or malformed value."""
    m = re.fullmatch(r"id (\d+)(?:, ECEF (\S+) (\S+) (\S+) m)?", text.strip())
    if m is None:
        return None
    ecef = None
    if m.group(2) is not None:
        try:
            ecef = (float(m.group(2)), float(m.group(3)), float(m.group(4)))
        except ValueError:
            return None
    return BaseStation(int(m.group(1)), ecef)


#: WGS84 ellipsoid: semi-major axis (m) and flattening, for the base's antenna reference point.
WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563


def ecef_from_lla_m(lat_deg: float, lon_deg: float, h_m: float) -> tuple[float, float, float]:
    """WGS84 geodetic latitude, longitude (degrees) and ellipsoidal height (m) to ECEF X, Y, Z (m)."""
    e2 = WGS84_F * (2.0 - WGS84_F)
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    n = WGS84_A_M / math.sqrt(1.0 - e2 * math.sin(lat) ** 2)  # prime-vertical radius of curvature
    return ((n + h_m) * math.cos(lat) * math.cos(lon), (n + h_m) * math.cos(lat) * math.sin(lon),
            (n * (1.0 - e2) + h_m) * math.sin(lat))


def ecef_shift_m(lat_deg: float, lon_deg: float, east_m: float, north_m: float,
                 up_m: float = 0.0) -> tuple[float, float, float]:
    """A local east/north/up displacement (m) at (lat, lon) as an ECEF displacement (m)."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    return (-so * east_m - sl * co * north_m + cl * co * up_m,
            co * east_m - sl * so * north_m + cl * so * up_m,
            cl * north_m + sl * up_m)


def base_from_gga(station: str) -> BaseStation | None:
    """The base as GGA's reference station field gives it (an id, no position); None when empty or not 0-4095."""
    text = station.strip()
    if not text.isdigit() or not 0 <= int(text) <= 4095:
        return None
    return BaseStation(int(text))


def base_shift_refusal(taught: BaseStation, today: BaseStation | None, max_shift_m: float) -> str | None:
    """Why a pass must not start on the day's base, in one line; None when it is the teach's base.

    Refused: the day's base unknown, another station id, or an antenna reference point more than
    ``max_shift_m`` (m) from the teach's (every taught row would move by that much). When either
    side knows only the id, the ids alone are compared.
    """
    if today is None:
        return (f"the teach's base station ({taught.header_text()}) cannot be checked: no base station is known "
                f"now (no RTCM 1005/1006, no reference station id in GGA); not starting the pass (--accept-base-shift drives anyway)")
    if today.station_id != taught.station_id:
        return (f"the base station is id {today.station_id}, the teach's was id {taught.station_id}: the taught "
                f"rows may have moved; not starting the pass (--accept-base-shift drives anyway)")
    shift = taught.distance_m(today)
    if shift is not None and shift > max_shift_m:
        return (f"the base station (id {today.station_id}) moved {shift:.3f} m since the teach (limit "
                f"{max_shift_m:g} m): every taught row moves with it; not starting the pass (--accept-base-shift drives anyway)")
    return None


def arp_payload(station_id: int, ecef_m: tuple[float, float, float], height_m: float | None = None) -> bytes:
    """The payload of RTCM 1005 (or 1006 with ``height_m``): a station's antenna reference point.

    Field layout of RTCM 10403.3 table 3.5-9: DF002 (12), DF003 (12), DF021 (6), DF022-DF024 and
    DF141 (1 each), DF025 (38, 0.1 mm), DF142, DF001 (1 each), DF026 (38), DF364 (2), DF027 (38),
    and for 1006 DF028 (16, 0.1 mm).
    """
    fields = [(1006 if height_m is not None else 1005, 12), (station_id, 12), (0, 6), (1, 1), (1, 1), (1, 1),
              (0, 1), (round(ecef_m[0] * 1e4), 38), (0, 1), (0, 1), (round(ecef_m[1] * 1e4), 38), (0, 2),
              (round(ecef_m[2] * 1e4), 38)]
    if height_m is not None:
        fields.append((round(height_m * 1e4), 16))
    bits = 0
    n = 0
    for value, width in fields:
        bits = (bits << width) | (value & ((1 << width) - 1))
        n += width
    pad = (-n) % 8
    return (bits << pad).to_bytes((n + pad) // 8, "big")


class RtcmWatch:
    """Finds complete, valid RTCM3 frames in a byte stream (without changing it) and decodes 1005/1006.

    Attributes
    ----------
    frames : valid frames seen.
    bad_frames : frames whose CRC failed (counted, skipped past their preamble).
    base : the last antenna reference point seen, or None.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.frames = 0
        self.bad_frames = 0
        self.base: BaseStation | None = None

    def feed(self, data: bytes) -> int:
        """Take the next bytes; returns how many complete valid frames they finished."""
        from pyrtcm.rtcmhelpers import calc_crc24q

        self._buf += data
        found = 0
        buf = self._buf
        while True:
            start = buf.find(bytes([RTCM_PREAMBLE]))
            if start < 0:
                buf.clear()
                break
            del buf[:start]
            if len(buf) < 3:
                break
            length = ((buf[1] & 0x03) << 8) | buf[2]
            if buf[1] & 0xFC:  # the 6 reserved bits are zero: this 0xD3 is not a frame's start
                del buf[:1]
                continue
            if len(buf) < length + 6:
                break
            frame = bytes(buf[:length + 6])
            if calc_crc24q(frame):
                self.bad_frames += 1
                del buf[:1]
                continue
            del buf[:length + 6]
            found += 1
            self.frames += 1
            self._decode(frame)
        return found

    def _decode(self, frame: bytes) -> None:
        if len(frame) < 8:
            return
        msg_type = (frame[3] << 4) | (frame[4] >> 4)
        if msg_type not in (1005, 1006):
            return  # observations, ephemerides: the receiver's business, not ours
        from pyrtcm import RTCMReader

        try:
            msg = RTCMReader.parse(frame)
        except Exception:  # a valid CRC around a payload pyrtcm cannot read: keep the last base
            return
        self.base = BaseStation(int(msg.DF003), (float(msg.DF025), float(msg.DF026), float(msg.DF027)),
                                float(getattr(msg, "DF028", 0.0)) if msg_type == 1006 else None)


# -- the HTTP answer ------------------------------------------------------------------------

class _Dechunk:
    """Chunked transfer coding (RFC 9112 §7.1) undone incrementally."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._left = 0  # bytes of the current chunk still to come
        self._crlf = False  # the CRLF after a chunk's data is still to come

    def feed(self, data: bytes) -> bytes:
        self._buf += data
        out = bytearray()
        buf = self._buf
        while buf:
            if self._left:
                take = min(self._left, len(buf))
                out += buf[:take]
                del buf[:take]
                self._left -= take
                if not self._left:
                    self._crlf = True
                continue
            if self._crlf:
                if len(buf) < 2:
                    break
                del buf[:2]
                self._crlf = False
                continue
            end = buf.find(b"\r\n")
            if end < 0:
                if len(buf) > 64:
                    raise ValueError("bad chunk size line")
                break
            size_text = bytes(buf[:end]).split(b";")[0].strip()
            size = int(size_text, 16)
            del buf[:end + 2]
            if size == 0:
                raise EOFError("the caster ended the stream")
            self._left = size
        return bytes(out)


def _printable(text: bytes, limit: int = 60) -> str:
    s = text.decode("latin-1")
    return "".join(c if c.isprintable() else "?" for c in s)[:limit]


def read_answer(sock: socket.socket, url: NtripUrl) -> tuple[bool, bytes]:
    """Read the caster's answer header; returns (chunked, the stream's first bytes).

    Raises
    ------
    NtripError
        a refusal, in one line: wrong credentials, unknown mountpoint, anything that is not a stream.
    """
    data = b""
    while b"\r\n\r\n" not in data:
        if data.startswith(b"ICY 200") and b"\r\n" in data:
            break  # NTRIP 1: some casters start the stream right after the status line
        try:
            more = sock.recv(4096)
        except socket.timeout:
            raise NtripError(f"caster {url.host}:{url.port} sent no answer within {CONNECT_TIMEOUT_S:g} s") from None
        if not more:
            break
        data += more
        if len(data) > MAX_HEADER_BYTES:
            raise NtripError(f"caster {url.host}:{url.port} sent an answer that is not NTRIP")
    if data.startswith(b"ICY 200"):
        status, _, rest = data.partition(b"\r\n")
        return False, rest[2:] if rest.startswith(b"\r\n") else rest
    head, sep, rest = data.partition(b"\r\n\r\n")
    status = head.split(b"\r\n", 1)[0]
    headers = head.lower()
    if status.startswith(b"SOURCETABLE 200") or (status.startswith(b"HTTP/") and b" 200" in status[:13]
                                                  and b"gnss/sourcetable" in headers):
        raise NtripRefused(f"mountpoint {url.mountpoint!r} is not on caster {url.host}:{url.port} (it sent its "
                         "source table instead)")
    code = status.split(b" ")[1] if status.startswith(b"HTTP/") and b" " in status else b""
    if code == b"200":
        return b"transfer-encoding: chunked" in headers, rest
    if code == b"401":
        raise NtripRefused(f"caster {url.host}:{url.port} refused the user name or password for {url.user!r} "
                         f"(mountpoint {url.mountpoint})")
    if code == b"404":
        raise NtripRefused(f"mountpoint {url.mountpoint!r} is not on caster {url.host}:{url.port}")
    if not data:
        raise NtripError(f"caster {url.host}:{url.port} closed the connection without an answer")
    raise NtripRefused(f"caster {url.host}:{url.port} answered {_printable(status)!r}")


def connect(auth: NtripAuth, software: str, gga: bytes | None = None,
            timeout_s: float = CONNECT_TIMEOUT_S) -> tuple[socket.socket, Callable[[bytes], bytes], bytes]:
    """Open the stream: (the socket, a function from received bytes to RTCM bytes, the first RTCM bytes).

    Raises
    ------
    NtripError
        unreachable, or refused (wrong credentials, unknown mountpoint).
    """
    url = auth.url
    try:
        sock = socket.create_connection((url.host, url.port), timeout=timeout_s)
    except OSError as exc:
        raise NtripError(f"cannot reach NTRIP caster {url.host}:{url.port} ({exc.strerror or exc})") from None
    try:
        sock.sendall(auth.request(software, gga))
        chunked, first = read_answer(sock, url)
    except OSError as exc:
        sock.close()
        raise NtripError(f"NTRIP caster {url.host}:{url.port} dropped the connection ({exc.strerror or exc})") from None
    except NtripError:
        sock.close()
        raise
    decode = _Dechunk().feed if chunked else (lambda b: b)
    try:
        first = decode(first)
    except (ValueError, EOFError):
        sock.close()
        raise NtripError(f"caster {url.host}:{url.port} sent a malformed stream") from None
    return sock, decode, first


# -- the relay -------------------------------------------------------------------------------

class _GgaTap:
    """The receiver's latest complete GGA sentence, from the bytes the job reads anyway."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self.latest: bytes | None = None

    def feed(self, data: bytes) -> None:
        self._buf += data
        while True:
            end = self._buf.find(b"\n")
            if end < 0:
                if len(self._buf) > 512:  # binary or noise without a newline: keep the tail only
                    del self._buf[:-256]
                return
            line = bytes(self._buf[:end + 1]).strip()
            del self._buf[:end + 1]
            if re.fullmatch(rb"\$G[A-Z]GGA,[^$*]*\*[0-9A-Fa-f]{2}", line):
                self.latest = line + b"\r\n"


class NtripRelay:
    """Corrections from the caster to the receiver's port, on a thread of its own, until closed.

    Parameters
    ----------
    auth : caster, mountpoint and credentials.
    sink : the receiver's port (``write(bytes)``), the same one the GNSS sentences are read from.
    now : the run's clock, s (the rig's ``clock.now``): the corrections' age is on it.
    software : the User-Agent's product and version.
    connector : opens the stream (:func:`connect`); tests may pass their own.
    """

    def __init__(self, auth: NtripAuth, sink, now: Callable[[], float], software: str = "teachrepeat",
                 connector=connect, backoff_s: tuple[float, ...] = BACKOFF_S, gga_period_s: float = GGA_PERIOD_S,
                 stale_s: float = STALE_STREAM_S) -> None:
        self.auth = auth
        self.sink = sink
        self.now = now
        self.software = software
        self._connector = connector
        self.backoff_s = backoff_s
        self.gga_period_s = gga_period_s
        self.stale_s = stale_s
        self.watch = RtcmWatch()
        self.tap = _GgaTap()
        self.last_frame_t: float | None = None
        self.last_error = ""  # why the link last dropped or a reconnect failed
        self._state = "connecting"  # connected, reconnecting, refused, closed (link_state)
        self._retry_at = 0.0  # wall time of the next reconnection attempt, while not connected
        self._received: list[tuple[float, int]] = []  # (wall time, bytes) of the last RATE_WINDOW_S
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None

    # what the job sees
    def corrections_age_s(self) -> float | None:
        """Seconds since the last complete, valid RTCM3 frame arrived; None before the first."""
        last = self.last_frame_t
        return None if last is None else max(self.now() - last, 0.0)

    @property
    def base(self) -> BaseStation | None:
        """The base station of the stream (RTCM 1005/1006), once one has been seen."""
        return self.watch.base

    def link_state(self) -> NtripLinkState:
        """The link now (:class:`NtripLinkState`): the caster, connected or when it is retried, bytes/s."""
        now = time.monotonic()
        with self._lock:
            recent = [(t, n) for t, n in self._received if now - t <= RATE_WINDOW_S]
            state, retry_in = self._state, max(self._retry_at - now, 0.0)
        if state in ("reconnecting", "refused"):
            state = (f"reconnecting in {retry_in:.0f} s" if state == "reconnecting"
                     else f"refused, retry in {retry_in:.0f} s")
        url = self.auth.url
        return NtripLinkState(f"{url.host}:{url.port}/{url.mountpoint}", state,
                              sum(n for _, n in recent) / RATE_WINDOW_S)

    def saw_receiver_bytes(self, data: bytes) -> None:
        """The bytes the job read from the receiver: the latest GGA is kept for the caster."""
        if data:
            self.tap.feed(data)

    # life
    def start(self) -> "NtripRelay":
        """Connect now (so a refusal ends the job before anything moves), then relay on a thread.

        Raises
        ------
        NtripError
            the caster is unreachable or refuses.
        """
        sock, decode, first = self._connector(self.auth, self.software, self.tap.latest)
        self._attach(sock, decode, first)
        self._thread = threading.Thread(target=self._run, args=(decode,), name="ntrip-relay", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop relaying and close the connection; safe to call more than once."""
        self._stop.set()
        self._drop()
        self._state = "closed"
        if self._thread is not None:
            self._thread.join(timeout=3.0)

    def __enter__(self) -> "NtripRelay":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # the thread
    def _attach(self, sock: socket.socket, decode, first: bytes) -> None:
        sock.settimeout(0.1)  # short: close() is answered within this, and bytes go out as they come
        with self._lock:
            self._sock = sock
            self._state = "connected"
        self._gga_due = time.monotonic()  # the first GGA as soon as the receiver has one
        self._last_bytes = time.monotonic()
        self._relay(first)

    def _drop(self) -> None:
        with self._lock:
            sock, self._sock = self._sock, None
        if sock is not None:
            try:
                sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            sock.close()

    def _relay(self, data: bytes) -> None:
        if not data:
            return
        now = time.monotonic()
        with self._lock:  # the rate's window: what came in the last RATE_WINDOW_S
            self._received = [(t, n) for t, n in self._received if now - t <= RATE_WINDOW_S]
            self._received.append((now, len(data)))
        try:
            self.sink.write(data)  # unchanged and in order: the receiver parses RTCM itself
        except DeviceError:
            self._stop.set()  # the receiver is gone; the job sees that on its own read
            return
        if self.watch.feed(data):
            self.last_frame_t = self.now()
        self._last_bytes = time.monotonic()

    def _run(self, decode) -> None:
        attempt = 0
        while not self._stop.is_set():
            if self._sock is None:
                wait = self.backoff_s[min(attempt, len(self.backoff_s) - 1)]
                with self._lock:
                    self._retry_at = time.monotonic() + wait
                    if self._state != "refused":
                        self._state = "reconnecting"
                if self._stop.wait(wait):
                    break
                attempt += 1
                try:
                    sock, decode, first = self._connector(self.auth, self.software, self.tap.latest)
                except NtripError as exc:
                    self.last_error = str(exc)
                    self._state = "refused" if isinstance(exc, NtripRefused) else "reconnecting"
                    continue
                attempt = 0
                self._attach(sock, decode, first)
                continue
            self._pump(decode)

    def _pump(self, decode) -> None:
        sock = self._sock
        if sock is None:
            return
        now = time.monotonic()
        if self.tap.latest is not None and now >= self._gga_due:
            try:
                sock.sendall(self.tap.latest)
            except OSError:
                self._lost("the link dropped while sending GGA")
                return
            self._gga_due = now + self.gga_period_s
        try:
            data = sock.recv(65536)
        except socket.timeout:
            if time.monotonic() - self._last_bytes > self.stale_s:
                self._lost(f"nothing received for {self.stale_s:g} s")
            return
        except OSError as exc:
            if not self._stop.is_set():
                self._lost(f"link error ({exc.strerror or exc})")
            return
        if not data:
            self._lost("the caster closed the connection")
            return
        try:
            self._relay(decode(data))
        except (ValueError, EOFError) as exc:
            self._lost(str(exc) or "malformed stream")

    def _lost(self, why: str) -> None:
        self.last_error = f"NTRIP caster {self.auth.url.host}:{self.auth.url.port}: {why}; reconnecting"
        self._drop()
        self._state = "reconnecting"


def read_password_file(path: str) -> str:
    """The password from the first line of ``path``, refused when group or others may read the file.

    Raises
    ------
    InputFileError
        missing, unreadable, empty, or readable by group or others (``chmod 600`` it); the
        message names the file, never its content.
    """
    import os
    import stat

    try:
        st = os.stat(path)
    except OSError as exc:
        raise InputFileError(f"{path}: cannot read ({exc.strerror})") from None
    if st.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise InputFileError(f"{path}: readable by group or others "
                             f"(mode {stat.S_IMODE(st.st_mode):03o}); chmod 600 it")
    try:
        with open(path, encoding="utf-8") as f:
            first = f.readline()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputFileError(f"{path}: cannot read ({getattr(exc, 'strerror', None) or 'not text'})") from None
    password = first.rstrip("\r\n")
    if not password:
        raise InputFileError(f"{path}: the first line is empty")
    return password
