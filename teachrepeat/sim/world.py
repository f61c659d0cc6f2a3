"""The simulated rover as the host sees it: a clock, a GNSS byte stream, a controller byte stream.

:class:`SimWorld` owns the truth (:mod:`.physics`), the receiver (:mod:`.gnss`),
the navigation controller (:mod:`.firmware`) and the IMUs, all from one seed.
:class:`SimClock`, :class:`SimGnssPort` and :class:`SimControllerPort`
implement the runtime's ports, so the loop cannot tell them from the serial
devices: bytes in, bytes out, time from the clock.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from teachrepeat.geo import UtmZone, course_deg_from_heading
from teachrepeat.profile import Profile
from teachrepeat.sim.firmware import SimFirmware, imu_sentence
from teachrepeat.sim.gnss import SimGnss
from teachrepeat.sim.physics import RoverPhysics


@dataclass(frozen=True)
class SimEvent:
    """A scheduled scenario event (issue 3): ``gnss_outage``, ``fix`` or ``slip``."""

    kind: str
    start_s: float
    duration_s: float
    quality: str = ""
    ratio: float = 0.0

    def active(self, t: float) -> bool:
        return self.start_s <= t < self.start_s + self.duration_s


@dataclass(frozen=True)
class SimTruthCalibration:
    """The simulated rover's own pot and encoders (what calibration would find)."""

    pot_centre_count: float
    pot_left_slope_deg_per_count: float
    pot_right_slope_deg_per_count: float
    left_m_per_count: float
    right_m_per_count: float


class SimWorld:
    """Everything physical, stepped at the physics rate up to the clock's time."""

    def __init__(self, profile: Profile, seed: int, start: tuple[float, float, float], zone: UtmZone,
                 events: tuple[SimEvent, ...] = (), manual_driver=None) -> None:
        self.profile = profile
        seeds = np.random.SeedSequence(seed).spawn(6)
        rng_phys, rng_gnss, rng_fw, rng_imu, rng_truth, rng_driver = (np.random.default_rng(s) for s in seeds)
        self.physics = RoverPhysics(profile, rng_phys, start)
        self.gnss = SimGnss(profile.sim, zone, rng_gnss)
        self.truth_cal = SimTruthCalibration(
            profile.pot.centre_count, profile.pot.left_slope_deg_per_count, profile.pot.right_slope_deg_per_count,
            profile.encoders.left_m_per_count, profile.encoders.right_m_per_count)
        self.rng_imu = rng_imu
        self.rng_driver = rng_driver
        self.events = tuple(events)
        self.driver = manual_driver
        cal = self.truth_cal
        self.firmware = SimFirmware(profile.sim.telemetry_rate_hz, self._ideal_adc, self._encoder_counts, rng_fw,
                                    profile.pot.samples_averaged, profile.sim.pot_noise_count)
        n_imu = profile.imu.count
        self.imu_heading_bias_deg = rng_imu.standard_normal(n_imu) * profile.sim.imu_heading_bias_deg
        self.gyro_bias_dps = rng_imu.standard_normal(n_imu) * profile.sim.gyro_bias_dps
        self.t = 0.0
        self.dt = self.physics.dt
        self.next_gnss = 0.0
        self.next_imu = 0.0
        self.gnss_queue: deque[tuple[float, bytes]] = deque()
        self.ctrl_queue: deque[tuple[float, bytes]] = deque()
        self._last_antenna = self.physics.antenna_position()
        del cal

    # -- truth to sensors -------------------------------------------------
    def _ideal_adc(self, articulation_rad: float) -> float:
        c = self.truth_cal
        deg = math.degrees(articulation_rad)
        # Positive (left) articulation lowers the reading (paper §2.3).
        slope = c.pot_left_slope_deg_per_count if deg > 0 else c.pot_right_slope_deg_per_count
        return c.pot_centre_count - deg / slope

    def _encoder_counts(self, truth) -> tuple[int, int]:
        c = self.truth_cal
        return int(math.floor(truth.wheel_left_m / c.left_m_per_count)), int(math.floor(truth.wheel_right_m / c.right_m_per_count))

    def _apply_events(self) -> None:
        t = self.t
        self.gnss.outage = any(e.kind == "gnss_outage" and e.active(t) for e in self.events)
        fixes = [e.quality for e in self.events if e.kind == "fix" and e.active(t)]
        self.gnss.quality_override = fixes[-1] if fixes else None
        slips = [e.ratio for e in self.events if e.kind == "slip" and e.active(t)]
        self.physics.extra_slip = max(slips) if slips else 0.0

    # -- stepping -----------------------------------------------------------
    def advance_to(self, t_target: float) -> None:
        ph = self.physics
        while self.t + 0.5 * self.dt < t_target:
            self._apply_events()
            pose = ph.pose()
            if self.driver is not None:
                ph.set_inputs(*self.driver.act(self.t, pose))
            else:
                ph.set_inputs(*self.firmware.tick(self.t, pose))
                out = self.firmware.take_output()
                if out:
                    self.ctrl_queue.append((self.t, out))
            ph.step()
            self.t = ph.t
            if self.t + 1e-9 >= self.next_gnss:
                ae, an = ph.antenna_position()
                dt_g = 1.0 / self.profile.sim.gnss_rate_hz
                ve, vn = (ae - self._last_antenna[0]) / dt_g, (an - self._last_antenna[1]) / dt_g
                self._last_antenna = (ae, an)
                self.gnss_queue.append(self.gnss.epoch(self.next_gnss, ae, an, ve, vn))
                self.next_gnss += dt_g
            if self.driver is None and self.t + 1e-9 >= self.next_imu:
                self._emit_imus(ph.pose())
                self.next_imu += 1.0 / self.profile.sim.imu_rate_hz

    def _emit_imus(self, pose) -> None:
        sim, imu = self.profile.sim, self.profile.imu
        for i in range(imu.count):
            compass = course_deg_from_heading(pose.heading_rad) - imu.declination_deg
            heading = compass + self.imu_heading_bias_deg[i] + sim.imu_heading_sd_deg * self.rng_imu.standard_normal()
            rate = math.degrees(pose.yaw_rate_radps) + self.gyro_bias_dps[i] + sim.gyro_noise_dps * self.rng_imu.standard_normal()
            mag = self._mag_body(pose)
            self.ctrl_queue.append((self.t, imu_sentence(self.t, i + 1, heading, rate, pose.roll_rad, pose.pitch_rad, mag)))

    def _mag_body(self, pose) -> tuple[float, float, float]:
        """Earth's field in the body frame (x forward, y left, z up), gauss; inclination ~58 deg (Tifton)."""
        f = self.profile.imu.field_gauss
        incl = math.radians(58.0)
        h, z = f * math.cos(incl), -f * math.sin(incl)
        mag_north_yaw = math.radians(90.0 - self.profile.imu.declination_deg)  # ENU yaw of magnetic north
        rel = mag_north_yaw - pose.heading_rad
        return h * math.cos(rel), h * math.sin(rel), z

    def truth(self):
        return self.physics.pose()


