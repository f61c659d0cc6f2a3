"""The navigation controller's firmware, simulated: the same link, the same rules.

Mirrors ``firmware/teachrepeat_nav`` (issue 5) so that a pass against the
simulated rover exercises the very codec and state machine the Arduino runs:
boot sentence, configuration from the profile, command timeout to the safe
state, the articulation loop of the paper's Algorithm 1 as corrected in
DESIGN §5 (left relay when the target is more than E_t left of the measured
angle, right relay when more than E_t right, never both, a minimum switching
interval), servo pulses clamped to the configured limits.
"""

from __future__ import annotations


import numpy as np

from teachrepeat.devices import link
from teachrepeat.devices.link import (FAULT_CONFIG, FAULT_ESTOP, FAULT_TIMEOUT, STATE_ACTIVE, STATE_SAFE,
                                      STATE_UNCONFIGURED, LineFramer)

FW_VERSION = (1, 0, 0)
LOOP_PERIOD_S = 0.01  # the articulation loop runs every 10 ms


def pulse_us(pct: float) -> int:
    """Servo pulse for a position in % of travel: 1000 us at 0 %, 2000 us at 100 %."""
    return int(round(1000.0 + 10.0 * pct))


def pot_to_articulation_deg(adc: float, centre: float, left_slope: float, right_slope: float) -> float:
    """Averaged ADC to articulation (positive LEFT): the reading falls when turning left (paper §2.3)."""
    slope = left_slope if adc < centre else right_slope
    return -(adc - centre) * slope


