"""The AUV co-simulation of a scenario: the three FMUs wired for the generic master.

This is where the AUV meets the master: parameters for each FMU from the scenario (trims
give the plant's initial state, the controller's initial commands and the reference's
course offsets), the connection list, the recorded signals, and the results
(``results.csv``, ``summary.json``, ``steps.csv``; the figures and ``report.html`` are
:mod:`gsfmu.report`'s and :mod:`gsfmu.report_html`'s, from these files).
"""
from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .conventions import INPUT_NAMES
from .fmu.interface import COMMANDS, REF, STATE
from .kinematics import wrap_angle
from .master import (Connection, ErrorControlled, Execution, FixedStep, InputExtrapolationControlled, Progress,
                     Recorder, Slave)
from .reference import SegmentReference, course_offset
from .trim import trim_eta

STATE_NAMES = list(STATE)
CMD_NAMES = list(COMMANDS)
REF_NAMES = list(REF)
ORDER = ("controller", "plant", "reference")     # Gauss-Seidel: the controller samples the plant at t_k
MODELS = {"plant": "AuvPlant", "controller": "GainScheduledController", "reference": "TrajectoryReference"}
POSITION = [("plant", f"p.{a}") for a in "xyz"]                      # p, NED (m)
REFERENCE_POSITION = [("reference", f"ref.p.{a}") for a in "xyz"]    # p_R


@dataclass
class Setup:
    """Everything derived from a scenario before the FMUs are loaded."""
    segments: list            # Segment with course offsets
    trims: list
    reference: SegmentReference
    plant: dict
    controller: dict
    reference_params: dict


def prepare(scenario) -> Setup:
    """Trims, course offsets and the three FMUs' parameters for a scenario."""
    from .reference import Segment
    trims = [trim_eta(s.eta) for s in scenario.segments]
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
                  "current.w": scenario.current.w})
    # The actuators start where the initial trim holds them (a physical initial condition,
    # not a trim value given to the control law: the integrators take over from there).
    controller = {f"u0.{n}": float(v) for n, v in zip(INPUT_NAMES, tr0.inputs)}
    controller.update({"schedule_on": scenario.schedule_on, "anti_windup": scenario.anti_windup})
    if scenario.gain_table is not None:
        controller["gain_table"] = str(scenario.gain_table)
    rp = {"segments.count": len(segs), "p0.x": float(scenario.reference_position[0]),
          "p0.y": float(scenario.reference_position[1]), "p0.z": float(scenario.reference_position[2]),
          "course0": scenario.reference_course, "transition.duration": scenario.reference_start.transition}
    for k, s in enumerate(segs):
        rp.update({f"segment[{k}].t_start": s.t_start, f"segment[{k}].speed": s.eta.speed,
                   f"segment[{k}].yaw_rate": s.eta.yaw_rate, f"segment[{k}].gamma": s.eta.gamma,
                   f"segment[{k}].course_offset": s.course_offset})
    return Setup(segs, trims, ref, plant, controller, rp)


def breakpoints(scenario) -> list[float]:
    """Times the master must land on: the segment switches and, with ramped joints, the
    ramps' ends (where the reference's yaw rate and eta have a kink)."""
    starts = [s.t_start for s in scenario.segments[1:]]
    T = scenario.reference_start.transition
    return sorted(set(starts) | ({t + T for t in starts} if T > 0 else set()))


def connections() -> list[Connection]:
    return ([Connection("plant", n, "controller", n) for n in STATE_NAMES]
            + [Connection("reference", n, "controller", n) for n in REF_NAMES]
            + [Connection("controller", n, "plant", n) for n in CMD_NAMES])


RECORDED = ([("plant", n) for n in STATE_NAMES + ["p_dot.x", "p_dot.y", "p_dot.z", "speed"]]
            + [("controller", n) for n in CMD_NAMES + ["eta.speed", "eta.yaw_rate", "eta.gamma",
                                                     "error.p_E.x", "error.p_E.y", "error.p_E.z"]]
            + [("reference", n) for n in REF_NAMES + ["segment"]])