class SimClock:
    """Injected clock: ``sleep_until`` advances the simulated world instead of waiting.

    With ``realtime`` it also waits on the wall clock, for watching a pass live.
    """

    def __init__(self, world: SimWorld, realtime: bool = False) -> None:
        self.world = world
        self.realtime = realtime
        self._t = 0.0
        self._wall0 = None

    def now(self) -> float:
        return self._t

    def sleep_until(self, t: float) -> None:
        if t <= self._t:
            return
        if self.realtime:
            import time

            if self._wall0 is None:
                self._wall0 = time.monotonic() - self._t
            delay = self._wall0 + t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        self.world.advance_to(t)
        self._t = t


class _QueuePort:
    def __init__(self, world: SimWorld, queue: deque) -> None:
        self.world = world
        self.queue = queue

    def read(self) -> bytes:
        out = bytearray()
        while self.queue and self.queue[0][0] <= self.world.t + 1e-9:
            out += self.queue.popleft()[1]
        return bytes(out)

    def close(self) -> None:
        pass


class SimGnssPort(_QueuePort):
    """The simulated receiver's serial output."""

    def __init__(self, world: SimWorld) -> None:
        super().__init__(world, world.gnss_queue)


class SimControllerPort(_QueuePort):
    """The simulated navigation controller's serial port, both ways."""

    def __init__(self, world: SimWorld) -> None:
        super().__init__(world, world.ctrl_queue)

    def write(self, data: bytes) -> int:
        self.world.firmware.receive(self.world.t, data)
        return len(data)
