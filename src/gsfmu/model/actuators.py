"""Optional actuator dynamics of the plant: first-order servos on the fins and the propeller.

The paper's plant takes its five inputs directly (:mod:`gsfmu.model.vehicle`); with
:class:`ActuatorParams` the plant is augmented with the five actual actuator positions
``a = [delta_d, delta_b, delta_s, delta_r, n]`` (rad x 4, rpm), each driven by

    a_i' = clip((sat(u_i) - a_i) / T_i, -R_i, R_i)

where ``u`` is the command, ``sat`` the actuator limits (:class:`gsfmu.model.params.InputLimits`),
``T_i`` the time constant (fins: ``fin_time_constant``, propeller:
``propeller_time_constant``) and ``R_i`` the rate limit (0: none).  The forces use the
saturated actual positions ``sat(a)``; since the lag aims at ``sat(u)`` and starts inside the
limits, ``a`` never leaves them (RK4 on a decay with h / T <= 0.5 does not overshoot).

Defaults (docs/design.md, "Actuator dynamics"): T = 0.1 s for all five, the "unified actuator
time constant" of Fossen's MSS ``npsauv.m`` (this vehicle's model, Healey & Lienard 1993);
fin rate limit 40 deg/s and no propeller rate limit are project assumptions (no published
servo rate for the NPS AUV II was found; MSS has none).

:func:`integrate` is the plant's RK4 on the 17-state augmented system (12 vehicle states and
the five actuator positions together).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from gsfmu.model.vehicle import rk4

FIN_TIME_CONSTANT = 0.1              # s, MSS npsauv.m T_actuator
PROPELLER_TIME_CONSTANT = 0.1        # s, MSS npsauv.m T_actuator (one constant for all five)
FIN_RATE_LIMIT = math.radians(40.0)  # rad/s, ASSUMPTION (see the module docstring)
PROPELLER_RATE_LIMIT = 0.0           # rpm/s, 0: none (ASSUMPTION)
SUBSTEP_FRACTION = 0.5               # RK4 substep <= this x the smallest time constant


@dataclass(frozen=True)
class ActuatorParams:
    """First-order servo parameters of the five actuators (SI, rpm for the propeller).

    Attributes
    ----------
    fin_time_constant : float
        Time constant of the four surfaces, s (> 0).
    fin_rate_limit : float
        Largest surface rate, rad/s (>= 0; 0: no rate limit).
    propeller_time_constant : float
        Time constant of the propeller speed, s (> 0).
    propeller_rate_limit : float
        Largest propeller acceleration, rpm/s (>= 0; 0: no rate limit).
    """
    fin_time_constant: float = FIN_TIME_CONSTANT
    fin_rate_limit: float = FIN_RATE_LIMIT
    propeller_time_constant: float = PROPELLER_TIME_CONSTANT
    propeller_rate_limit: float = PROPELLER_RATE_LIMIT

    def __post_init__(self):
        for name in ("fin_time_constant", "propeller_time_constant", "fin_rate_limit", "propeller_rate_limit"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"ActuatorParams.{name} must be a finite number, got {v!r}")
        for name in ("fin_time_constant", "propeller_time_constant"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"ActuatorParams.{name} must be > 0 s, got {getattr(self, name)!r}")
        for name in ("fin_rate_limit", "propeller_rate_limit"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"ActuatorParams.{name} must be >= 0 (0: no rate limit), got "
                                 f"{getattr(self, name)!r}")

    @property
    def time_constants(self) -> tuple[float, ...]:
        """T of [delta_d, delta_b, delta_s, delta_r, n], s."""
        return (self.fin_time_constant,) * 4 + (self.propeller_time_constant,)

    @property
    def rate_limits(self) -> tuple[float, ...]:
        """Rate limit of the five actuators (rad/s x 4, rpm/s; inf: none)."""
        fin = self.fin_rate_limit or math.inf
        return (fin,) * 4 + (self.propeller_rate_limit or math.inf,)

    def to_dict(self) -> dict:
        """The parameters as a JSON-safe dict (SI, rpm/s).

        Returns
        -------
        dict
        """
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "ActuatorParams":
        """Inverse of :meth:`to_dict`.

        Parameters
        ----------
        d : dict
            As from :meth:`to_dict`.

        Returns
        -------
        ActuatorParams
        """
        return cls(**d)


def actuator_rates(a, u_sat, params: ActuatorParams) -> list[float]:
    """a' of the five actuators for saturated commands ``u_sat``.

    Parameters
    ----------
    a : sequence of 5 float
        Actual positions (rad x 4, rpm).
    u_sat : sequence of 5 float
        Commands, already saturated at the actuator limits.
    params : ActuatorParams

    Returns
    -------
    list of 5 float
        Rates, rad/s x 4 and rpm/s.
    """
    out = []
    for ai, ui, T, R in zip(a, u_sat, params.time_constants, params.rate_limits):
        r = (ui - ai) / T
        out.append(R if r > R else (-R if r < -R else r))
    return out


def integrate(vehicle, params: ActuatorParams, x, a, u, h: float, max_substep: float = 0.01,
              u_rate=None) -> tuple[list[float], list[float]]:
    """State and actuator positions after h seconds: classical RK4 on the 17-state system
    [x; a] in n equal substeps, each at most ``max_substep`` and at most
    :data:`SUBSTEP_FRACTION` times the smallest time constant.  The command is ``u`` held,
    or the ramp u + u_rate tau, saturated at every RK stage (like
    :meth:`gsfmu.model.vehicle.Vehicle.integrate`); the forces use sat(a).

    Parameters
    ----------
    vehicle : Vehicle
        The plant.
    params : ActuatorParams
        The servos.
    x : sequence of 12 float
        Vehicle state.
    a : sequence of 5 float
        Actual actuator positions (rad x 4, rpm).
    u : sequence of 5 float
        Commands at the step's start.
    h : float
        Step, s.
    max_substep : float
        Largest RK4 substep, s.
    u_rate : sequence of 5 float, optional
        Command rate over the step (None or zeros: held).

    Returns
    -------
    x : list of 12 float
    a : list of 5 float
    """
    dt_max = min(max_substep, SUBSTEP_FRACTION * min(params.time_constants))
    sat, f = vehicle.saturate, vehicle._f

    def rhs(y, us):
        return f(y[:12], sat(y[12:])) + actuator_rates(y[12:], us, params)

    y = rk4(rhs, list(x) + list(a), u, h, max(1, math.ceil(h / dt_max - 1e-9)), sat, u_rate)
    return y[:12], y[12:]
