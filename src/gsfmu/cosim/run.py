"""The AUV co-simulation of a scenario: the three FMUs wired for the generic master.

This is where the AUV meets the master: parameters for each FMU from the scenario (trims
give the plant's initial state, the controller's initial commands and the reference's
course offsets), the connection list, the recorded signals, and the results
(``results.csv``, ``summary.json``, ``steps.csv``; the figures and ``report.html`` are
:mod:`gsfmu.report.figures`'s and :mod:`gsfmu.report.html`'s, from these files).
"""
from __future__ import annotations

import csv
import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gsfmu.conventions import INPUT_NAMES
from gsfmu.fmu.interface import ACTUAL, COMMANDS, REF, STATE, actuator_parameters
from gsfmu.guidance.reference import SegmentReference, course_offset
from gsfmu.master.algorithms import AtStepLimit, ErrorControlled, FixedStep, InputExtrapolationControlled
from gsfmu.master.execution import Connection, Execution
from gsfmu.master.observers import Progress, Recorder
from gsfmu.master.slave import Slave
from gsfmu.model.trim import trim_eta
from gsfmu.results.metrics import ERROR_COLUMNS, segment_ends, time_rms, tracking
from gsfmu.scenario.scenario import MasterSettings, Scenario

STATE_NAMES = list(STATE)
CMD_NAMES = list(COMMANDS)
REF_NAMES = list(REF)
ORDER = ("controller", "plant", "reference")     # Gauss-Seidel: the controller samples the plant at t_k
MODELS = {"plant": "AuvPlant", "controller": "GainScheduledController", "reference": "TrajectoryReference"}


@dataclass
class Setup:
    """Everything derived from a scenario before the FMUs are loaded."""
    segments: list            # Segment with course offsets
    trims: list                           # Trim of each segment
    reference: SegmentReference           # the in-process reference (same as the FMU's)
    plant: dict                           # AuvPlant parameters by FMU name, SI
    controller: dict                      # controller parameters by FMU name
    reference_params: dict                # TrajectoryReference parameters by FMU name, SI


def prepare(scenario) -> Setup:
    """Trims, course offsets and the three FMUs' parameters for a scenario.

    Parameters
    ----------
    scenario : Scenario
        The loaded scenario.

    Returns
    -------
    Setup
    """
    from gsfmu.guidance.reference import Segment
    solved = {}                   # a survey repeats a few etas many times: one trim solve each
    trims = [solved[s.eta] if s.eta in solved else solved.setdefault(s.eta, trim_eta(s.eta))
             for s in scenario.segments]
    segs = [Segment(s.t_start, s.eta, course_offset(tr)) for s, tr in zip(scenario.segments, trims)]
    ref = SegmentReference(segs, p0=scenario.reference_position, course0=scenario.reference_course,
                           transition=scenario.reference_start.transition)
    r0 = ref(scenario.segments[0].t_start)
    tr0 = trims[0]
    p0 = scenario.initial_position if scenario.initial_position is not None else r0.p
    psi0 = scenario.initial_heading if scenario.initial_heading is not None else r0.psi
    plant = {f"initial.{n}": float(v) for n, v in zip(STATE_NAMES[:6], tr0.nu)}
    plant.update({"initial.p.x": float(p0[0]), "initial.p.y": float(p0[1]), "initial.p.z": float(p0[2]),
                  "initial.lambda.phi": tr0.phi, "initial.lambda.theta": tr0.theta, "initial.lambda.psi": psi0,
                  "current.speed": scenario.current.speed, "current.direction": scenario.current.direction,
                  "current.w": scenario.current.w, "solver.max_substep": scenario.max_substep})
    # The actuators start where the initial trim holds them (a physical initial condition,
    # not a trim value given to the control law: the integrators take over from there).
    controller = {f"u0.{n}": float(v) for n, v in zip(INPUT_NAMES, tr0.inputs)}
    plant.update(actuator_parameters(scenario.actuators, tr0.inputs))
    if scenario.actuators is not None:      # the controller checks its gain table was designed for them
        controller["plant.actuators"] = json.dumps(scenario.actuators.to_dict())
    controller.update({"schedule_on": scenario.schedule_on, "anti_windup": scenario.anti_windup})
    if scenario.gain_table is not None:
        controller["gain_table"] = str(scenario.gain_table)
    rp = {"p0.x": float(scenario.reference_position[0]),
          "p0.y": float(scenario.reference_position[1]), "p0.z": float(scenario.reference_position[2]),
          "course0": scenario.reference_course, "transition.duration": scenario.reference_start.transition}
    rp.update(reference_segment_parameters(segs))
    return Setup(segs, trims, ref, plant, controller, rp)


