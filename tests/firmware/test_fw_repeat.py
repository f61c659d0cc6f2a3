"""The real firmware closes the articulation loop of the simulated rover (issue 5, third test bullet).

``teachrepeat repeat --sim --hil-elf ...``: the built ELF runs on the simulated
ATmega2560 (tr_harness, lockstep with the simulated clock), the host speaks to
it over the harness's pty as a serial port, and the simulated rover moves from
the chip's relay pins and swashplate pulse and feeds back the pot voltage and
the encoder edges (teachrepeat/sim/hil.py). A short pass is taught, splined and
repeated through the CLI; a few seconds of the loop are also driven in-process
to check the pins, the pot and the encoders against the truth.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from teachrepeat.devices import link

EXE = Path(sys.executable).parent / "teachrepeat"
LAT0, LON0 = 31.472985, -83.531228  # the paper's field (UTM 17N)
TRUE_MAE_BOUND_M = 0.2


def tr(args, cwd, timeout=180):
    res = subprocess.run([str(EXE), *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=timeout,
                         env=dict(os.environ, COLUMNS="160"))
    assert "Traceback" not in res.stderr, res.stderr
    return res


def read_csv(file):
    body = [line for line in open(file, encoding="utf-8") if not line.startswith("#")]
    return list(csv.DictReader(io.StringIO("".join(body))))


def short_route(file: Path) -> None:
    """About 12 m: 3 m north, 25 degrees left and 25 degrees right on 8 m arcs, 2 m on."""
    from teachrepeat.sim.routes import RouteBuilder

    pts = (RouteBuilder(0.1).straight(3.0).arc(8.0, math.radians(25.0)).arc(8.0, -math.radians(25.0))
           .straight(2.0).points)
    m_per_deg_lon = 111320.0 * math.cos(math.radians(LAT0))
    with open(file, "w", encoding="utf-8") as f:
        f.write("lat_deg,lon_deg\n")
        for e, n in pts:
            f.write(f"{LAT0 + n / 111320.0:.9f},{LON0 + e / m_per_deg_lon:.9f}\n")


@pytest.fixture(scope="module")
def hil_pass(firmware_built, tmp_path_factory):
    d = tmp_path_factory.mktemp("hil-pass")
    short_route(d / "route.csv")
    res = tr(["record", "--sim", "--seed", "2", "--route", "route.csv", "--out", "wp.csv"], d)
    assert res.returncode == 0, res.stderr
    res = tr(["spline", "wp.csv", "--out", "path.csv"], d)
    assert res.returncode == 0, res.stderr
    t0 = time.monotonic()
    rep = tr(["repeat", "--sim", "--seed", "2", "--hil-elf", firmware_built / "teachrepeat_nav.elf",
              "--hil-harness", firmware_built / "tr_harness", "--path", "path.csv", "--log", "run.csv"], d)
    wall = time.monotonic() - t0
    print(f"\nHIL repeat: {wall:.1f} s wall; {rep.stdout.strip()}")
    return d, rep, wall


def test_hil_pass_completes_with_the_real_firmware_steering(hil_pass):
    d, rep, wall = hil_pass
    assert rep.returncode == 0, (rep.stdout, rep.stderr)
    assert "end of path" in rep.stdout
    rows = read_csv(d / "run.csv")
    assert rows[-1]["stop_reason"] == "end of path"
    moving = [r for r in rows if not r["stop_reason"]]
    # the relay columns are the REAL firmware's telemetry (pins D7/D8 as it drives them)
    assert sum(r["relay_left"] == "1" for r in moving) >= 3
    assert sum(r["relay_right"] == "1" for r in moving) >= 3
    assert not any(r["relay_left"] == "1" and r["relay_right"] == "1" for r in rows)
    assert all(r["fw_state"] == "2" for r in moving[5:]), "the firmware left ACTIVE during the pass"
    assert all(r["fw_faults"] == "0" for r in moving)
    # the firmware's pot reading of the simulated articulation follows the truth
    err = [abs(float(r["articulation_deg"]) - float(r["true_articulation_deg"])) for r in moving]
    assert max(err) < 1.5, max(err)
    # it steered: the S-bend needs several degrees both ways
    art = [float(r["true_articulation_deg"]) for r in moving]
    assert max(art) > 3.0 and min(art) < -3.0, (max(art), min(art))
    # the encoders' edges came back as counts going up
    assert int(moving[-1]["enc_left_count"]) > 4000 and int(moving[-1]["enc_right_count"]) > 4000
    res = tr(["report", "run.csv", "--path", "path.csv", "--json", "r.json"], d)
    assert res.returncode == 0, res.stderr
    true = json.loads((d / "r.json").read_text())["errors"]["true"]["overall"]
    assert true["mae_m"] < TRUE_MAE_BOUND_M, true
    print(f"HIL pass took {wall:.1f} s wall")  # a figure, not a bound: timing belongs in bench/


def test_hil_refuses_a_missing_build(tmp_path, hil_pass):
    d, _, _ = hil_pass
    res = tr(["repeat", "--sim", "--hil-elf", tmp_path / "none.elf", "--path", d / "path.csv",
              "--log", tmp_path / "run.csv"], tmp_path)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "build the firmware first: make -C firmware" in lines[0], res.stderr


# --------------------------------------------------------------------------- in-process: pins, pot, encoders


def _profile_config(p):
    """The PTRCF the host sends for profile ``p`` (runtime/loop.py's handshake)."""
    pot, c = p.pot, p.controller
    return link.Config(1, pot.centre_count, pot.left_slope_deg_per_count, pot.right_slope_deg_per_count,
                       c.threshold_deg, c.min_switch_interval_ms, c.command_timeout_ms, p.rover.max_articulation_deg,
                       c.swash_min_pct, c.swash_neutral_pct, c.swash_max_pct, c.throttle_min_pct, c.throttle_max_pct)


def _closed_loop(build: Path, seed: int = 1):
    """Configure the chip as the host does, hold +8 then -8 degrees standing, then drive ahead.
    Returns (telemetry with the truth at its arrival, the harness's relay events)."""
    from teachrepeat.geo import utm_zone_for
    from teachrepeat.profile import load_profile
    from teachrepeat.sim.session import hil_repeat_session

    p = load_profile()
    c = p.controller
    zone = utm_zone_for(LAT0, LON0)
    got = []
    with hil_repeat_session(p, seed, zone, (0.0, 0.0, math.pi / 2), build / "teachrepeat_nav.elf",
                            build / "tr_harness") as (world, clock, _gnss, ctrl):
        framer = link.LineFramer()
        t, seq = 0.0, 1

        def run(duration, target=None, swash=c.swash_neutral_pct):
            nonlocal t, seq
            end = t + duration
            while t < end - 1e-9:
                if target is not None and round(t / 0.02) % 5 == 0:  # 10 Hz, as the loop's heartbeat
                    seq += 1
                    ctrl.write(link.encode(link.Command(seq, target, swash, c.throttle_run_pct, 1)))
                t = round(t + 0.02, 6)
                clock.sleep_until(t)
                for line in framer.feed(ctrl.read()):
                    if line.strip():
                        got.append((link.decode(line), world.truth()))

        run(0.2)
        ctrl.write(link.encode(_profile_config(p)))
        run(0.2)
        run(2.5, 8.0)
        run(3.0, -8.0)
        run(2.5, 0.0, 90.0)  # 114 degrees: past the deadband (108), ~0.9 m/s
        relays = list(world.firmware.harness.relay_events)
        _closed_loop.truth_cal = world.truth_cal  # the simulated rover's own encoder scales
    return got, relays


def test_real_firmware_closes_the_articulation_loop(firmware_built):
    got, relays = _closed_loop(firmware_built)
    names = [type(m).__name__ for m, _ in got]
    assert names[0] == "PTRBT"
    assert "PTRIM" in names  # the world's IMU sentences merged into the stream, whole lines
    assert 1 in [m.accepted for m, _ in got if type(m).__name__ == "PTRAK" and m.seq == 1]
    tl = [(m, tp) for m, tp in got if type(m).__name__ == "PTRTL"]
    assert all(m.bad_sentences == 0 for m, _ in tl)
    assert not any(left and right for _, left, right in relays)
    assert (1, 0) in [(l, r) for _, l, r in relays] and (0, 1) in [(l, r) for _, l, r in relays]
    ms = [m.ms for m, _ in tl]
    assert all(b - a == 20 for a, b in zip(ms, ms[1:])), "telemetry every 20 ms of chip time"

    def at(ms_):
        return next((m, tp) for m, tp in tl if m.ms >= ms_)

    # The firmware drove the simulated valves to the target and holds it. Alone (no host valve
    # lead) Algorithm 1 limit-cycles about it: the relay drops E_t = 3.5 degrees short and the
    # cylinder coasts on for the 0.25 s valve delay and the flow's decay (25 deg/s x ~0.35 s,
    # ~9 degrees), so the truth swings about 4-5 degrees either side. Over the last 1.2 s of each
    # hold: the mean within 1.5 degrees of the target, no sample beyond 6.
    for start, end, target in ((1700, 2900, 8.0), (4700, 5900, -8.0)):
        hold = [(m, tp) for m, tp in tl if start <= m.ms < end]
        assert all(m.state == link.STATE_ACTIVE for m, _ in hold)
        true_deg = [math.degrees(tp.articulation_rad) for _, tp in hold]
        assert abs(sum(true_deg) / len(true_deg) - target) < 1.5, (target, true_deg)
        assert max(abs(d - target) for d in true_deg) < 6.0, (target, true_deg)
        m, tp = at(end - 300)
        assert abs(m.articulation_deg - math.degrees(tp.articulation_rad)) < 0.6
    # driving ahead on the servo pulse; the encoder edges counted with the right sign
    m, tp = tl[-1]
    assert tp.speed_mps > 0.3
    # Against the simulated rover's true metres per count, which differ from the
    # profile's nominal ones (sim.calibration_error) until `calibrate encoders`.
    # Bound: 8 counts of batching + 4 of the x4 idle rule + up to one telemetry
    # interval (20 ms at 1.2 m/s = 13 counts) between the sentence and the truth sample.
    e = _closed_loop.truth_cal
    assert abs(m.enc_left_count - tp.wheel_left_m / e.left_m_per_count) < 8 + 4 + 13
    assert abs(m.enc_right_count - tp.wheel_right_m / e.right_m_per_count) < 8 + 4 + 13
    assert m.enc_left_count > 400 and m.enc_right_count > 400  # ~1.5 m ahead


def test_hil_is_deterministic(firmware_built):
    a, ra = _closed_loop(firmware_built, seed=5)
    b, rb = _closed_loop(firmware_built, seed=5)
    assert ra == rb
    assert [m for m, _ in a] == [m for m, _ in b]
    assert [(tp.easting_m, tp.northing_m, tp.articulation_rad) for _, tp in a] == \
        [(tp.easting_m, tp.northing_m, tp.articulation_rad) for _, tp in b]


# --------------------------------------------------------------------------- faults through sim/hil.py (issue 10)


def _fault_loop(build: Path, events=(), inject=None, seconds: float = 3.0):
    """Configure, drive with the articulation target 40 deg left (the left valve stays open past
    1.5 s at ~25 deg/s) and swash 90 %, and call
    ``inject(world.firmware)`` at 1.5 s. Returns (messages with their arrival time, harness)."""
    from teachrepeat.geo import utm_zone_for
    from teachrepeat.profile import load_profile
    from teachrepeat.sim.session import Scenario, hil_repeat_session

    p = load_profile()
    c = p.controller
    got = []
    scenario = Scenario({}, tuple(events)) if events else None
    with hil_repeat_session(p, 3, utm_zone_for(LAT0, LON0), (0.0, 0.0, math.pi / 2), build / "teachrepeat_nav.elf",
                            build / "tr_harness", scenario=scenario) as (world, clock, _gnss, ctrl):
        framer = link.LineFramer()
        t, seq, injected = 0.0, 1, False
        clock.sleep_until(0.2)
        ctrl.write(link.encode(_profile_config(p)))
        t = 0.4
        while t < seconds - 1e-9:
            if inject is not None and not injected and t >= 1.5:
                inject(world.firmware)
                injected = True
            if round(t / 0.02) % 5 == 0:  # 10 Hz heartbeat
                seq += 1
                ctrl.write(link.encode(link.Command(seq, 40.0, 90.0, c.throttle_run_pct, 1)))
            t = round(t + 0.02, 6)
            clock.sleep_until(t)
            for line in framer.feed(ctrl.read()):
                if line.strip():
                    got.append((t, link.decode(line)))
        harness = world.firmware.harness
        return got, list(harness.relay_events), list(harness.servo_events), list(harness.resets)


def _safe_after(relays, servos, t0_s):
    """Seconds from t0 to relays off and to the swash pulse at neutral (1500 us), from the pins;
    the left relay and the swash must have been driving at t0."""
    assert [(l, r) for t, l, r in relays if t < t0_s * 1e6][-1] == (1, 0)
    assert [s for t, s, _ in servos if t < t0_s * 1e6][-1] == 1900
    off = next(t for t, l, r in relays if t >= t0_s * 1e6 - 1 and (l, r) == (0, 0))
    neutral = next(t for t, s, _ in servos if t >= t0_s * 1e6 - 1 and abs(s - 1500) <= 1)
    return off / 1e6 - t0_s, neutral / 1e6 - t0_s


def _telemetry(got, after_s=0.0):
    return [m for t, m in got if type(m).__name__ == "PTRTL" and t > after_s]


@pytest.mark.parametrize("adc", [0, 1023])
def test_hil_pot_held_at_a_rail_stops_the_chip(firmware_built, adc):
    got, relays, servos, _ = _fault_loop(firmware_built, inject=lambda fw: fw.hold_pot_adc(adc))
    before = [m for m in _telemetry(got) if m.ms < 1490]
    assert before[-1].state == link.STATE_ACTIVE and before[-1].faults == 0
    off_s, neutral_s = _safe_after(relays, servos, 1.5)
    assert off_s <= 0.05 and neutral_s <= 0.05, (off_s, neutral_s)
    last = _telemetry(got)[-1]
    assert last.state == link.STATE_SAFE and last.latched_faults & link.FAULT_POT
    assert last.pot_adc_count == float(adc)
    acks = [m for t, m in got if type(m).__name__ == "PTRAK" and t > 1.7]
    assert acks and all(a.code == link.REFUSED_LATCHED for a in acks), "the heartbeats are refused"


def test_hil_world_estop_of_10_ms_is_latched(firmware_built):
    from teachrepeat.sim.world import SimEvent

    got, relays, servos, _ = _fault_loop(firmware_built, events=[SimEvent("estop", 1.505, 0.01)])
    off_s, neutral_s = _safe_after(relays, servos, 1.5)
    assert off_s <= 0.05 and neutral_s <= 0.05
    tl = _telemetry(got, 1.6)
    assert tl and all(m.state == link.STATE_SAFE and m.latched_faults & link.FAULT_ESTOP for m in tl)
    assert not tl[-1].faults & link.FAULT_ESTOP, "released long ago, still latched"
    assert not any(t > 1.6e6 and (l or r) for t, l, r in relays)


def test_hil_encoder_glitch_and_reset_by_hand(firmware_built):
    got, relays, servos, _ = _fault_loop(firmware_built, inject=lambda fw: fw.encoder_glitch("right", 400))
    off_s, _ = _safe_after(relays, servos, 1.5)
    assert off_s <= 0.05
    assert _telemetry(got)[-1].latched_faults & link.FAULT_ENCODER
    got, relays, servos, resets = _fault_loop(firmware_built, inject=lambda fw: fw.reset_chip())
    assert len(resets) == 1 and 1.5 <= resets[0] / 1e6 <= 1.52
    boots = [m for t, m in got if type(m).__name__ == "PTRBT"]
    assert len(boots) == 2 and boots[1].reset_cause == 0
    last = _telemetry(got)[-1]
    assert last.state == link.STATE_UNCONFIGURED and last.latched_faults == 0
    off_s, neutral_s = _safe_after(relays, servos, 1.5)
    assert off_s <= 0.05 and neutral_s <= 0.05


def test_hil_world_controller_reset(firmware_built):
    from teachrepeat.sim.world import SimEvent

    got, relays, servos, resets = _fault_loop(firmware_built, events=[SimEvent("controller_reset", 1.5, 0.0)])
    assert len(resets) == 1
    assert [m.reset_cause for t, m in got if type(m).__name__ == "PTRBT"] == [0, 0]
