"""GainScheduledController.fmu: the discrete D-methodology law (:class:`gsfmu.control.controller.DiscreteController`)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from pythonfmu.enums import Fmi2Status

from gsfmu.control.controller import DiscreteController, Reference
from gsfmu.control.dynamic_controller import ControllerSchedule, ControllerTable, DiscreteDynamicController
from gsfmu.control.schedule import GainSchedule, GainTable, plant_mismatch
from gsfmu.fmu.base import Discard, GsfmuSlave
from gsfmu.fmu.interface import ACTUAL, COMMANDS, STATE, parse_actuators_parameter
from gsfmu.fmu.state import is_number, is_numbers
from gsfmu.model.sensors import STD_FIELDS, SensorNoise

EMBEDDED_TABLE = "gain_table.json"   # in the FMU's resources/


class GainScheduledController(GsfmuSlave):
    """Gain-scheduled trajectory-tracking controller.  At each communication point t_k it
    reads the measured state and the reference, and outputs u_k (held until t_k+1).  The
    outputs change only in doStep (no direct feedthrough).

    ``max_step`` is the longest next step at which the sampled loop keeps its margin (the
    gain table's h_max at the last scheduling point, for ``max_step.coupling``).  A longer
    doStep is taken, and the first one logs a warning that names the limit and what it
    costs, so that a master that knows nothing of ``max_step`` (fmuCheck's and fmusim's
    defaults, a user's fixed step) runs to its end; with ``max_step.enforce`` it is refused
    with fmi2Discard instead, for masters that retry shorter (gsfmu's own master and the
    exported system files set it).  A refused step never asks the master to terminate
    (``fmi2GetBooleanStatus(fmi2Terminated)`` stays false: :mod:`gsfmu.fmu.build.hostload`).

    Parameters
    ----------
    **kwargs
        As for :class:`gsfmu.fmu.base.GsfmuSlave`.
    """
    description = ("Gain-scheduled H-infinity trajectory-tracking controller, D-methodology "
                   "(Silvestre, Pascoal & Kaminer 2002, eq. 70), discrete incremental form")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.law = None
        self.noise = SensorNoise()
        self._warned_long_step = False      # the first step above max_step has been reported

    def _table_file(self) -> str:
        return self.values["gain_table"] or str(Path(self.resources) / EMBEDDED_TABLE)

    def _build_models(self):
        v = self.values
        output = v["feedback"] == "output"
        try:
            table = (ControllerTable if output else GainTable).load(self._table_file())
        except (ValueError, KeyError) as exc:
            return f"parameter 'gain_table': {exc} (parameter 'feedback' = {v['feedback']!r})"
        problem = plant_mismatch(table.actuators, parse_actuators_parameter(v["plant.actuators"])[0])
        if problem:
            return f"parameter 'plant.actuators': {problem}"
        if output:
            if v["derivative"] != "difference":
                return (f"parameter 'derivative' = {v['derivative']!r}: the output-feedback law takes increments of "
                        "its measurements ('difference') only")
            self.law = DiscreteDynamicController(ControllerSchedule(table), anti_windup=v["anti_windup"])
        else:
            self.law = DiscreteController(GainSchedule(table), anti_windup=v["anti_windup"],
                                          schedule_on=v["schedule_on"], derivative=v["derivative"])
        self.noise = SensorNoise(**{name: v[f"noise.{name}"] for name in STD_FIELDS}, seed=v["noise.seed"])
        return None

    def _initialize(self):
        msg = self._build_models()
        if msg:
            return msg
        v = self.values
        self.law.reset([v[f"u0.{name[4:]}"] for name in COMMANDS])
        self._publish()
        return None

    def _publish(self):
        v, law = self.values, self.law
        for name, value in zip(COMMANDS, law.u):
            v[name] = float(value)
        v["error.p_E.x"], v["error.p_E.y"], v["error.p_E.z"] = (float(a) for a in law.e_p)
        v["eta.speed"], v["eta.yaw_rate"], v["eta.gamma"] = law.eta_k
        v["out_of_envelope_time"] = law.out_of_envelope_time
        limit = law.max_step(v["max_step.coupling"])
        v["max_step"] = 0.0 if limit is None else limit

    def _step(self, t, h):
        v = self.values
        limit = v["max_step"]
        if limit > 0.0 and h > limit * (1.0 + 1e-9):
            what = (f"communication step {h:.6g} s at t = {t:.9g} s exceeds max_step = {limit:.6g} s, the largest "
                    f"step at which the sampled loop is stable with margin at the current scheduling point "
                    f"(coupling {v['max_step.coupling']!r})")
            if v["max_step.enforce"]:
                return Discard(f"fmi2DoStep: {what}; take steps <= max_step (read it after each step)")
            if not self._warned_long_step:
                self._warned_long_step = True
                self.log(f"{self.instance_name}: fmi2DoStep: {what}; the step is taken, but the closed loop "
                         "may oscillate or diverge and its results are not those of the design: take steps "
                         "<= max_step, or set max_step.enforce = true to have such steps refused with "
                         "fmi2Discard (reported once per instance)", Fmi2Status.warning)
        measured = np.array([v[name] for name in STATE])
        if self.noise.enabled:                      # the sensors' noise, when the scenario gives one
            measured += self.noise.sample(t)
        nu, p, lam = measured[0:6], measured[6:9], measured[9:12]
        ref = Reference(p=np.array([v["ref.p.x"], v["ref.p.y"], v["ref.p.z"]]), psi=v["ref.psi"],
                        yaw_rate=v["ref.yaw_rate"], yaw_integral=v["ref.yaw_integral"],
                        eta=(v["ref.eta.speed"], v["ref.eta.yaw_rate"], v["ref.eta.gamma"]))
        if self.law.schedule.table.actuators is None:
            self.law.step(t, nu, p, lam, ref)
        else:
            self.law.step(t, nu, p, lam, ref, [v[name] for name in ACTUAL])
        self._publish()
        return None

    def _core_state(self):
        return {"law": None if self.law is None else self.law.state()}

    def _set_core_state(self, core):
        if core["law"] is not None and self.law is not None:
            self.law.set_state(core["law"])

    @classmethod
    def _core_state_problem(cls, core):
        if isinstance(core, dict) and set(core) == {"law"} and (core["law"] is None or is_law_state(core["law"])
                                                                 or is_dynamic_law_state(core["law"])):
            return None
        return ("core state must be {law: null or the control law's state (DiscreteController.state() or "
                "DiscreteDynamicController.state())}")


# What both laws' states hold besides their own (DiscreteController.state, DiscreteDynamicController.state).
_LAW_KEYS = {"u", "prev", "out_of_envelope_time", "clamp_count", "e_p", "eta_k"}


def _has_law_fields(law: dict) -> bool:
    """The fields of :data:`_LAW_KEYS` but ``prev`` have their layout."""
    return (is_numbers(law["u"], len(COMMANDS)) and is_numbers(law["e_p"], 3) and is_numbers(law["eta_k"], 3)
            and is_number(law["out_of_envelope_time"]) and type(law["clamp_count"]) is int)


def is_law_state(law) -> bool:
    """Whether decoded JSON has the layout of :meth:`DiscreteController.state`.

    Parameters
    ----------
    law : object
        Decoded JSON.

    Returns
    -------
    bool
    """
    if not (isinstance(law, dict) and set(law) == _LAW_KEYS):
        return False
    prev = law["prev"]
    return (_has_law_fields(law)
            and (prev is None or isinstance(prev, list) and len(prev) == 7 and is_number(prev[0])
                 and is_numbers(prev[1], 6) and is_numbers(prev[2], 3) and is_numbers(prev[3], 3)
                 and is_number(prev[4]) and (prev[5] is None or is_numbers(prev[5], 5))
                 and is_numbers(prev[6], 3)))


def is_dynamic_law_state(law) -> bool:
    """Whether decoded JSON has the layout of :meth:`DiscreteDynamicController.state`.

    Parameters
    ----------
    law : object
        Decoded JSON.

    Returns
    -------
    bool
    """
    if not (isinstance(law, dict) and set(law) == _LAW_KEYS | {"x_c1"}):
        return False
    prev = law["prev"]
    return (_has_law_fields(law) and isinstance(law["x_c1"], list) and is_numbers(law["x_c1"], len(law["x_c1"]))
            and (prev is None or isinstance(prev, list) and len(prev) == 6 and is_number(prev[0])
                 and is_numbers(prev[1], 6) and is_numbers(prev[2], 3) and is_numbers(prev[3], 3)
                 and is_numbers(prev[4], 3) and is_number(prev[5])))
