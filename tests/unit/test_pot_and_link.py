"""The articulation pot conversion (paper §2.3) and the firmware link codec (DESIGN §4).

Pot: articulation_deg = -(adc - centre) * slope, the LEFT slope below centre
(the reading falls when the rover turns left), articulation positive LEFT.
"""

import random
import zlib

import pytest

from teachrepeat.devices import link
from teachrepeat.devices.link import MESSAGES, LineFramer, LinkDecodeError, Messages, checksum, decode, encode
from teachrepeat.errors import TeachRepeatError
from teachrepeat.sim.firmware import pot_to_articulation_deg

CENTRE, LEFT, RIGHT = 493.0, 0.190225, 0.1932075  # paper §2.3


# --------------------------------------------------------------------------- pot


def test_pot_paper_values():
    # adc 513, 20 counts above centre: turning RIGHT, right slope: -(20) * 0.1932075 = -3.86415 deg
    assert pot_to_articulation_deg(513, CENTRE, LEFT, RIGHT) == pytest.approx(-3.86415, abs=1e-9)
    # adc 473, 20 counts below centre: turning LEFT, left slope: -(-20) * 0.190225 = +3.8045 deg
    assert pot_to_articulation_deg(473, CENTRE, LEFT, RIGHT) == pytest.approx(3.8045, abs=1e-9)
    assert pot_to_articulation_deg(493, CENTRE, LEFT, RIGHT) == 0.0


def test_pot_full_lock():
    # 45 deg left needs 45 / 0.190225 = 236.56 counts below centre: adc 256.44
    assert pot_to_articulation_deg(CENTRE - 45.0 / LEFT, CENTRE, LEFT, RIGHT) == pytest.approx(45.0, abs=1e-9)
    # 45 deg right needs 45 / 0.1932075 = 232.91 counts above centre: adc 725.91
    assert pot_to_articulation_deg(CENTRE + 45.0 / RIGHT, CENTRE, LEFT, RIGHT) == pytest.approx(-45.0, abs=1e-9)


def test_pot_averaged_reading_uses_the_side_slope():
    # a fractional (averaged) reading half a count either side of centre
    assert pot_to_articulation_deg(492.5, CENTRE, LEFT, RIGHT) == pytest.approx(0.5 * LEFT, abs=1e-12)
    assert pot_to_articulation_deg(493.5, CENTRE, LEFT, RIGHT) == pytest.approx(-0.5 * RIGHT, abs=1e-12)


def test_pot_monotonic_decreasing():
    values = [pot_to_articulation_deg(a, CENTRE, LEFT, RIGHT) for a in range(0, 1024, 8)]
    assert all(b < a for a, b in zip(values, values[1:]))


# --------------------------------------------------------------------------- checksum


def test_checksum_hand_computed():
    # "PTRAK,1,1": P 0x50 ^ T 0x54 = 0x04; ^ R 0x52 = 0x56; ^ A 0x41 = 0x17; ^ K 0x4B = 0x5C;
    # ^ ',' 0x2C = 0x70; ^ '1' 0x31 = 0x41; ^ ',' 0x2C = 0x6D; ^ '1' 0x31 = 0x5C
    assert checksum(b"PTRAK,1,1") == 0x5C
    assert encode(link.Ack(1, 1)) == b"$PTRAK,1,1*5C\r\n"
    # "PTRAK,2,0": '2' 0x32 and '0' 0x30 in place of the ones: 0x70 ^ 0x32 = 0x42; ^ 0x2C = 0x6E; ^ 0x30 = 0x5E
    assert encode(link.Ack(2, 0)) == b"$PTRAK,2,0*5E\r\n"
    assert checksum(b"") == 0


def test_decode_hand_made_sentence():
    msg = decode(b"$PTRAK,1,1*5C\r\n")
    assert type(msg).__name__ == "PTRAK"
    assert (msg.seq, msg.accepted) == (1, 1)
    # lower-case hex and no CRLF are fine too
    assert decode(b"$PTRAK,1,1*5c") == msg


# --------------------------------------------------------------------------- round trip


def _sample(name: str, rng: random.Random) -> tuple:
    values = []
    for f in MESSAGES[name]:
        if f.decimals < 0:
            values.append(rng.randint(-100000, 100000))
        else:
            values.append(round(rng.uniform(-500.0, 500.0), f.decimals))
    return Messages[name](*values)


@pytest.mark.parametrize("name", sorted(MESSAGES))
def test_round_trip_every_message(name):
    rng = random.Random(zlib.crc32(name.encode()))  # stable across runs
    for _ in range(20):
        msg = _sample(name, rng)
        line = encode(msg)
        assert line.startswith(b"$" + name.encode() + b",") and line.endswith(b"\r\n")
        assert len(line) <= link.MAX_SENTENCE_BYTES
        back = decode(line)
        assert type(back).__name__ == name
        assert len(back) == len(MESSAGES[name])
        for f, a, b in zip(MESSAGES[name], msg, back):
            if f.decimals < 0:
                assert isinstance(b, int) and b == a, f.name
            else:
                assert b == pytest.approx(a, abs=0.5 * 10 ** -f.decimals), f.name
        # and encoding what was decoded gives the same bytes (both ends agree)
        assert encode(back) == line


