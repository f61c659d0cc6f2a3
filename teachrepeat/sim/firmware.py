"""The navigation controller's firmware, simulated: the same link, the same rules.

Mirrors ``firmware/teachrepeat_nav`` (``controller.h``; issues 5 and 10) so that
a pass against the simulated rover exercises the very codec and state machine
the Arduino runs:

* boot sentence, configuration from the profile, checked against bounds
  compiled into the firmware (:data:`COMMAND_TIMEOUT_MAX_MS`, the neutral and
  idle windows) and refused outside them, never clamped;
* the articulation loop of the paper's Algorithm 1 as docs/design.md §7.7 reads it
  (left relay when the target is more than E_t left of the measured angle,
  right relay when more than E_t right, never both, a minimum switching
  interval);
* the safe state (relays off, swashplate neutral, throttle idle) on a command
  timeout, on an out-of-range command (refused, ``FAULT_COMMAND``), on the
  firmware's own sensor faults (the pot outside its calibrated range plus
  :data:`POT_MARGIN_DEG` or moving faster than :data:`POT_MAX_RATE_DPS`:
  ``FAULT_POT``; an encoder jumping more than :data:`ENCODER_MAX_COUNTS_PER_LOOP`:
  ``FAULT_ENCODER``) and on any e-stop press, however short;
* faults latch (telemetry ``latched_faults``); a latched
  :data:`~teachrepeat.devices.link.BLOCKING_FAULTS` bit refuses ``enable=1``
  until the host re-arms (``PTRRA``), which is refused while a cause is still
  present. Nothing is latched at power-on, so a freshly configured firmware
  drives without a re-arm.

The inputs come from the world as the pins would give them: the pot's ADC
count, the encoder counts, the e-stop level, a reboot.
"""

from __future__ import annotations

import math

import numpy as np

from teachrepeat.devices import link
from teachrepeat.devices.link import (ACCEPTED, BLOCKING_FAULTS, FAULT_COMMAND, FAULT_CONFIG, FAULT_ENCODER,
                                      FAULT_ESTOP, FAULT_POT, FAULT_TIMEOUT, FAULT_WATCHDOG, REFUSED_BAD_CONFIG,
                                      REFUSED_CAUSE_PRESENT, REFUSED_LATCHED, REFUSED_NOT_CONFIGURED,
                                      REFUSED_OUT_OF_RANGE, STATE_ACTIVE, STATE_SAFE, STATE_UNCONFIGURED, LineFramer)

FW_VERSION = (3, 0, 1)
LOOP_PERIOD_S = 0.01  # the articulation loop runs every 10 ms

# Bounds compiled into the firmware (controller.h); a configuration can narrow the command
# limits, never move the safe state.
COMMAND_TIMEOUT_MIN_MS = 20
COMMAND_TIMEOUT_MAX_MS = 1000  # 1.2 m at 1.2 m/s if the host dies without a word
#: The configured neutral must lie in this window, 87-93 degrees of swashplate on the reference
#: rover (0 % at 60, 100 % at 120 degrees), at least 7 degrees inside the pump's 80-108 degree deadband.
SWASH_NEUTRAL_MIN_PCT = 45.0
SWASH_NEUTRAL_MAX_PCT = 55.0
DEFAULT_SWASH_NEUTRAL_PCT = 50.0  # before any valid PTRCF
SAFE_THROTTLE_PCT = 0.0  # the safe throttle is idle whatever the PTRCF says
#: The pot is implausible beyond the configured maximum articulation plus this margin (a 10 %
#: slope error at 90 degrees, and the noise) ...
POT_MARGIN_DEG = 10.0
#: ... or with its average within this many counts of either rail (a broken or shorted wire,
#: whatever the calibration; checked even before one) ...
POT_RAIL_COUNTS = 8
#: ... or moving more in one loop than 200 deg/s (8 times the valves' 25 deg/s) plus 2 degrees of noise.
POT_MAX_RATE_DPS = 200.0
POT_RATE_SLACK_DEG = 2.0
#: A wheel at 1.8 m/s turns ~960 counts/s; more than 10000 counts/s (18.7 m/s) is a glitch.
ENCODER_MAX_COUNTS_PER_S = 10000
ENCODER_MAX_COUNTS_PER_LOOP = int(ENCODER_MAX_COUNTS_PER_S * LOOP_PERIOD_S)  # 100

