"""AuvPlant.fmu: the nonlinear NPS AUV (:class:`gsfmu.vehicle.Vehicle`) integrated in do_step."""
from __future__ import annotations

import math

from ..params import NPS_AUV, perturbed_params
from ..vehicle import OceanCurrent, Vehicle, kinematics_rates
from .base import GsfmuSlave, is_numbers
from .interface import COMMANDS, STATE, parse_perturbation


class AuvPlant(GsfmuSlave):
    """6-DOF AUV plant.  Inputs: the five actuator commands (saturated at the actuator
    limits); outputs: body velocities nu, position p, Euler angles lambda, inertial
    velocity p_dot and speed.  All outputs are states (no direct feedthrough).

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
        self._last_input = None      # (t_k, u_k) of the previous doStep, for input.extrapolation

    def _build_models(self):
        v = self.values
        factors, _ = parse_perturbation(v["perturbation"])     # validated when set
        params = perturbed_params(factors) if factors else NPS_AUV
        self.vehicle = Vehicle(params, OceanCurrent(v["current.speed"], v["current.direction"], v["current.w"]))

    def _initialize(self):
        self._build_models()
        self.x = [self.values[f"initial.{name}"] for name in STATE]
        self._publish()

    def _publish(self):
        v, x = self.values, self.x
        for name, value in zip(STATE, x):
            v[name] = value
        v["p_dot.x"], v["p_dot.y"], v["p_dot.z"] = kinematics_rates(x[0:6], x[9], x[10], x[11])[:3]   # R(lambda) v
        v["speed"] = math.sqrt(x[0] ** 2 + x[1] ** 2 + x[2] ** 2)

    def _step(self, t, h):
        v = self.values
        u = [v[name] for name in COMMANDS]
        rate = None
        last = self._last_input
        if v["input.extrapolation"] == 1 and last is not None and t > last[0]:
            dt = t - last[0]
            rate = [(a - b) / dt for a, b in zip(u, last[1])]
        x = self.vehicle.integrate(self.x, u, h, v["solver.max_substep"], u_rate=rate)
        if not all(math.isfinite(a) for a in x):
            return f"the plant state is no longer finite at t = {t + h}"
        self.x = x
        self._last_input = (t, u)
        self._publish()
        return None

    def _core_state(self):
        last = self._last_input
        return {"x": list(self.x), "last_input": None if last is None else [last[0], list(last[1])]}

    def _set_core_state(self, core):
        self.x = [float(a) for a in core["x"]]
        last = core["last_input"]
        self._last_input = None if last is None else (float(last[0]), [float(a) for a in last[1]])

    @classmethod
    def _core_state_problem(cls, core):
        last = core.get("last_input", ()) if isinstance(core, dict) else ()
        if not (isinstance(core, dict) and set(core) == {"x", "last_input"} and is_numbers(core["x"], len(STATE))
                and (last is None or isinstance(last, list) and len(last) == 2 and is_numbers(last[:1], 1)
                     and is_numbers(last[1], len(COMMANDS)))):
            return (f"core state must be {{x: {len(STATE)} numbers, last_input: null or [t, "
                    f"{len(COMMANDS)} numbers]}}")
        return None