def reference_segment_parameters(segs) -> dict:
    """The TrajectoryReference's segment parameters: up to MAX_SEGMENTS segments as the
    inline ``segment[k].*`` parameters (what SSP/OSP tools show one by one), more as the CSV
    text of its ``segment_table`` String parameter (any number).

    Parameters
    ----------
    segs : list of Segment
        The segments with their course offsets.

    Returns
    -------
    dict
        FMU parameter name -> value (s, m/s, rad/s, rad; the table as text).
    """
    from gsfmu.fmu.interface import MAX_SEGMENTS
    from gsfmu.guidance.reference import segment_table_text
    if len(segs) > MAX_SEGMENTS:
        return {"segment_table": segment_table_text(segs)}
    rp = {"segments.count": len(segs)}
    for k, s in enumerate(segs):
        rp.update({f"segment[{k}].t_start": s.t_start, f"segment[{k}].speed": s.eta.speed,
                   f"segment[{k}].yaw_rate": s.eta.yaw_rate, f"segment[{k}].gamma": s.eta.gamma,
                   f"segment[{k}].course_offset": s.course_offset})
    return rp


def breakpoints(scenario) -> list[float]:
    """Times the master must land on: the segment switches and, with ramped joints, the
    ramps' ends (where the reference's yaw rate and eta have a kink).

    Parameters
    ----------
    scenario : Scenario
        The loaded scenario.

    Returns
    -------
    list of float
        Sorted times, s.
    """
    starts = [s.t_start for s in scenario.segments[1:]]
    T = scenario.reference_start.transition
    return sorted(set(starts) | ({t + T for t in starts} if T > 0 else set()))


def connections() -> list[Connection]:
    """The couplings of the three FMUs: plant state to controller, reference to controller,
    controller commands to plant, the plant's actual actuator positions to the controller
    (used by a gain table designed with actuators).

    Returns
    -------
    list of Connection
    """
    return ([Connection("plant", n, "controller", n) for n in STATE_NAMES]
            + [Connection("reference", n, "controller", n) for n in REF_NAMES]
            + [Connection("controller", n, "plant", n) for n in CMD_NAMES]
            + [Connection("plant", n, "controller", n) for n in ACTUAL])


RECORDED = ([("plant", n) for n in STATE_NAMES + ["p_dot.x", "p_dot.y", "p_dot.z", "speed"] + list(ACTUAL)]
            + [("controller", n) for n in CMD_NAMES + ["eta.speed", "eta.yaw_rate", "eta.gamma",
                                                     "error.p_E.x", "error.p_E.y", "error.p_E.z"]]
            + [("reference", n) for n in REF_NAMES + ["segment"]])
RECORDED_COLUMNS = [f"{s}.{v}" for s, v in RECORDED] + ERROR_COLUMNS   # the columns of results.csv after time


def make_algorithm(master: MasterSettings):
    """FixedStep, AtStepLimit, InputExtrapolationControlled or ErrorControlled (step doubling) from the
    scenario's master settings (:class:`gsfmu.scenario.scenario.MasterSettings`, SI).

    Parameters
    ----------
    master : MasterSettings
        Mode, step sizes (s) and tolerances (SI).

    Returns
    -------
    FixedStep or AtStepLimit or InputExtrapolationControlled or ErrorControlled
    """
    from gsfmu.scenario.scenario import INPUT_EXTRAPOLATION
    if master.mode == "fixed":
        return FixedStep(master.step)
    if master.mode == "limit":            # every step the controller's max_step (its h_max), <= max_step_s
        return AtStepLimit((("controller", "max_step"),), h_max=master.max_step)
    # The controller announces the largest step its sampled loop stays stable at (max_step:
    # the gain table's h_max at the current scheduling point, for the plant's coupling, see
    # parameters()); the step control never exceeds it (without the cap it settles at the edge
    # of stability, a period-2 limit cycle in the commands: docs/design.md).
    steps = dict(rtol=master.rtol, h0=master.step, h_min=master.min_step, h_max=master.max_step,
                 step_limits=(("controller", "max_step"),))
    # The body velocities: their local errors are what the positions integrate into a
    # deviation later.  Positions and angles get absolute tolerances only (how far the vehicle
    # is from the origin says nothing about how accurate its position is).
    velocities = ([(v, master.atol_velocity) for v in ("nu.u", "nu.v", "nu.w")]
                  + [(v, master.atol_rate) for v in ("nu.p", "nu.q", "nu.r")])
    if master.error_estimate == "extrapolation":
        # The controller's inputs (the plant's velocities, as sampled) and the plant's
        # inputs (the commands it extrapolates); the commands' sizes say nothing of their
        # accuracy either.
        monitor = [("controller", v, atol) for v, atol in velocities]
        monitor += [("plant", f"cmd.{n}", master.atol_command_angle, 0.0) for n in INPUT_NAMES[:4]]
        monitor += [("plant", "cmd.n", master.atol_command_speed, 0.0)]
        return InputExtrapolationControlled(monitor, order=INPUT_EXTRAPOLATION[master.input_extrapolation],
                                            **steps)
    monitor = [("plant", v, master.atol, 0.0) for v in ("p.x", "p.y", "p.z")]
    monitor += [("plant", v, master.atol_angle, 0.0) for v in ("lambda.phi", "lambda.theta", "lambda.psi")]
    monitor += [("plant", v, atol) for v, atol in velocities]
    return ErrorControlled(monitor, **steps)