def make_algorithm(master: dict):
    """FixedStep, InputExtrapolationControlled or ErrorControlled (step doubling) from the
    scenario's master settings (SI)."""
    from .scenario import INPUT_EXTRAPOLATION
    if master["mode"] == "fixed":
        return FixedStep(master["step"])
    steps = dict(rtol=master["rtol"], h0=master["step"], h_min=master["min_step"], h_max=master["max_step"])
    # The body velocities: their local errors are what the positions integrate into a
    # deviation later.  Positions and angles get absolute tolerances only (how far the vehicle
    # is from the origin says nothing about how accurate its position is).
    velocities = ([(v, master["atol_velocity"]) for v in ("nu.u", "nu.v", "nu.w")]
                  + [(v, master["atol_rate"]) for v in ("nu.p", "nu.q", "nu.r")])
    if master["error_estimate"] == "extrapolation":
        # The controller's inputs (the plant's velocities, as sampled) and the plant's
        # inputs (the commands it extrapolates); the commands' sizes say nothing of their
        # accuracy either.
        monitor = [("controller", v, atol) for v, atol in velocities]
        monitor += [("plant", f"cmd.{n}", master["atol_command_angle"], 0.0) for n in INPUT_NAMES[:4]]
        monitor += [("plant", "cmd.n", master["atol_command_speed"], 0.0)]
        return InputExtrapolationControlled(monitor, order=INPUT_EXTRAPOLATION[master["input_extrapolation"]],
                                            **steps)
    monitor = [("plant", v, master["atol"], 0.0) for v in ("p.x", "p.y", "p.z")]
    monitor += [("plant", v, master["atol_angle"], 0.0) for v in ("lambda.phi", "lambda.theta", "lambda.psi")]
    monitor += [("plant", v, atol) for v, atol in velocities]
    return ErrorControlled(monitor, **steps)


def parameters(setup: Setup, master: dict) -> dict[str, dict]:
    """The FMU parameter values per slave name: the scenario's (``setup``) and the plant's
    input extrapolation from the master settings."""
    from .scenario import INPUT_EXTRAPOLATION
    plant = dict(setup.plant, **{"input.extrapolation": INPUT_EXTRAPOLATION[master.get("input_extrapolation",
                                                                                         "linear")]})
    return {"plant": plant, "controller": dict(setup.controller), "reference": dict(setup.reference_params)}


def run(scenario, fmus: dict, master: dict, progress: bool = True, overrides: dict | None = None,
        scheme: str = "gauss-seidel", recorded=RECORDED, algorithm=None, observers=()):
    """Co-simulate; returns (setup, recorder, statistics, error or None).

    ``overrides`` maps a slave name ("plant", "controller", "reference") to extra FMU
    parameter values applied over the scenario's (e.g. a campaign's plant perturbations);
    ``scheme`` is the :class:`Execution`'s, ``recorded`` the (slave, variable) pairs to
    record, ``algorithm`` replaces the one the master settings give (e.g. a Replay);
    ``observers`` are added to the execution's (after the recorder and the progress bar)."""
    from .master import CosimError
    setup = prepare(scenario)
    params = parameters(setup, master)
    for name, values in (overrides or {}).items():
        if name not in params:
            raise ValueError(f"overrides: unknown slave {name!r}; allowed: {sorted(params)}")
        params[name].update(values)
    rec = Recorder(recorded)
    marks = [s.t_start for s in scenario.segments[1:]]           # a progress line per segment in logs
    observers = [rec] + ([Progress(scenario.stop_time, marks=marks)] if progress else []) + list(observers)
    slaves = []
    try:
        for n in ORDER:
            slaves.append(Slave(n, fmus[MODELS[n]], params[n]))
        ex = Execution(slaves, connections(), observers, scheme=scheme)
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
    return setup, rec, stats, error


