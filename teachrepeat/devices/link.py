"""Firmware link codec: NMEA-style proprietary sentences (DESIGN §4).

Every sentence is ``$NAME,field,field,...*CS\\r\\n`` with the standard NMEA XOR
checksum over the characters between ``$`` and ``*``, so a serial monitor shows
it as text and it frames exactly as GNSS data does.

The protocol is this one table, :data:`MESSAGES`; the firmware's
``firmware/teachrepeat_nav/link_table.h`` mirrors it field for field and the
shared vectors in ``firmware/protocol/vectors.txt`` are produced and parsed
identically by both sides. Never reuse a retired name: add a new one and bump
:data:`PROTOCOL_VERSION`.

Units are in the field names.  Articulation is positive to the LEFT
(counter-clockwise seen from above, the ENU yaw sense) everywhere in this
project; the pot conversion carries the sign (DESIGN §5, paper §2.3).
"""

from __future__ import annotations

import re
from collections import namedtuple
from dataclasses import dataclass

from teachrepeat.errors import TeachRepeatError

#: Bumped on any change to :data:`MESSAGES`; the host refuses a mismatch.
PROTOCOL_VERSION = 1


@dataclass(frozen=True)
class Field:
    """One field of a sentence: its name (with unit) and how it is written."""

    name: str
    decimals: int = -1  # -1: integer; >= 0: fixed-point with this many decimals


def _i(name: str) -> Field:
    return Field(name, -1)


def _f(name: str, decimals: int) -> Field:
    return Field(name, decimals)


#: Firmware state codes carried in telemetry ``state``.
STATE_UNCONFIGURED = 0  # booted, waiting for PTRCF
STATE_SAFE = 1  # relays off, swashplate neutral; needs a fresh enable
STATE_ACTIVE = 2  # following commands

#: Fault bits carried in telemetry ``faults``.
FAULT_TIMEOUT = 1  # no valid command within command_timeout_ms
FAULT_ESTOP = 2  # e-stop input low
FAULT_WATCHDOG = 4  # the last reset was the hardware watchdog
FAULT_CONFIG = 8  # configuration missing or out of range
FAULT_POT = 16  # pot reading outside the plausible band (wire off?)

#: name -> fields, in wire order. Direction in the comment.
MESSAGES: dict[str, tuple[Field, ...]] = {
    # firmware -> host, once at boot
    "PTRBT": (_i("fw_major"), _i("fw_minor"), _i("fw_patch"), _i("protocol_version"), _i("reset_cause")),
    # host -> firmware, at start-up: the calibration and limits from the profile
    "PTRCF": (
        _i("seq"),
        _f("pot_centre_count", 1),
        _f("pot_left_slope_deg_per_count", 7),
        _f("pot_right_slope_deg_per_count", 7),
        _f("threshold_deg", 2),
        _i("min_switch_interval_ms"),
        _i("command_timeout_ms"),
        _f("max_articulation_deg", 1),
        _f("swash_min_pct", 1),
        _f("swash_neutral_pct", 1),
        _f("swash_max_pct", 1),
        _f("throttle_min_pct", 1),
        _f("throttle_max_pct", 1),
    ),
    # host -> firmware, at the loop rate
    "PTRCM": (
        _i("seq"),
        _f("target_articulation_deg", 2),
        _f("swash_pct", 1),
        _f("throttle_pct", 1),
        _i("enable"),
    ),
    # firmware -> host, one per PTRCM / PTRCF: accepted 1, refused 0
    "PTRAK": (_i("seq"), _i("accepted")),
    # firmware -> host, at 20-50 Hz
    "PTRTL": (
        _i("ms"),
        _i("enc_left_count"),
        _i("enc_right_count"),
        _f("pot_adc_count", 1),
        _f("articulation_deg", 2),
        _i("relay_left"),
        _i("relay_right"),
        _i("swash_us"),
        _i("throttle_us"),
        _i("state"),
        _i("faults"),
        _i("bad_sentences"),
        _i("last_seq"),
    ),
    # firmware -> host, per IMU fitted, at its own rate
    "PTRIM": (
        _i("ms"),
        _i("imu_id"),
        _f("heading_deg", 2),
        _f("yaw_rate_dps", 3),
        _f("accel_x_mps2", 3),
        _f("accel_y_mps2", 3),
        _f("accel_z_mps2", 3),
        _f("gyro_x_dps", 3),
        _f("gyro_y_dps", 3),
        _f("gyro_z_dps", 3),
        _f("mag_x_gauss", 4),
        _f("mag_y_gauss", 4),
        _f("mag_z_gauss", 4),
    ),
}