class SimFirmware:
    """State machine of the navigation controller.

    ``receive(t, data)`` takes host bytes; ``tick(t, truth)`` runs the 10 ms
    loop and returns (relay_left, relay_right, swash_pct) for the hydraulics
    and any bytes to send; telemetry goes out at ``telemetry_rate_hz``.
    """

    def __init__(self, telemetry_rate_hz: float, adc_from_angle, enc_counts, rng: np.random.Generator,
                 samples_averaged: int, pot_noise_count: float) -> None:
        self._framer = LineFramer()
        self._adc_from_angle = adc_from_angle  # true articulation (rad) -> ideal ADC value
        self._enc_counts = enc_counts  # truth -> (left, right) counts
        self.rng = rng
        self.samples = samples_averaged
        self.pot_noise = pot_noise_count
        self.telemetry_period = 1.0 / telemetry_rate_hz
        self.next_telemetry = 0.0
        self.next_loop = 0.0
        self.state = STATE_UNCONFIGURED
        self.faults = FAULT_CONFIG  # booted without a configuration
        self.bad_sentences = 0
        self.last_seq = 0
        self.config = None
        self.target_deg = 0.0
        self.swash_pct = 50.0
        self.throttle_pct = 0.0
        self.relay_left = 0
        self.relay_right = 0
        self.last_switch_t = -1e9
        self.last_command_t = 0.0
        self.pot_adc = 0.0
        self.articulation_deg = 0.0
        self.estop = False
        # CRLF first, as the firmware does: a sentence cut by a reset cannot swallow the boot line.
        self._out = bytearray(b"\r\n" + link.encode(link.Boot(*FW_VERSION, link.PROTOCOL_VERSION, 0)))

    # -- host -> firmware -------------------------------------------------
    def receive(self, t: float, data: bytes) -> None:
        for line in self._framer.feed(data):
            try:
                msg = link.decode(line)
            except link.LinkDecodeError:
                self.bad_sentences += 1
                continue
            name = type(msg).__name__
            if name == "PTRCF":
                self._configure(msg)
            elif name == "PTRCM":
                self._command(t, msg)
            else:
                self.bad_sentences += 1  # a firmware-to-host sentence sent to us

    def _configure(self, cf) -> None:
        # The same ranges as firmware/README.md "Behaviour"; any PTRCF drops to the
        # safe outputs, and a bad one discards the previous configuration.
        ok = (0.0 < cf.pot_centre_count < 1023.0 and 0 < cf.pot_left_slope_deg_per_count <= 1.0
              and 0 < cf.pot_right_slope_deg_per_count <= 1.0 and 0 <= cf.threshold_deg <= 20.0
              and 0 <= cf.min_switch_interval_ms <= 10000 and 20 <= cf.command_timeout_ms <= 10000
              and 0 < cf.max_articulation_deg <= 90.0
              and 0 <= cf.swash_min_pct <= cf.swash_neutral_pct <= cf.swash_max_pct <= 100
              and 0 <= cf.throttle_min_pct <= cf.throttle_max_pct <= 100)
        self.last_seq = cf.seq
        self.config = cf if ok else None
        if ok:
            self.faults &= ~FAULT_CONFIG
        else:
            self.faults |= FAULT_CONFIG
        self._safe()
        self._out += link.encode(link.Ack(cf.seq, 1 if ok else 0))

    def _command(self, t: float, cm) -> None:
        self.last_seq = cm.seq
        accepted = (self.config is not None and cm.enable in (0, 1)
                    and not (cm.enable == 1 and self.estop))
        if accepted:
            self.last_command_t = t
            lim = self.config.max_articulation_deg
            self.target_deg = max(-lim, min(lim, cm.target_articulation_deg))
            self.swash_pct = min(max(cm.swash_pct, self.config.swash_min_pct), self.config.swash_max_pct)
            self.throttle_pct = min(max(cm.throttle_pct, self.config.throttle_min_pct), self.config.throttle_max_pct)
            if cm.enable == 1:
                self.faults &= ~FAULT_TIMEOUT
                self.state = STATE_ACTIVE
            else:
                self._safe()  # keeps FAULT_TIMEOUT: only a fresh enable clears it
        self._out += link.encode(link.Ack(cm.seq, 1 if accepted else 0))

    def _safe(self) -> None:
        self.state = STATE_SAFE if self.config is not None else STATE_UNCONFIGURED
        self.relay_left = self.relay_right = 0

    # -- the 10 ms loop -----------------------------------------------------
    def tick(self, t: float, truth) -> tuple[int, int, float]:
        while self.next_loop <= t:
            self._loop(self.next_loop, truth)
            self.next_loop += LOOP_PERIOD_S
        while self.next_telemetry <= t:
            self._telemetry(self.next_telemetry, truth)
            self.next_telemetry += self.telemetry_period
        return self.outputs()

    def outputs(self) -> tuple[int, int, float]:
        if self.state != STATE_ACTIVE:
            neutral = self.config.swash_neutral_pct if self.config else 50.0
            return 0, 0, neutral
        return self.relay_left, self.relay_right, self.swash_pct

    def _loop(self, t: float, truth) -> None:
        ideal = self._adc_from_angle(truth.articulation_rad)
        # Algorithm 1 averages 20 samples of the 10-bit ADC.
        samples = np.clip(np.round(ideal + self.pot_noise * self.rng.standard_normal(self.samples)), 0, 1023)
        self.pot_adc = float(samples.mean())
        if self.config is not None:
            c = self.config
            self.articulation_deg = pot_to_articulation_deg(self.pot_adc, c.pot_centre_count,
                                                            c.pot_left_slope_deg_per_count,
                                                            c.pot_right_slope_deg_per_count)
        if self.estop:
            self.faults |= FAULT_ESTOP
            self._safe()
            return
        self.faults &= ~FAULT_ESTOP
        if self.state == STATE_ACTIVE and (t - self.last_command_t) * 1000.0 > self.config.command_timeout_ms:
            self.faults |= FAULT_TIMEOUT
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
                self.last_switch_t = t

    def _telemetry(self, t: float, truth) -> None:
        left, right = self._enc_counts(truth)
        rl, rr, swash = self.outputs()
        throttle = self.throttle_pct if self.state == STATE_ACTIVE else (self.config.throttle_min_pct if self.config else 0.0)
        self._out += link.encode(link.Telemetry(
            int(round(t * 1000.0)), left, right, round(self.pot_adc, 1), round(self.articulation_deg, 2),
            rl, rr, pulse_us(swash), pulse_us(throttle), self.state, self.faults, self.bad_sentences,
            self.last_seq))

    def take_output(self) -> bytes:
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
