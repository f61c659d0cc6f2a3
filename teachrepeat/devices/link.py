"""Firmware link codec, protocol 3: NMEA-style proprietary sentences with a CRC-16 (docs/design.md §4.2).

Every sentence is ``$NAME,field,field,...*HHHH\\r\\n``. ``HHHH`` is the
CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, xorout 0) of the
bytes between ``$`` and ``*``, as four upper-case hex digits (``"123456789"``
gives ``29B1``). Protocol 1 carried the NMEA XOR there, which misses same-bit
double errors (a stop can turn into a drive command); the GNSS side stays plain
NMEA (its XOR is :func:`teachrepeat.devices.nmea.checksum`).

Number grammar, the same in ``firmware/teachrepeat_nav/link_codec.h``; nothing
else is a number (no ``+5``, ``5.``, ``.5``, leading zeros, exponents, spaces,
``nan``):

* integer: ``-?(0|[1-9][0-9]*)`` within int32; an unsigned field (the
  ``ms`` clocks and ``relay_switches``) ``(0|[1-9][0-9]*)`` within uint32;
* fixed point with N decimals: ``-?(0|[1-9][0-9]*)(\\.[0-9]{1,N})?`` with
  ``round(value * 10**N)`` within int32. At most the field's own N decimals, so
  both sides decode exactly (no rounding rule to agree on). ``-0`` and
  ``-0.00`` read as 0; the encoder writes exactly N decimals and never ``-0.00``.

The protocol is this one table, :data:`MESSAGES`; the firmware's
``firmware/teachrepeat_nav/link_table.h`` mirrors it field for field and the
shared vectors in ``firmware/protocol/vectors.txt`` are produced and parsed
identically by both sides. Never reuse a retired name: add a new one and bump
:data:`PROTOCOL_VERSION`.

Faults: telemetry ``faults`` holds the causes present now, ``latched_faults``
everything seen since the last accepted re-arm (:data:`Rearm`, ``PTRRA``), so a
press of the e-stop shorter than the telemetry period still reaches the host.
While any of :data:`BLOCKING_FAULTS` is latched the firmware refuses
``enable=1`` (``PTRAK`` code :data:`REFUSED_LATCHED`). A freshly powered
firmware has nothing latched. Refusals are never clamps: an out-of-range
command is refused (:data:`REFUSED_OUT_OF_RANGE`), drops the firmware to its
safe state and latches :data:`FAULT_COMMAND`.

Units are in the field names.  Articulation is positive to the LEFT
(counter-clockwise seen from above, the ENU yaw sense) everywhere in this
project; the pot conversion carries the sign (docs/design.md §5.1, paper §2.3).
"""

from __future__ import annotations

import binascii
import re
from collections import namedtuple
from dataclasses import dataclass

from teachrepeat.errors import TeachRepeatError

#: Bumped on any change to :data:`MESSAGES`; the host refuses a mismatch.
#: 3: PTRTL gained ``relay_switches`` (issue 13).
PROTOCOL_VERSION = 3


@dataclass(frozen=True)
class Field:
    """One field of a sentence: its name (with unit) and how it is written."""

    name: str
    decimals: int = -1  # -1: integer; >= 0: fixed-point with this many decimals
    unsigned: bool = False  # carried as uint32 (the millis() clocks, the relay-switch counter); else int32


def _i(name: str) -> Field:
    return Field(name, -1)


def _u(name: str) -> Field:
    return Field(name, -1, True)


def _f(name: str, decimals: int) -> Field:
    return Field(name, decimals)


#: Firmware state codes carried in telemetry ``state``.
STATE_UNCONFIGURED = 0  # booted, waiting for PTRCF
STATE_SAFE = 1  # relays off, swashplate neutral; needs a fresh enable
STATE_ACTIVE = 2  # following commands

