"""NmeaReader on hand-made sentences: what it returns, what it counts, and that chunking does not matter."""

import math

import pytest

from teachrepeat.devices.nmea import (KNOT_MPS, GnssErrorStats, GnssFix, GnssMotion, NmeaReader, quality_accepted)


def nmea(body: str) -> bytes:
    """A sentence with its XOR checksum, as a receiver sends it."""
    cs = 0
    for c in body.encode("ascii"):
        cs ^= c
    return f"${body}*{cs:02X}\r\n".encode("ascii")


GGA_RTK = nmea("GPGGA,123519.00,4807.038,N,01131.000,E,4,12,0.8,545.4,M,46.9,M,1.0,0000")
GGA_SOUTH_WEST = nmea("GNGGA,010203.40,3354.000,S,01824.000,W,5,09,1.2,12.0,M,30.0,M,,")
RMC = nmea("GPRMC,123519.00,A,4807.038,N,01131.000,E,2.0,84.4,230394,003.1,W,A")
RMC_VOID = nmea("GPRMC,123520.00,V,,,,,,,230394,,,N")
VTG = nmea("GPVTG,84.4,T,,M,2.0,N,3.7,K,A")
GST = nmea("GPGST,123519.00,0.5,0.02,0.01,30.0,0.015,0.012,0.03")
GGA_EMPTY = nmea("GPGGA,,,,,,0,00,99.99,,,,,,")
BAD_CS = GGA_RTK[:-4] + (b"00" if GGA_RTK[-4:-2] != b"00" else b"01") + b"\r\n"
NOT_NMEA = b"this is not NMEA at all\r\n"
COMMENT = b"# a comment line, as in the gpsd logs\r\n"
VENDOR = nmea("PGLOR,1,SPS,280930179,0,-1,0,0,12,,")
GSV = nmea("GPGSV,1,1,01,05,45,120,40")


def test_nmea_helper_matches_a_hand_computed_checksum():
    # "GPVTG,,T,,M,0.0,N,0.0,K,A": G^P = 0x17, ^V=0x41, ^T=0x15, ^G=0x52, ^','=0x7E, ^','=0x52, ^T=0x06,
    # ^','=0x2A, ^','=0x06, ^M=0x4B, ^','=0x67, ^'0'=0x57, ^'.'=0x79, ^'0'=0x49, ^','=0x65, ^N=0x2B,
    # ^','=0x07, ^'0'=0x37, ^'.'=0x19, ^'0'=0x29, ^','=0x05, ^K=0x4E, ^','=0x62, ^A=0x23
    assert nmea("GPVTG,,T,,M,0.0,N,0.0,K,A") == b"$GPVTG,,T,,M,0.0,N,0.0,K,A*23\r\n"


def test_gga_rtk_fixed():
    r = NmeaReader()
    [fix] = r.feed(GGA_RTK)
    assert isinstance(fix, GnssFix)
    assert fix.time_utc == "123519.00"
    # 4807.038 N = 48 + 7.038/60 = 48.1173; 01131.000 E = 11 + 31/60 = 11.516667
    assert fix.lat_deg == pytest.approx(48.1173, abs=1e-9)
    assert fix.lon_deg == pytest.approx(11.5166667, abs=1e-7)
    assert fix.alt_m == pytest.approx(545.4)
    assert (fix.fix_quality, fix.num_sats) == (4, 12)
    assert fix.hdop == pytest.approx(0.8)
    assert fix.has_position
    assert r.counts.gga == 1 and r.counts.lines == 1 and r.counts.bad == 0


def test_gga_south_west_is_negative():
    [fix] = NmeaReader().feed(GGA_SOUTH_WEST)
    # 3354.000 S = -(33 + 54/60) = -33.9; 01824.000 W = -(18 + 24/60) = -18.4
    assert fix.lat_deg == pytest.approx(-33.9, abs=1e-9)
    assert fix.lon_deg == pytest.approx(-18.4, abs=1e-9)
    assert fix.fix_quality == 5
    assert fix.time_utc == "010203.40"


def test_rmc_speed_in_knots_to_mps():
    r = NmeaReader()
    [m] = r.feed(RMC)
    assert isinstance(m, GnssMotion)
    # 2.0 kn * 1852 m / 3600 s = 1.028889 m/s
    assert m.speed_mps == pytest.approx(1.028889, abs=1e-6)
    assert m.course_deg == pytest.approx(84.4)
    assert m.time_utc == "123519.00"
    assert KNOT_MPS == pytest.approx(0.514444, abs=1e-6)
    assert r.counts.rmc == 1


