"""Scenario files: one co-simulation run (trim segments, initial state, current, master, controller).

A scenario is a TOML file (read with :mod:`tomllib`) such as ``scenarios/s_manoeuvre.toml``
(Table I of Silvestre, Pascoal & Kaminer 2002).  Every key carries its unit in its name;
the loaded :class:`Scenario` holds SI values (m, s, m/s, rad, rad/s).  Signs and frames are
those of :mod:`gsfmu.conventions` (NED, z down, gamma > 0 climbs).

Schema (``[[segment]]`` is an array of tables, one per trim segment, in time order; key
paths in messages count segments from 0, like the TrajectoryReference FMU's parameters)::

    ===========================  =======  ======  ====================  =====================================
    key                          type     unit    default               allowed
    ===========================  =======  ======  ====================  =====================================
    name                         string   -       the file's stem       letters, digits, ``_ . -``; <= 64 chars,
                                                                        starting with a letter or digit
    description                  string   -       ""                    any
    stop_time_s                  number   s       required              > the last segment's start_s
    [[segment]]                  array    -       required              >= 1 tables, any number (up to 16
                                                                        go to the reference FMU as inline
                                                                        segment[k].* parameters, more as
                                                                        its segment_table String)
    segment[k].start_s           number   s       required              segment[0]: exactly 0; then strictly
                                                                        increasing (each segment lasts until
                                                                        the next starts, the last until
                                                                        stop_time_s: no gap, no overlap)
    segment[k].speed_m_s         number   m/s     required              > 0
    segment[k].yaw_rate_deg_s    number   deg/s   required              finite (> 0 turns to starboard)
    segment[k].gamma_deg         number   deg     required              |gamma| < 90 (> 0 climbs)
    [initial]                    table    -       {}                    vehicle initial conditions
    initial.position_m           array    m       reference.position_m  3 finite numbers, NED [x, y, z]
    initial.heading_deg          number   deg     (unset)               finite; unset: the first segment's
                                                                        trim heading at the reference start,
                                                                        reference.course_deg minus the trim's
                                                                        course offset (resolved by the master)
    initial.speed_m_s            number   m/s     segment[0].speed_m_s  > 0
    [reference]                  table    -       {}                    where the reference path starts
    reference.position_m         array    m       [0, 0, 0]             3 finite numbers, NED [x, y, z]
    reference.course_deg         number   deg     0                     finite (NED, 0 = north)
    reference.transition_s       number   s       0                     >= 0 and <= every segment[k]'s
                                                                        duration, k >= 1 (to the next
                                                                        start_s); > 0: at each joint the
                                                                        reference ramps linearly from the
                                                                        old segment's eta to the new one's
                                                                        over this time, instead of a step
                                                                        (:class:`SegmentReference`)
    [current]                    table    -       no current            constant ocean current
    current.speed_m_s            number   m/s     0                     >= 0 (horizontal speed)
    current.direction_deg        number   deg     0                     finite; the NED direction the
                                                                        current flows to (90 = to the east)
    current.w_body_m_s           number   m/s     0                     finite; body z-axis component (> 0
                                                                        down), :class:`OceanCurrent` ``w``
    [master]                     table    -       {}                    co-simulation master settings
    master.mode                  string   -       "variable"            "fixed", "variable" or "limit" (each
                                                                        step the controller's max_step)
    master.step_s                number   s       0.01                  > 0, <= stop_time_s; the fixed step
                                                                        (fixed), the initial step (variable:
                                                                        min_step_s <= step_s <= max_step_s)
    master.error_estimate        string   -       "extrapolation"       variable mode's local error estimate:
                                                                        "extrapolation" (of the coupled
                                                                        signals, one doStep per step) or
                                                                        "step-doubling" (three doSteps)
    master.rtol                  number   -       1e-4                  0 < rtol < 1 (variable mode; on the
                                                                        velocities, not on positions/angles)
    master.atol_m                number   m       1e-3                  > 0, on positions (step doubling)
    master.atol_rad              number   rad     1e-3                  > 0, on Euler angles (step doubling)
    master.atol_m_s              number   m/s     1e-3                  > 0, on body linear velocities
    master.atol_rad_s            number   rad/s   1e-3                  > 0, on body angular velocities
    master.atol_cmd_rad          number   rad     1e-2                  > 0, on the plane and rudder commands
                                                                        (extrapolation)
    master.atol_cmd_rpm          number   rpm     10                    > 0, on the propeller command
                                                                        (extrapolation)
    master.min_step_s            number   s       1e-3                  > 0, <= max_step_s
    master.max_step_s            number   s       0.5                   > 0
    master.input_extrapolation   string   -       "linear"              "linear" or "hold": how the plant
                                                                        continues the commands between
                                                                        communication points (AuvPlant
                                                                        parameter input.extrapolation)
    [plant]                      table    -       {}                    the plant's options
    plant.max_substep_s          number   s       0.2                   in (0, 1]; the plant's largest RK4 substep
    plant.actuators              table    -       off                   actuator dynamics (:mod:`gsfmu.model.actuators`)
    plant.actuators.enabled      boolean  -       false                 true: first-order servos, rate-limited
    plant.actuators.fin_time_constant_s  number  s  0.1                 > 0 (the four control surfaces)
    plant.actuators.fin_rate_limit_deg_s  number  deg/s  40             >= 0 (0: no rate limit)
    plant.actuators.propeller_time_constant_s  number  s  0.1           > 0
    plant.actuators.propeller_rate_limit_rpm_s  number  rpm/s  0        >= 0 (0: no rate limit)
    [controller]                 table    -       {}                    controller settings
    controller.gain_table        string   -       "auto"                "auto" (design the paper's table) or
                                                                        the path of a gain-table JSON file,
                                                                        relative to the scenario file
    controller.schedule_on       string   -       "measured"            "measured" or "reference"
    controller.anti_windup       boolean  -       true                  true or false
    controller.derivative        string   -       "difference"          "difference" or "kinematic": the
                                                                        discrete law's derivative path
                                                                        (:mod:`gsfmu.control.controller`)
    controller.feedback          string   -       "state"               "state" (the full state, eq. 70) or
                                                                        "output" (the dynamic controller of
                                                                        section 5.1 without body velocities,
                                                                        :mod:`gsfmu.control.dynamic_controller`;
                                                                        "auto": observer-based on the default
                                                                        table; schedule_on = "reference" and
                                                                        "difference" only, no actuators)
    [sensors]                    table    -       exact measurements    white Gaussian noise on the
                                                                        controller's measured inputs
                                                                        (:mod:`gsfmu.model.sensors`)
    sensors.velocity_std_m_s     number   m/s     0                     >= 0; body velocities (DVL)
    sensors.rate_std_deg_s       number   deg/s   0                     >= 0; angular rates (gyros)
    sensors.position_std_m       number   m       0                     >= 0; north and east (USBL/LBL)
    sensors.depth_std_m          number   m       0                     >= 0; depth (pressure sensor)
    sensors.roll_pitch_std_deg   number   deg     0                     >= 0; roll and pitch (AHRS)
    sensors.heading_std_deg      number   deg     0                     >= 0; heading (AHRS)
    sensors.seed                 integer  -       0                     0..2147483647
    [targets]                    table    -       {}                    what the run should achieve (reported
                                                                        by ``gsfmu run``; enforced by
                                                                        ``gsfmu run --check``: status 3)
    targets.end_error_m          number   m       0.05                  > 0, or an array of one such number
                                 or array                               per segment: |p - p_R| at the end of
                                                                        each segment
    [output]                     table    -       {}                    what the run writes
    output.format                string   -       "csv"                 "csv" (results.csv) or "binary"
                                                                        (results.f64 + results.columns.json,
                                                                        :mod:`gsfmu.results.files`; for long runs)
    output.interval_s            number   s       0                     >= 0; the least time between two
                                                                        rows of the results file (0: every
                                                                        communication point); the summary's
                                                                        figures of merit still use every point
    ===========================  =======  ======  ====================  =====================================

Numbers may be TOML integers or floats; booleans are not numbers, NaN and inf are
rejected.  Unknown keys (typos) are errors at every level.  ``rtol``, the ``atol_*``,
``min_step_s`` and ``max_step_s`` are checked in every mode; limit mode steps at the
controller's announced ``max_step`` (its h_max for the plant's coupling), at most ``max_step_s``,
without error control (for long missions).  The gain-table file's existence is checked when it is loaded
(:func:`gsfmu.scenario.envelope.load_gain_table`), not by the parser.

Every problem raises one :class:`ScenarioError` naming the file, the key path, the bad
value and what is allowed, e.g. ``scenarios/x.toml: segment[2].start_s = 50.0: segments
must be in increasing start time (previous starts at 60.0 s)``.
"""
from __future__ import annotations