#: PTRBT reset causes (MCUSR): power-on 0, watchdog 1, external 2, brown-out 3.
RESET_POWER_ON, RESET_WATCHDOG, RESET_EXTERNAL, RESET_BROWN_OUT = 0, 1, 2, 3


def pulse_us(pct: float) -> int:
    """Servo pulse for a position in % of travel: 1000 us at 0 %, 2000 us at 100 %."""
    return int(round(1000.0 + 10.0 * pct))


def pot_to_articulation_deg(adc: float, centre: float, left_slope: float, right_slope: float) -> float:
    """Averaged ADC to articulation (positive LEFT): the reading falls when turning left (paper §2.3)."""
    slope = left_slope if adc < centre else right_slope
    return -(adc - centre) * slope


def _x(value: float, decimals: int) -> int:
    """A decoded field back to the firmware's scaled integer (exact: the wire has at most N decimals)."""
    return int(round(value * 10 ** decimals))


def config_valid(cf) -> bool:
    """A PTRCF inside the firmware's compiled bounds (controller.h ``config_valid``)."""
    return (0 < _x(cf.pot_centre_count, 1) < 10230
            and 0 < _x(cf.pot_left_slope_deg_per_count, 7) <= 10_000_000
            and 0 < _x(cf.pot_right_slope_deg_per_count, 7) <= 10_000_000
            and 0 <= _x(cf.threshold_deg, 2) <= 2000
            and 0 <= cf.min_switch_interval_ms <= 10000
            and COMMAND_TIMEOUT_MIN_MS <= cf.command_timeout_ms <= COMMAND_TIMEOUT_MAX_MS
            and 0 < _x(cf.max_articulation_deg, 1) <= 900
            and _x(SWASH_NEUTRAL_MIN_PCT, 1) <= _x(cf.swash_neutral_pct, 1) <= _x(SWASH_NEUTRAL_MAX_PCT, 1)
            and 0 <= _x(cf.swash_min_pct, 1) <= _x(cf.swash_neutral_pct, 1) <= _x(cf.swash_max_pct, 1) <= 1000
            and 0 <= _x(cf.throttle_min_pct, 1) <= _x(cf.throttle_max_pct, 1) <= 1000)


def command_in_range(cf, cm) -> bool:
    """A PTRCM inside the configured limits, boundaries included, enable 0 or 1 (whatever enable says)."""
    lim = _x(cf.max_articulation_deg, 1) * 10
    return (cm.enable in (0, 1) and -lim <= _x(cm.target_articulation_deg, 2) <= lim
            and _x(cf.swash_min_pct, 1) <= _x(cm.swash_pct, 1) <= _x(cf.swash_max_pct, 1)
            and _x(cf.throttle_min_pct, 1) <= _x(cm.throttle_pct, 1) <= _x(cf.throttle_max_pct, 1))


#: Loops whose pot noise is drawn at once (:meth:`SimFirmware._pot_average`): 0.64 s of the 100 Hz loop.
_POT_BLOCK_LOOPS = 64


