"""The calibration flows: what to ask the person, what to read from the controller, in what order.

A flow talks to the rover through :class:`CalIO` (the rig's controller link
and, for the RTK method, its GNSS receiver, with the injected clock; the link
read through :class:`~teachrepeat.devices.link.LinkReader`) and to the person
through an :class:`Operator`:

* :class:`ConsoleOperator`: a person at the terminal (typer/rich prompts): every
  step says what to do, every reading can be redone, nothing is written until
  the fit is shown and accepted;
* a scripted person (the simulator's, handed over by the calibration rig for
  ``--sim``): does what is asked with the simulated rover's levers and
  measures with realistic errors.

Each flow returns its raw samples (rows for the samples CSV); the fits are
pure (:mod:`.pot`, :mod:`.encoders`, :mod:`.compass`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np

from teachrepeat.calibrate.compass import ACCEL_MAX_MPS2, GYRO_MAX_DPS, MAG_MAX_GAUSS
from teachrepeat.calibrate.pot import ADC_MAX_COUNT, ADC_MIN_COUNT
from teachrepeat.devices import link
from teachrepeat.devices.telemetry import COUNT_MODULUS
from teachrepeat.devices.nmea import FixQuality
from teachrepeat.errors import DeviceError, TeachRepeatError
from teachrepeat.runtime.ports import step

STEP_COUNTS = 20  # the paper's interval from the centre


class Quit(TeachRepeatError):
    """The person ended the calibration without a result; nothing is written to the profile."""

    exit_code = 1


# -- the rover ---------------------------------------------------------------------
@dataclass
class ImuSample:
    t_s: float
    imu_id: int
    mag: tuple[float, float, float]
    accel: tuple[float, float, float]
    gyro_z_dps: float
    true_heading_rad: float = math.nan


class CalIO:
    """The controller link (and optionally the receiver) as calibration reads them.

    Every wait is "step the clock, then drain the ports" at ``period_s`` (the
    controller's telemetry rate or faster), so the simulator runs as fast as it
    can and a real controller is read as its bytes come.
    """

    def __init__(self, ctrl, clock, gnss=None, reference_heading_rad: Callable[[], float] | None = None,
                 period_s: float = 0.02) -> None:
        self.ctrl, self.clock, self.gnss = ctrl, clock, gnss
        self.reference_heading_rad = reference_heading_rad
        self.period = period_s
        self.reader = link.LinkReader()
        self.telemetry = None
        self.pot_log: list[tuple[float, float]] = []
        self.imu: list[ImuSample] = []
        self.recording_imu = False
        self.imu_phase = "fit"  # the compass samples' phase while recording: "fit" or "check"
        self.fixes: list[tuple[float, float, float, int]] = []
        self.zone = None
        self._nmea = None
        self.t = clock.now()
        self.rejected = 0  # frames dropped as outside the sensors' ranges (telemetry pot, IMU)
        # The rows a flow takes, in order; the service puts a list here that writes each row to the
        # samples file as it is appended, so quitting part-way keeps the field work done.
        self.samples: list[dict] = []

    def pump(self, seconds: float, until: Callable[[], bool] | None = None) -> None:
        end = self.t + seconds
        while self.t < end - 1e-9:
            self.t = step(self.clock, self.t, self.period)
            self._drain()
            if until is not None and until():
                return

    def _drain(self) -> None:
        for msg in self.reader.feed(self.ctrl.read()):
            if isinstance(msg, link.Telemetry):
                # The CRC passes a frame a firmware bug or a reset mid-frame spoiled; one such pot
                # reading in a 1 s mean moves a step by counts, so it is dropped, not averaged.
                if not (ADC_MIN_COUNT <= msg.pot_adc_count <= ADC_MAX_COUNT):
                    self.rejected += 1
                    continue
                self.telemetry = msg
                self.pot_log.append((self.t, msg.pot_adc_count))
                if len(self.pot_log) > 2000:
                    del self.pot_log[:1000]
            elif isinstance(msg, link.Imu) and self.recording_imu:
                if not _imu_in_range(msg):
                    self.rejected += 1
                    continue
                th = self.reference_heading_rad() if self.reference_heading_rad is not None else math.nan
                s = ImuSample(self.t, msg.imu_id, (msg.mag_x_gauss, msg.mag_y_gauss, msg.mag_z_gauss),
                              (msg.accel_x_mps2, msg.accel_y_mps2, msg.accel_z_mps2), msg.gyro_z_dps, th)
                self.imu.append(s)
                # Into the samples (and so the file) as it comes, not when the circle is over: a Ctrl-C
                # or a lost controller two circles in once left no samples file at all.
                self.samples.append(imu_row(self.imu_phase, s))
        if self.gnss is not None:
            self._drain_gnss()

    def _drain_gnss(self) -> None:
        from teachrepeat.devices.nmea import GnssFix, NmeaReader
        from teachrepeat.geo import to_utm, utm_zone_for  # pyproj only when a receiver is read

        if self._nmea is None:
            self._nmea = NmeaReader()
        for msg in self._nmea.feed(self.gnss.read()):
            if isinstance(msg, GnssFix) and msg.has_position:
                if self.zone is None:
                    self.zone = utm_zone_for(msg.lat_deg, msg.lon_deg)
                e, n = to_utm(msg.lat_deg, msg.lon_deg, self.zone)
                self.fixes.append((self.t, e, n, msg.fix_quality))

    def wait_for_controller(self, timeout_s: float = 5.0) -> None:
        self.pump(timeout_s, until=lambda: self.telemetry is not None)
        if self.telemetry is None:
            raise DeviceError(f"no telemetry from the navigation controller within {timeout_s:g} s: is it the right "
                              "port, running teachrepeat firmware?")

    def read_pot(self, seconds: float = 1.0) -> tuple[float, float]:
        """Mean and sd of the (already 20-sample averaged) pot reading over a while, rover standing."""
        t0 = self.t
        self.pump(seconds)
        vals = np.array([v for t, v in self.pot_log if t > t0])
        if len(vals) == 0:
            raise DeviceError("no pot readings from the navigation controller")
        return float(vals.mean()), float(vals.std())

    def counts(self) -> tuple[int, int]:
        """The encoder counts as sent (int32 on the link: take differences with :func:`count_change`)."""
        self.pump(0.2)
        if self.telemetry is None:
            raise DeviceError("no telemetry from the navigation controller")
        return int(self.telemetry.enc_left_count), int(self.telemetry.enc_right_count)

    def position(self, seconds: float = 3.0) -> tuple[float, float, int]:
        """Mean RTK position over a while, standing: (easting, northing, fixes used)."""
        t0 = self.t
        self.pump(seconds)
        fx = [(e, n) for t, e, n, q in self.fixes if t > t0 and q == FixQuality.RTK_FIXED]
        if len(fx) < 3:
            raise DeviceError("fewer than 3 RTK fixed positions while standing: wait for RTK fixed and try again")
        a = np.array(fx)
        return float(a[:, 0].mean()), float(a[:, 1].mean()), len(fx)


def imu_row(phase: str, s: ImuSample) -> dict:
    """One compass samples row (the compass kind's columns) of an IMU sample."""
    return {"phase": phase, "imu": s.imu_id, "t_s": round(s.t_s, 3), "mx": s.mag[0], "my": s.mag[1], "mz": s.mag[2],
            "ax": s.accel[0], "ay": s.accel[1], "az": s.accel[2], "gz_dps": s.gyro_z_dps,
            "true_heading_rad": None if math.isnan(s.true_heading_rad) else round(s.true_heading_rad, 6)}


def _imu_in_range(msg) -> bool:
    """An IMU sentence whose magnetometer and accelerometer are within what the IMU can read."""
    mag = (msg.mag_x_gauss, msg.mag_y_gauss, msg.mag_z_gauss)
    acc = (msg.accel_x_mps2, msg.accel_y_mps2, msg.accel_z_mps2)
    return (all(abs(v) <= MAG_MAX_GAUSS for v in mag) and all(abs(v) <= ACCEL_MAX_MPS2 for v in acc)
            and abs(msg.gyro_z_dps) <= GYRO_MAX_DPS)


def count_change(after: int, before: int) -> int:
    """The change of an int32 encoder count, across its wrap (a long-running controller passes 2^31)."""
    d = (after - before) % COUNT_MODULUS
    return d - COUNT_MODULUS if d >= COUNT_MODULUS // 2 else d


# -- the person ------------------------------------------------------------------------
class Operator(Protocol):
    def tell(self, text: str) -> None: ...

    def act(self, task: str, instruction: str, **kw) -> str: ...  # "ok" | "done" (this side / series) | "quit"

    def measure(self, what: str, prompt: str, default: float | None = None) -> float | None: ...

    def review(self, text: str) -> str: ...  # "keep" | "redo" | "done" | "quit"

    def at_lock(self) -> bool: ...  # the last articulation stopped at full lock (the series is over)

    def accept(self, text: str) -> bool: ...


class ConsoleOperator:
    """A person at the terminal."""

    def __init__(self, console=None, yes: bool = False) -> None:
        from rich.console import Console

        self.console = console or Console(stderr=True)
        self.yes = yes

    def tell(self, text: str) -> None:
        self.console.print(text, markup=False, highlight=False, soft_wrap=True)

    def _ask(self, prompt: str) -> str:
        from rich.prompt import Prompt

        return Prompt.ask(prompt, console=self.console, default="").strip().lower()

    def act(self, task: str, instruction: str, **kw) -> str:
        self.console.print(instruction, style="bold", markup=False, highlight=False)
        ans = self._ask("Enter when done, d when this series is finished, q to quit")
        return {"": "ok", "d": "done", "q": "quit"}.get(ans[:1], "ok")

    def measure(self, what: str, prompt: str, default: float | None = None) -> float | None:
        while True:
            text = self._ask(prompt + (f" [{default:g}]" if default is not None else "") + " (several values are averaged; r redo, q quit)")
            if text == "" and default is not None:
                return default
            if text in ("r", "redo"):
                return None
            if text in ("q", "quit"):
                raise Quit("calibration ended by the operator; nothing written to the profile")
            try:
                vals = [float(x) for x in text.replace(",", " ").split()]
                if vals:
                    return sum(vals) / len(vals)
            except ValueError:
                pass
            self.console.print("  a number please (metres, or degrees with --angle)")

    def review(self, text: str) -> str:
        self.tell(text)
        ans = self._ask("Enter to keep, r to redo this step, d to end the series, q to quit")
        return {"": "keep", "r": "redo", "d": "done", "q": "quit"}.get(ans[:1], "keep")

    def at_lock(self) -> bool:
        return False  # a person at full lock answers "d" (series done) instead

    def accept(self, text: str) -> bool:
        self.tell(text)
        if self.yes:
            return True
        from rich.prompt import Confirm

        return Confirm.ask("Write this into the profile?", console=self.console, default=False)


# -- the flows ----------------------------------------------------------------------------
def _check(ans: str) -> None:
    if ans == "quit":
        raise Quit("calibration ended by the operator; nothing written to the profile")


def pot_flow(io: CalIO, op: Operator, angle_mode: bool, max_steps: int = 15) -> list[dict]:
    """Straight, then 20-count steps left to full lock, then right; each reading paired with Z or the angle."""
    rows = io.samples  # appended as each is taken: the service saves every row at once
    io.wait_for_controller()
    what = "angle_deg" if angle_mode else "z_m"
    prompt = ("Articulation measured with the gauge, degrees" if angle_mode
              else "Z, the distance between the axle centres, m")

    def take(side: str, label: str) -> bool:
        while True:
            adc, sd = io.read_pot(1.0)
            if sd > 2.0:
                op.tell(f"  the reading is moving (sd {sd:.1f} counts): let it settle")
                continue
            if side == "straight":
                val = 0.0
            else:
                val = op.measure(what, f"{label}: reading {adc:.1f}. {prompt}")
                if val is None:
                    continue
            ans = op.review(f"  {label}: ADC {adc:.1f} (sd {sd:.2f})" + ("" if side == "straight" else f", {what} {val:g}"))
            _check(ans)
            if ans == "redo":
                continue
            rows.append({"side": side, "adc": round(adc, 2), "z_m": val if what == "z_m" and side != "straight" else None,
                         "angle_deg": val if (what == "angle_deg" or side == "straight") else None})
            return ans == "done"

    _check(op.act("straight", "Line the rover up straight (a string line along both bodies), valves closed."))
    take("straight", "straight")
    centre = rows[-1]["adc"]
    for side in ("left", "right"):
        _check(op.act("straight", f"Back to straight before the {side} series."))
        for k in range(1, max_steps + 1):
            target = centre - STEP_COUNTS * k if side == "left" else centre + STEP_COUNTS * k
            ans = op.act("articulate", f"Articulate {side.upper()} until the reading is about {target:.0f} "
                         f"(it {'falls' if side == 'left' else 'rises'} turning {side}); stop at full lock.",
                         side=side, target_adc=target)
            _check(ans)
            if ans == "done":
                break
            if take(side, f"{side} step {k}"):
                break
            if op.at_lock():
                break
    return rows


def encoder_flow(io: CalIO, op: Operator, method: str, runs: int, distance_m: float, circumference_m: float) -> list[dict]:
    """Runs of the chosen method; each row: run, left_counts, right_counts, distance_m, revolutions."""
    rows = io.samples  # appended as each is taken: the service saves every row at once
    io.wait_for_controller()
    k = 0
    while k < runs:
        k += 1
        if method == "revolution":
            for wheel in ("left", "right"):
                _check(op.act("lift", f"Lift the {wheel} front wheel clear of the ground and chalk a mark on the tyre by a fixed pointer."))
                c0 = io.counts()
                _check(op.act("revolution", f"Turn the {wheel} wheel forward exactly one revolution, mark to pointer.",
                              wheel=wheel, turns=1.0))
                c1 = io.counts()
                if wheel == "left":
                    left = count_change(c1[0], c0[0])
                else:
                    right = count_change(c1[1], c0[1])
            row = {"run": k, "left_counts": left, "right_counts": right, "distance_m": circumference_m, "revolutions": 1.0}
            label = f"revolution {k}: left {left}, right {right} counts"
        else:
            _check(op.act("mark", f"Run {k}: stand the rover straight at the start mark on hard, level ground."))
            c0 = io.counts()
            p0 = io.position() if method == "rtk" else None
            _check(op.act("drive", f"Drive straight, slowly (about 0.6 m/s), about {distance_m:g} m, and stop.",
                          distance_m=distance_m))
            io.pump(1.0)
            c1 = io.counts()
            if method == "rtk":
                p1 = io.position()
                dist = math.hypot(p1[0] - p0[0], p1[1] - p0[1])
                op.tell(f"  RTK: {dist:.3f} m between the standing positions ({p0[2]} and {p1[2]} fixes)")
            else:
                dist = op.measure("distance_m", f"Run {k}: distance from the start mark to where the front axle stopped, m")
                if dist is None:
                    k -= 1
                    continue
            row = {"run": k, "left_counts": count_change(c1[0], c0[0]), "right_counts": count_change(c1[1], c0[1]),
                   "distance_m": round(dist, 4),
                   "revolutions": None}
            label = f"run {k}: {dist:.3f} m, left {row['left_counts']}, right {row['right_counts']} counts"
        ans = op.review("  " + label)
        _check(ans)
        if ans == "redo":
            k -= 1
            continue
        rows.append(row)
        if ans == "done":
            break
    return rows


def compass_flow(io: CalIO, op: Operator, turns: float = 2.0, check: bool = False) -> list[dict]:
    """Samples from every IMU while the rover is driven in slow circles; with ``check`` a further circle to judge by."""
    io.wait_for_controller()
    rows = io.samples  # CalIO appends each IMU sample as it is read: the service saves every row at once

    def collect(phase: str, n_turns: float, instruction: str) -> None:
        io.imu.clear()
        io.imu_phase, io.recording_imu = phase, True
        try:
            _check(op.act("circle", instruction, turns=n_turns, articulation_deg=30.0, speed_mps=0.4))
        finally:
            io.recording_imu = False

    collect("fit", turns, f"Drive {turns:g} slow full circles (about 0.4 m/s, articulation about 30 degrees) "
                          f"in the open, away from steel; or turn the IMUs by hand through every orientation.")
    if check:
        collect("check", 1.0, "Drive one more slow circle, to check the headings.")
    return rows