import math
import re
from collections.abc import Mapping
import dataclasses
import hashlib
from dataclasses import dataclass, field
from pathlib import Path

from gsfmu.control.controller import DERIVATIVES, SCHEDULE_ON
from gsfmu.guidance.reference import Segment, SegmentReference
from gsfmu.model.actuators import ActuatorParams
from gsfmu.model.sensors import SensorNoise
from gsfmu.model.trim import Eta
from gsfmu.model.vehicle import OceanCurrent
from gsfmu.scenario.plant import MAX_SUBSTEP, parse_plant
from gsfmu.scenario.sensors import parse_sensors
from gsfmu.scenario.schema import REQUIRED, Reader, SchemaError, kind, read_utf8, show, toml_document

MODES = ("fixed", "variable", "limit")
INPUT_EXTRAPOLATION = {"linear": 1, "hold": 0}   # master.input_extrapolation -> AuvPlant input.extrapolation
ERROR_ESTIMATES = ("extrapolation", "step-doubling")
AUTO = "auto"

NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
_TOP_KEYS = ("name", "description", "stop_time_s", "segment", "initial", "reference", "current", "master",
             "controller", "targets", "output", "plant", "sensors")
OUTPUT_FORMATS = ("csv", "binary")
_OUTPUT_KEYS = ("format", "interval_s")
_SEGMENT_KEYS = ("start_s", "speed_m_s", "yaw_rate_deg_s", "gamma_deg")
_INITIAL_KEYS = ("position_m", "heading_deg", "speed_m_s")
_REFERENCE_KEYS = ("position_m", "course_deg", "transition_s")
_CURRENT_KEYS = ("speed_m_s", "direction_deg", "w_body_m_s")
MASTER_KEYS = ("mode", "step_s", "error_estimate", "rtol", "atol_m", "atol_rad", "atol_m_s", "atol_rad_s",
                "atol_cmd_rad", "atol_cmd_rpm", "min_step_s", "max_step_s", "input_extrapolation")