def parameters(setup: Setup, master: MasterSettings) -> dict[str, dict]:
    """The FMU parameter values per slave name: the scenario's (``setup``) and the plant's
    input extrapolation from the master settings.

    Parameters
    ----------
    setup : Setup
        As from :func:`prepare`.
    master : MasterSettings
        The master settings.

    Returns
    -------
    dict of str to dict
        {slave name: {FMU parameter name: value}}, SI.
    """
    from gsfmu.scenario.scenario import INPUT_EXTRAPOLATION
    order = INPUT_EXTRAPOLATION[master.input_extrapolation]
    plant = dict(setup.plant, **{"input.extrapolation": order})
    # The controller's max_step is the h_max of the coupling the plant uses; gsfmu's master
    # and the exported systems want a longer step refused (fmi2Discard), not taken.
    controller = dict(setup.controller, **{"max_step.coupling": "extrapolated" if order == 1 else "held",
                                           "max_step.enforce": True})
    return {"plant": plant, "controller": controller, "reference": dict(setup.reference_params)}


@dataclass
class RunResult:
    """What :func:`run` returns: the run's inputs, its recorded signals and the master's
    statistics; ``error`` is the failed FMI call that stopped it (None: it reached the stop
    time), the recorder then holding the results up to that call."""
    scenario: Scenario                    # what was run
    setup: Setup                          # derived from it (:func:`prepare`)
    master: MasterSettings                # the master settings used
    overrides: dict                       # FMU parameters set on top, {slave: {name: value}}
    recorder: Recorder                    # the signals at every communication point
    stats: dict                 # :meth:`gsfmu.master.Statistics.to_dict`
    error: Exception | None               # CosimError that stopped the run, or None

    @property
    def completed(self) -> bool:
        return self.error is None

    def summary(self) -> dict:
        """The figures of merit and run description of ``summary.json`` (:func:`summarize`)."""
        return summarize(self)

    def write(self, out) -> dict:
        """results.csv, summary.json and steps.csv in ``out`` (:func:`write_results`)."""
        return write_results(out, self)


def run(scenario: Scenario, fmus: dict, master: MasterSettings | None = None, *, progress: bool = True,
        overrides: dict | None = None, scheme: str = "gauss-seidel", recorded=RECORDED, algorithm=None,
        recorder=None, observers=(), keep_steps: bool = True) -> RunResult:
    """Co-simulate a scenario with the three FMUs.

    Parameters
    ----------
    scenario : Scenario
        The scenario (segments, initial conditions, current, master and controller settings).
    fmus : dict
        Model name (:data:`MODELS`'s values) -> path of its FMU.
    master : MasterSettings, optional
        The master's settings (default: the scenario's); ``dataclasses.replace`` overrides them.
    progress : bool
        Show the progress observer on stderr.
    overrides : dict, optional
        Slave name ("plant", "controller", "reference") -> extra FMU parameter values applied
        over the scenario's (e.g. a campaign's plant perturbations).
    scheme : str
        The :class:`Execution`'s coupling, "gauss-seidel" or "jacobi".
    recorded : list of (str, str)
        The (slave, variable) pairs to record.
    algorithm : optional
        Replaces the algorithm the master settings give (e.g. a :class:`gsfmu.master.Replay`).
    recorder : Recorder, optional
        The recorder of ``recorded`` (default: a :class:`gsfmu.master.Recorder`; for long runs
        :class:`gsfmu.results.files.StreamingRecorder`).
    observers : sequence, optional
        Further observers of the execution, after the recorder and the progress bar (e.g. the
        command line's interrupt check).
    keep_steps : bool
        Keep every step size in the statistics (``trace``, for a replay); a long run does
        not need them (memory two floats a step).

    Returns
    -------
    RunResult
        A failed FMI call during the run ends it and is the result's ``error``; problems
        before the run starts (unknown override, FMU that cannot be loaded) raise.
    """
    from gsfmu.master.slave import CosimError
    master = scenario.master if master is None else master
    overrides = {k: dict(v) for k, v in (overrides or {}).items()}
    setup = prepare(scenario)
    params = parameters(setup, master)
    for name, values in overrides.items():
        if name not in params:
            raise ValueError(f"overrides: unknown slave {name!r}; allowed: {sorted(params)}")
        params[name].update(values)
    rec = Recorder(recorded) if recorder is None else recorder
    marks = [s.t_start for s in scenario.segments[1:]]           # a progress line per segment in logs
    observers = [rec] + ([Progress(scenario.stop_time, marks=marks)] if progress else []) + list(observers)
    slaves = []
    try:
        for n in ORDER:
            slaves.append(Slave(n, fmus[MODELS[n]], params[n]))
        ex = Execution(slaves, connections(), observers, scheme=scheme, keep_steps=keep_steps)
    except Exception:
        for s in slaves:             # removes the folders they were extracted into
            s.free()
        raise
    t0 = scenario.segments[0].t_start
    error = None
    try:
        ex.run(algorithm or make_algorithm(master), t0, scenario.stop_time, breakpoints=breakpoints(scenario))
    except CosimError as exc:
        error = exc
    finally:
        stats = ex.stats.to_dict(ex.slaves)
        ex.free()
    return RunResult(scenario, setup, master, overrides, rec, stats, error)


