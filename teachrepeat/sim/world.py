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

from teachrepeat.fastnp import dot  # np.dot without its dispatch: the same products
from teachrepeat.geo import UtmZone, course_deg_from_heading
from teachrepeat.profile import Profile
from teachrepeat.sim.firmware import SimFirmware, imu_sentence
from teachrepeat.sim.gnss import SimGnss
from teachrepeat.sim.physics import GRAVITY_MPS2, Field, RoverPhysics, body_to_world
from teachrepeat.sim.rover import rover_truth

@dataclass(frozen=True)
class SimEvent:
    """A scheduled scenario event (issues 3 and 10), active over ``[start_s, start_s + duration_s)``.

    Kinds and their own fields (validated by :func:`teachrepeat.sim.session.load_scenario`):

    * ``gnss_outage``; ``fix`` (``quality``); ``slip`` (``ratio``): the receiver and the ground;
    * ``pot_stuck`` (``adc``): the pot's wiper reads this ADC count (0 or 1023: a broken wire);
    * ``estop`` : the e-stop input is pressed (as short as 0.01 s);
    * ``encoder_glitch`` (``counts``, ``wheel``): that wheel's count jumps by ``counts`` at
      ``start_s`` and stays jumped (or jumps back after ``duration_s``);
    * ``controller_reset`` : the navigation controller reboots at ``start_s`` (no duration);
    * ``valve_stuck`` (``side``): that articulation valve stays open whatever the relays say;
    * ``corrections_outage`` : no RTK corrections reach the receiver (caster, radio or mobile link
      down): GGA's age of differential grows from 1 s, and after ``[sim] rtk_hold_s`` an RTK fixed
      fix falls to RTK float, as a real receiver's does.

    * ``base_moved`` (``east_m``, ``north_m``): the base station stands that far from where it stood
      at the teach (set up on another mark); the base reports its new position (RTCM 1005) and every
      fix the receiver gives moves by the same offset, as RTK positions relative to a base do.

    A ``duration_s`` of infinity means "for the rest of the run" (a broken wire stays broken).
    """

    kind: str
    start_s: float
    duration_s: float = math.inf
    quality: str = ""
    ratio: float = 0.0
    adc: float = 0.0
    counts: int = 0
    wheel: str = "left"
    side: str = ""
    east_m: float = 0.0
    north_m: float = 0.0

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
                 events: tuple[SimEvent, ...] = (), manual_driver=None, firmware=None, field: Field | None = None,
                 field_origin: tuple[float, float] | None = None) -> None:
        """``firmware``: optional factory ``firmware(world, rng) -> controller`` used instead of
        :class:`SimFirmware` (same ``tick``/``take_output``/``receive``; e.g. the real ELF on the
        simulated chip, :mod:`teachrepeat.sim.hil`). It gets the firmware's own random stream.

        ``field``: a scenario's position-fixed ground (:class:`~teachrepeat.sim.physics.Field`), its
        patches placed from ``field_origin`` (easting_m, northing_m: the path's first point; None: where
        the rover starts, which is the path's first point for a pass started on it)."""
        self.profile = profile
        seeds = np.random.SeedSequence(seed).spawn(6)
        rng_phys, rng_gnss, rng_fw, rng_imu, rng_truth, rng_driver = (np.random.default_rng(s) for s in seeds)
        origin = (start[0], start[1]) if field_origin is None else field_origin
        self.physics = RoverPhysics(profile, rng_phys, start, field, origin)
        self.gnss = SimGnss(profile.sim, zone, rng_gnss)
        # The rover's own pot, encoders and magnetometers, not the profile's beliefs (sim/rover.py, issue 6).
        rt = rover_truth(profile, max(profile.imu.count, 2))
        self.truth_cal = SimTruthCalibration(rt.pot_centre_count, rt.pot_left_slope_deg_per_count,
                                             rt.pot_right_slope_deg_per_count, rt.left_m_per_count, rt.right_m_per_count)
        self.magnetometers = rt.magnetometers
        self.rng_mag = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(101,)))
        self.rng_imu = rng_imu
        self.rng_driver = rng_driver
        self.events = tuple(events)
        self._pot_stuck = tuple(e for e in self.events if e.kind == "pot_stuck")
        self._glitches = tuple(e for e in self.events if e.kind == "encoder_glitch")
        self._estops = tuple(e for e in self.events if e.kind == "estop")
        self._resets_pending = sorted(e.start_s for e in self.events if e.kind == "controller_reset")
        self.driver = manual_driver
        if firmware is None:
            self.firmware = SimFirmware(profile.sim.telemetry_rate_hz, self.pot_adc_count, self.encoder_counts, rng_fw,
                                        profile.pot.samples_averaged, profile.sim.pot_noise_count,
                                        estop_pressed=self.estop_pressed, controller_reset=self.take_controller_reset)
        else:
            self.firmware = firmware(self, rng_fw)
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
        self._apply_events()  # the state at t = 0 (a base moved before the run) before anything asks

    # -- truth to sensors: what either firmware (simulated or the real ELF, sim/hil.py) reads -----
    def pot_adc_count(self, articulation_rad: float) -> float:
        """The pot's reading for a true articulation, in ADC counts, before noise and quantisation.

        The rover's own pot (:attr:`truth_cal`), positive (left) articulation lowering the
        reading (paper §2.3). While a ``pot_stuck`` event is active the wiper reads the event's
        count whatever the articulation (a broken wire: 0 or 1023).
        """
        stuck = [e.adc for e in self._pot_stuck if e.active(self.t)]
        if stuck:
            return stuck[-1]
        c = self.truth_cal
        deg = math.degrees(articulation_rad)
        slope = c.pot_left_slope_deg_per_count if deg > 0 else c.pot_right_slope_deg_per_count
        return c.pot_centre_count - deg / slope

    def encoder_counts(self, truth) -> tuple[int, int]:
        """The two front wheels' quadrature counts (left, right) for the distance their treads rolled.

        An ``encoder_glitch`` active at ``truth.t_s`` adds its ``counts`` to its wheel: a burst of
        false edges from a chafed cable, counted by the firmware's decoder like real ones.
        """
        c = self.truth_cal
        left = int(math.floor(truth.wheel_left_m / c.left_m_per_count))
        right = int(math.floor(truth.wheel_right_m / c.right_m_per_count))
        for e in self._glitches:
            if e.active(truth.t_s):
                if e.wheel == "left":
                    left += e.counts
                else:
                    right += e.counts
        return left, right

    def estop_pressed(self, t: float) -> bool:
        """The e-stop input's level at ``t``: pressed while an ``estop`` event is active."""
        return bool(self._estops) and any(e.active(t) for e in self._estops)

    def take_controller_reset(self, t: float) -> bool:
        """True once for each ``controller_reset`` event, at the first call with ``t >= start_s``."""
        if self._resets_pending and self._resets_pending[0] <= t:
            self._resets_pending.pop(0)
            return True
        return False

    def _apply_events(self) -> None:
        if not self.events:  # what the rules below give with no event (every physics step: said at once)
            g = self.gnss
            g.outage, g.quality_override, g.corrections_age_s, g.base_shift_m = False, None, 1.0, (0, 0)
            self.physics.extra_slip, self.physics.stuck_valve = 0.0, 0
            return
        t = self.t
        self.gnss.outage = any(e.kind == "gnss_outage" and e.active(t) for e in self.events)
        fixes = [e.quality for e in self.events if e.kind == "fix" and e.active(t)]
        self.gnss.quality_override = fixes[-1] if fixes else None
        silent = [t - e.start_s for e in self.events if e.kind == "corrections_outage" and e.active(t)]
        self.gnss.corrections_age_s = 1.0 + max(silent) if silent else 1.0
        if silent and max(silent) > self.gnss.sim.rtk_hold_s and \
                (self.gnss.quality_override or self.gnss.sim.fix_quality) == "rtk-fixed":
            self.gnss.quality_override = "rtk-float"
        moved = [e for e in self.events if e.kind == "base_moved" and e.active(t)]
        self.gnss.base_shift_m = (sum(e.east_m for e in moved), sum(e.north_m for e in moved))
        slips = [e.ratio for e in self.events if e.kind == "slip" and e.active(t)]
        self.physics.extra_slip = max(slips) if slips else 0.0
        stuck = [e.side for e in self.events if e.kind == "valve_stuck" and e.active(t)]
        self.physics.stuck_valve = (1 if stuck[-1] == "left" else -1) if stuck else 0

    # -- stepping -----------------------------------------------------------
    def advance_to(self, t_target: float) -> None:
        ph = self.physics
        events = self.events
        if not events and self.t + 0.5 * self.dt < t_target:
            # With no event the rules set the same values at every step, and nothing in the steps
            # below sets them: once for the whole advance is every step's.
            self._apply_events()
        # The simulated firmware reads the truth only when its loop or its telemetry is due (a
        # quarter of the steps): the pose, a terrain evaluation, is made for those steps alone, as
        # its ``needs_truth(t)`` says. A controller without one (the real ELF, sim/hil.py) or a
        # person gets it at every step; whoever wraps the firmware's tick and reads the pose itself
        # (bench/faults.py's recorder) says so through ``needs_truth`` too.
        driver, firmware, half_dt = self.driver, self.firmware, 0.5 * self.dt
        needs_truth = getattr(firmware, "needs_truth", None) if driver is None else None
        # ``t`` is ``self.t`` (set together below; nothing in a step sets the world's time otherwise).
        t, ctrl_queue, set_inputs, step = self.t, self.ctrl_queue, ph.set_inputs, ph.step
        while t + half_dt < t_target:
            if events:
                self._apply_events()
            if driver is not None:
                set_inputs(*driver.act(t, ph.pose()))
            else:
                pose = ph.pose() if needs_truth is None or needs_truth(t) else None
                set_inputs(*firmware.tick(t, pose))
                out = firmware.take_output()
                if out:
                    ctrl_queue.append((t, out))
            step()
            self.t = t = ph.t
            if t + 1e-9 >= self.next_gnss:
                ae, an = ph.antenna_position()
                dt_g = 1.0 / self.profile.sim.gnss_rate_hz
                ve, vn = (ae - self._last_antenna[0]) / dt_g, (an - self._last_antenna[1]) / dt_g
                self._last_antenna = (ae, an)
                self.gnss_queue.append(self.gnss.epoch(self.next_gnss, ae, an, ve, vn))
                self.next_gnss += dt_g
            if self.driver is None and t + 1e-9 >= self.next_imu:
                self._emit_imus(ph.pose())
                self.next_imu += 1.0 / self.profile.sim.imu_rate_hz

    def _emit_imus(self, pose) -> None:
        """One sentence per IMU: compass heading, body-axis gyros, specific force, magnetic field.

        Each IMU (a Phidget 1044 class sensor, paper §2.1) sits on the front body at
        its height and distance ahead of the front axle ([imu]). What it reads is
        what that point of the body really does:

        * gyros: body rates of the roll-pitch-yaw body (x forward, y left, z up),
          ``p = roll_dot + psi_dot sin(pitch)``, ``q = -pitch_dot cos(roll) + psi_dot cos(pitch) sin(roll)``,
          ``r = pitch_dot sin(roll) + psi_dot cos(pitch) cos(roll)``, each the mean over the sample
          interval (the sensor integrates between outputs);
        * accelerometers: specific force ``R^T (a + g z_up)`` with ``a`` the mean acceleration of the
          IMU's own point over the interval: the front axle's velocity (side slip included), the
          lever arm turning with the body, and the mast of the IMU tilting with the ground. At rest
          and level they read ``(0, 0, +9.81)``. The field's heave is not modelled (under
          0.07 m/s^2 for a 5 degree, 12 m wave at 1.2 m/s);
        * noise and constant biases per axis from [sim]: gyro white noise 0.1 deg/s (datasheet
          0.095), bias 0.05 deg/s (datasheet bias instability 0.0042 deg/s, but the turn-on bias
          after a zeroing on a running engine is larger); accelerometer noise 0.15 m/s^2 (the
          sensor alone is 0.0027 m/s^2, 280 ug; on this rover the 20 hp engine, the pump and the
          ground shake the mount, and the part of that vibration that survives the sensor's own
          averaging is what the filter sees as noise), bias 0.01 m/s^2 (what is left after the
          installer levels the IMU on flat ground: 0.06 degrees of tilt).
        """
        sim, imu = self.profile.sim, self.profile.imu
        rng = self.rng_imu
        n = imu.count
        if not hasattr(self, "_imu_bias"):
            # Per IMU: gyro x/y biases (z is gyro_bias_dps, drawn at start) and accelerometer biases.
            self._imu_bias = ((rng.standard_normal((n, 2)) * sim.gyro_bias_dps).tolist(),
                              (rng.standard_normal((n, 3)) * sim.accel_bias_mps2).tolist())
            self._imu_prev = None
        gyro_xy_bias, accel_bias = self._imu_bias
        ph = self.physics
        roll, pitch, psi = pose.roll_rad, pose.pitch_rad, pose.heading_rad
        # The front axle's ground velocity, with the side slip of physics.step.
        beta = -math.radians(sim.side_slip_deg_per_rad) * ph.gamma * min(1.0, abs(ph.v) / 1.2)
        va = (ph.v * math.cos(psi + beta), ph.v * math.sin(psi + beta))
        if ph.field is not None:  # the side-hill creep is the axle's motion too
            va = (va[0] + ph.creep_e, va[1] + ph.creep_n)
        prev = self._imu_prev
        dt = self.t - prev[0] if prev is not None else 0.0
        if prev is not None and dt > 1e-6:
            roll_dot = (roll - prev[1]) / dt
            pitch_dot = (pitch - prev[2]) / dt
            psi_dot = math.remainder(psi - prev[3], 2.0 * math.pi) / dt
        else:
            roll_dot = pitch_dot = 0.0
            psi_dot = pose.yaw_rate_radps
        c, s = math.cos(psi), math.sin(psi)
        sr, cr, sp, cp = math.sin(roll), math.cos(roll), math.sin(pitch), math.cos(pitch)
        R = body_to_world(roll, pitch, psi)  # the sim's own rotations, not the host's levelling (issue 28)
        # In degrees: np.degrees is x * (180 / pi), math.degrees the same product.
        gyro_true_dps = (math.degrees(roll_dot + psi_dot * sp), math.degrees(-pitch_dot * cr + psi_dot * cp * sr),
                         math.degrees(pitch_dot * sr + psi_dot * cp * cr))
        mag = self._mag_body(pose, R)
        velocities = []
        differentiate = prev is not None and dt > 1e-6
        # Each IMU's seven normals (accelerometers, gyros, heading) in one draw: a Generator's
        # array of normals is its scalars one after another (the same ziggurat per value), so
        # these are the values three, three and one draws gave, in the same order.
        zs = rng.standard_normal(7 * n).tolist()
        # Three-vector arithmetic on plain floats, element for element what numpy's would be (each
        # sum and product rounded once, in the same order); the rotations stay numpy's products.
        for i in range(n):
            h = (imu.imu1_height_m, imu.imu2_height_m)[i]
            d = (imu.imu1_ahead_of_front_axle_m, imu.imu2_ahead_of_front_axle_m)[i]
            fwd, lft = d - h * sp, -h * sr  # the IMU's point on the ground plane, body axes
            fwd_dot, lft_dot = -h * cp * pitch_dot, -h * cr * roll_dot
            bx, by = fwd_dot - psi_dot * lft, lft_dot + psi_dot * fwd
            u = (va[0] + c * bx - s * by, va[1] + s * bx + c * by, 0.0)
            velocities.append(u)
            if differentiate:
                u0 = prev[4][i]
                a_w = ((u[0] - u0[0]) / dt, (u[1] - u0[1]) / dt, (u[2] - u0[2]) / dt)
            else:
                a_w = (0.0, 0.0, 0.0)
            specific = dot(R.T, np.array([a_w[0] + 0.0, a_w[1] + 0.0, a_w[2] + GRAVITY_MPS2])).tolist()
            ab, an, z = accel_bias[i], sim.accel_noise_mps2, zs[7 * i:7 * i + 3]
            f_b = (specific[0] + ab[0] + an * z[0], specific[1] + ab[1] + an * z[1], specific[2] + ab[2] + an * z[2])
            gb = (gyro_xy_bias[i][0], gyro_xy_bias[i][1], float(self.gyro_bias_dps[i]))
            gn, z = sim.gyro_noise_dps, zs[7 * i + 3:7 * i + 6]
            gyro = (gyro_true_dps[0] + gb[0] + gn * z[0], gyro_true_dps[1] + gb[1] + gn * z[1],
                    gyro_true_dps[2] + gb[2] + gn * z[2])
            compass = course_deg_from_heading(psi) - sim.field_declination_deg
            heading = compass + self.imu_heading_bias_deg[i] + sim.imu_heading_sd_deg * zs[7 * i + 6]
            self.ctrl_queue.append((self.t, imu_sentence(self.t, i + 1, heading, gyro, f_b,
                                                           self.magnetometers[i].apply(mag, self.rng_mag))))
        self._imu_prev = (self.t, roll, pitch, psi, velocities)

    def _mag_body(self, pose, body_to_world=None) -> tuple[float, float, float]:
        """Earth's field in the body frame (x forward, y left, z up), gauss.

        The field is the place's ([sim] field_*: the WMM at the paper's field), not the
        profile's belief about it, so a wrong declination in the profile is a real error.
        The world field (horizontal towards magnetic north, the rest down) is turned into
        the tilted body: ``m_b = R^T m_w``.
        """
        sim = self.profile.sim
        f = sim.field_strength_gauss
        incl = math.radians(sim.field_dip_deg)
        h, z = f * math.cos(incl), -f * math.sin(incl)
        mag_north_yaw = math.radians(90.0 - sim.field_declination_deg)  # ENU yaw of magnetic north
        if body_to_world is None:
            rel = mag_north_yaw - pose.heading_rad
            return h * math.cos(rel), h * math.sin(rel), z
        m_b = dot(body_to_world.T, np.array([h * math.cos(mag_north_yaw), h * math.sin(mag_north_yaw), z]))
        x, y, z = m_b.tolist()  # the same doubles as float(m_b[i]), without three numpy scalars
        return x, y, z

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
        queue = self.queue
        due = self.world.t + 1e-9
        if not queue or queue[0][0] > due:
            return b""  # nothing due: most reads of one of the two ports
        out = queue.popleft()[1]
        if not queue or queue[0][0] > due:
            return bytes(out)  # one chunk due, given as it is (bytes of bytes is no copy)
        out = bytearray(out)
        while queue and queue[0][0] <= due:
            out += queue.popleft()[1]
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
