"""What a pass, a teach, a spline or a simulation is asked to do: frozen option types built once by the CLI.

Each validates itself when it is built and names the command-line flag in its
message (:class:`~teachrepeat.errors.OptionError`), so no check below the option types
words a message with a flag: below them a message names the quantity (``spacing must be
...``, a :class:`~teachrepeat.errors.ValueRefused`), and a flag appears only as a remedy
(``--accept-undrivable writes it anyway``; ``tests/unit/test_error_types.py``). Values
left ``None`` mean "the profile's".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from teachrepeat.control.trackers import TRACKERS, chassis_of, make_tracker, parameter_text, with_overrides
from teachrepeat.devices.nmea import MIN_QUALITY_NAMES
from teachrepeat.errors import InputFileError, OptionError, ValueRefused
from teachrepeat.logs import check_outputs
from teachrepeat.path import MAX_SPACING_M, MIN_SPACING_M


def _finite(v: float | None) -> bool:
    return v is None or (isinstance(v, (int, float)) and math.isfinite(v))


@dataclass(frozen=True)
class PassOptions:
    """One autonomous pass.

    Attributes
    ----------
    path_file : the path CSV from ``spline`` (``--path``).
    log_file : the run log to write (``--log``); None with ``check``.
    tracker : tracking law name, None for the profile's ``[control] tracker`` (``--tracker``).
    rate_hz : control loop rate, None for the tracker's own (``--rate``), 1-100 Hz.
    lookahead_m : look-ahead distance L overriding the profile's (``--lookahead``), m.
    k : path-error gain K of Eq. 12 overriding the profile's (``--k``).
    speed_mps : target speed overriding the profile's (``--speed``), m/s.
    force : write over an existing ``log_file`` (``--force``); never over the path or the profile.
    accept_base_shift : start although the day's base station is not the teach's (``--accept-base-shift``):
        a safety refusal set aside, so never implied by ``force``, which is about files.
    profile_file : the profile's file, for the run log's header (its name and SHA-256); None when unknown.
    reads : ``(what, file)`` of the other files the command reads (a scenario), never written over.
    join : ``"nearest"``: start wherever the rover stands near the path (``--join``); None: at the path's start.
    resume_log : a stopped pass's run log to continue (``--resume``): ``--join nearest`` no earlier than where
        it stopped (``runtime/join.py``); never written over.
    reverse : drive the path from its end to its start, forward gear (``--reverse``; ``path.reverse_path``,
        applied after the path's checks); the run log's header says ``direction: reverse``.
    check : only check, as the pass's start-up would, never enabling the drive; no run log (``--check``).

    A pass that learns is asked for apart (:class:`LearnOptions`, given to :meth:`resolve`).
    """

    path_file: str
    log_file: str | None
    tracker: str | None = None
    rate_hz: float | None = None
    lookahead_m: float | None = None
    k: float | None = None
    speed_mps: float | None = None
    force: bool = False
    accept_base_shift: bool = False
    profile_file: str | None = None
    reads: tuple[tuple[str, str], ...] = ()
    join: str | None = None
    resume_log: str | None = None
    reverse: bool = False
    check: bool = False

    def __post_init__(self) -> None:
        problems = []
        if self.check and self.log_file is not None:
            problems.append("--check writes nothing: give --log to a pass, not to --check")
        if not self.check and self.log_file is None:
            problems.append("a pass needs --log FILE, the run log to write (or --check, which drives nothing)")
        if self.join is not None and self.join != "nearest":
            problems.append(f"--join takes nearest (the nearest point of the path ahead), got {self.join!r}")
        if self.join is not None and self.resume_log is not None:
            problems.append("--resume joins the nearest point already: give --join or --resume, not both")
        if self.tracker is not None and self.tracker not in TRACKERS:
            problems.append(f"--tracker must be one of {', '.join(TRACKERS)}, got {self.tracker!r}")
        # At least the paper's 1 Hz: the swashplate's speed loop runs on the same ticks, and a probe's
        # --rate 0.1 held full stroke for 10 s (1.75 m/s for a 1.2 target), then sat in the pump's
        # dead band until the stall check stopped the pass.
        if not _finite(self.rate_hz) or (self.rate_hz is not None and not 1.0 <= self.rate_hz <= 100.0):
            problems.append(f"--rate must be between 1 and 100 Hz (the tracking law's rate), got {self.rate_hz:g}")
        if not _finite(self.speed_mps) or (self.speed_mps is not None and not 0.05 <= self.speed_mps <= 5.0):
            problems.append(f"--speed must be between 0.05 and 5 m/s (and at most the profile's "
                            f"max_forward_speed_mps), got {self.speed_mps:g}")
        if not _finite(self.lookahead_m) or (self.lookahead_m is not None and not 0.1 <= self.lookahead_m <= 50.0):
            problems.append(f"--lookahead must be between 0.1 and 50 m, got {self.lookahead_m:g}")
        if not _finite(self.k) or (self.k is not None and not 0.0 <= self.k <= 20.0):
            problems.append(f"--k must be between 0 and 20, got {self.k:g}")
        if problems:
            raise OptionError("\n".join(problems))
        check_outputs([("--log", self.log_file)],
                      [("path file", self.path_file), ("profile", self.profile_file), *self.reads,
                       *((("--resume log", self.resume_log),) if self.resume_log is not None else ())], self.force)

    @property
    def joins(self) -> bool:
        """The pass starts wherever the rover stands near the path (``--join nearest`` or ``--resume``)."""
        return self.join is not None or self.resume_log is not None

    @property
    def overrides(self) -> dict[str, str]:
        """The flags given that override the profile, as written in the run log's header."""
        given = (("--tracker", self.tracker), ("--rate", self.rate_hz), ("--lookahead", self.lookahead_m),
                 ("--k", self.k), ("--speed", self.speed_mps))
        return {flag: f"{v:g}" if isinstance(v, float) else str(v) for flag, v in given if v is not None}

    def resolve(self, profile, learn: "LearnOptions | None" = None) -> "PassPlan":
        """The pass as it will drive: each option given overrides the profile's value, the rest are the profile's.

        Raises
        ------
        OptionError
            every problem at once, a line each: a flag the law does not take (``--k`` with ``preview``),
            or ``--speed`` above the profile's ``[swashplate] max_forward_speed_mps`` (the swashplate is
            at full stroke there: a faster target could only be asked for, never driven).
        TeachRepeatError
            parameters the law refuses once overridden (``trackers.py``).
        """
        name = self.tracker or profile.control.tracker
        takes = TRACKERS[name].takes
        given = {o: v for o, v in (("rate", self.rate_hz), ("lookahead", self.lookahead_m), ("k", self.k))
                 if v is not None}
        whose = "--tracker" if self.tracker is not None else "the profile's [control] tracker"
        problems = []
        for o in given:
            if o not in takes:
                others = [n for n, kind in TRACKERS.items() if o in kind.takes]
                problems.append(f"{_FLAGS[o]} does not apply to the {name} tracker ({whose}): "
                                f"{_and(others)} {'takes' if len(others) == 1 else 'take'} it")
        top = profile.swashplate.max_forward_speed_mps
        if self.speed_mps is not None and self.speed_mps > top + 1e-9:
            problems.append(f"--speed must be at most {top:g} m/s, the profile's [swashplate] max_forward_speed_mps; "
                            f"got {self.speed_mps:g}")
        if problems:
            raise OptionError("\n".join(problems))
        speed = profile.control.target_speed_mps if self.speed_mps is None else self.speed_mps
        params = with_overrides(name, profile.control.params(name), given)
        if learn is not None and self.check:
            raise OptionError("--check drives nothing and so learns nothing: give --learn to a pass, not to --check")
        return PassPlan(options=self, tracker_name=name, tracker_params=params,
                        tracker=make_tracker(name, params, chassis_of(profile), speed),
                        control_rate_hz=params.rate_hz, speed_mps=speed, learn=learn)


@dataclass(frozen=True)
class LearnOptions:
    """A pass that learns (``repeat --learn``): it drives with the path's field memory, ``PATH.learned.csv`` beside
    it (``control/learning.py``, ``learnio.py``), and writes it back updated at its end.

    Attributes
    ----------
    forget : start a new memory instead of the one beside the path (``--forget``).
    """

    forget: bool = False

    @classmethod
    def from_flags(cls, learn: bool, forget: bool) -> "LearnOptions | None":
        """``--learn`` and ``--forget`` as given: None without ``--learn``; ``--forget`` alone refused."""
        if forget and not learn:
            raise OptionError("--forget starts a new memory for --learn: give it with --learn")
        return cls(forget) if learn else None


#: The flag of each override a tracker may take (``control/trackers.py`` TrackerKind.takes).
_FLAGS = {"rate": "--rate", "lookahead": "--lookahead", "k": "--k"}


def _and(names: list[str]) -> str:
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


@dataclass(frozen=True, kw_only=True)
class PassPlan:
    """A pass's options resolved against the profile, once (:meth:`PassOptions.resolve`).

    Attributes
    ----------
    options : what was asked (the files, ``--force``, ``--accept-base-shift``, the overrides given).
    tracker_name : the law that drives, a name of ``control/trackers.py`` TRACKERS.
    tracker_params : its ``[control.<name>]`` table with the overrides applied: every parameter it drives with.
    tracker : the law, built.
    control_rate_hz : the rate it runs at, Hz.
    speed_mps : the pass's target speed, m/s.
    learn : how the pass learns (``repeat --learn``, :class:`LearnOptions`); None: it does not.
    """

    options: PassOptions
    tracker_name: str
    tracker_params: object
    tracker: object
    control_rate_hz: float
    speed_mps: float
    learn: "LearnOptions | None" = None

    def tracker_header(self) -> dict[str, str]:
        """The run log's header lines naming the law and every parameter it used."""
        return {"tracker": self.tracker_name,
                "tracker_parameters": f"[control.{self.tracker_name}] {parameter_text(self.tracker_params)}"}


@dataclass(frozen=True)
class TeachOptions:
    """One teach (``record``).

    Attributes
    ----------
    out_file : waypoint CSV to write (``--out``).
    min_quality : lowest fix kept, one of :data:`MIN_QUALITY_NAMES` (``--min-quality``).
    min_spacing_m : skip fixes closer than this to the last kept one, m (``--min-spacing``).
    duration_s : stop after this long, s; None for no limit (``--duration``).
    force : write over an existing ``out_file`` (and, with ``patch_file``, its stretch file) (``--force``).
    reads : ``(what, file)`` of the files the command reads (profile, route, scenario), never written over.
    patch_file : the waypoint file this teach mends (``--patch``): the teach is recorded to
        :attr:`record_file` and ``out_file`` is the mended teach (``teachrepeat.patch``); None: a teach.
    """

    out_file: str
    min_quality: str = "rtk-float"
    min_spacing_m: float = 0.03
    duration_s: float | None = None
    force: bool = False
    reads: tuple[tuple[str, str], ...] = ()
    patch_file: str | None = None

    @property
    def record_file(self) -> str:
        """Where the recorder writes: ``out_file``, or with ``patch_file`` the stretch beside it (``NEW.stretch.csv``)."""
        if self.patch_file is None:
            return self.out_file
        from teachrepeat.patch import stretch_file

        return str(stretch_file(self.out_file))

    def __post_init__(self) -> None:
        problems = []
        if self.min_quality not in MIN_QUALITY_NAMES:
            problems.append(f"--min-quality must be one of {', '.join(MIN_QUALITY_NAMES)}, got {self.min_quality!r}")
        if self.duration_s is not None and not (_finite(self.duration_s) and self.duration_s > 0):
            problems.append("--duration must be a number of seconds more than 0")
        if not (_finite(self.min_spacing_m) and self.min_spacing_m >= 0):
            problems.append("--min-spacing must be 0 or more metres")
        if problems:
            raise OptionError("\n".join(problems))
        if self.patch_file is None:
            check_outputs([("--out", self.out_file)], self.reads, self.force)
        else:
            check_outputs([("--out", self.out_file), ("the stretch (--out's .stretch.csv)", self.record_file)],
                          [*self.reads, ("--patch waypoints", self.patch_file)], self.force)


#: Largest ``spline --offset-m`` either way, m: a few beds over; farther is another field, to be taught.
MAX_OFFSET_M = 50.0


@dataclass(frozen=True)
class SplineOptions:
    """One ``spline``: waypoints to a path (``pathio.spline_waypoints`` does the work).

    Attributes
    ----------
    waypoints_file : waypoint CSV from ``record``.
    out_file : path CSV to write (``--out``).
    spacing_m : path sample spacing, m (``--spacing``), between ``path.MIN_SPACING_M`` and ``MAX_SPACING_M``.
    smoothing_m : RMS distance the curve may keep from the waypoints, m, 0 or more (``--smoothing``).
    force : write over an existing ``out_file`` (``--force``); never over the waypoints or one of ``reads``.
    accept_undrivable : write a path the rover cannot drive, each place named in its header (``--accept-undrivable``).
    reads : ``(what, file)`` of the other files the command reads (the profile), never written over.
    offset_m : the path moved this far right of its direction of travel (negative: left), m (``--offset-m``),
        at most :data:`MAX_OFFSET_M` either way; 0: the taught path.
    """

    waypoints_file: str
    out_file: str
    spacing_m: float = 0.1
    smoothing_m: float = 0.02
    force: bool = False
    accept_undrivable: bool = False
    reads: tuple[tuple[str, str], ...] = ()
    offset_m: float = 0.0

    def __post_init__(self) -> None:
        problems = []
        if not (_finite(self.spacing_m) and MIN_SPACING_M <= self.spacing_m <= MAX_SPACING_M):
            problems.append(f"--spacing must be >= {MIN_SPACING_M:g} and <= {MAX_SPACING_M:g} m, got {self.spacing_m}")
        if not (_finite(self.smoothing_m) and self.smoothing_m >= 0.0):
            problems.append(f"--smoothing must be >= 0 m, got {self.smoothing_m}")
        if not (_finite(self.offset_m) and abs(self.offset_m) <= MAX_OFFSET_M):
            problems.append(f"--offset-m must be between -{MAX_OFFSET_M:g} and {MAX_OFFSET_M:g} m (right of the "
                            f"direction of travel; negative: left), got {self.offset_m}")
        if problems:
            raise OptionError("\n".join(problems))


@dataclass(frozen=True)
class SimOptions:
    """The simulated rover (``--sim``).

    Attributes
    ----------
    seed : seed of every random generator of the run (``--seed``).
    scenario_file : ``--sim-scenario`` TOML ([sim] overlay and [[events]]), or None.
    realtime : run at wall-clock speed (``--realtime``).
    route_file : for a teach, a CSV of lat_deg, lon_deg to drive (``--route``); None for the paper's field.
    hil : the real firmware on the simulated chip steers (``--hil``).
    hil_elf, hil_harness : the firmware ELF and the simavr harness for ``--hil``; None for the checkout's.
    start_s_m, start_offset_m, start_heading_deg : for a pass, where the simulated rover stands: at arc length
        ``start_s_m`` of the path, ``start_offset_m`` to its left (negative: right), facing ``start_heading_deg``
        left of its direction (``--sim-start-s-m``, ``--sim-start-offset-m``, ``--sim-start-heading-deg``);
        None each: 0 (the path's start, on it, along it; ``sim/rig.py`` sim_start).
    """

    seed: int = 1
    scenario_file: str | None = None
    realtime: bool = False
    route_file: str | None = None
    hil: bool = False
    hil_elf: str | None = None
    hil_harness: str | None = None
    start_s_m: float | None = None
    start_offset_m: float | None = None
    start_heading_deg: float | None = None

    def __post_init__(self) -> None:
        if not 0 <= self.seed < 2**32:
            raise OptionError(f"--seed must be between 0 and {2**32 - 1}, got {self.seed}")
        for flag, v, lim in (("--sim-start-s-m", self.start_s_m, 1e6), ("--sim-start-offset-m", self.start_offset_m, 100.0),
                             ("--sim-start-heading-deg", self.start_heading_deg, 180.0)):
            if not _finite(v) or (v is not None and not -lim <= v <= lim):
                raise OptionError(f"{flag} must be a number between {-lim:g} and {lim:g}, got {v}")
        if self.start_s_m is not None and self.start_s_m < 0:
            raise OptionError(f"--sim-start-s-m must be 0 or more metres along the path, got {self.start_s_m:g}")

    @property
    def placed(self) -> bool:
        """A start was given (``--sim-start-*``)."""
        return any(v is not None for v in (self.start_s_m, self.start_offset_m, self.start_heading_deg))


@dataclass(frozen=True)
class DeviceOptions:
    """Serial devices of the real rover (``--gnss``, ``--controller``); bauds None for the profile's."""

    gnss_port: str | None = None
    gnss_baud: int | None = None
    controller_port: str | None = None
    controller_baud: int | None = None

    def __post_init__(self) -> None:
        for flag, baud in (("--baud", self.gnss_baud), ("--controller-baud", self.controller_baud)):
            if baud is not None and not 300 <= baud <= 4_000_000:
                raise OptionError(f"{flag} must be a serial bit rate between 300 and 4000000, got {baud}")


@dataclass(frozen=True)
class NtripOptions:
    """RTK corrections from an NTRIP caster (``--ntrip``, ``--ntrip-password-file``, ``TEACHREPEAT_NTRIP_PASSWORD``).

    The password is kept out of ``repr`` and ``str``: ``str()`` is the URL as shown everywhere,
    ``ntrip://USER@HOST:PORT/MOUNT``.

    Attributes
    ----------
    url : the caster and mountpoint (:class:`~teachrepeat.devices.ntrip.NtripUrl`).
    password : the caster's password for ``url.user``.
    """

    url: object
    password: str = field(repr=False)

    def __str__(self) -> str:
        return str(self.url)

    @classmethod
    def from_flags(cls, ntrip: str, password_file: str | None, environ) -> "NtripOptions":
        """Built from ``--ntrip URL``, ``--ntrip-password-file`` (first) or ``TEACHREPEAT_NTRIP_PASSWORD``.

        The URL's and the password file's problems come back as :class:`OptionError` naming the flag.
        """
        from teachrepeat.devices.ntrip import PASSWORD_ENV, parse_ntrip_url, read_password_file

        try:
            url = parse_ntrip_url(ntrip)
        except ValueRefused as exc:
            raise OptionError(f"--ntrip: {exc}") from None
        if password_file is not None:
            try:
                password = read_password_file(password_file)
            except InputFileError as exc:
                raise OptionError(f"--ntrip-password-file {exc}") from None
        else:
            password = environ.get(PASSWORD_ENV, "")
            if not password:
                raise OptionError(f"--ntrip needs the caster's password: set {PASSWORD_ENV} or give "
                                  "--ntrip-password-file FILE (mode 600)")
        return cls(url, password)

    def auth(self):
        """The :class:`~teachrepeat.devices.ntrip.NtripAuth` the relay connects with."""
        from teachrepeat.devices.ntrip import NtripAuth

        return NtripAuth(self.url, self.password)