#: One namedtuple type per message, named after it (``Messages["PTRCM"]``).
Messages = {
    name: namedtuple(name, [f.name for f in fields]) for name, fields in MESSAGES.items()
}
Boot = Messages["PTRBT"]
Config = Messages["PTRCF"]
Command = Messages["PTRCM"]
Ack = Messages["PTRAK"]
Telemetry = Messages["PTRTL"]
Imu = Messages["PTRIM"]

MAX_SENTENCE_BYTES = 160

# Only the canonical forms the firmware writes and accepts: no "+5", " 5", "1e3",
# "nan" or "inf" (a NaN target would be unsafe), no digit separators.
_INT = re.compile(r"-?[0-9]+\Z")
_FIXED = re.compile(r"-?[0-9]+(\.[0-9]+)?\Z")
_HEX2 = re.compile(r"[0-9A-Fa-f]{2}\Z")


class LinkDecodeError(TeachRepeatError):
    """A sentence that fails framing, checksum or parse; counted, never fatal."""


def checksum(body: bytes) -> int:
    """NMEA XOR checksum of the bytes between ``$`` and ``*``."""
    cs = 0
    for b in body:
        cs ^= b
    return cs


def _format(field: Field, value: float | int) -> str:
    if field.decimals < 0:
        if int(value) != value:
            raise ValueError(f"{field.name}: {value!r} is not a whole number")
        return str(int(value))
    if value != value or value in (float("inf"), float("-inf")):
        raise ValueError(f"{field.name}: {value!r} cannot be sent")
    text = f"{float(value):.{field.decimals}f}"
    # "-0.00" and "0.00" mean the same; write one of them so both codecs agree.
    if text.startswith("-") and float(text) == 0.0:
        text = text[1:]
    return text


def encode(message: tuple) -> bytes:
    """Encode one message namedtuple to its sentence bytes, CRLF included."""
    name = type(message).__name__
    fields = MESSAGES[name]
    body = ",".join([name] + [_format(f, v) for f, v in zip(fields, message)]).encode("ascii")
    return b"$" + body + b"*%02X\r\n" % checksum(body)


def decode(line: bytes) -> tuple:
    """Decode one sentence (with or without CRLF) to its message namedtuple.

    Raises
    ------
    LinkDecodeError
        on bad framing, checksum, unknown name, field count or number.
    """
    line = line.strip()
    if len(line) > MAX_SENTENCE_BYTES:
        raise LinkDecodeError("sentence too long")
    if not line.startswith(b"$") or len(line) < 4 or line[-3:-2] != b"*":
        raise LinkDecodeError("bad framing")
    body, cs_text = line[1:-3], line[-2:]
    if not _HEX2.match(cs_text.decode("ascii", "replace")):
        raise LinkDecodeError("bad checksum field")
    cs = int(cs_text, 16)
    if checksum(body) != cs:
        raise LinkDecodeError("checksum mismatch")
    try:
        parts = body.decode("ascii").split(",")
    except UnicodeDecodeError:
        raise LinkDecodeError("non-ASCII bytes") from None
    name, raw = parts[0], parts[1:]
    fields = MESSAGES.get(name)
    if fields is None:
        raise LinkDecodeError(f"unknown sentence {name!r}")
    if len(raw) != len(fields):
        raise LinkDecodeError(f"{name}: {len(raw)} fields, expected {len(fields)}")
    values = []
    for f, text in zip(fields, raw):
        if not (_INT if f.decimals < 0 else _FIXED).match(text):
            raise LinkDecodeError(f"{name}: bad {f.name} {text!r}")
        values.append(int(text) if f.decimals < 0 else float(text))
    return Messages[name](*values)


class LineFramer:
    """Splits a byte stream into lines; keeps the partial tail for next time.

    A line longer than ``max_bytes`` without a newline is garbage (a baud-rate
    mismatch looks like that): it is dropped and counted.
    """

    def __init__(self, max_bytes: int = 512) -> None:
        self._buf = bytearray()
        self._max = max_bytes
        self.overflows = 0

    def feed(self, data: bytes) -> list[bytes]:
        self._buf.extend(data)
        lines = []
        while True:
            i = self._buf.find(b"\n")
            if i < 0:
                break
            lines.append(bytes(self._buf[: i + 1]))
            del self._buf[: i + 1]
        if len(self._buf) > self._max:
            self._buf.clear()
            self.overflows += 1
        return lines


class LinkReader:
    """Bytes from the controller in, decoded messages out; bad sentences counted, never fatal.

    The one place that turns the link's byte stream into messages: the loop and
    calibration both read through it and dispatch with ``isinstance`` on the
    message types above.
    """

    def __init__(self) -> None:
        self.framer = LineFramer()
        self.bad_sentences = 0

    def feed(self, data: bytes) -> list[tuple]:
        out = []
        for line in self.framer.feed(data):
            try:
                out.append(decode(line))
            except LinkDecodeError:
                self.bad_sentences += 1
        return out