#: Fault bits carried in telemetry ``faults`` (present now) and ``latched_faults`` (seen since the last re-arm).
FAULT_TIMEOUT = 1  # no valid command within command_timeout_ms
FAULT_ESTOP = 2  # e-stop input low (the firmware samples it every 1 ms)
FAULT_WATCHDOG = 4  # the last reset was the hardware watchdog
FAULT_CONFIG = 8  # configuration missing or out of range
FAULT_POT = 16  # pot outside its calibrated range (wire off?) or moving faster than the valves can
FAULT_ENCODER = 32  # an encoder jumped more counts per loop than the wheels can
FAULT_COMMAND = 64  # an out-of-range PTRCM was refused
#: Latched, these refuse ``enable=1`` until an accepted PTRRA (timeout and config only inform).
BLOCKING_FAULTS = FAULT_ESTOP | FAULT_WATCHDOG | FAULT_POT | FAULT_ENCODER | FAULT_COMMAND

#: PTRAK ``code``: 0 accepted, otherwise why the firmware refused the sentence.
ACCEPTED = 0
REFUSED_OUT_OF_RANGE = 1  # a PTRCM field outside the configured limits (also safe state + FAULT_COMMAND)
REFUSED_NOT_CONFIGURED = 2  # PTRCM / PTRRA before a valid PTRCF
REFUSED_LATCHED = 3  # enable=1 while a blocking fault is latched: re-arm (PTRRA) first
REFUSED_BAD_CONFIG = 4  # PTRCF outside the firmware's compiled bounds
REFUSED_CAUSE_PRESENT = 5  # PTRRA while a fault's cause is still there (e-stop held, pot off range)


def refusal(code: int) -> str:
    """Why the firmware refused a sentence (PTRAK ``code``), in words."""
    return {REFUSED_OUT_OF_RANGE: "a value out of range", REFUSED_NOT_CONFIGURED: "not configured",
            REFUSED_LATCHED: "a fault is latched", REFUSED_BAD_CONFIG: "outside the firmware's compiled bounds",
            REFUSED_CAUSE_PRESENT: "the fault's cause is still there"}.get(code, f"code {code}")


