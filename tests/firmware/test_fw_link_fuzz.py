"""The host decoder (teachrepeat/devices/link.py) and the firmware's decoder
(link_codec.h, built for the host as ``vectors_tool --decode``) agree on every
sentence: random valid ones, and the same ones mutated by bit flips, same-bit
double errors, truncation and numbers outside the grammar ("+5", "5.", ".5",
leading zeros, beyond int32). Same verdict, same reject code, same values.

The C++ decoder runs in one subprocess for the whole module; sentences go
through its pipe in batches (one hypothesis example = one batch).
"""

from __future__ import annotations

import random
import subprocess

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from teachrepeat.devices import link, nmea

from .conftest import FIRMWARE

TOOL = FIRMWARE / "build" / "host" / "vectors_tool"
NAMES = sorted(link.MESSAGES)
#: numbers outside the grammar, or at its edges (must be judged alike on both sides)
ODD_NUMBERS = [b"+5", b"5.", b".5", b"05", b"00", b"-0", b"-0.0", b"-", b"", b"1e3", b" 1", b"1 ", b"0x10",
               b"nan", b"inf", b"2147483647", b"2147483648", b"-2147483648", b"-2147483649",
               b"4294967295", b"4294967296", b"99999999999", b"99999999999999999999", b"21474836.47",
               b"21474836.48", b"-21474836.48", b"214.7483647", b"214.7483648", b"1.2.3", b"--1",
               b"1.", b"0.000", b"0.00000001", b"12,5"]


class CppDecoder:
    """``vectors_tool --decode`` over a pipe: hex lines in, ``OK NAME values`` / ``ERR code`` out."""

    def __init__(self) -> None:
        self.proc = subprocess.Popen([str(TOOL), "--decode"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     text=True, bufsize=1 << 16)

    def decode_many(self, lines: list[bytes], batch: int = 256) -> list[str]:
        # batches small enough that the replies fit the pipe while we still write
        out = []
        for k in range(0, len(lines), batch):
            chunk = [x for x in lines[k:k + batch] if x]
            self.proc.stdin.write("".join(x.hex() + "\n" for x in chunk) + "\n")
            self.proc.stdin.flush()
            out += [self.proc.stdout.readline().strip() for _ in chunk]
        got = iter(out)
        # an empty line cannot travel as hex (it ends a batch): the firmware sees it as framing
        return [next(got) if x else f"ERR {link.DEC_FRAMING}" for x in lines]

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=5)


@pytest.fixture(scope="module")
def cpp(firmware_built):
    d = CppDecoder()
    yield d
    d.close()


def py_verdict(line: bytes) -> str:
    try:
        msg = link.decode(line)
    except link.LinkDecodeError as e:
        return f"ERR {e.code}"
    name = type(msg).__name__
    return f"OK {name} " + ",".join(link._format(f, v) for f, v in zip(link.MESSAGES[name], msg))


def framed(body: bytes) -> bytes:
    return b"$" + body + b"*%04X\r\n" % link.crc16(body)


# --------------------------------------------------------------------------- strategies


@st.composite
def valid_sentence(draw) -> bytes:
    name = draw(st.sampled_from(NAMES))
    values = []
    for f in link.MESSAGES[name]:
        lo, hi = (0, link.UINT32_MAX) if f.unsigned else (link.INT32_MIN, link.INT32_MAX)
        scaled = draw(st.one_of(st.integers(-1000, 1000), st.integers(lo, hi), st.sampled_from([lo, hi]))
                      .filter(lambda v, lo=lo, hi=hi: lo <= v <= hi))
        values.append(scaled if f.decimals < 0 else scaled / 10 ** f.decimals)
    return link.encode(link.Messages[name](*values))