def test_rmc_void_gives_no_motion_but_is_counted():
    r = NmeaReader()
    assert r.feed(RMC_VOID) == []
    assert r.counts.rmc == 1 and r.counts.bad == 0


def test_vtg_kmh_to_mps():
    r = NmeaReader()
    [m] = r.feed(VTG)
    # 3.7 km/h / 3.6 = 1.027778 m/s
    assert m.speed_mps == pytest.approx(1.027778, abs=1e-6)
    assert m.course_deg == pytest.approx(84.4)
    assert r.counts.vtg == 1


def test_gst():
    r = NmeaReader()
    [g] = r.feed(GST)
    assert isinstance(g, GnssErrorStats)
    assert (g.lat_sd_m, g.lon_sd_m, g.alt_sd_m) == (pytest.approx(0.015), pytest.approx(0.012), pytest.approx(0.03))
    assert g.time_utc == "123519.00"
    assert r.counts.gst == 1


def test_empty_no_fix_gga():
    r = NmeaReader()
    [fix] = r.feed(GGA_EMPTY)
    assert fix.fix_quality == 0
    assert math.isnan(fix.lat_deg) and math.isnan(fix.lon_deg)
    assert not fix.has_position
    assert r.counts.gga == 1 and r.counts.bad == 0


@pytest.mark.parametrize("line, counter", [
    (BAD_CS, "bad_checksum"),
    (NOT_NMEA, "not_nmea"),
    (COMMENT, "not_nmea"),
    (b"\x00\xff\xfe garbage\r\n", "not_nmea"),
    (VENDOR, "other"),
    (GSV, "other"),
])
def test_skipped_lines_are_counted(line, counter):
    r = NmeaReader()
    assert r.feed(line) == []
    assert getattr(r.counts, counter) == 1
    assert r.counts.lines == 1
    assert r.counts.gga == 0
    if counter == "other":
        assert r.counts.bad == 0  # a valid sentence we do not use is not "bad"
    else:
        assert r.counts.bad == 1


def test_blank_lines_are_not_counted():
    r = NmeaReader()
    assert r.feed(b"\r\n\r\n\n") == []
    assert r.counts.lines == 0 and r.counts.bad == 0


STREAM = [COMMENT, GGA_RTK, RMC, VTG, GST, GSV, VENDOR, BAD_CS, NOT_NMEA, GGA_EMPTY, RMC_VOID, GGA_SOUTH_WEST, RMC]


def _key(msgs):
    return [repr(m) for m in msgs]  # repr: NaN fields compare equal


def test_stream_counts():
    r = NmeaReader()
    msgs = r.feed(b"".join(STREAM))
    kinds = [type(m).__name__ for m in msgs]
    assert kinds == ["GnssFix", "GnssMotion", "GnssMotion", "GnssErrorStats", "GnssFix", "GnssFix", "GnssMotion"]
    c = r.counts
    assert (c.lines, c.gga, c.rmc, c.vtg, c.gst) == (13, 3, 3, 1, 1)
    assert (c.bad_checksum, c.not_nmea, c.other, c.unparsed) == (1, 2, 2, 0)
    assert c.bad == 3


@pytest.mark.parametrize("chunk", [1, 2, 7, 64, 10_000])
def test_chunked_feeding_gives_the_same_messages(chunk):
    data = b"".join(STREAM)
    whole = NmeaReader()
    expected = whole.feed(data)
    r = NmeaReader()
    got = []
    for i in range(0, len(data), chunk):
        got += r.feed(data[i:i + chunk])
    assert _key(got) == _key(expected)
    assert r.counts == whole.counts


def test_a_line_split_across_feeds_is_held_back():
    r = NmeaReader()
    assert r.feed(GGA_RTK[:20]) == []
    assert r.counts.lines == 0
    [fix] = r.feed(GGA_RTK[20:])
    assert fix.fix_quality == 4


def test_lf_only_line_endings():
    r = NmeaReader()
    msgs = r.feed(GGA_RTK.replace(b"\r\n", b"\n") + RMC.replace(b"\r\n", b"\n"))
    assert [type(m).__name__ for m in msgs] == ["GnssFix", "GnssMotion"]


@pytest.mark.parametrize("quality, level, ok", [
    (4, "rtk-fixed", True), (5, "rtk-fixed", False), (2, "rtk-fixed", False),
    (4, "rtk-float", True), (5, "rtk-float", True), (2, "rtk-float", False),
    (2, "dgps", True), (1, "dgps", False),
    (1, "single", True), (2, "single", True), (5, "single", True), (4, "single", True),
    (0, "single", False),
])
def test_quality_accepted(quality, level, ok):
    assert quality_accepted(quality, level) is ok
