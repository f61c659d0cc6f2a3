"""`record` against a receiver that lies with valid checksums (issue 10 item 6).

The stream is made by the simulated receiver's own sentence builders (sim/gnss.py): a rover walking
north at 1 m/s near Tifton (31.47 N, 83.53 W), one GGA + RMC per epoch at 5 Hz, then faults are
spliced in: a first fix with latitude 95, a flipped E/W letter, a replayed block, fixes that never
reach the minimum quality. Each recording must go on, keep every good row, and leave a file that
`spline` accepts.
"""

from __future__ import annotations

import datetime as dt
import math

import pytest

from teachrepeat.devices.nmea import FixQuality
from teachrepeat.errors import DeviceError, EXIT_STOPPED
from teachrepeat.logs import read_table
from teachrepeat.pathio import spline_waypoints
from teachrepeat.runtime.recorder import (JUMP_SLACK_M, JUMP_SPEED_MPS, NothingRecorded, elapsed_s,
                                          ground_distance_m, plausible_step, record)
from teachrepeat.sim.gnss import gga, nmea_sentence, rmc

T0 = dt.datetime(2019, 10, 21, 14, 0, 0, tzinfo=dt.timezone.utc)
LAT0, LON0 = 31.47, -83.53
M_PER_DEG_LAT = 6_371_008.8 * math.pi / 180.0  # 111 195.08 m on the recorder's sphere


def epoch(i: int, quality=FixQuality.RTK_FIXED, lon_sign: float = 1.0, lat_deg: float | None = None) -> bytes:
    """Epoch i (0.2 s apart): 0.2 m further north than epoch i-1."""
    t = T0 + dt.timedelta(seconds=0.2 * i)
    lat = LAT0 + 0.2 * i / M_PER_DEG_LAT if lat_deg is None else lat_deg
    lon = lon_sign * LON0
    return gga(t, lat, lon, quality, 14, 0.7, 110.0) + rmc(t, lat, lon, 1.0, 0.0, True)


class Script:
    """A receiver that sends one chunk per read, then goes away (the recording ends "device gone")."""

    def __init__(self, chunks: list[bytes]) -> None:
        self.chunks = list(chunks)

    def read(self) -> bytes:
        if not self.chunks:
            raise DeviceError("receiver unplugged")
        return self.chunks.pop(0)

    def close(self) -> None:
        pass


class StepClock:
    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def sleep_until(self, t: float) -> None:
        self.t = max(self.t, t)


def run(chunks, tmp_path, **kw):
    out = tmp_path / "wp.csv"
    summary = record(Script(chunks), StepClock(), str(out), min_spacing_m=0.0, **kw)
    return summary, read_table(out, kind="waypoints")


def times(table) -> list[str]:
    return table.text("time_utc")


def hhmmss(i: int) -> str:
    t = T0 + dt.timedelta(seconds=0.2 * i)
    return t.strftime("%H%M%S") + f".{t.microsecond // 10000:02d}"


def splines(table, tmp_path) -> None:
    s = spline_waypoints(table.path, tmp_path / "path.csv", 0.1, 0.02)
    assert s.length_m > 0


# --------------------------------------------------------------------------- the pure parts, hand-worked


def test_ground_distance_of_one_degree_of_latitude():
    # 6 371 008.8 m * pi / 180 = 111 195.08 m
    assert ground_distance_m(0.0, 0.0, 1.0, 0.0) == pytest.approx(111_195.08, abs=0.01)
    # a flipped E/W at 31.47 N, 83.53 W: the haversine of 167.06 deg of longitude at that latitude,
    # 2 R asin(sqrt(cos^2(31.47) sin^2(83.53))) = R * 2.02245 rad = 12 885 km
    assert ground_distance_m(31.47, -83.53, 31.47, 83.53) == pytest.approx(12_885_015.0, abs=1.0)


def test_plausible_step_limits():
    assert (JUMP_SPEED_MPS, JUMP_SLACK_M) == (15.0, 5.0)
    # 5 Hz: 15 m/s * 0.2 s + 5 m = 8 m between consecutive fixes
    assert plausible_step(8.0, 0.2, 0.2) and not plausible_step(8.01, 0.2, 0.2)
    # a 10 Hz receiver's 0.1 s still gets a whole 0.2 s period
    assert plausible_step(8.0, 0.1, 0.2)
    # after a 60 s gap: 905 m
    assert plausible_step(905.0, 60.0, 0.2) and not plausible_step(905.1, 60.0, 0.2)
    assert plausible_step(8.0, None, 0.2) and not plausible_step(8.1, None, 0.2)


def test_elapsed_across_midnight():
    assert elapsed_s("235959.80", "000000.20") == pytest.approx(0.4)
    assert elapsed_s("140000.00", "140001.20") == pytest.approx(1.2)
    assert elapsed_s("", "140001.20") is None


# --------------------------------------------------------------------------- recordings


def test_clean_walk_keeps_every_fix(tmp_path):
    summary, table = run([epoch(i) for i in range(20)], tmp_path)
    assert summary.accepted == 20 and len(table) == 20
    assert times(table) == [hhmmss(i) for i in range(20)]
    # each row its own epoch's RMC: 1 m/s sent as 1.944 kn = 1.0001 m/s
    assert table.floats("speed_mps").tolist() == [1.0001] * 20
    assert summary.ended_by.startswith("device gone")