def _failure(error) -> dict | None:
    """Where and why a run stopped: time, FMU, FMI function, status and the FMU's message."""
    from gsfmu.master.slave import STATUS, CosimError
    if error is None:
        return None
    if isinstance(error, CosimError):
        return {"time": error.time, "fmu": error.fmu, "function": error.function,
                "status": STATUS.get(error.status, str(error.status)), "detail": error.detail}
    return {"time": None, "fmu": None, "function": None, "status": type(error).__name__, "detail": str(error)}


def summarize(result: RunResult) -> dict:
    """The figures of merit of a run (the ``summary.json`` of :func:`write_results`), no files,
    with what a report needs to show the run: the segments (Table I, SI) and their targets,
    the FMU parameters set (``overrides`` as given to :func:`run`), the actuator limits and,
    for a run that stopped, where and why.  End-of-segment values are taken at the
    communication point on the segment end (the master lands on every switch time); None
    where the run did not get there.

    Parameters
    ----------
    result : RunResult
        A finished or stopped run.

    Returns
    -------
    dict
        JSON-safe; errors in m, times in s, angles in rad.
    """
    t, col, err = tracking(result.recorder)
    i_max = int(np.argmax(err)) if len(err) else 0
    ends = [(float(err[i]), dict(zip(INPUT_NAMES, [float(col[f"controller.{c}"][i]) for c in CMD_NAMES])))
            if i is not None else None for _, i in segment_ends(result.scenario, t)]
    merit = {"t_reached": float(t[-1]) if len(t) else None,
             "max_error": float(err.max()) if len(err) else None,
             "max_error_time": float(t[i_max]) if len(err) else None,
             "rms": time_rms(t, err) if len(err) else None, "ends": ends}
    return summary_dict(result, merit)