def tracking(rec: Recorder) -> tuple[np.ndarray, dict, np.ndarray]:
    """(t, columns by "slave.variable", tracking errors): the recorded signals and the
    derived ``error.*`` columns (position error |p - p_R|, its NED components, heading and
    roll errors)."""
    cols = [f"{s}.{v}" for s, v in rec.variables]
    data = rec.array()
    t = np.array(rec.t)
    col = {c: data[:, i] for i, c in enumerate(cols)} if len(data) else {c: np.zeros(0) for c in cols}
    p = np.column_stack([col["plant.p.x"], col["plant.p.y"], col["plant.p.z"]])
    pr = np.column_stack([col["reference.ref.p.x"], col["reference.ref.p.y"], col["reference.ref.p.z"]])
    dp = p - pr
    err = np.linalg.norm(dp, axis=1)
    extra = {"error.position": err, "error.x": dp[:, 0], "error.y": dp[:, 1], "error.z": dp[:, 2],
             "error.heading": wrap_angle(col["plant.lambda.psi"] - col["reference.ref.psi"]),
             "error.roll": col["plant.lambda.phi"]}
    return t, {**col, **extra}, err


def segment_ends(scenario, t) -> list[tuple[float, int | None]]:
    """(t_end, index of the communication point on it, or None if the run did not reach it)
    for every segment of the scenario."""
    out = []
    for t_end in [s.t_start for s in scenario.segments[1:]] + [scenario.stop_time]:
        i = int(np.argmin(np.abs(t - t_end))) if len(t) else 0
        out.append((t_end, i if len(t) and abs(t[i] - t_end) < 1e-9 * max(1.0, t_end) else None))
    return out


def segment_end_errors(scenario, t, p, p_ref) -> list[float]:
    """|p - p_R| at each segment end (the next segment's start; the last: the stop time), as
    in ``summary.json``; where a run has no communication point at a segment end (e.g.
    libcosim's ECCO), the error vector is interpolated linearly between the two points
    around it."""
    t = np.asarray(t)
    e = np.asarray(p) - np.asarray(p_ref)
    out = []
    for t_end, landed in segment_ends(scenario, t):
        k = int(np.searchsorted(t, t_end))
        if landed is not None:
            ev = e[landed]
        elif 0 < k < len(t):
            w = (t_end - t[k - 1]) / (t[k] - t[k - 1])
            ev = (1 - w) * e[k - 1] + w * e[k]
        else:
            raise ValueError(f"the run does not reach t = {t_end:g} s (it ends at {t[-1]:g} s)")
        out.append(float(np.linalg.norm(ev)))
    return out


def time_rms(t, e) -> float:
    """sqrt(1/T integral e^2 dt) (trapezoid): the RMS over time, not over samples, which a
    variable step would weight towards the transients where its samples crowd."""
    t, e = np.asarray(t, float), np.asarray(e, float)
    if len(t) < 2 or t[-1] <= t[0]:
        return float(np.sqrt(np.mean(e ** 2)))
    return float(np.sqrt(np.trapezoid(e ** 2, t) / (t[-1] - t[0])))


def _failure(error) -> dict | None:
    """Where and why a run stopped: time, FMU, FMI function, status and the FMU's message."""
    from .master import STATUS, CosimError
    if error is None:
        return None
    if isinstance(error, CosimError):
        return {"time": error.time, "fmu": error.fmu, "function": error.function,
                "status": STATUS.get(error.status, str(error.status)), "detail": error.detail}
    return {"time": None, "fmu": None, "function": None, "status": type(error).__name__, "detail": str(error)}