_CONTROLLER_KEYS = ("gain_table", "schedule_on", "anti_windup", "derivative", "feedback")
FEEDBACKS = ("state", "output")
_TARGET_KEYS = ("end_error_m",)
END_ERROR_TARGET = 0.05      # m, targets.end_error_m's default (the project's target for Table I's segments)


class ScenarioError(SchemaError):
    """A scenario file cannot be read or breaks the schema; ``source`` and ``key`` name where."""


@dataclass(frozen=True)
class InitialConditions:
    """Vehicle initial conditions, SI.  ``heading`` None: the first segment's trim heading at
    the reference start (reference course minus the trim's course offset)."""
    position: tuple[float, float, float]  # m, NED
    heading: float | None                 # rad, or None
    speed: float                          # m/s


@dataclass(frozen=True)
class ReferenceStart:
    """Position (m, NED) and course (rad) of the reference at the first segment's start, and
    the duration (s) of the linear ramps at the joints (0: steps; see
    :class:`gsfmu.guidance.reference.SegmentReference`)."""
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m, NED
    course: float = 0.0                   # rad
    transition: float = 0.0               # s


@dataclass(frozen=True)
class MasterSettings:
    """Co-simulation master: ``mode`` "fixed" (step ``step``), "limit" (the controller's
    max_step) or "variable" (initial step ``step``, local error from ``error_estimate``,
    tolerances ``rtol`` (velocities), ``atol`` (positions, m), ``atol_angle`` (Euler angles,
    rad), ``atol_velocity`` (m/s),
    ``atol_rate`` (rad/s), ``atol_command_angle`` (surface commands, rad) and
    ``atol_command_speed`` (propeller command, rpm), steps within [min_step, max_step]), SI;
    ``input_extrapolation`` "linear" or "hold" (the plant's input.extrapolation 1 / 0).
    ``dataclasses.asdict`` gives the master dict of :func:`gsfmu.cosim.wiring.make_algorithm` and
    :func:`gsfmu.cosim.run.run`."""
    mode: str = "variable"                # "fixed" or "variable"
    step: float = 0.01                    # s, fixed or initial step
    rtol: float = 1e-4                    # relative tolerance (velocities)
    atol: float = 1e-3                    # m (positions)
    atol_angle: float = 1e-3              # rad (Euler angles)
    atol_velocity: float = 1e-3           # m/s
    atol_rate: float = 1e-3               # rad/s
    min_step: float = 1e-3                # s
    max_step: float = 0.5                 # s
    input_extrapolation: str = "linear"   # "linear" or "hold"
    error_estimate: str = "extrapolation"  # "extrapolation" or "step-doubling"
    atol_command_angle: float = 1e-2      # rad (surface commands)
    atol_command_speed: float = 10.0      # rpm (propeller command)

    def as_toml(self) -> dict:
        """The settings under their ``[master]`` keys (:data:`MASTER_FIELDS`), in the file's
        units: what summary.json and the report show."""
        return {key: getattr(self, field) for key, field in MASTER_FIELDS.items()}