def fault_names(bits: int) -> str:
    """The firmware's fault bits as words: "e-stop, pot"."""
    names = [(FAULT_ESTOP, "e-stop"), (FAULT_POT, "pot"), (FAULT_ENCODER, "encoder"),
             (FAULT_COMMAND, "refused command"), (FAULT_WATCHDOG, "watchdog reset"),
             (FAULT_TIMEOUT, "command timeout"), (FAULT_CONFIG, "configuration")]
    return ", ".join(n for b, n in names if bits & b) or "no fault bit"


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
    # host -> firmware, at the start of a pass: re-arm (clears the latched faults)
    "PTRRA": (_i("seq"),),
    # firmware -> host, one per PTRCF / PTRCM / PTRRA: accepted 1 (code 0) or 0 (code REFUSED_*)
    "PTRAK": (_i("seq"), _i("accepted"), _i("code")),
    # firmware -> host, at 20-50 Hz
    "PTRTL": (
        _u("ms"),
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
        _i("latched_faults"),
        _i("bad_sentences"),
        _i("last_seq"),
        # every change of relay state since boot, wrapping at 2^32: the valves' switching
        _u("relay_switches"),
    ),
    # firmware -> host, per IMU fitted, at its own rate
    "PTRIM": (
        _u("ms"),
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
Rearm = Messages["PTRRA"]
Ack = Messages["PTRAK"]
Telemetry = Messages["PTRTL"]
Imu = Messages["PTRIM"]

MAX_SENTENCE_BYTES = 160

INT32_MIN, INT32_MAX, UINT32_MAX = -(2**31), 2**31 - 1, 2**32 - 1

# The grammar above; the digit-count limits come after the match.
_INT = re.compile(rb"-?(0|[1-9][0-9]*)\Z")
_UINT = re.compile(rb"(0|[1-9][0-9]*)\Z")
_FIXED = re.compile(rb"-?(0|[1-9][0-9]*)(\.[0-9]+)?\Z")
_HEX4 = re.compile(rb"[0-9A-F]{4}\Z")

#: Why a sentence was rejected; the same numbers as ``DecodeError`` in link_codec.h.
DEC_TOO_LONG, DEC_FRAMING, DEC_CHECKSUM_FIELD, DEC_CHECKSUM, DEC_NON_ASCII, DEC_UNKNOWN, DEC_FIELD_COUNT, \
    DEC_NUMBER = range(1, 9)


class LinkDecodeError(TeachRepeatError):
    """A sentence that fails framing, CRC or parse; counted, never fatal.

    ``code`` is one of the ``DEC_*`` constants (the firmware's decoder gives the same).
    """

    def __init__(self, message: str, code: int = 0) -> None:
        super().__init__(message)
        self.code = code


def crc16(body: bytes) -> int:
    """CRC-16/CCITT-FALSE of the bytes between ``$`` and ``*``: poly 0x1021, init 0xFFFF, no reflection."""
    # binascii's CRC-CCITT is this CRC (MSB first, poly 0x1021) with the initial value given;
    # in C it is ~50x the bit loop, which took 13 % of a simulated pass (two sentences per
    # 20 ms). tests/unit/test_pot_and_link.py checks it against the bit-by-bit definition.
    return binascii.crc_hqx(body, 0xFFFF)


def _scaled_limits(field: Field) -> tuple[int, int]:
    return (0, UINT32_MAX) if field.unsigned else (INT32_MIN, INT32_MAX)


def _format(field: Field, value: float | int) -> str:
    lo, hi = _scaled_limits(field)
    if field.decimals < 0:
        if int(value) != value:
            raise ValueError(f"{field.name}: {value!r} is not a whole number")
        if not lo <= int(value) <= hi:
            raise ValueError(f"{field.name}: {value!r} does not fit the link's {'uint32' if field.unsigned else 'int32'}")
        return str(int(value))
    if value != value or value in (float("inf"), float("-inf")):
        raise ValueError(f"{field.name}: {value!r} cannot be sent")
    text = f"{float(value):.{field.decimals}f}"
    # "-0.00" and "0.00" mean the same; write one of them so both codecs agree.
    if text.startswith("-") and float(text) == 0.0:
        text = text[1:]
    # Well inside the range the exact scaled check cannot fail (a value is 2^31 / 10^decimals at most):
    # it is made near the limits (and for unsigned fields) only, where the text's rounding matters.
    if (field.unsigned or not -_SAFE_ABS[field.decimals] < value < _SAFE_ABS[field.decimals]) and \
            not lo <= _scaled(text.encode("ascii"), field.decimals) <= hi:
        raise ValueError(f"{field.name}: {value!r} does not fit the link's scaled int32")
    return text


#: |value| below which a fixed-point field of these decimals fits int32 (and uint32) whatever its rounding.
_SAFE_ABS = {d: 0.5 * INT32_MAX / 10 ** d for d in range(10)}


def _scaled(text: bytes, decimals: int) -> int:
    """``round(value * 10**decimals)`` of a text that matched the grammar, exactly."""
    neg = text.startswith(b"-")
    whole, _, frac = text.lstrip(b"-").partition(b".")
    mag = int(whole) * 10**decimals + (int(frac.ljust(decimals, b"0")) if frac else 0)
    return -mag if neg else mag


def _parse(field: Field, text: bytes) -> int | float | None:
    """The field's value, or None when the text is not a number of this field's grammar and range."""
    lo, hi = _scaled_limits(field)
    if field.decimals < 0:
        if not (_UINT if field.unsigned else _INT).match(text) or len(text.lstrip(b"-")) > 10:
            return None
        v = int(text)
        return v if lo <= v <= hi else None
    m = _FIXED.match(text)
    if not m:
        return None
    whole, frac = m.group(1, 2)
    if len(whole) > 10 or (frac and len(frac) - 1 > field.decimals):
        return None
    # _scaled(text, decimals), the groups already split: the digits with the fraction padded to ``decimals``.
    mag = int(whole + frac[1:].ljust(field.decimals, b"0") if frac else whole + _ZEROS[field.decimals])
    scaled = -mag if text[:1] == b"-" else mag
    if not lo <= scaled <= hi:
        return None
    return scaled / _POW10[field.decimals]  # correctly rounded: the same double as float(text)


_ZEROS = {d: b"0" * d for d in range(10)}
_POW10 = {d: 10 ** d for d in range(10)}


def encode(message: tuple) -> bytes:
    """Encode one message namedtuple to its sentence bytes, CRLF included.

    Raises ValueError for a value the grammar cannot carry (NaN, beyond int32).
    """
    name = type(message).__name__
    fmt, usual = _ENCODE_PLAN[name]
    # The usual sentence (every value finite and well inside its range, the integers ints) in one
    # %-format: "%d" is str() of an int and "%.Nf" is format(float(v), ".Nf"), the texts below.
    if usual(*message):
        text = fmt % message
        if "-0.0" in text:  # a field written "-0.00" is written "0.00" (see _format)
            text = _NEGATIVE_ZERO_FIELD.sub(r",\1", text)
        body = text.encode("ascii")
        return b"$" + body + b"*%04X\r\n" % crc16(body)
    return _encode_fields(name, message)


def _encode_fields(name: str, message: tuple) -> bytes:
    """:func:`encode` field by field: what a value near a limit, a non-int integer or a bad value needs."""
    fields = MESSAGES[name]
    texts = [name]
    for f, v in zip(fields, message):
        d = f.decimals
        # The usual value (finite, well inside the range) written at once; the rest by _format, which
        # writes the same text or raises the error.
        if d >= 0 and not f.unsigned and -_SAFE_ABS[d] < v < _SAFE_ABS[d]:
            text = format(float(v), _SPEC[d])
            texts.append(text[1:] if text == _NEG_ZERO[d] else text)
        elif d < 0 and type(v) is int and (0 if f.unsigned else INT32_MIN) <= v <= (UINT32_MAX if f.unsigned else INT32_MAX):
            texts.append(str(v))
        else:
            texts.append(_format(f, v))
    body = ",".join(texts).encode("ascii")
    return b"$" + body + b"*%04X\r\n" % crc16(body)


_SPEC = {d: f".{d}f" for d in range(10)}
_NEG_ZERO = {d: format(-0.0, f".{d}f") for d in range(10)}  # "-0.00": written "0.00" (see _format)
#: A fixed-point field whose text is a negative zero ("-0.00": every fixed field has decimals), in a body.
_NEGATIVE_ZERO_FIELD = re.compile(r",-(0\.0+)(?=,|\Z)")


def _encode_plan(fields: tuple[Field, ...], name: str) -> tuple[str, tuple, tuple, tuple]:
    """(%-format of the body, lows, highs, is-integer) of a message, for :func:`encode`'s one-format path.

    Integers pass with ``lo <= v <= hi`` (int32, or uint32 for unsigned), fixed-point values with
    ``lo < v < hi`` (:data:`_SAFE_ABS`); an unsigned fixed-point field never passes (``lo == hi``):
    :func:`_format` checks its scaled value.
    """
    fmt = ",".join([name.replace("%", "%%")] + ["%d" if f.decimals < 0 else f"%.{f.decimals}f" for f in fields])
    lows = tuple((0 if f.unsigned else INT32_MIN) if f.decimals < 0 else
                 (0.0 if f.unsigned else -_SAFE_ABS[f.decimals]) for f in fields)
    highs = tuple((UINT32_MAX if f.unsigned else INT32_MAX) if f.decimals < 0 else
                  (0.0 if f.unsigned else _SAFE_ABS[f.decimals]) for f in fields)
    return fmt, lows, highs, tuple(f.decimals < 0 for f in fields)


def _usual_check(lows: tuple, highs: tuple, whole: tuple):
    """:func:`_encode_plan`'s test of the one-format path as one function of the fields: the same
    comparisons, field after field, with the limits as constants (a loop over zipped tuples cost
    more than the format; tests/unit/test_fast_paths.py holds it to the loop)."""
    args = [f"v{i}" for i in range(len(lows))]
    terms = [f"type({a}) is int and {lo!r} <= {a} <= {hi!r}" if is_int else f"{lo!r} < {a} < {hi!r}"
             for a, lo, hi, is_int in zip(args, lows, highs, whole)]
    code = f"def usual({', '.join(args)}):\n    return {' and '.join(terms) or 'True'}\n"
    namespace: dict = {}
    exec(compile(code, "<link._usual_check>", "exec"), namespace)  # noqa: S102 (made from the tables above)
    return namespace["usual"]


_ENCODE_PLAN = {name: (plan[0], _usual_check(*plan[1:]))
                for name, plan in ((name, _encode_plan(fields, name)) for name, fields in MESSAGES.items())}


def _field_pattern(f: Field) -> bytes:
    """The grammar :func:`_parse` accepts for a field, as a regular expression (digits before the point <= 10)."""
    digits = rb"(?:0|[1-9][0-9]{0,9})"
    if f.decimals < 0:
        return digits if f.unsigned else rb"-?" + digits
    frac = rb"(?:\.[0-9]{1,%d})?" % f.decimals if f.decimals > 0 else b""
    return rb"-?" + digits + frac


#: Each message's fields as one expression (their texts as groups): a sentence that matches needs only
#: the range checks; one that does not goes field by field through _parse for its error.
_SENTENCE = {name: re.compile(rb",".join(b"(" + _field_pattern(f) + b")" for f in fields) + rb"\Z")
             for name, fields in MESSAGES.items()}


def _fast_field_pattern(f: Field) -> bytes:
    """The part of :func:`_field_pattern`'s grammar whose every value is inside the field's range.

    At most 9 digits before the point (a whole number below 10^9 < 2^31; a fixed-point value
    below 10^(9 - d) < :data:`_SAFE_ABS`), and no fixed-point negative zero (read as 0.0).
    """
    digits = rb"(?:0|[1-9][0-9]{0,%d})" % (8 if f.decimals < 0 else 8 - f.decimals)
    if f.decimals < 0:
        return digits if f.unsigned else rb"-?" + digits
    frac = rb"(?:\.[0-9]{1,%d})?" % f.decimals if f.decimals > 0 else b""
    return rb"(?!-0(?:\.0*)?(?:,|\Z))-?" + digits + frac


def _fast_maker(name: str, fields: tuple):
    """The message of a narrow match's groups: ``Messages[name](int(g[0]), float(g[1]), ...)``, each
    text's converter written out (int, or float: the correctly rounded double, as ``scaled / 10^d``),
    which costs half the loop over converters and texts it replaces."""
    args = ", ".join(f"{'int' if f.decimals < 0 else 'float'}(g[{i}])" for i, f in enumerate(fields))
    namespace = {"message": Messages[name]}
    exec(compile(f"def make(g):\n    return message({args})\n", "<link._fast_maker>", "exec"),  # noqa: S102
         namespace)
    return namespace["make"]


#: Per message, by its name's bytes: its fields' texts in that narrower grammar, and the message
#: of a match's groups (:func:`_fast_maker`). A match needs no range check at all; anything else
#: goes through :func:`_values`, then :func:`_parse`, which give the same values or the error.
_FAST = {name.encode("ascii"): (re.compile(rb",".join(b"(" + _fast_field_pattern(f) + b")" for f in fields) + rb"\Z"),
                                _fast_maker(name, fields))
         for name, fields in MESSAGES.items() if not any(f.unsigned and f.decimals >= 0 for f in fields)}


def _values(name: str, fields: tuple, body: bytes, start: int) -> list | None:
    """The values of a sentence whose fields begin at ``body[start:]``, as :func:`_parse` gives them; None:
    some field needs :func:`_parse` itself (no match, or near a limit)."""
    m = _SENTENCE[name].match(body, start)
    if m is None:
        return None
    values = []
    for f, text in zip(fields, m.groups()):
        if f.decimals < 0:
            v = int(text)
            lo, hi = _scaled_limits(f)
            if not lo <= v <= hi:
                return None
        else:
            v = float(text) or 0.0  # the correctly rounded double of the text, as scaled / 10^d; "-0" is 0.0
            if f.unsigned or not -_SAFE_ABS[f.decimals] < v < _SAFE_ABS[f.decimals]:
                return None
        values.append(v)
    return values


def decode(line: bytes) -> tuple:
    """Decode one sentence (with or without CRLF) to its message namedtuple.

    The checks run in the firmware decoder's order, so both give the same ``code``.

    Raises
    ------
    LinkDecodeError
        on bad framing, CRC, unknown name, field count or number.
    """
    line = line.strip()
    if len(line) > MAX_SENTENCE_BYTES:
        raise LinkDecodeError("sentence too long", DEC_TOO_LONG)
    if len(line) < 6 or not line.startswith(b"$") or line[-5:-4] != b"*":
        raise LinkDecodeError("bad framing", DEC_FRAMING)
    body, crc_text = line[1:-5], line[-4:]
    if not _HEX4.match(crc_text):
        raise LinkDecodeError("bad CRC field", DEC_CHECKSUM_FIELD)
    if crc16(body) != int(crc_text, 16):
        raise LinkDecodeError("CRC mismatch", DEC_CHECKSUM)
    if not body.isascii():
        raise LinkDecodeError("non-ASCII bytes", DEC_NON_ASCII)
    # The usual sentence: a known name whose fields match the narrow grammar, which has the name's
    # number of fields and needs no range check, so every later check would pass.
    comma = body.find(b",")
    fast = _FAST.get(body[:comma]) if comma > 0 else None
    if fast is not None:
        m = fast[0].match(body, comma + 1)
        if m is not None:
            return fast[1](m.groups())
    parts = body.split(b",")
    name, raw = parts[0].decode("ascii"), parts[1:]
    fields = MESSAGES.get(name)
    if fields is None:
        raise LinkDecodeError(f"unknown sentence {name!r}", DEC_UNKNOWN)
    if len(raw) != len(fields):
        raise LinkDecodeError(f"{name}: {len(raw)} fields, expected {len(fields)}", DEC_FIELD_COUNT)
    values = _values(name, fields, body, len(parts[0]) + 1)
    if values is None:
        values = []
        for f, text in zip(fields, raw):
            v = _parse(f, text)
            if v is None:
                raise LinkDecodeError(f"{name}: bad {f.name} {text!r}", DEC_NUMBER)
            values.append(v)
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
        """The complete lines (each with its ``\\n``) of what was held plus ``data``, in order."""
        buf = self._buf
        if buf:
            buf.extend(data)
            data = bytes(buf)
            buf.clear()
        elif not data:
            return []  # most reads of a 50 Hz loop find nothing new on one of its ports
        elif type(data) is not bytes:
            data = bytes(data)  # lines are bytes whatever came in (a bytearray, a memoryview)
        # One split of everything up to the last newline, not a find and a delete per line: the
        # same lines (tests/unit/test_fast_paths.py holds it to that loop on random chunkings).
        end = data.rfind(b"\n") + 1
        if end < len(data):
            buf.extend(data[end:])
            if len(buf) > self._max:
                buf.clear()
                self.overflows += 1
        if not end:
            return []
        lines = data[:end].split(b"\n")
        lines.pop()  # the empty text after the last newline
        return [line + b"\n" for line in lines]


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
            if not line.strip():  # the bare CRLF a firmware sends as it boots is no sentence, good or bad
                continue
            try:
                out.append(decode(line))
            except LinkDecodeError:
                self.bad_sentences += 1
        return out
