"""AuvPlant.fmu: the nonlinear NPS AUV (:class:`gsfmu.vehicle.Vehicle`) integrated in do_step."""
from __future__ import annotations

import dataclasses
import json
import math

from ..params import NPS_AUV
from ..vehicle import OceanCurrent, Vehicle, kinematics_rates
from .base import GsfmuSlave

STATE = (("nu.u", "surge velocity, m/s"), ("nu.v", "sway velocity, m/s"), ("nu.w", "heave velocity, m/s"),
         ("nu.p", "roll rate, rad/s"), ("nu.q", "pitch rate, rad/s"), ("nu.r", "yaw rate, rad/s"),
         ("p.x", "north position (NED), m"), ("p.y", "east position (NED), m"),
         ("p.z", "depth (NED, down), m"), ("lambda.phi", "roll angle, rad"),
         ("lambda.theta", "pitch angle, rad"), ("lambda.psi", "yaw angle (heading), rad"))
COMMANDS = (("cmd.delta_d", "differential bow/stern planes command, rad"),
            ("cmd.delta_b", "common bow planes command, rad"),
            ("cmd.delta_s", "common stern planes command, rad"),
            ("cmd.delta_r", "rudder command, rad"),
            ("cmd.n", "propeller speed command, rpm"))


# Relative perturbations of the plant (robustness campaigns): "mass" scales the weight W
# and the buoyancy B together (m = W / g; the vehicle stays neutrally buoyant, so the
# perturbation is one of inertia, not of ballast), "buoyancy" scales B alone (a heavy or
# light vehicle), the inertias scale one entry of the inertia tensor, and any name of
# gsfmu.params.NPS_AUV_COEFFICIENTS scales that hydrodynamic coefficient.
RIGID_BODY_FACTORS = ("mass", "buoyancy", "Ix", "Iy", "Iz")
PERTURBABLE = RIGID_BODY_FACTORS + tuple(NPS_AUV.coefficients)


def parse_perturbation(text: str):
    """(factors dict, None) from the JSON text of the ``perturbation`` parameter, or
    (None, error message).  Empty text: no perturbation."""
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
                          "coefficient of gsfmu.params (e.g. Zds, Nr, Yv)")
        if isinstance(f, bool) or not isinstance(f, (int, float)) or not math.isfinite(f) or f <= 0:
            return None, f"factor of {name!r} must be a finite number > 0, got {f!r}"
    return {k: float(v) for k, v in data.items()}, None


def perturbed_params(factors: dict, base=NPS_AUV):
    """The plant parameters with the relative factors applied (see RIGID_BODY_FACTORS)."""
    coeffs = {k: base.coefficients[k] * f for k, f in factors.items() if k in base.coefficients}
    params = base.with_coefficients(**coeffs) if coeffs else base
    m, b = factors.get("mass", 1.0), factors.get("buoyancy", 1.0)
    return dataclasses.replace(params, W=base.W * m, B=base.B * m * b, Ix=base.Ix * factors.get("Ix", 1.0),
                               Iy=base.Iy * factors.get("Iy", 1.0), Iz=base.Iz * factors.get("Iz", 1.0))