# [master] key -> MasterSettings field (the TOML's names carry their units; the fields are SI)
MASTER_FIELDS = {"mode": "mode", "step_s": "step", "error_estimate": "error_estimate", "rtol": "rtol",
                 "atol_m": "atol", "atol_rad": "atol_angle", "atol_m_s": "atol_velocity",
                 "atol_rad_s": "atol_rate", "atol_cmd_rad": "atol_command_angle",
                 "atol_cmd_rpm": "atol_command_speed", "min_step_s": "min_step", "max_step_s": "max_step",
                 "input_extrapolation": "input_extrapolation"}


@dataclass(frozen=True)
class ControllerSettings:
    """``gain_table`` None: "auto" (design the paper's table); else the resolved file path."""
    gain_table: Path | None = None        # resolved path, None for "auto"
    schedule_on: str = "measured"         # "measured" or "reference"
    anti_windup: bool = True              # saturate the integrated commands
    derivative: str = "difference"        # the discrete law's derivative path: "difference" or "kinematic"
    feedback: str = "state"               # FEEDBACKS: the state-feedback law or the dynamic (output) controller


@dataclass(frozen=True)
class OutputSettings:
    """What a run writes: ``format`` "csv" (results.csv) or "binary" (results.f64 with
    results.columns.json, :mod:`gsfmu.results.files`); ``interval`` (s) the least time between
    two rows (0: every communication point)."""
    format: str = "csv"           # "csv" or "binary"
    interval: float = 0.0         # s, least time between two rows (0: every communication point)


@dataclass(frozen=True)
class Scenario:
    """A loaded scenario, SI units.  ``segments`` carry no course offsets (0.0): add them
    with :func:`gsfmu.guidance.reference.course_offsets` before building the reference."""
    name: str                             # scenario name
    description: str                      # free text
    stop_time: float                      # s
    segments: tuple[Segment, ...]         # the trim segments, course offsets 0.0
    initial: InitialConditions            # vehicle initial conditions
    reference_start: ReferenceStart       # where the reference starts
    current: OceanCurrent                 # constant ocean current
    master: MasterSettings                # master settings
    controller: ControllerSettings        # controller settings
    source: str = "<string>"              # file path or "<string>", for messages
    end_error_targets: tuple[float, ...] = ()    # m, per segment (targets.end_error_m)
    output: OutputSettings = OutputSettings()      # what the run writes ([output])
    actuators: ActuatorParams | None = None        # [plant.actuators] when enabled, else None
    max_substep: float = MAX_SUBSTEP               # s, plant.max_substep_s
    sensors: SensorNoise = SensorNoise()           # [sensors]: the noise on the controller's measurements
    # Left out of ==, which compares what the scenario says, not where it was read from.
    source_sha256: str | None = field(default=None, compare=False)   # of the file load_scenario read; else None

    def end_error_target(self, k: int) -> float:
        """The target |p - p_R| at the end of segment k, m."""
        return self.end_error_targets[k] if k < len(self.end_error_targets) else END_ERROR_TARGET

    # Flat views, for callers that do not want the nested settings.
    @property
    def reference_position(self) -> tuple[float, float, float]:
        return self.reference_start.position

    @property
    def reference_course(self) -> float:
        return self.reference_start.course

    @property
    def initial_position(self) -> tuple[float, float, float]:
        return self.initial.position

    @property
    def initial_heading(self) -> float | None:
        return self.initial.heading

    @property
    def gain_table(self) -> Path | None:
        return self.controller.gain_table

    @property
    def schedule_on(self) -> str:
        return self.controller.schedule_on

    @property
    def anti_windup(self) -> bool:
        return self.controller.anti_windup

    def spans(self) -> list[tuple[float, float]]:
        """(start, end) of every segment, s; the last ends at the stop time."""
        starts = [s.t_start for s in self.segments]
        return list(zip(starts, starts[1:] + [self.stop_time]))

    def reference(self, segments=None) -> SegmentReference:
        """The segment reference from the scenario's start; pass ``segments`` with course
        offsets (``course_offsets(scenario.segments, vehicle)``) for the trim headings."""
        return SegmentReference(self.segments if segments is None else segments,
                                p0=self.reference_start.position, course0=self.reference_start.course,
                                transition=self.reference_start.transition)