def summarize(scenario, setup: Setup, rec: Recorder, stats: dict, master: dict, error=None,
              overrides: dict | None = None) -> dict:
    """The figures of merit of a run (the ``summary.json`` of :func:`write_results`), no files,
    with what a report needs to show the run: the segments (Table I, SI) and their targets,
    the FMU parameters set (``overrides`` as given to :func:`run`), the actuator limits and,
    for a run that stopped, where and why.  End-of-segment values are taken at the
    communication point on the segment end (the master lands on every switch time); None
    where the run did not get there."""
    from .params import InputLimits
    t, col, err = tracking(rec)
    segs = []
    for k, ((t_end, i), tr, seg) in enumerate(zip(segment_ends(scenario, t), setup.trims, setup.segments)):
        segs.append({"t_end": t_end,
                     "position_error_end": float(err[i]) if i is not None else None,
                     "commands_end": dict(zip(INPUT_NAMES, [float(col[f"controller.{c}"][i]) for c in CMD_NAMES]))
                     if i is not None else None,
                     "trim_commands": dict(zip(INPUT_NAMES, map(float, tr.inputs))),
                     "t_start": seg.t_start, "speed": seg.eta.speed, "yaw_rate": seg.eta.yaw_rate,
                     "gamma": seg.eta.gamma, "course_offset": seg.course_offset,
                     "end_error_target": scenario.end_error_target(k)})
    i_max = int(np.argmax(err)) if len(err) else 0
    params = parameters(setup, master)
    for name, values in (overrides or {}).items():
        params[name].update(values)
    limits = InputLimits()
    return {
        "scenario": scenario.name, "segments": segs,
        "max_position_error": float(err.max()) if len(err) else None,
        "max_position_error_time": float(t[i_max]) if len(err) else None,
        "rms_position_error": time_rms(t, err) if len(err) else None,
        "steps": {k: stats[k] for k in ("accepted", "rejected", "dostep_calls", "h_min", "h_mean", "h_max")},
        "wall_time_s": stats["wall_time_s"], "realtime_factor": stats["realtime_factor"],
        "master": master,
        "completed": error is None, "error": None if error is None else str(error),
        "failure": _failure(error), "t_reached": float(t[-1]) if len(t) else None,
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


def write_results(out: Path, scenario, setup: Setup, rec: Recorder, stats: dict, master: dict, error=None,
                  overrides: dict | None = None) -> dict:
    """results.csv, summary.json (:func:`summarize`) and steps.csv (the master's steps: start
    time, size and whether it was accepted, in time order) in ``out``; the figures and the
    HTML report are :mod:`gsfmu.report`'s and :mod:`gsfmu.report_html`'s."""
    out.mkdir(parents=True, exist_ok=True)
    t, col, _ = tracking(rec)
    names = list(col)
    with open(out / "results.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time"] + names)
        for i in range(len(t)):
            w.writerow([repr(float(t[i]))] + [repr(float(col[c][i])) for c in names])
    summary = summarize(scenario, setup, rec, stats, master, error, overrides)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    steps = [(float(a), float(b - a), "accepted") for a, b in zip(t[:-1], t[1:])]
    steps += [(float(a), float(h), "rejected") for a, h in stats.get("rejections", [])]
    steps.sort(key=lambda s: (s[0], s[2] == "accepted"))        # a rejected try before the step taken
    with open(out / "steps.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t_start_s", "step_s", "outcome"])
        w.writerows([repr(a), repr(h), o] for a, h, o in steps)
    return summary


def monolithic(scenario, table, t_eval, rtol: float = 1e-9):
    """The accuracy anchor: plant + continuous-time law (eq. 70) in one solve_ivp, same
    initial conditions and gains as the co-simulation.  Returns (t, x (n x 12), u (n x 5))."""
    from .closed_loop import simulate_continuous
    from .controller import ContinuousController
    from .schedule import GainSchedule
    setup = prepare(scenario)
    x0 = np.array([setup.plant[f"initial.{n}"] for n in STATE_NAMES])
    u0 = np.array([setup.controller[f"u0.{n}"] for n in INPUT_NAMES])
    from .vehicle import OceanCurrent, Vehicle
    veh = Vehicle(current=OceanCurrent(scenario.current.speed, scenario.current.direction, scenario.current.w))
    ctl = ContinuousController(GainSchedule(table), anti_windup=scenario.anti_windup, schedule_on=scenario.schedule_on)
    t0 = scenario.segments[0].t_start
    sol = simulate_continuous(veh, ctl, lambda t: setup.reference(t), x0, u0, scenario.stop_time - t0,
                              t_eval=np.asarray(t_eval) - t0, rtol=rtol, atol=rtol)
    return sol.t + t0, sol.y[:12].T, sol.y[12:].T