def test_round_trip_command_values():
    cm = link.Command(42, -12.34, 87.5, 80.0, 1)
    assert encode(cm).startswith(b"$PTRCM,42,-12.34,87.5,80.0,1*")
    assert decode(encode(cm)) == cm


def test_negative_zero_is_normalised():
    # -0.001 rounds to "-0.00" at two decimals; it must go on the wire as "0.00"
    line = encode(link.Command(7, -0.001, -0.04, 0.0, 1))
    assert b"-0.0" not in line
    assert line.startswith(b"$PTRCM,7,0.00,0.0,0.0,1*")
    assert encode(link.Command(7, -0.001, -0.04, 0.0, 1)) == encode(link.Command(7, 0.0, 0.0, 0.0, 1))
    # a real negative still carries its sign
    assert b",-0.01," in encode(link.Command(7, -0.006, 0.0, 0.0, 1))


def test_message_table_is_consistent():
    assert isinstance(link.PROTOCOL_VERSION, int) and link.PROTOCOL_VERSION >= 1
    for name, fields in MESSAGES.items():
        assert name.startswith("PTR") and len(name) == 5
        names = [f.name for f in fields]
        assert len(set(names)) == len(names), name
    assert link.Boot._fields[3] == "protocol_version"


# --------------------------------------------------------------------------- decode errors


def _with_cs(body: bytes) -> bytes:
    return b"$" + body + b"*%02X\r\n" % checksum(body)


@pytest.mark.parametrize("line", [
    b"$PTRAK,1,1*5D\r\n",  # checksum off by one
    b"$PTRAK,1,2*5C\r\n",  # field changed, checksum not
    b"$PTRAK,1,1*ZZ\r\n",  # not hex
    b"$PTRAK,1,1\r\n",  # no checksum at all
    b"PTRAK,1,1*5C\r\n",  # no '$'
    _with_cs(b"PTRXX,1,1"),  # unknown name
    _with_cs(b"GPGGA,1,1"),  # a GNSS sentence is not ours
    _with_cs(b"PTRAK,1"),  # too few fields
    _with_cs(b"PTRAK,1,1,1"),  # too many fields
    _with_cs(b"PTRAK,1,yes"),  # not a number
    _with_cs(b"PTRAK,1.5,1"),  # an integer field with decimals
    _with_cs(b"PTRCM,1,abc,50.0,0.0,1"),
    # numbers the firmware's fixed-point parser refuses must be refused here too (shared vectors)
    _with_cs(b"PTRCM,1,nan,50.0,0.0,1"),
    _with_cs(b"PTRCM,1,inf,50.0,0.0,1"),
    _with_cs(b"PTRCM,1,1e3,50.0,0.0,1"),
    _with_cs(b"PTRCM,1, 1.0,50.0,0.0,1"),
    _with_cs(b"PTRCM,1,,50.0,0.0,1"),  # empty field
    b"hello world\r\n",  # garbage
    b"\xff\xfe\x00\x01\r\n",
    b"",
    b"$",
    b"$*00",
    b"$" + b"A" * 400 + b"*00\r\n",  # longer than any sentence
])
def test_decode_rejects(line):
    with pytest.raises(LinkDecodeError):
        decode(line)


def test_decode_rejects_non_ascii_with_valid_checksum():
    with pytest.raises(LinkDecodeError):
        decode(_with_cs("PTRAK,1,\u00e9".encode("latin-1")))


def test_decode_error_is_a_teachrepeat_error():
    # counted and skipped by callers, but the CLI could show it as one line
    assert issubclass(LinkDecodeError, TeachRepeatError)


# --------------------------------------------------------------------------- framing


def test_framer_keeps_the_partial_tail():
    f = LineFramer()
    a, b = encode(link.Ack(1, 1)), encode(link.Ack(2, 0))
    stream = a + b
    cut = len(a) + 5
    assert f.feed(stream[:cut]) == [a]
    assert f.feed(stream[cut:]) == [b]
    assert f.feed(b"") == []
    assert f.overflows == 0


def test_framer_byte_at_a_time():
    f = LineFramer()
    msgs = [link.Ack(i, i % 2) for i in range(5)] + [link.Command(9, -3.25, 55.5, 80.0, 1)]
    stream = b"".join(encode(m) for m in msgs)
    lines = []
    for i in range(len(stream)):
        lines += f.feed(stream[i:i + 1])
    assert [decode(x) for x in lines] == msgs


def test_framer_drops_over_long_garbage_and_recovers():
    f = LineFramer(max_bytes=512)
    assert f.feed(b"\x55" * 600) == []  # a baud-rate mismatch: no newline ever
    assert f.overflows == 1
    good = encode(link.Ack(3, 1))
    lines = f.feed(b"junk\n" + good)
    assert lines[-1] == good and decode(lines[-1]) == link.Ack(3, 1)
    # the held-back buffer never grows without bound
    for _ in range(10):
        f.feed(b"x" * 300)
    assert f.overflows >= 2
    assert f.feed(b"\n" + good)[-1] == good


def test_framer_tail_below_limit_is_kept():
    f = LineFramer(max_bytes=512)
    part = b"$PTRAK," + b"1" * 100
    assert f.feed(part) == []
    assert f.overflows == 0
    assert f.feed(b"\r\n") == [part + b"\r\n"]