# --------------------------------------------------------------------------- parsing

def _segments(top: Reader) -> list[Segment]:
    raw = top.get("segment", REQUIRED)
    if isinstance(raw, Mapping):
        top.fail("segment", "must be an array of tables: write [[segment]] (two brackets) for each segment")
    if not isinstance(raw, (list, tuple)):
        top.fail("segment", f"must be an array of tables ([[segment]]), got {kind(raw)}", raw)
    if not raw:
        top.fail("segment", "at least one [[segment]] is required")
    out, prev = [], None
    for k, item in enumerate(raw):
        path = f"segment[{k}]"
        if not isinstance(item, Mapping):
            raise ScenarioError(f"{top.source}: {path} = {show(item)}: must be a table with keys "
                                f"{', '.join(_SEGMENT_KEYS)}, got {kind(item)}", top.source, path)
        seg = Reader(top.source, item, path, _SEGMENT_KEYS, top.error)
        t = seg.number("start_s", unit="s")
        V = seg.number("speed_m_s", unit="m/s")
        yaw = seg.number("yaw_rate_deg_s", unit="deg/s")
        gamma = seg.number("gamma_deg", unit="deg")
        if k == 0 and t != 0.0:
            seg.fail("start_s", "the first segment must start at 0.0 s (a later start would leave a gap "
                     "without reference)", t)
        if prev is not None and t == prev:
            seg.fail("start_s", f"starts at the same time as segment[{k - 1}]; segments must be in strictly "
                     "increasing start time (each lasts until the next starts)", t)
        if prev is not None and t < prev:
            seg.fail("start_s", f"segments must be in increasing start time (previous starts at {prev!r} s)", t)
        if V <= 0.0:
            seg.fail("speed_m_s", "must be > 0 m/s", V)
        if abs(gamma) >= 90.0:
            seg.fail("gamma_deg", "must satisfy |gamma| < 90 deg", gamma)
        try:
            eta = Eta.from_paper_units(V, yaw, gamma)
        except ValueError as exc:                       # e.g. a yaw rate so large its radians overflow
            raise ScenarioError(f"{top.source}: {path}: {exc}", top.source, path) from None
        out.append(Segment(t, eta))
        prev = t
    return out