class AuvPlant(GsfmuSlave):
    """6-DOF AUV plant.  Inputs: the five actuator commands (saturated at the actuator
    limits); outputs: body velocities nu, position p, Euler angles lambda, inertial
    velocity p_dot and speed.  All outputs are states (no direct feedthrough)."""

    description = "NPS AUV / SDV 6-DOF plant (Healey & Lienard 1993) with the inputs of Silvestre et al. 2002"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, desc in COMMANDS:
            self._declare(name, "input", 0.0, desc)
        for name, desc in STATE:
            self._declare(name, "output", 0.0, desc)
        for axis in "xyz":
            self._declare(f"p_dot.{axis}", "output", 0.0, f"inertial velocity {axis} (NED), m/s")
        self._declare("speed", "output", 0.0, "total speed |v|, m/s")
        for name, desc in STATE:
            self._declare(f"initial.{name}", "parameter", 1.5 if name == "nu.u" else 0.0, f"initial {desc}")
        self._declare("current.speed", "parameter", 0.0, "ocean current speed (horizontal), m/s (>= 0)",
                      check=lambda v: None if v >= 0 else "must be >= 0")
        self._declare("current.direction", "parameter", 0.0, "direction the current flows to (NED), rad")
        self._declare("current.w", "parameter", 0.0, "vertical current component (body z), m/s")
        # 0.2 s: the plant's fastest open-loop eigenvalue is about 3 rad/s up to 3 m/s (1.8 at
        # 2 m/s), so h |lambda| <= 0.6, far inside RK4's stability bound (2.78), and the
        # S-manoeuvre's deviation from the continuous anchor does not change (docs/benchmarks.md).
        self._declare("solver.max_substep", "parameter", 0.2,
                      "largest internal RK4 substep, s (accuracy knob; global error ~ max_substep^4)",
                      check=lambda v: None if 0 < v <= 1 else "must be in (0, 1] s")
        self._declare("input.extrapolation", "parameter", 1,
                      "commands between communication points: 0 = held (zero-order hold), 1 = linear "
                      "extrapolation from the last two communication points (first-order coupling)",
                      check=lambda v: None if v in (0, 1) else "must be 0 (hold) or 1 (linear)")
        self._declare("perturbation", "parameter", "",
                      "relative plant perturbations, JSON {name: factor > 0}: hydrodynamic coefficient names, "
                      "mass (W and B together), buoyancy (B alone), Ix, Iy, Iz; empty: nominal",
                      check=lambda v: parse_perturbation(v)[1])
        self.vehicle = None
        self.x = [0.0] * 12
        self._last_input = None      # (t_k, u_k) of the previous doStep, for input.extrapolation

    def _make_vehicle(self):
        v = self.values
        factors, _ = parse_perturbation(v["perturbation"])     # validated when set
        params = perturbed_params(factors) if factors else NPS_AUV
        return Vehicle(params, OceanCurrent(v["current.speed"], v["current.direction"], v["current.w"]))

    def _initialize(self):
        self.vehicle = self._make_vehicle()
        self.x = [self.values[f"initial.{name}"] for name, _ in STATE]
        self._publish()

    def _publish(self):
        v, x = self.values, self.x
        for (name, _), value in zip(STATE, x):
            v[name] = value
        v["p_dot.x"], v["p_dot.y"], v["p_dot.z"] = kinematics_rates(x[0:6], x[9], x[10], x[11])[:3]   # R(lambda) v
        v["speed"] = math.sqrt(x[0] ** 2 + x[1] ** 2 + x[2] ** 2)

    def _step(self, t, h):
        v = self.values
        u = (v["cmd.delta_d"], v["cmd.delta_b"], v["cmd.delta_s"], v["cmd.delta_r"], v["cmd.n"])
        rate = None
        last = self._last_input
        if v["input.extrapolation"] == 1 and last is not None and t > last[0]:
            dt = t - last[0]
            rate = [(a - b) / dt for a, b in zip(u, last[1])]
        x = self.vehicle.integrate(self.x, u, h, v["solver.max_substep"], u_rate=rate)
        if not all(math.isfinite(a) for a in x):
            return f"the plant state is no longer finite at t = {t + h}"
        self.x = x
        self._last_input = (t, list(u))
        self._publish()
        return None

    def _core_state(self):
        last = self._last_input
        return {"x": list(self.x), "last_input": None if last is None else [last[0], list(last[1])]}

    def _set_core_state(self, core):
        self.x = [float(a) for a in core["x"]]
        last = core.get("last_input")
        self._last_input = None if last is None else (float(last[0]), [float(a) for a in last[1]])
        if self._phase == "stepping" and self.vehicle is None:
            self.vehicle = self._make_vehicle()