def summary_dict(result: RunResult, merit: dict) -> dict:
    """:func:`summarize`'s dict from the figures of merit ``merit``, however they were
    computed (from the recorder's arrays, or streamed: :mod:`gsfmu.results.files`).

    Parameters
    ----------
    result : RunResult
        The run (its recorder is not read).
    merit : dict
        ``t_reached`` (s), ``max_error`` (m), ``max_error_time`` (s), ``rms`` (m) and ``ends``:
        per segment end (|p - p_R| in m, {input: command}) or None where the run did not get there.

    Returns
    -------
    dict
        JSON-safe; errors in m, times in s, angles in rad.
    """
    from gsfmu.model.params import InputLimits
    scenario, setup, stats, master, error = result.scenario, result.setup, result.stats, result.master, result.error
    segs = []
    t_ends = [s.t_start for s in scenario.segments[1:]] + [scenario.stop_time]
    for k, (t_end, end, tr, seg) in enumerate(zip(t_ends, merit["ends"], setup.trims, setup.segments)):
        segs.append({"t_end": t_end,
                     "position_error_end": end[0] if end is not None else None,
                     "commands_end": end[1] if end is not None else None,
                     "trim_commands": dict(zip(INPUT_NAMES, map(float, tr.inputs))),
                     "t_start": seg.t_start, "speed": seg.eta.speed, "yaw_rate": seg.eta.yaw_rate,
                     "gamma": seg.eta.gamma, "course_offset": seg.course_offset,
                     "end_error_target": scenario.end_error_target(k)})
    params = parameters(setup, master)
    for name, values in result.overrides.items():
        params[name].update(values)
    limits = InputLimits()
    return {
        "scenario": scenario.name, "segments": segs,
        "max_position_error": merit["max_error"],
        "max_position_error_time": merit["max_error_time"],
        "rms_position_error": merit["rms"],
        "steps": {k: stats[k] for k in ("accepted", "rejected", "dostep_calls", "h_min", "h_mean", "h_max")},
        "wall_time_s": stats["wall_time_s"], "realtime_factor": stats["realtime_factor"],
        "master": dataclasses.asdict(master),
        "completed": error is None, "error": None if error is None else str(error),
        "failure": _failure(error), "t_reached": merit["t_reached"],
        "description": scenario.description, "source": scenario.source, "stop_time": scenario.stop_time,
        "initial": {"position": scenario.initial.position, "heading": scenario.initial.heading,
                    "speed": scenario.initial.speed},
        "reference": {"position": scenario.reference_start.position, "course": scenario.reference_start.course,
                      "transition": scenario.reference_start.transition},
        "current": {"speed": scenario.current.speed, "direction": scenario.current.direction,
                    "w": scenario.current.w},
        "fmu_parameters": params,
        "input_limits": {n: [lo, hi] for n, lo, hi in zip(INPUT_NAMES, limits.lower, limits.upper)},
    }


def write_results(out: Path, result: RunResult) -> dict:
    """results.csv, summary.json (:func:`summarize`) and steps.csv (the master's steps: start
    time, size and whether it was accepted, in time order) in ``out``; the figures and the
    HTML report are :mod:`gsfmu.report.figures`'s and :mod:`gsfmu.report.html`'s.

    Parameters
    ----------
    out : str or path-like
        Output folder (created).
    result : RunResult
        The run.

    Returns
    -------
    dict
        The summary written.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t, col, _ = tracking(result.recorder)
    names = list(col)
    with open(out / "results.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time"] + names)
        for i in range(len(t)):
            w.writerow([repr(float(t[i]))] + [repr(float(col[c][i])) for c in names])
    summary = summarize(result)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    steps = [(float(a), float(b - a), "accepted") for a, b in zip(t[:-1], t[1:])]
    steps += [(float(a), float(h), "rejected") for a, h in result.stats.get("rejections", [])]
    steps.sort(key=lambda s: (s[0], s[2] == "accepted"))        # a rejected try before the step taken
    with open(out / "steps.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t_start_s", "step_s", "outcome"])
        w.writerows([repr(a), repr(h), o] for a, h, o in steps)
    return summary


def monolithic(scenario, table, t_eval, rtol: float = 1e-9):
    """The accuracy anchor: plant + continuous-time law (eq. 70) in one solve_ivp, same
    initial conditions and gains as the co-simulation.  Returns (t, x (n x 12), u (n x 5)).

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    table : GainTable
        The gains.
    t_eval : (n,) array_like
        Output times, s (absolute, from the first segment's start).
    rtol : float
        Relative and absolute tolerance of the solver.

    Returns
    -------
    t : (n,) array
        Times, s.
    x : (n, 12) array
        Plant states (m/s, rad/s, m, rad).
    u : (n, 5) array
        Commands (rad x 4, rpm).
    """
    from gsfmu.control.closed_loop import simulate_continuous
    from gsfmu.control.controller import ContinuousController
    from gsfmu.control.schedule import GainSchedule
    if scenario.actuators is not None:
        raise ValueError(f"{scenario.source}: the monolithic anchor has no actuator dynamics ([plant.actuators])")
    setup = prepare(scenario)
    x0 = np.array([setup.plant[f"initial.{n}"] for n in STATE_NAMES])
    u0 = np.array([setup.controller[f"u0.{n}"] for n in INPUT_NAMES])
    from gsfmu.model.vehicle import OceanCurrent, Vehicle
    veh = Vehicle(current=OceanCurrent(scenario.current.speed, scenario.current.direction, scenario.current.w))
    ctl = ContinuousController(GainSchedule(table), anti_windup=scenario.anti_windup, schedule_on=scenario.schedule_on)
    t0 = scenario.segments[0].t_start
    sol = simulate_continuous(veh, ctl, lambda t: setup.reference(t), x0, u0, scenario.stop_time - t0,
                              t_eval=np.asarray(t_eval) - t0, rtol=rtol, atol=rtol)
    return sol.t + t0, sol.y[:12].T, sol.y[12:].T