def parse_master(top: Reader, stop_time: float) -> MasterSettings:
    """The ``[master]`` table as :class:`MasterSettings` (defaults for missing keys), validated.

    Parameters
    ----------
    top : Reader
        The scenario document's top-level reader.
    stop_time : float
        The scenario's stop time, s (bounds the step).

    Returns
    -------
    MasterSettings

    Raises
    ------
    ScenarioError
        A key is unknown, of the wrong type or out of range.
    """
    m = top.subtable("master", MASTER_KEYS)
    d = MasterSettings()
    mode = m.choice("mode", d.mode, MODES)
    step = m.number("step_s", d.step, "s")
    rtol = m.number("rtol", d.rtol)
    atol = m.number("atol_m", d.atol, "m")
    atol_angle = m.number("atol_rad", d.atol_angle, "rad")
    atol_velocity = m.number("atol_m_s", d.atol_velocity, "m/s")
    atol_rate = m.number("atol_rad_s", d.atol_rate, "rad/s")
    min_step = m.number("min_step_s", d.min_step, "s")
    max_step = m.number("max_step_s", d.max_step, "s")
    extrapolation = m.choice("input_extrapolation", d.input_extrapolation, tuple(INPUT_EXTRAPOLATION))
    estimate = m.choice("error_estimate", d.error_estimate, ERROR_ESTIMATES)
    atol_cmd = m.number("atol_cmd_rad", d.atol_command_angle, "rad")
    atol_rpm = m.number("atol_cmd_rpm", d.atol_command_speed, "rpm")
    for key, value in (("step_s", step), ("atol_m", atol), ("atol_rad", atol_angle), ("atol_m_s", atol_velocity),
                       ("atol_rad_s", atol_rate), ("atol_cmd_rad", atol_cmd), ("atol_cmd_rpm", atol_rpm),
                       ("min_step_s", min_step), ("max_step_s", max_step)):
        if value <= 0.0:
            m.fail(key, "must be > 0", value)
    if not 0.0 < rtol < 1.0:
        m.fail("rtol", "must satisfy 0 < rtol < 1", rtol)
    if min_step > max_step:
        m.fail("min_step_s", f"must be <= master.max_step_s = {max_step!r}", min_step)
    if step > stop_time:
        m.fail("step_s", f"must be <= stop_time_s = {stop_time!r}", step)
    if mode == "variable" and not min_step <= step <= max_step:
        m.fail("step_s", f"the initial step of variable mode must lie in [min_step_s, max_step_s] = "
               f"[{min_step!r}, {max_step!r}] s", step)
    return MasterSettings(mode, step, rtol, atol, atol_angle, atol_velocity, atol_rate, min_step, max_step,
                          extrapolation, estimate, atol_cmd, atol_rpm)


def _controller(top: Reader, source: str) -> ControllerSettings:
    c = top.subtable("controller", _CONTROLLER_KEYS)
    table = c.string("gain_table", AUTO)
    if not table.strip() or "\0" in table:
        c.fail("gain_table", f'must be "{AUTO}" or the path of a gain-table JSON file', table)
    path = None
    if table != AUTO:
        path = Path(table)
        if not path.is_absolute() and not source.startswith("<"):
            path = Path(source).parent / path
    settings = ControllerSettings(path, c.choice("schedule_on", "measured", SCHEDULE_ON),
                                  c.boolean("anti_windup", True), c.choice("derivative", "difference", DERIVATIVES),
                                  c.choice("feedback", "state", FEEDBACKS))
    if settings.feedback == "output" and settings.schedule_on != "reference":
        c.fail("schedule_on", 'must be "reference" with feedback = "output" (eta from the state needs the body '
                              'velocities, which the output-feedback sensors do not give)', settings.schedule_on)
    if settings.feedback == "output" and settings.derivative != "difference":
        c.fail("derivative", 'must be "difference" with feedback = "output" (the sensors give no body '
                             'velocities to integrate)', settings.derivative)
    return settings


def _targets(top: Reader, n_segments: int) -> tuple[float, ...]:
    t = top.subtable("targets", _TARGET_KEYS)
    value = t.get("end_error_m", END_ERROR_TARGET)
    if isinstance(value, (list, tuple)):
        if len(value) != n_segments:
            t.fail("end_error_m", f"an array needs one value per segment ({n_segments}), got {len(value)}", value)
        values = [t.as_number("end_error_m", v, "m") for v in value]
    else:
        values = [t.as_number("end_error_m", value, "m")] * n_segments
    if min(values) <= 0.0:
        t.fail("end_error_m", "must be > 0 m (a number, or an array of one per segment)", value)
    return tuple(values)


