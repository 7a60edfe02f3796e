"""The AUV co-simulation's wiring: the three FMUs set up for the generic master.

This is where the AUV meets the master (:mod:`gsfmu.master`): parameters for each FMU from
the scenario (trims give the plant's initial state, the controller's initial commands and
the reference's course offsets), the connection list, the recorded signals, the master's
algorithm from the scenario's settings, and the in-process anchor problem of the same
scenario (:func:`anchor_problem`).  :mod:`gsfmu.cosim.run` runs it; :mod:`gsfmu.results`
writes and summarises the runs.
"""
from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from gsfmu.conventions import INPUT_NAMES
from gsfmu.errors import GsfmuError
from gsfmu.fmu.interface import ACTUAL, COMMANDS, REF, STATE, actuator_parameters
from gsfmu.guidance.reference import SegmentReference, course_offset
from gsfmu.master.algorithms import AtStepLimit, ErrorControlled, FixedStep, InputExtrapolationControlled
from gsfmu.master.execution import Connection
from gsfmu.model.trim import trim_eta
from gsfmu.results.metrics import ERROR_COLUMNS
from gsfmu.scenario.scenario import MasterSettings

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
    if scenario.controller.derivative != "difference":     # the FMU's default
        controller["derivative"] = scenario.controller.derivative
    if scenario.controller.feedback != "state":            # the FMU's default
        controller["feedback"] = scenario.controller.feedback
    if scenario.sensors.enabled:                             # the FMU's default: exact measurements
        controller.update({f"noise.{k}": v for k, v in scenario.sensors.to_dict().items()})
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


class WiringError(GsfmuError, ValueError):
    """A scenario or an override the co-simulation cannot be wired for (a ValueError, as
    callers catching bad input expect)."""


def anchor_problem(scenario, table) -> dict:
    """The scenario as the in-process closed loop of
    :func:`gsfmu.control.closed_loop.monolithic`: the co-simulation's initial state and
    commands (:func:`prepare`), its current, reference and controller settings, the gains
    ``table``.

    Parameters
    ----------
    scenario : Scenario
        The scenario (without ``[plant.actuators]``: the anchor has no actuator dynamics).
    table : GainTable or ControllerTable
        The gains, or the dynamic controllers (then the law is
        :class:`gsfmu.control.dynamic_controller.ContinuousDynamicController`).

    Returns
    -------
    dict
        The keyword arguments of :func:`gsfmu.control.closed_loop.monolithic` but ``t_eval``
        and ``rtol``: ``vehicle``, ``controller``, ``reference``, ``x0``, ``u0``, ``t0`` and
        ``t_stop`` (SI).

    Raises
    ------
    WiringError
        The scenario has actuator dynamics.
    """
    from gsfmu.control.controller import ContinuousController
    from gsfmu.control.schedule import GainSchedule
    from gsfmu.model.vehicle import OceanCurrent, Vehicle
    if scenario.actuators is not None:
        raise WiringError(f"{scenario.source}: the monolithic anchor has no actuator dynamics ([plant.actuators])")
    setup = prepare(scenario)
    current = scenario.current
    if table.feedback == "output":
        from gsfmu.control.dynamic_controller import ContinuousDynamicController, ControllerSchedule
        law = ContinuousDynamicController(ControllerSchedule(table), anti_windup=scenario.anti_windup)
    else:
        law = ContinuousController(GainSchedule(table), anti_windup=scenario.anti_windup,
                                   schedule_on=scenario.schedule_on)
    return {"vehicle": Vehicle(current=OceanCurrent(current.speed, current.direction, current.w)),
            "controller": law,
            "reference": setup.reference,
            "x0": np.array([setup.plant[f"initial.{n}"] for n in STATE_NAMES]),
            "u0": np.array([setup.controller[f"u0.{n}"] for n in INPUT_NAMES]),
            "t0": scenario.segments[0].t_start, "t_stop": scenario.stop_time}