def test_a_bad_first_fix_does_not_end_the_recording(tmp_path):
    first = nmea_sentence("GNGGA,135959.80,9500.00000000,N,08331.80000000,W,4,14,0.7,110.000,M,-29.500,M,1.0,0000")
    summary, table = run([first] + [epoch(i) for i in range(10)], tmp_path)
    assert summary.accepted == 10
    assert times(table) == [hhmmss(i) for i in range(10)]
    assert "1 out of range (lat_deg 1)" in summary.line
    splines(table, tmp_path)


def test_a_flipped_first_fix_is_dropped_not_made_the_anchor(tmp_path):
    # Epoch 0 says E instead of W: it waits for confirmation, epoch 1 contradicts it and epoch 2 agrees
    # with epoch 1, so epoch 1 onwards is kept, and the flipped one is refused as a jump.
    summary, table = run([epoch(0, lon_sign=-1.0)] + [epoch(i) for i in range(1, 10)], tmp_path)
    assert times(table) == [hhmmss(i) for i in range(1, 10)]
    assert summary.rejected_jump == 1 and summary.accepted == 9
    assert read_table(table.path).meta["utm_zone"] == "17N"  # the zone of the good fixes (83.53 W), not 17 E's 44N
    assert (table.floats("lon_deg") < 0).all()
    splines(table, tmp_path)


def test_a_flipped_second_fix_loses_nothing_good(tmp_path):
    # Epoch 0 good, epoch 1 flipped, epoch 2 good: epoch 2 confirms epoch 0 (0.4 m in 0.4 s).
    summary, table = run([epoch(0), epoch(1, lon_sign=-1.0)] + [epoch(i) for i in range(2, 8)], tmp_path)
    assert times(table) == [hhmmss(i) for i in (0, 2, 3, 4, 5, 6, 7)]
    assert summary.rejected_jump == 1


def test_a_flipped_fix_mid_teach_is_refused_as_a_jump(tmp_path):
    stream = [epoch(i) for i in range(10)] + [epoch(10, lon_sign=-1.0)] + [epoch(i) for i in range(11, 20)]
    summary, table = run(stream, tmp_path)
    assert hhmmss(10) not in times(table)
    assert len(table) == 19 and summary.rejected_jump == 1
    assert "1 refused as jumps" in summary.line
    splines(table, tmp_path)


def test_a_replayed_block_is_not_written(tmp_path):
    # epochs 0..14, then 5..9 re-sent (a forwarder replaying its buffer), then 15..24
    stream = [epoch(i) for i in range(15)] + [epoch(i) for i in range(5, 10)] + [epoch(i) for i in range(15, 25)]
    summary, table = run(stream, tmp_path)
    assert times(table) == [hhmmss(i) for i in range(25)]
    n = table.floats("northing_m")
    assert (n[1:] > n[:-1]).all()  # never a step back: spline gets no reversal
    assert "10 time backwards" in summary.line  # 5 GGA and their 5 RMC
    splines(table, tmp_path)


def test_one_late_jump_after_a_gap_is_allowed(tmp_path):
    # A 60 s outage while the rover was driven 100 m: plausible (15 m/s * 60 s + 5 m = 905 m), kept.
    gap = [epoch(i) for i in range(5)] + [epoch(305, lat_deg=LAT0 + 100.0 / M_PER_DEG_LAT), epoch(306,
                                           lat_deg=LAT0 + 100.2 / M_PER_DEG_LAT)]
    summary, table = run(gap, tmp_path)
    assert len(table) == 7 and summary.rejected_jump == 0


def test_nothing_reaching_the_minimum_ends_with_exit_1_and_the_reason(tmp_path):
    out = tmp_path / "wp.csv"
    stream = [epoch(i, quality=FixQuality.SINGLE) for i in range(50)]
    with pytest.raises(NothingRecorded) as err:
        record(Script(stream), StepClock(), str(out), "rtk-float", 0.0)
    assert err.value.exit_code == EXIT_STOPPED == 1
    msg = str(err.value)
    assert "\n" not in msg
    assert "no fix reached --min-quality rtk-float: 50 seen, best single" in msg
    assert "ended by device gone (receiver unplugged)" in msg
    t = read_table(out, kind="waypoints")  # closed, valid, header only
    assert len(t) == 0 and t.columns[0] == "time_utc"


def test_dead_reckoning_is_never_recorded(tmp_path):
    stream = [epoch(i, quality=FixQuality.DEAD_RECKONING) for i in range(10)]
    with pytest.raises(NothingRecorded, match="no fix reached --min-quality single: 10 seen, best dead-reckoning"):
        record(Script(stream), StepClock(), str(tmp_path / "wp.csv"), "single", 0.0)


def test_no_gga_at_all_says_so(tmp_path):
    with pytest.raises(NothingRecorded, match=r"no GGA fix received \(2 bad sentences: 2 not NMEA\)"):
        record(Script([b"garbage\r\n", b"more garbage\r\n"]), StepClock(), str(tmp_path / "wp.csv"), "single", 0.0)


def test_rows_already_written_are_kept_when_the_source_fails(tmp_path):
    class Broken(Script):
        def read(self) -> bytes:
            if not self.chunks:
                raise OSError("bus error")
            return super().read()

    out = tmp_path / "wp.csv"
    with pytest.raises(OSError):
        record(Broken([epoch(i) for i in range(6)]), StepClock(), str(out), "rtk-float", 0.0)
    assert times(read_table(out, kind="waypoints")) == [hhmmss(i) for i in range(6)]