def _scenario(doc: Mapping, source: str) -> Scenario:
    top = Reader(source, doc, "", _TOP_KEYS, ScenarioError)
    default_name = Path(source).stem if not source.startswith("<") else "scenario"
    name = top.string("name", default_name if NAME_RE.fullmatch(default_name) else "scenario")
    if not NAME_RE.fullmatch(name):
        top.fail("name", "must be 1..64 letters, digits, '_', '.' or '-', starting with a letter or digit", name)
    description = top.string("description", "")
    stop_time = top.number("stop_time_s", unit="s")
    segments = _segments(top)
    if stop_time <= segments[-1].t_start:
        top.fail("stop_time_s", f"must be after the last segment's start (segment[{len(segments) - 1}].start_s "
                 f"= {segments[-1].t_start!r})", stop_time)

    ref = top.subtable("reference", _REFERENCE_KEYS)
    position0 = ref.vector3("position_m", (0.0, 0.0, 0.0))
    course0 = math.radians(ref.number("course_deg", 0.0, "deg"))
    transition = ref.number("transition_s", 0.0, "s")
    if transition < 0.0:
        ref.fail("transition_s", "must be >= 0 s (0: the segments meet in steps)", transition)
    # A ramp starts at every joint and must end before the next one.
    durations = [(segments[k + 1].t_start - segments[k].t_start, k) for k in range(1, len(segments) - 1)]
    if durations and transition > min(durations)[0]:
        duration, k = min(durations)
        ref.fail("transition_s", f"must be <= {duration!r} s, the duration of the shortest segment after the "
                 f"first (segment[{k}]): a ramp may not run into the next joint", transition)
    reference_start = ReferenceStart(position0, course0, transition)

    ini = top.subtable("initial", _INITIAL_KEYS)
    position = ini.vector3("position_m", reference_start.position)
    heading = ini.number("heading_deg", None, "deg") if "heading_deg" in ini.table else None
    speed = ini.number("speed_m_s", segments[0].eta.speed, "m/s")
    if speed <= 0.0:
        ini.fail("speed_m_s", "must be > 0 m/s", speed)
    initial = InitialConditions(position, None if heading is None else math.radians(heading), speed)

    cur = top.subtable("current", _CURRENT_KEYS)
    c_speed = cur.number("speed_m_s", 0.0, "m/s")
    if c_speed < 0.0:
        cur.fail("speed_m_s", "must be >= 0 m/s (set direction_deg for the direction)", c_speed)
    current = OceanCurrent(c_speed, math.radians(cur.number("direction_deg", 0.0, "deg")),
                           cur.number("w_body_m_s", 0.0, "m/s"))

    out = top.subtable("output", _OUTPUT_KEYS)
    fmt = out.choice("format", "csv", OUTPUT_FORMATS)
    interval = out.number("interval_s", 0.0, "s")
    if interval < 0.0:
        out.fail("interval_s", "must be >= 0 s (0: a row at every communication point)", interval)
    if interval > stop_time:
        out.fail("interval_s", f"must be <= stop_time_s = {stop_time!r} s", interval)

    return Scenario(name=name, description=description, stop_time=stop_time, segments=tuple(segments),
                    initial=initial, reference_start=reference_start, current=current,
                    master=parse_master(top, stop_time), controller=_controller(top, source), source=source,
                    end_error_targets=_targets(top, len(segments)), output=OutputSettings(fmt, interval),
                    sensors=parse_sensors(top), **parse_plant(top))


def parse_scenario(text_or_dict: str | Mapping, source: str = "<string>") -> Scenario:
    """A :class:`Scenario` from TOML text or an already parsed mapping; ``source`` names it in
    messages and is the base of a relative ``controller.gain_table`` (unless it starts with
    "<", then the path stays relative to the working directory).

    Raises :class:`ScenarioError` for any problem of the document, TypeError if
    ``text_or_dict`` is neither a string nor a mapping.

    Parameters
    ----------
    text_or_dict : str or Mapping
        TOML text or a parsed document.
    source : str
        File name for messages and relative paths.

    Returns
    -------
    Scenario
    """
    source = str(source)
    return _scenario(toml_document(text_or_dict, source, ScenarioError), source)


def load_scenario(path) -> Scenario:
    """Read and validate the scenario file ``path`` (see the module docstring for the schema).

    Parameters
    ----------
    path : str or path-like
        A TOML scenario file.

    Returns
    -------
    Scenario
    """
    text = read_utf8(path, "scenario file", ScenarioError)
    scenario = parse_scenario(text, str(path))
    # The text is the file's bytes decoded as UTF-8, so encoding it again gives those bytes.
    return dataclasses.replace(scenario, source_sha256=hashlib.sha256(text.encode("utf-8")).hexdigest())
