"""AuvPlant.fmu: the nonlinear NPS AUV (:class:`gsfmu.model.vehicle.Vehicle`) integrated in do_step."""
from __future__ import annotations

import math

import gsfmu.model.actuators as actuators
from gsfmu.fmu.base import GsfmuSlave
from gsfmu.fmu.interface import ACTUAL, COMMANDS, STATE, parse_perturbation
from gsfmu.fmu.state import is_numbers
from gsfmu.model.actuators import ActuatorParams
from gsfmu.model.params import NPS_AUV, perturbed_params
from gsfmu.model.vehicle import OceanCurrent, Vehicle, kinematics_rates


class AuvPlant(GsfmuSlave):
    """6-DOF AUV plant.  Inputs: the five actuator commands (saturated at the actuator
    limits); outputs: body velocities nu, position p, Euler angles lambda, inertial
    velocity p_dot, speed and the actual actuator positions ``actual.*``.  With
    ``actuators.enabled`` the five actuators are first-order servos with rate limits
    (:mod:`gsfmu.model.actuators`) integrated with the vehicle, their positions part of the FMU
    state; without, ``actual.*`` are the saturated commands.  All outputs are states (no
    direct feedthrough).

    Parameters
    ----------
    **kwargs
        As for :class:`gsfmu.fmu.base.GsfmuSlave`.
    """
    description = "NPS AUV / SDV 6-DOF plant (Healey & Lienard 1993) with the inputs of Silvestre et al. 2002"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.vehicle = None
        self.x = [0.0] * 12
        self.a = [0.0] * 5           # actual actuator positions (the saturated commands when disabled)
        self.servos = None           # ActuatorParams, or None: no actuator dynamics
        self._last_input = None      # (t_k, u_k) of the previous doStep, for input.extrapolation

    def _build_models(self):
        v = self.values
        factors, _ = parse_perturbation(v["perturbation"])     # validated when set
        params = perturbed_params(factors) if factors else NPS_AUV
        vehicle = Vehicle(params, OceanCurrent(v["current.speed"], v["current.direction"], v["current.w"]))
        servos = None
        if v["actuators.enabled"]:
            servos = ActuatorParams(v["actuators.fin_time_constant"], v["actuators.fin_rate_limit"],
                                    v["actuators.propeller_time_constant"], v["actuators.propeller_rate_limit"])
        self.vehicle, self.servos = vehicle, servos

    def _initialize(self):
        self._build_models()
        v = self.values
        self.x = [v[f"initial.{name}"] for name in STATE]
        initial = [v[f"initial.{name}"] for name in ACTUAL] if self.servos else [v[n] for n in COMMANDS]
        self.a = list(self.vehicle.saturate(initial))
        self._publish()

    def _publish(self):
        v, x = self.values, self.x
        for name, value in zip(STATE, x):
            v[name] = value
        v["p_dot.x"], v["p_dot.y"], v["p_dot.z"] = kinematics_rates(x[0:6], x[9], x[10], x[11])[:3]   # R(lambda) v
        v["speed"] = math.sqrt(x[0] ** 2 + x[1] ** 2 + x[2] ** 2)
        for name, value in zip(ACTUAL, self.a):
            v[name] = value

    def _step(self, t, h):
        v = self.values
        u = [v[name] for name in COMMANDS]
        rate = None
        last = self._last_input
        if v["input.extrapolation"] == 1 and last is not None and t > last[0]:
            dt = t - last[0]
            rate = [(a - b) / dt for a, b in zip(u, last[1])]
        if self.servos is None:
            x = self.vehicle.integrate(self.x, u, h, v["solver.max_substep"], u_rate=rate)
            a = list(self.vehicle.saturate(u if rate is None else [c + h * r for c, r in zip(u, rate)]))
        else:
            x, a = actuators.integrate(self.vehicle, self.servos, self.x, self.a, u, h, v["solver.max_substep"],
                                       u_rate=rate)
        if not all(math.isfinite(c) for c in x + a):
            return f"the plant state is no longer finite at t = {t + h}"
        self.x, self.a = x, a
        self._last_input = (t, u)
        self._publish()
        return None

    def _core_state(self):
        last = self._last_input
        return {"x": list(self.x), "a": list(self.a),
                "last_input": None if last is None else [last[0], list(last[1])]}

    def _set_core_state(self, core):
        self.x = [float(c) for c in core["x"]]
        self.a = [float(c) for c in core["a"]]
        last = core["last_input"]
        self._last_input = None if last is None else (float(last[0]), [float(a) for a in last[1]])

    @classmethod
    def _core_state_problem(cls, core):
        last = core.get("last_input", ()) if isinstance(core, dict) else ()
        if not (isinstance(core, dict) and set(core) == {"x", "a", "last_input"}
                and is_numbers(core["x"], len(STATE)) and is_numbers(core["a"], len(ACTUAL))
                and (last is None or isinstance(last, list) and len(last) == 2 and is_numbers(last[:1], 1)
                     and is_numbers(last[1], len(COMMANDS)))):
            return (f"core state must be {{x: {len(STATE)} numbers, a: {len(ACTUAL)} numbers, last_input: null or [t, "
                    f"{len(COMMANDS)} numbers]}}")
        return None
