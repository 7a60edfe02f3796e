"""The interface of the three FMUs, written down once.

Per FMU (:data:`INTERFACES`): every variable's name, causality, FMI type, unit, range,
start value and description, in value-reference order; and the signal groups the
co-simulation wires (:data:`STATE`, :data:`COMMANDS`, :data:`REF`, :data:`MAX_SEGMENTS`).

Who reads it: the pythonfmu adapters declare their variables from it and check set values
against its ranges (:meth:`Variable.problem`); ``gsfmu build`` writes its units, ranges and
the :data:`DEFAULT_EXPERIMENT` into each modelDescription.xml
(:func:`annotate_model_description`; pythonfmu writes neither); cosim, scenario and export
take signal names from it.  It does not import pythonfmu, so neither do its readers.

Ranges: ``min``/``max`` are inclusive unless ``open_min``/``open_max`` (FMI 2.0 bounds are
inclusive only: an open end is declared as the bound, and the FMU rejects the bound itself).
Values outside are rejected with fmi2Error, except for a ``saturated`` input: the plant's
actuator commands are accepted beyond the actuator limits and saturated there, as the
actuators do.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Callable
from xml.etree import ElementTree as ET

from gsfmu.control.controller import DERIVATIVES, SCHEDULE_ON, STEP_COUPLINGS

FEEDBACKS = ("state", "output")     # the controller FMU's kinds of law (its parameter 'feedback')
from gsfmu.conventions import INPUT_NAMES, INPUT_UNITS
from gsfmu.formats import fmi_text
from gsfmu.guidance.reference import SEGMENT_TABLE_HEADER, TABLE_I, parse_segment_table
from gsfmu.model.actuators import SUBSTEP_FRACTION, ActuatorParams
from gsfmu.model.params import PERTURBABLE, RIGID_BODY_FACTORS, InputLimits
from gsfmu.model.sensors import MAX_SEED, STD_FIELDS

MAX_SEGMENTS = 16                 # the TrajectoryReference's inline segment[k].* parameters (segment_table: any number)
DEFAULT_EXPERIMENT = {"startTime": 0.0, "stopTime": 200.0, "stepSize": 0.01}   # s: the S-manoeuvre

# unit -> (SI base-unit exponents, factor to them, {display unit: factor}), FMI 2.0 section 2.2.2:
# value in base units = factor * value; value in display unit = factor * value.
UNITS = {
    "m": ({"m": 1}, 1.0, {}),
    "m/s": ({"m": 1, "s": -1}, 1.0, {}),
    "s": ({"s": 1}, 1.0, {}),
    "rad": ({"rad": 1}, 1.0, {"deg": math.degrees(1.0)}),
    "rad/s": ({"rad": 1, "s": -1}, 1.0, {"deg/s": math.degrees(1.0)}),
    "rpm": ({"rad": 1, "s": -1}, 2.0 * math.pi / 60.0, {}),
    "rpm/s": ({"rad": 1, "s": -2}, 2.0 * math.pi / 60.0, {}),
}
TYPES = {"Real": float, "Integer": int, "Boolean": bool, "String": str}
CAUSALITIES = ("input", "output", "parameter")


@dataclass(frozen=True)
class Variable:
    """One FMU variable (see the module docstring for the range attributes).

    ``choices``: the allowed values of a String; ``check(value)``: a further validity test
    returning an error text or None (e.g. the JSON of the plant's perturbation).

    Attributes
    ----------
    name : str
        FMI variable name.
    causality : {"input", "output", "parameter"}
    type : {"Real", "Integer", "Boolean", "String"}
    start : object
        Start value, of the Python type of ``type``.
    description : str
    unit : str or None
        One of :data:`UNITS` (every Real has one, no other type does).
    min, max : float or None
        Range, in ``unit``.
    open_min, open_max : bool
        The bound itself is excluded.
    saturated : bool
        An input accepted beyond its range and saturated there.
    choices : tuple of str
        Allowed values of a String (empty: any).
    check : callable or None
        ``check(value)`` returns an error text or None.
    """
    name: str
    causality: str
    type: str
    start: object
    description: str
    unit: str | None = None
    min: float | None = None
    max: float | None = None
    open_min: bool = False
    open_max: bool = False
    saturated: bool = False
    choices: tuple = ()
    check: Callable[[object], str | None] | None = None

    def __post_init__(self):
        where = f"interface variable {self.name!r}"
        if self.type not in TYPES or self.causality not in CAUSALITIES:
            raise ValueError(f"{where}: type {self.type!r} / causality {self.causality!r} unknown")
        if (self.unit is not None) != (self.type == "Real") or (self.unit is not None and self.unit not in UNITS):
            raise ValueError(f"{where}: every Real (and only a Real) has one of the units {sorted(UNITS)}")
        if (self.min is not None or self.max is not None) and self.type not in ("Real", "Integer"):
            raise ValueError(f"{where}: only Real and Integer variables have a range")
        if self.saturated and not (self.causality == "input" and self.min is not None and self.max is not None):
            raise ValueError(f"{where}: only an input with a range can be saturated")
        if type(self.start) is not TYPES[self.type]:
            raise ValueError(f"{where}: start {self.start!r} is not a {self.type}")
        if self.causality != "output" and self.problem(self.start):
            raise ValueError(f"{where}: start {self.start!r}: {self.problem(self.start)}")

    @property
    def display_unit(self) -> str | None:
        """The FMI displayUnit: deg for rad, deg/s for rad/s."""
        return next(iter(UNITS[self.unit][2]), None) if self.unit else None

    def range_text(self) -> str:
        """The allowed range, e.g. "(0, 1] s", ">= 0 m/s" or "1..16"; "" without one."""
        lo, hi, unit = self.min, self.max, f" {self.unit}" if self.unit else ""
        if lo is None and hi is None:
            return ""
        if self.type == "Integer" and lo is not None and hi is not None:
            return f"{lo}..{hi}"
        if hi is None:
            return f"{'>' if self.open_min else '>='} {lo}{unit}"
        if lo is None:
            return f"{'<' if self.open_max else '<='} {hi}{unit}"
        return f"{'(' if self.open_min else '['}{lo}, {hi}{')' if self.open_max else ']'}{unit}"

    @property
    def checked(self) -> bool:
        """Whether :meth:`problem` can refuse a (finite) value."""
        ranged = not self.saturated and (self.min is not None or self.max is not None)
        return ranged or bool(self.choices) or self.check is not None

    def problem(self, value) -> str | None:
        """Why ``value`` may not be set (naming the allowed values), or None.  A saturated
        input takes any finite value."""
        if self.choices and value not in self.choices:
            return f"must be one of {', '.join(map(repr, self.choices))}, got {value!r}"
        if not self.saturated and (self.min is not None or self.max is not None):
            lo, hi = self.min, self.max
            below = lo is not None and (value <= lo if self.open_min else value < lo)
            above = hi is not None and (value >= hi if self.open_max else value > hi)
            if below or above or value != value:
                return f"must be in {self.range_text()}, got {value!r}"
        return self.check(value) if self.check else None


@dataclass(frozen=True)
class Signal:
    """A signal that passes between FMUs: name, unit, description.

    Attributes
    ----------
    name : str
        FMI variable name.
    unit : str
        One of :data:`UNITS`.
    description : str
    """
    name: str
    unit: str
    description: str


STATE_SIGNALS = (
    Signal("nu.u", "m/s", "surge velocity"), Signal("nu.v", "m/s", "sway velocity"),
    Signal("nu.w", "m/s", "heave velocity"), Signal("nu.p", "rad/s", "roll rate"),
    Signal("nu.q", "rad/s", "pitch rate"), Signal("nu.r", "rad/s", "yaw rate"),
    Signal("p.x", "m", "north position (NED)"), Signal("p.y", "m", "east position (NED)"),
    Signal("p.z", "m", "depth (NED, down)"), Signal("lambda.phi", "rad", "roll angle"),
    Signal("lambda.theta", "rad", "pitch angle"), Signal("lambda.psi", "rad", "yaw angle (heading)"))
_COMMAND_TEXT = ("differential bow/stern planes", "common bow planes", "common stern planes", "rudder",
                 "propeller speed")
COMMAND_SIGNALS = tuple(Signal(f"cmd.{n}", unit, f"{text} command")
                        for n, unit, text in zip(INPUT_NAMES, INPUT_UNITS, _COMMAND_TEXT))
REF_SIGNALS = (
    Signal("ref.p.x", "m", "reference north position"), Signal("ref.p.y", "m", "reference east position"),
    Signal("ref.p.z", "m", "reference depth"), Signal("ref.psi", "rad", "reference (trim) heading"),
    Signal("ref.yaw_rate", "rad/s", "reference yaw rate"),
    Signal("ref.yaw_integral", "rad", "integral of the reference yaw rate since the first segment's start "
           "(the controller takes any fixed origin)"),
    Signal("ref.eta.speed", "m/s", "reference eta: speed"),
    Signal("ref.eta.yaw_rate", "rad/s", "reference eta: yaw rate"),
    Signal("ref.eta.gamma", "rad", "reference eta: flight-path angle (> 0 climbs)"))

STATE = tuple(s.name for s in STATE_SIGNALS)        # plant outputs -> controller inputs
COMMANDS = tuple(s.name for s in COMMAND_SIGNALS)   # controller outputs -> plant inputs
REF = tuple(s.name for s in REF_SIGNALS)            # reference outputs -> controller inputs


# One AuvPlant doStep of h s is ceil(h / dt) RK4 substeps, dt = min(solver.max_substep, SUBSTEP_FRACTION
# x the smallest actuator time constant with actuators.enabled): these lower bounds keep dt >= MIN_SUBSTEP,
# at most MAX_SUBSTEPS_PER_SECOND substeps per simulated second (plus one); controller, reference: O(1).
MIN_SUBSTEP = 1e-3                                        # s
MIN_TIME_CONSTANT = MIN_SUBSTEP / SUBSTEP_FRACTION        # s, 2 ms
MAX_SUBSTEPS_PER_SECOND = round(1.0 / MIN_SUBSTEP)


def _real(name, causality, start, unit, description, **kw) -> Variable:
    return Variable(name, causality, "Real", float(start), description, unit=unit, **kw)


# ----------------------------------------------------------------------------- AuvPlant
# The plant's relative perturbations (robustness campaigns): gsfmu.model.params.PERTURBABLE.


def parse_perturbation(text: str):
    """(factors dict, None) from the JSON text of the ``perturbation`` parameter, or
    (None, error message).  Empty text: no perturbation.

    Parameters
    ----------
    text : str
        The parameter's JSON text.

    Returns
    -------
    factors : dict of str to float or None
    error : str or None
    """
    if not text.strip():
        return {}, None
    try:
        data = json.loads(text)
    except ValueError as exc:
        return None, f"must be a JSON object of relative factors, e.g. {{\"Zds\": 1.1}} ({exc})"
    if not isinstance(data, dict):
        return None, "must be a JSON object of relative factors, e.g. {\"Zds\": 1.1}"
    for name, f in data.items():
        if name not in PERTURBABLE:
            return None, (f"unknown name {name!r}; allowed: {', '.join(RIGID_BODY_FACTORS)} or a hydrodynamic "
                          "coefficient of gsfmu.model.params (e.g. Zds, Nr, Yv)")
        if isinstance(f, bool) or not isinstance(f, (int, float)) or not math.isfinite(f) or f <= 0:
            return None, f"factor of {name!r} must be a finite number > 0, got {f!r}"
    return {k: float(v) for k, v in data.items()}, None


def _plant() -> tuple[Variable, ...]:
    limits = InputLimits()
    v = [_real(s.name, "input", 0.0, s.unit, f"{s.description}, saturated at the actuator limits [min, max]",
               min=lo, max=hi, saturated=True)
         for s, lo, hi in zip(COMMAND_SIGNALS, limits.lower, limits.upper)]
    v += [_real(s.name, "output", 0.0, s.unit, s.description) for s in STATE_SIGNALS]
    v += [_real(f"p_dot.{a}", "output", 0.0, "m/s", f"inertial velocity {a} (NED)") for a in "xyz"]
    v.append(_real("speed", "output", 0.0, "m/s", "total speed |v|", min=0.0))
    v += [_real(f"initial.{s.name}", "parameter", 1.5 if s.name == "nu.u" else 0.0, s.unit,
                f"initial {s.description}") for s in STATE_SIGNALS]
    v += [_real("current.speed", "parameter", 0.0, "m/s", "ocean current speed (horizontal)", min=0.0),
          _real("current.direction", "parameter", 0.0, "rad", "direction the current flows to (NED)"),
          _real("current.w", "parameter", 0.0, "m/s", "vertical current component (body z)"),
          # 0.2 s: the plant's fastest open-loop eigenvalue is about 3 rad/s up to 3 m/s (1.8 at
          # 2 m/s), so h |lambda| <= 0.6, far inside RK4's stability bound (2.78), and the
          # S-manoeuvre's deviation from the continuous anchor does not change (docs/benchmarks.md).
          _real("solver.max_substep", "parameter", 0.2, "s",
                "largest internal RK4 substep (accuracy knob; global error ~ max_substep^4; at the lower "
                f"bound RK4's error is far below round-off: it bounds the work, {MAX_SUBSTEPS_PER_SECOND} "
                "substeps per simulated second)", min=MIN_SUBSTEP, max=1.0),
          Variable("input.extrapolation", "parameter", "Integer", 1,
                   "commands between communication points: 0 = held (zero-order hold), 1 = linear "
                   "extrapolation from the last two communication points (first-order coupling)", min=0, max=1),
          Variable("perturbation", "parameter", "String", "",
                   "relative plant perturbations, JSON {name: factor > 0}: hydrodynamic coefficient names, "
                   "mass (W and B together), buoyancy (B alone), Ix, Iy, Iz; empty: nominal",
                   check=lambda text: parse_perturbation(text)[1])]
    v += _plant_actuators()
    return tuple(v)


ACTUAL = tuple(f"actual.{n}" for n in INPUT_NAMES)   # the plant's actual actuator positions (outputs)


def _plant_actuators() -> list[Variable]:
    """The AuvPlant's optional actuator dynamics (:mod:`gsfmu.model.actuators`): parameters, the
    actual positions' initial values, and the actual positions as outputs."""
    d = ActuatorParams()
    v = [Variable("actuators.enabled", "parameter", "Boolean", False,
                  "first-order actuator dynamics with rate limits (false: the commands act at once, saturated, "
                  "as in the paper)"),
         _real("actuators.fin_time_constant", "parameter", d.fin_time_constant, "s",
               f"time constant of the four control-surface servos (the RK4 substep is at most half the "
               f"smallest time constant: the lower bound keeps it >= {MIN_SUBSTEP} s)", min=MIN_TIME_CONSTANT),
         _real("actuators.fin_rate_limit", "parameter", d.fin_rate_limit, "rad/s",
               "largest control-surface rate, >= 0 (0: no rate limit)", min=0.0),
         _real("actuators.propeller_time_constant", "parameter", d.propeller_time_constant, "s",
               "time constant of the propeller speed (bounded below as actuators.fin_time_constant)",
               min=MIN_TIME_CONSTANT),
         _real("actuators.propeller_rate_limit", "parameter", d.propeller_rate_limit, "rpm/s",
               "largest propeller acceleration, >= 0 (0: no rate limit)", min=0.0)]
    v += [_real(f"initial.{name}", "parameter", 0.0, s.unit,
                f"initial actual {s.description[:-len(' command')]} (with actuators.enabled)")
          for name, s in zip(ACTUAL, COMMAND_SIGNALS)]
    v += [_real(name, "output", 0.0, s.unit, f"actual {s.description[:-len(' command')]}: the servo's "
                "position (with actuators.enabled), else the saturated command")
          for name, s in zip(ACTUAL, COMMAND_SIGNALS)]
    return v


def actuator_parameters(servos, u0) -> dict:
    """The AuvPlant's actuator parameters when the plant has actuator dynamics:
    ``actuators.enabled``, the servos' constants and their initial positions ``u0`` (the
    first trim's inputs, so a run that starts on trim stays there); none without (the FMU's
    defaults are the paper's plant).

    Parameters
    ----------
    servos : ActuatorParams or None
        The scenario's ``[plant.actuators]`` (None: no actuator dynamics).
    u0 : sequence of 5 float
        Initial actuator positions (rad x 4, rpm).

    Returns
    -------
    dict
        FMU parameter name -> value (SI, rpm, rpm/s).
    """
    if servos is None:
        return {}                       # the FMU's default: no actuator dynamics (the paper's plant)
    out: dict = {"actuators.enabled": True}
    out.update({f"actuators.{k}": float(v) for k, v in servos.to_dict().items()})
    out.update({f"initial.actual.{n}": float(v) for n, v in zip(INPUT_NAMES, u0)})
    return out


# ----------------------------------------------------------------------------- GainScheduledController
def _controller() -> tuple[Variable, ...]:
    v = [_real(s.name, "input", 2.0 if s.name == "nu.u" else 0.0, s.unit, f"measured {s.description}")
         for s in STATE_SIGNALS]
    v += [_real(s.name, "input", 2.0 if s.name == "ref.eta.speed" else 0.0, s.unit,
                s.description + (" (used when schedule_on = reference)" if ".eta." in s.name else ""))
          for s in REF_SIGNALS]
    v += [_real(s.name, "output", 0.0, s.unit, f"{s.description} (clamped at the actuator limits when anti_windup)")
          for s in COMMAND_SIGNALS]
    v += [_real(f"error.p_E.{a}", "output", 0.0, "m", f"body-frame position error {a}") for a in "xyz"]
    v += [_real("eta.speed", "output", 0.0, "m/s", "scheduling variable: speed"),
          _real("eta.yaw_rate", "output", 0.0, "rad/s", "scheduling variable: yaw rate"),
          _real("eta.gamma", "output", 0.0, "rad", "scheduling variable: flight-path angle"),
          _real("out_of_envelope_time", "output", 0.0, "s", "time scheduled outside the gain grid (clamped)",
                min=0.0),
          _real("max_step", "output", 0.0, "s",
                "largest communication step the controller accepts for its next doStep: the gain table's "
                "h_max (linearized sampled loop keeps half the design's decay rate) for max_step.coupling at "
                "the last scheduling variable, the minimum over the grid nodes around it (before the first "
                "step: over the whole table); 0 if the table has no h_max (no limit known)", min=0.0)]
    v += [_real(f"u0.{s.name[4:]}", "parameter", 0.0, s.unit, f"initial {s.description}") for s in COMMAND_SIGNALS]
    v += [Variable("gain_table", "parameter", "String", "",
                   "gain-table file (JSON from gsfmu design); empty: the table embedded in resources/"),
          Variable("schedule_on", "parameter", "String", "measured",
                   "scheduling variable: 'measured' (from the state) or 'reference' (ref.eta.*)",
                   choices=SCHEDULE_ON),
          Variable("anti_windup", "parameter", "Boolean", True,
                   "clamp the integrators (the commands) at the actuator limits"),
          Variable("max_step.coupling", "parameter", "String", "extrapolated",
                   "how the plant is driven between communication points, for max_step: 'extrapolated' "
                   "(commands ramped from the last two points, AuvPlant input.extrapolation = 1) or 'held' "
                   "(zero-order hold, input.extrapolation = 0, as libcosim and ecos)", choices=STEP_COUPLINGS),
          Variable("max_step.enforce", "parameter", "Boolean", False,
                   "true: refuse a doStep longer than max_step with fmi2Discard (a warning names the limit; "
                   "the instance stays at the step's start), for masters that retry shorter; false: take it, "
                   "the first such step logging one warning (for masters that know nothing of max_step)")]
    v += [_real(name, "input", 0.0, s.unit, f"measured actual {s.description[:-len(' command')]} (AuvPlant "
                f"{name}; used only by a gain table designed with actuator dynamics)")
          for name, s in zip(ACTUAL, COMMAND_SIGNALS)]
    v.append(Variable("plant.actuators", "parameter", "String", "",
                      "the actuator dynamics of the plant the controller is connected to, as JSON "
                      "{fin_time_constant, fin_rate_limit, propeller_time_constant, propeller_rate_limit} (SI, "
                      "rpm/s) or empty for none; initialization fails unless the gain table was designed for it",
                      check=lambda text: parse_actuators_parameter(text)[1]))
    v.append(Variable("derivative", "parameter", "String", "difference",
                      "the derivative path of the law: 'difference' (increments of the measured position "
                      "error and Euler angles) or 'kinematic' (integrated from the measured body velocities "
                      "and rates, the paper's property 9 after Theorem 5.1)", choices=DERIVATIVES))
    v += _controller_noise()
    v.append(Variable("feedback", "parameter", "String", "state",
                      "the controller: 'state' (the state-feedback law of eq. 70 and a state-feedback gain "
                      "table) or 'output' (the dynamic controller of section 5.1, eq. 43, and an output-feedback "
                      "table from gsfmu design --feedback output: it reads only the measurements the table names, "
                      "schedules on ref.eta.* and takes the 'difference' derivative path); initialization fails "
                      "for a table of the other kind", choices=FEEDBACKS))
    return tuple(v)


_NOISE_TEXT = {"velocity": "body velocities u, v, w (DVL)", "rate": "angular rates p, q, r (gyros)",
               "position": "north and east position (USBL or LBL fix)", "depth": "depth (pressure sensor)",
               "roll_pitch": "roll and pitch (AHRS)", "heading": "heading (AHRS)"}


def _controller_noise() -> list[Variable]:
    """The sensor noise the controller adds to its measured inputs (:mod:`gsfmu.model.sensors`):
    one standard deviation per sensor and the seed; all 0: exact measurements."""
    v = [_real(f"noise.{name}", "parameter", 0.0, unit,
               f"standard deviation of the white Gaussian noise on the measured {_NOISE_TEXT[name]}, >= 0 "
               "(0: exact)", min=0.0)
         for name, (unit, _) in STD_FIELDS.items()]
    v.append(Variable("noise.seed", "parameter", "Integer", 0,
                      "seed of the sensor noise: each sample is a function of (seed, channel, sample time) only, "
                      "so a step re-done from a restored state sees the same noise", min=0, max=MAX_SEED))
    return v


def parse_actuators_parameter(text: str):
    """(ActuatorParams or None, None) from the controller's ``plant.actuators`` JSON text, or
    (None, error message).  Empty text: a plant without actuator dynamics.

    Parameters
    ----------
    text : str
        The parameter's text.

    Returns
    -------
    servos : ActuatorParams or None
    error : str or None
    """
    if not text.strip():
        return None, None
    try:
        return ActuatorParams.from_dict(json.loads(text)), None
    except (ValueError, TypeError) as exc:
        return None, (f"must be empty or a JSON object with the keys fin_time_constant, fin_rate_limit, "
                      f"propeller_time_constant, propeller_rate_limit ({exc})")


# ----------------------------------------------------------------------------- TrajectoryReference
def _reference() -> tuple[Variable, ...]:
    v = [_real(s.name, "output", 0.0, s.unit, s.description) for s in REF_SIGNALS]
    v += [_real(f"ref.p_dot.{a}", "output", 0.0, "m/s", f"reference inertial velocity {a} (NED)") for a in "xyz"]
    v.append(Variable("segment", "output", "Integer", 0, "index of the active segment (0-based)", min=0))
    v.append(Variable("segments.count", "parameter", "Integer", len(TABLE_I),
                      "number of inline segment[k] parameters used (ignored when segment_table is set)",
                      min=1, max=MAX_SEGMENTS))
    for k in range(MAX_SEGMENTS):
        t0, V, yr, g = TABLE_I[k] if k < len(TABLE_I) else (1e4 + k, 2.0, 0.0, 0.0)
        v += [_real(f"segment[{k}].t_start", "parameter", t0, "s", f"segment {k} start time"),
              _real(f"segment[{k}].speed", "parameter", V, "m/s", f"segment {k} speed V, > 0",
                    min=0.0, open_min=True),
              _real(f"segment[{k}].yaw_rate", "parameter", math.radians(yr), "rad/s", f"segment {k} yaw rate"),
              _real(f"segment[{k}].gamma", "parameter", math.radians(g), "rad",
                    f"segment {k} flight-path angle (> 0 climbs), |gamma| < 90 deg",
                    min=-math.pi / 2, max=math.pi / 2, open_min=True, open_max=True),
              # start: the Table I trims' offsets, computed by gsfmu build (TrajectoryReference)
              _real(f"segment[{k}].course_offset", "parameter", 0.0, "rad",
                    f"segment {k} trim course offset (course = heading + offset)")]
    v += [_real(f"p0.{a}", "parameter", 0.0, "m", f"reference position {a} at the first segment start")
          for a in "xyz"]
    v += [_real("course0", "parameter", 0.0, "rad", "reference course at the first segment start (NED)"),
          _real("transition.duration", "parameter", 0.0, "s",
                "duration of the linear ramps from one segment's eta to the next's at every joint "
                "(0: steps, the pure segment table)", min=0.0),
          Variable("segment_table", "parameter", "String", "",
                   "the whole segment table as CSV text, any number of segments, one line each: "
                   f"{SEGMENT_TABLE_HEADER} (SI; header optional); replaces segments.count and the "
                   "inline segment[k].* parameters; empty: use those",
                   check=lambda text: parse_segment_table(text)[1] if text.strip() else None)]
    return tuple(v)


INTERFACES: dict[str, tuple[Variable, ...]] = {
    "AuvPlant": _plant(), "GainScheduledController": _controller(), "TrajectoryReference": _reference()}


# ----------------------------------------------------------------------------- modelDescription.xml
def _insert_before(root, element, later_tags) -> None:
    """Insert ``element`` as a child of ``root`` before its first child tagged one of
    ``later_tags`` (the FMI 2.0 schema fixes the order of fmiModelDescription's children)."""
    at = next((i for i, child in enumerate(root) if child.tag in later_tags), len(root))
    root.insert(at, element)


def annotate_model_description(xml: bytes, model: str) -> bytes:
    """Write :data:`INTERFACES`'s units, display units and ranges and the
    :data:`DEFAULT_EXPERIMENT` into a pythonfmu modelDescription.xml.

    Raises ValueError if the XML's variables are not the table's (name, causality, type, in
    order) or a start value in it lies outside its variable's range.

    Parameters
    ----------
    xml : bytes
        pythonfmu's modelDescription.xml.
    model : str
        Key of :data:`INTERFACES`.

    Returns
    -------
    bytes
        The annotated modelDescription.xml.
    """
    table = INTERFACES[model]
    root = ET.fromstring(xml)
    found = [(sv.get("name"), sv.get("causality"), sv[0].tag) for sv in root.find("ModelVariables")]
    expected = [(v.name, v.causality, v.type) for v in table]
    if found != expected:
        diff = next((f"{f} != {e}" for f, e in zip(found, expected) if f != e), f"{len(found)} != {len(expected)}")
        raise ValueError(f"{model}: modelDescription.xml variables are not the interface table's ({diff})")
    for sv, var in zip(root.find("ModelVariables"), table):
        element = sv[0]
        if var.unit:
            element.set("unit", var.unit)
            if var.display_unit:
                element.set("displayUnit", var.display_unit)
        for attr, bound in (("min", var.min), ("max", var.max)):
            if bound is not None:
                element.set(attr, fmi_text(var.type, bound))
        start = element.get("start")
        if start is not None and var.type in ("Real", "Integer"):
            problem = var.problem(TYPES[var.type](start))
            if problem:
                raise ValueError(f"{model}: start value of '{var.name}' {problem}")
    for old in root.findall("UnitDefinitions") + root.findall("DefaultExperiment"):
        root.remove(old)
    units = ET.Element("UnitDefinitions")
    for name in sorted({v.unit for v in table if v.unit}):
        exponents, factor, display = UNITS[name]
        unit = ET.SubElement(units, "Unit", name=name)
        base = ET.SubElement(unit, "BaseUnit", {k: str(e) for k, e in exponents.items()})
        if factor != 1.0:
            base.set("factor", repr(factor))
        for shown, f in display.items():
            ET.SubElement(unit, "DisplayUnit", name=shown, factor=repr(f))
    _insert_before(root, units, ("TypeDefinitions", "LogCategories", "DefaultExperiment", "VendorAnnotations",
                                 "ModelVariables"))
    experiment = ET.Element("DefaultExperiment", {k: repr(v) for k, v in DEFAULT_EXPERIMENT.items()})
    _insert_before(root, experiment, ("VendorAnnotations", "ModelVariables"))
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)