class SimFirmware:
    """State machine of the navigation controller.

    ``receive(t, data)`` takes host bytes; ``tick(t, truth)`` samples the
    e-stop, runs the 10 ms loop and returns (relay_left, relay_right,
    swash_pct) for the hydraulics; telemetry goes out at ``telemetry_rate_hz``.

    Parameters
    ----------
    telemetry_rate_hz : PTRTL rate.
    adc_from_angle : true articulation (rad) -> the pot's ADC count before noise (``SimWorld.pot_adc_count``).
    enc_counts : truth -> (left, right) encoder counts (``SimWorld.encoder_counts``).
    rng : this firmware's random stream (pot noise).
    samples_averaged, pot_noise_count : Algorithm 1's averaging and one sample's 1-sigma noise, counts.
    estop_pressed : t -> the e-stop input's level (``SimWorld.estop_pressed``); never pressed if None.
    controller_reset : t -> True once when the chip reboots (``SimWorld.take_controller_reset``).
    """

    def __init__(self, telemetry_rate_hz: float, adc_from_angle, enc_counts, rng: np.random.Generator,
                 samples_averaged: int, pot_noise_count: float, estop_pressed=None, controller_reset=None) -> None:
        self._adc_from_angle = adc_from_angle
        self._enc_counts = enc_counts
        self._estop_pressed = estop_pressed if estop_pressed is not None else (lambda t: False)
        self._controller_reset = controller_reset if controller_reset is not None else (lambda t: False)
        self.rng = rng
        self.samples = samples_averaged
        self._pot_normals: list[np.ndarray] = []  # the next loops' pot noise, a row a loop, the next one last
        self.pot_noise = pot_noise_count
        self.telemetry_period = 1.0 / telemetry_rate_hz
        self.next_telemetry = 0.0
        self.next_loop = 0.0
        self.boots = 0
        self._out = bytearray()
        self._boot(0.0, RESET_POWER_ON)

    def _boot(self, t: float, cause: int) -> None:
        """Power-on or reset: everything forgotten, the safe pins, the boot sentence."""
        self._framer = LineFramer()  # the UART's buffer does not survive a reset
        self.boot_t = t
        self.reset_cause = cause
        self.state = STATE_UNCONFIGURED
        self.faults = FAULT_CONFIG | (FAULT_WATCHDOG if cause == RESET_WATCHDOG else 0)
        # Nothing latched at power-on (a freshly configured firmware drives without a re-arm);
        # a watchdog reset is a fault of the firmware itself and must be re-armed.
        self.latched_faults = FAULT_WATCHDOG if cause == RESET_WATCHDOG else 0
        self.bad_sentences = 0
        self.last_seq = 0
        self.config = None
        self.target_deg = 0.0
        self.swash_pct = DEFAULT_SWASH_NEUTRAL_PCT
        self.throttle_pct = SAFE_THROTTLE_PCT
        self.relay_left = self.relay_right = 0
        self.relay_switches = 0  # every change of relay state since boot (PTRTL relay_switches)
        self.last_switch_t = -1e9
        self.last_command_t = t
        self.pot_adc = 0.0
        self.articulation_deg = 0.0
        self._prev_articulation_deg = None
        self._prev_counts = None
        self.estop = False
        self.boots += 1
        # CRLF first, as the firmware does: a sentence cut by a reset cannot swallow the boot line.
        self._out += b"\r\n" + link.encode(link.Boot(*FW_VERSION, link.PROTOCOL_VERSION, cause))

    # -- host -> firmware -------------------------------------------------
    def receive(self, t: float, data: bytes) -> None:
        self._poll_estop(t)  # e-stop first: nothing read from the link may drive before it is seen
        for line in self._framer.feed(data):
            try:
                msg = link.decode(line)
            except link.LinkDecodeError:
                self.bad_sentences += 1
                continue
            if isinstance(msg, link.Config):
                code = self._configure(t, msg)
            elif isinstance(msg, link.Command):
                code = self._command(t, msg)
            elif isinstance(msg, link.Rearm):
                code = self._rearm(msg)
            else:
                self.bad_sentences += 1  # a firmware-to-host sentence sent to us
                continue
            self.last_seq = msg.seq
            self._out += link.encode(link.Ack(msg.seq, 1 if code == ACCEPTED else 0, code))

    def _configure(self, t: float, cf) -> int:
        # Any PTRCF drops to the safe outputs, and a bad one discards the previous configuration.
        if not config_valid(cf):
            self.config = None
            self._latch(FAULT_CONFIG)
            self._safe()
            return REFUSED_BAD_CONFIG
        self.config = cf
        self.faults &= ~FAULT_CONFIG
        self._prev_articulation_deg = None  # the next reading is the first in the new calibration
        self._safe()
        return ACCEPTED

    def _command(self, t: float, cm) -> int:
        if self.config is None:
            return REFUSED_NOT_CONFIGURED
        if not command_in_range(self.config, cm):
            self._latch(FAULT_COMMAND)
            self._safe()
            return REFUSED_OUT_OF_RANGE
        self.faults &= ~FAULT_COMMAND
        if cm.enable == 0:
            self.last_command_t = t
            self._safe()  # keeps FAULT_TIMEOUT: only a fresh enable clears it
            return ACCEPTED
        # Every blocking cause present now is latched too, and PTRRA is refused while the
        # e-stop or the pot is still bad.
        if self.latched_faults & BLOCKING_FAULTS:
            return REFUSED_LATCHED
        self.last_command_t = t
        self.target_deg = cm.target_articulation_deg
        self.swash_pct = cm.swash_pct
        self.throttle_pct = cm.throttle_pct
        self.faults &= ~FAULT_TIMEOUT
        self.state = STATE_ACTIVE
        return ACCEPTED

    def _rearm(self, ra) -> int:
        """Re-arm: standing (it drops to the safe state), with no fault's cause present now."""
        if self.config is None:
            return REFUSED_NOT_CONFIGURED
        self._safe()
        if self.faults & (FAULT_ESTOP | FAULT_POT):
            return REFUSED_CAUSE_PRESENT
        self.latched_faults = 0
        self.faults &= ~(FAULT_COMMAND | FAULT_ENCODER)  # FAULT_WATCHDOG stays (the last reset's cause)
        return ACCEPTED

    def _latch(self, bit: int) -> None:
        self.faults |= bit
        self.latched_faults |= bit

    def _safe(self) -> None:
        self.state = STATE_SAFE if self.config is not None else STATE_UNCONFIGURED
        if self.relay_left or self.relay_right:
            self.relay_switches += 1  # the drop to both-off is a switch of the valves too
        self.relay_left = self.relay_right = 0

    # -- the pins and the 10 ms loop ------------------------------------------
    def needs_truth(self, t: float) -> bool:
        """Whether :meth:`tick` at ``t`` reads its ``truth`` (the loop or the telemetry is due); else None will do."""
        return self.next_loop <= t or self.next_telemetry <= t

    def tick(self, t: float, truth) -> tuple[int, int, float]:
        if self._controller_reset(t):
            self._boot(t, RESET_BROWN_OUT)
        self._poll_estop(t)
        while self.next_loop <= t:
            self._loop(self.next_loop, truth)
            self.next_loop += LOOP_PERIOD_S
        while self.next_telemetry <= t:
            self._telemetry(self.next_telemetry, truth)
            self.next_telemetry += self.telemetry_period
        return self.outputs()

    def _poll_estop(self, t: float) -> None:
        # Sampled on every call, at the physics step (the firmware: a 1 ms timer interrupt), so
        # a press of a few ms is seen and latched even between two articulation loops.
        self.estop = bool(self._estop_pressed(t))
        if self.estop:
            self._latch(FAULT_ESTOP)
            self._safe()
        else:
            self.faults &= ~FAULT_ESTOP

    def outputs(self) -> tuple[int, int, float]:
        """(relay_left, relay_right, swash_pct) on the pins: the safe ones unless ACTIVE."""
        if self.state != STATE_ACTIVE:
            return 0, 0, self.config.swash_neutral_pct if self.config else DEFAULT_SWASH_NEUTRAL_PCT
        return self.relay_left, self.relay_right, self.swash_pct

    def _loop(self, t: float, truth) -> None:
        self.pot_adc = self._pot_average(self._adc_from_angle(truth.articulation_rad))
        self._check_pot()
        self._check_encoders(self._enc_counts(truth))
        if self.state == STATE_ACTIVE and (t - self.last_command_t) * 1000.0 > self.config.command_timeout_ms:
            self._latch(FAULT_TIMEOUT)
            self._safe()
            return
        if self.state != STATE_ACTIVE:
            return
        error = self.target_deg - self.articulation_deg
        th = self.config.threshold_deg
        want = (1, 0) if error > th else (0, 1) if error < -th else (0, 0)
        if want != (self.relay_left, self.relay_right):
            # Against chatter: a relay change waits out the minimum interval,
            # except a change to both-off, which is always allowed at once.
            if want == (0, 0) or (t - self.last_switch_t) * 1000.0 >= self.config.min_switch_interval_ms:
                self.relay_left, self.relay_right = want
                self.relay_switches += 1
                self.last_switch_t = t

    def _pot_average(self, ideal: float) -> float:
        """Algorithm 1's reading: the mean of ``samples`` 10-bit ADC samples of ``ideal`` plus the pot's noise.

        On plain floats (this runs at 100 Hz of every simulated pass): each sample rounded half to
        even and clipped to 0..1023 as ``np.clip(np.round(...))`` does, so the samples are whole
        numbers and their sum is exact in any order, and ``sum / n`` is the double numpy's mean
        gives. A sum of zero (a clipped -0.0 keeps its sign in numpy) and a reading that is not finite go
        through numpy itself.
        """
        rows = self._pot_normals
        if not rows:
            # The loops' samples a block of rows at a time, taken in order: a Generator's array of normals
            # is its draws one after another (row after row), so each row is the draw of ``samples`` a
            # loop made (this generator has no other use: tests/unit/test_fast_paths.py).
            rows += reversed(list(self.rng.standard_normal((_POT_BLOCK_LOOPS, self.samples))))
        z = rows.pop()
        ideal, noise = float(ideal), self.pot_noise
        if not math.isfinite(ideal):  # round() of a NaN raises; numpy's carries it
            return float(np.clip(np.round(ideal + noise * z), 0, 1023).mean())
        # Each sample's ideal + noise z in one array pass (the same product and sum, addition commuting),
        # rounded half to even by np.rint as round() does; whole numbers as floats, summed exactly.
        counts = np.rint(noise * z + ideal).tolist()
        if min(counts) < 0 or max(counts) > 1023:
            counts = [0 if c < 0 else 1023 if c > 1023 else c for c in counts]
        total = sum(counts)
        if total == 0:
            return float(np.clip(np.round(ideal + noise * z), 0, 1023).mean())
        return total / self.samples

    def _check_pot(self) -> None:
        """The articulation from the pot, and FAULT_POT (latched, safe at once) when it is implausible.

        Present while the average is near a rail or, configured, beyond the calibrated range plus
        the margin, or when it jumped further in one loop than the valves can move the joint.
        """
        bad = not POT_RAIL_COUNTS <= self.pot_adc <= 1023 - POT_RAIL_COUNTS
        c = self.config
        if c is not None:
            deg = pot_to_articulation_deg(self.pot_adc, c.pot_centre_count, c.pot_left_slope_deg_per_count,
                                          c.pot_right_slope_deg_per_count)
            prev, self._prev_articulation_deg = self._prev_articulation_deg, deg
            step_max = POT_MAX_RATE_DPS * LOOP_PERIOD_S + POT_RATE_SLACK_DEG
            bad = (bad or abs(deg) > c.max_articulation_deg + POT_MARGIN_DEG
                   or (prev is not None and abs(deg - prev) > step_max))
            self.articulation_deg = deg
        if bad:
            self._latch(FAULT_POT)
            self._safe()
        else:
            self.faults &= ~FAULT_POT

    def _check_encoders(self, counts: tuple[int, int]) -> None:
        """FAULT_ENCODER (latched, safe at once) when a count moves more in one loop than a wheel can."""
        prev, self._prev_counts = self._prev_counts, counts
        if prev is not None and max(abs(counts[0] - prev[0]), abs(counts[1] - prev[1])) > ENCODER_MAX_COUNTS_PER_LOOP:
            self._latch(FAULT_ENCODER)
            self._safe()
        else:
            self.faults &= ~FAULT_ENCODER

    def _telemetry(self, t: float, truth) -> None:
        left, right = self._enc_counts(truth)
        rl, rr, swash = self.outputs()
        throttle = self.throttle_pct if self.state == STATE_ACTIVE else SAFE_THROTTLE_PCT
        self._out += link.encode(link.Telemetry(
            int(round((t - self.boot_t) * 1000.0)), left, right, round(self.pot_adc, 1),
            round(self.articulation_deg, 2), rl, rr, pulse_us(swash), pulse_us(throttle), self.state, self.faults,
            self.latched_faults, self.bad_sentences, self.last_seq, self.relay_switches % 2**32))

    def take_output(self) -> bytes:
        if not self._out:
            return b""  # three physics steps in four send nothing
        out = bytes(self._out)
        self._out.clear()
        return out


def imu_sentence(t: float, imu_id: int, heading_deg: float, gyro_dps, accel_mps2, mag_gauss) -> bytes:
    """One PTRIM sentence as the firmware forwards an IMU: heading, then gyros, accelerometers, magnetometer.

    All body axes x forward, y left, z up. ``gyro_dps`` are the body rates (the
    yaw-rate field repeats the z gyro), ``accel_mps2`` the specific force (at
    rest and level ``(0, 0, +9.81)``), ``mag_gauss`` the field. The caller
    (:meth:`teachrepeat.sim.world.SimWorld._emit_imus`) adds the sensors' noise and biases.
    """
    gx, gy, gz = gyro_dps
    ax, ay, az = accel_mps2
    return link.encode(link.Imu(int(round(t * 1000.0)), imu_id, heading_deg % 360.0, gz,
                                ax, ay, az, gx, gy, gz, *mag_gauss))