@st.composite
def mutated_sentence(draw) -> bytes:
    line = bytearray(draw(valid_sentence()))
    kind = draw(st.sampled_from(["flip", "double", "truncate", "number", "number_bad_crc", "bytes", "as_is"]))
    if kind == "flip":
        i = draw(st.integers(0, len(line) - 1))
        line[i] ^= 1 << draw(st.integers(0, 7))
    elif kind == "double":  # the same bit in two bytes: what the XOR of protocol 1 missed
        i, j = draw(st.lists(st.integers(0, len(line) - 3), min_size=2, max_size=2, unique=True))
        bit = 1 << draw(st.integers(0, 7))
        line[i] ^= bit
        line[j] ^= bit
    elif kind == "truncate":
        line = line[:draw(st.integers(0, len(line) - 1))]
    elif kind in ("number", "number_bad_crc"):  # one field replaced; CRC recomputed, so the grammar decides
        body = bytes(line[1:line.rindex(b"*")])
        parts = body.split(b",")
        k = draw(st.integers(1, len(parts) - 1)) if len(parts) > 1 else 0
        parts[k] = draw(st.one_of(st.sampled_from(ODD_NUMBERS),
                                  st.binary(max_size=12),
                                  st.text("0123456789.-+", max_size=14).map(str.encode)))
        line = bytearray(framed(b",".join(parts)))
        if kind == "number_bad_crc":
            line[-3] ^= 1
    elif kind == "bytes":
        line = bytearray(draw(st.binary(max_size=200)))
    return bytes(line)


FUZZ = settings(max_examples=250, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@FUZZ
@given(lines=st.lists(st.one_of(valid_sentence(), mutated_sentence()), min_size=1, max_size=40))
def test_both_decoders_give_the_same_verdict(cpp, lines):
    for line, c in zip(lines, cpp.decode_many(lines)):
        assert c == py_verdict(line), line


@FUZZ
@given(lines=st.lists(valid_sentence(), min_size=1, max_size=20))
def test_valid_sentences_round_trip_on_both_sides(cpp, lines):
    for line, c in zip(lines, cpp.decode_many(lines)):
        assert c.startswith("OK "), (line, c)
        assert link.encode(link.decode(line)) == line


def test_odd_numbers_are_refused_alike(cpp):
    lines = [framed(b"PTRCM,1," + n + b",50.0,0.0,0") for n in ODD_NUMBERS]
    lines += [framed(b"PTRAK," + n + b",1,0") for n in ODD_NUMBERS]
    verdicts = cpp.decode_many(lines)
    assert verdicts == [py_verdict(x) for x in lines]
    ok = {x for x, v in zip(lines, verdicts) if v.startswith("OK")}
    # hand-checked: only these are numbers of the grammar, in range for the field
    assert ok == {framed(b"PTRCM,1," + n + b",50.0,0.0,0") for n in (b"-0", b"-0.0", b"21474836.47", b"-21474836.48")} \
        | {framed(b"PTRAK," + n + b",1,0") for n in (b"-0", b"2147483647", b"-2147483648")}


def test_no_same_bit_double_error_turns_a_stop_into_a_command(cpp):
    """50 000 random same-bit double errors on a stop command: none decodes at all (CRC-16
    detects every 2-bit error at these lengths), on either side. Protocol 1's XOR passed every
    one of those inside the body (the issue measured 440 decoding as enable=1)."""
    rng = random.Random(10)
    stop = link.encode(link.Command(4711, 0.0, 50.0, 0.0, 0))
    end = len(stop) - 2  # CRLF is stripped by both decoders, not part of the check
    lines = []
    for _ in range(50_000):
        i, j = rng.sample(range(end), 2)
        bit = 1 << rng.randrange(8)
        b = bytearray(stop)
        b[i] ^= bit
        b[j] ^= bit
        lines.append(bytes(b))
    py = [py_verdict(x) for x in lines]
    assert py == cpp.decode_many(lines)
    assert not [x for x, v in zip(lines, py) if v.startswith("OK")]
    # the XOR would have passed the body-only pairs: the test would catch a weak check
    body = lines[:1000]
    assert sum(nmea.checksum(x[1:x.rfind(b"*")]) == nmea.checksum(stop[1:stop.rfind(b"*")]) for x in body) > 300
