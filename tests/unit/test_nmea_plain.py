"""The reader's own parse of plain GGA / RMC / GST lines against pynmeagps, the oracle (issue 31).

``devices.nmea._parse_plain`` reads the sentences a receiver sends at 5-20 Hz without pynmeagps;
every other line still goes through pynmeagps. What it returns must be what pynmeagps gives
(message id, payload, latitude and longitude to the bit), and a reader with it must give the
same messages and counts as one without, on the recorded receiver logs and on those lines and
the simulator's mangled a character at a time (checksum recomputed, so only the fields differ).
"""

from __future__ import annotations

import datetime as dt
import random
from pathlib import Path

import pytest
from pynmeagps import NMEAReader

from teachrepeat.devices import nmea
from teachrepeat.devices.nmea import FixQuality, NmeaReader, checksum
from teachrepeat.sim import gnss

LOGS = sorted((Path(__file__).parent.parent / "data" / "nmea").glob("*.log"))


def sim_lines() -> list[bytes]:
    """The simulator's own sentences: fixes of every quality, both hemispheres, void and moving RMC, GST."""
    t = dt.datetime(2024, 6, 1, 13, 59, 58, 800000)
    out = []
    for i, (la, lo) in enumerate([(35.7712345678, -78.6812345678), (-33.9, 151.2), (0.0, -0.0), (89.99, 179.99)]):
        t += dt.timedelta(seconds=0.2)
        for q in FixQuality:
            out.append(gnss.gga(t, la, lo, q, 12, 0.7, 110.0 + i, 1.0, 7))
        out.append(gnss.rmc(t, la, lo, 1.234, 359.99, True))
        out.append(gnss.rmc(t, la, lo, 0.0, 0.0, False))
        out.append(gnss.gst(t, 0.012, 0.015, 0.03))
    return [line.strip() for line in out]


def log_lines() -> list[bytes]:
    return [line.strip() for p in LOGS for line in p.read_bytes().splitlines() if line.strip()]


def mangled(lines: list[bytes], n: int, seed: int = 31) -> list[bytes]:
    """Lines with one character of the body replaced, inserted or removed, the checksum made right again."""
    rng = random.Random(seed)
    alphabet = "0123456789.,-+ eENSWAVMx*$_"
    out = []
    for _ in range(n):
        line = rng.choice(lines)
        if not line.startswith(b"$") or b"*" not in line:
            continue
        body = line[1:line.rindex(b"*")].decode("ascii", "replace")
        i = rng.randrange(len(body) + 1)
        how = rng.randrange(3)
        c = rng.choice(alphabet)
        body = body[:i] + c + body[i + 1:] if how == 0 else body[:i] + c + body[i:] if how == 1 else body[:i] + body[i + 1:]
        b = body.encode("ascii")
        out.append(b"$" + b + b"*%02X" % checksum(b))
    return out


def test_the_plain_parse_is_pynmeagps_parse():
    lines = sim_lines() + log_lines()
    cases = lines + mangled(lines, 6000)
    plain = 0
    for line in cases:
        mine = nmea._parse_plain(line)
        if mine is None:
            continue
        plain += 1
        theirs = NMEAReader.parse(line + b"\r\n", validate=1)
        assert (mine.msgID, mine.payload) == (theirs.msgID, theirs.payload), line
        if mine.msgID != "GST":
            assert (repr(mine.lat), repr(mine.lon)) == (repr(theirs.lat), repr(theirs.lon)), line
    # The simulator's sentences all take the plain parse (else the pass pays pynmeagps's cost again),
    # and most of the mangled ones too: the comparison above is not an empty one.
    assert all(nmea._parse_plain(line) is not None for line in sim_lines())
    kinds = sum(1 for line in cases if line[3:7] in (b"GGA,", b"RMC,", b"GST,"))
    assert plain > 0.6 * kinds


@pytest.mark.parametrize("source", ["sim", "logs"])
def test_a_reader_gives_the_same_messages_and_counts_with_or_without_it(source, monkeypatch):
    lines = sim_lines() if source == "sim" else log_lines()
    stream = b"\r\n".join(lines + mangled(lines, 3000, seed=7) + lines) + b"\r\n"

    def read() -> tuple[list[str], nmea.NmeaCounts]:
        reader = NmeaReader()
        out = []
        for k in range(0, len(stream), 97):  # in chunks, as a serial port hands them over
            out += [repr(m) for m in reader.feed(stream[k:k + 97], t_s=k / 5000.0)]
        return out, reader.counts

    fast = read()
    monkeypatch.setattr(nmea, "_parse_plain", lambda line: None)
    oracle = read()
    assert fast == oracle
    assert fast[1].gga > 0 and fast[1].bad > 0  # both kept and refused sentences were compared
