"""The vehicle's parameter set: every constant and coefficient of the plant, in one place.

NPS AUV / Swimmer Delivery Vehicle of Healey & Lienard (1993) as coded in Fossen's MSS
``npsauv.m`` (current structure: M = M_RB + M_A, rho = 1025, mass = W/g, cross-flow drag
with H_x = B_x = 0.53 m).  Hydrodynamic coefficients are non-dimensional ("prime" system);
each one's meaning is in Healey & Lienard (1993), Table 1, and in ``npsauv.m``.

Project assumptions, not source data, are marked ASSUMPTION below.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field

# Non-dimensional hydrodynamic coefficients (MSS npsauv.m, identical in the legacy file).
NPS_AUV_COEFFICIENTS: dict[str, float] = {
    # X
    "Xpp": 7.0e-3, "Xqq": -1.5e-2, "Xrr": 4.0e-3, "Xpr": 7.5e-4, "Xudot": -7.6e-3,
    "Xwq": -2.0e-1, "Xvp": -3.0e-3, "Xvr": 2.0e-2, "Xqds": 2.5e-2, "Xqdb2": -1.3e-3,
    "Xrdr": -1.0e-3, "Xvv": 5.3e-2, "Xww": 1.7e-1, "Xvdr": 1.7e-3, "Xwds": 4.6e-2,
    "Xwdb2": 0.5e-2, "Xdsds": -1.0e-2, "Xdrdr": -1.0e-2, "Xqdsn": 2.0e-3,
    "Xwdsn": 3.5e-3, "Xdsdsn": -1.6e-3,
    # Y
    "Ypdot": 1.2e-4, "Yrdot": 1.2e-3, "Ypq": 4.0e-3, "Yqr": -6.5e-3, "Yvdot": -5.5e-2,
    "Yp": 3.0e-3, "Yr": 3.0e-2, "Yvq": 2.4e-2, "Ywp": 2.3e-1, "Ywr": -1.9e-2,
    "Yv": -1.0e-1, "Yvw": 6.8e-2, "Ydr": 2.7e-2,
    # Z
    "Zqdot": -6.8e-3, "Zpp": 1.3e-4, "Zpr": 6.7e-3, "Zrr": -7.4e-3, "Zwdot": -2.4e-1,
    "Zq": -1.4e-1, "Zvp": -4.8e-2, "Zvr": 4.5e-2, "Zw": -3.0e-1, "Zvv": -6.8e-2,
    "Zds": -7.3e-2, "Zdb2": -1.3e-2, "Zqn": -2.9e-3, "Zwn": -5.1e-3, "Zdsn": -1.0e-2,
    # K
    "Kpdot": -1.0e-3, "Krdot": -3.4e-5, "Kpq": -6.9e-5, "Kqr": 1.7e-2, "Kvdot": 1.2e-4,
    "Kp": -1.1e-2, "Kr": -8.4e-4, "Kvq": -5.1e-3, "Kwp": -1.3e-4, "Kwr": 1.4e-2,
    "Kv": 3.1e-3, "Kvw": -1.9e-1, "Kdb2": 0.0, "Kpn": -5.7e-4, "Kprop": 0.0,
    # M
    "Mqdot": -1.7e-2, "Mpp": 5.3e-5, "Mpr": 5.0e-3, "Mrr": 2.9e-3, "Mwdot": -6.8e-3,
    "Muq": -6.8e-2, "Mvp": 1.2e-3, "Mvr": 1.7e-2, "Muw": 1.0e-1, "Mvv": -2.6e-2,
    "Mds": -4.1e-2, "Mdb2": 3.5e-3, "Mqn": -1.6e-3, "Mwn": -2.9e-3, "Mdsn": -5.2e-3,
    # N
    "Npdot": -3.4e-5, "Nrdot": -3.4e-3, "Npq": -2.1e-2, "Nqr": 2.7e-3, "Nvdot": 1.2e-3,
    "Np": -8.4e-4, "Nr": -1.6e-2, "Nvq": -1.0e-2, "Nwp": -1.7e-2, "Nwr": 7.4e-3,
    "Nv": -7.4e-3, "Nvw": -2.7e-2, "Ndr": -1.3e-2, "Nprop": 0.0,
}


def _default_kdd() -> float:
    # ASSUMPTION (project, not source data): roll authority of the differential planes,
    # tau_4 += r3 u^2 K'dd delta_d.  The source model has none (Kdb2 = 0).  In the paper
    # delta_d is the differential mode of the bow AND stern planes, so K'dd is sized from
    # both pairs' lift with an assumed spanwise centre of pressure of 0.5 m for each:
    # K'dd = (2 |Zdb2| y_b + |Zds| y_s) / L  (about 9.3e-3).
    c = NPS_AUV_COEFFICIENTS
    y_b = y_s = 0.5
    return (2.0 * abs(c["Zdb2"]) * y_b + abs(c["Zds"]) * y_s) / 5.3


@dataclass(frozen=True)
class InputLimits:
    """Actuator limits; the plant saturates its inputs here and the controller's
    anti-windup uses the same numbers.  Order: [delta_d, delta_b, delta_s, delta_r, n]."""
    surface_max: float = math.radians(20.0)       # rad, all control surfaces
    # ASSUMPTION: 2500 rpm instead of the source's 1500 rpm, which cannot hold the
    # Table I trims (V = 2 m/s needs about 1590 rpm straight, about 1920 rpm in the turns).
    n_min: float = 0.0                            # rpm
    n_max: float = 2500.0                         # rpm

    @property
    def lower(self) -> tuple[float, ...]:
        s = self.surface_max
        return (-s, -s, -s, -s, self.n_min)

    @property
    def upper(self) -> tuple[float, ...]:
        s = self.surface_max
        return (s, s, s, s, self.n_max)


@dataclass(frozen=True)
class VehicleParams:
    """All constants of the NPS AUV / SDV plant (SI units unless stated)."""
    L: float = 5.3                 # m, length and reference length
    g: float = 9.81                # m/s^2
    W: float = 53400.0             # N, weight
    B: float = 53400.0             # N, buoyancy (neutral)
    rho: float = 1025.0            # kg/m^3
    r_bg: tuple[float, float, float] = (0.0, 0.0, 0.061)   # m, CG w.r.t. CO (= CB)
    r_bb: tuple[float, float, float] = (0.0, 0.0, 0.0)     # m, CB w.r.t. CO
    Ix: float = 2038.0             # kg m^2
    Iy: float = 13587.0            # kg m^2
    Iz: float = 13587.0            # kg m^2
    Ixy: float = -13.58            # inertia tensor [[Ix,-Ixy,-Ixz],[-Ixy,Iy,-Iyz],[-Ixz,-Iyz,Iz]]
    Iyz: float = -13.58            # kg m^2
    Ixz: float = -13.58            # kg m^2
    Cdy: float = 0.5               # cross-flow drag coefficients
    Cdz: float = 0.6               # (z direction; Cdy: y direction)
    Hx: float = 0.53               # m, average body height / width for cross-flow drag
    Bx: float = 0.53               # m (Hx: height, Bx: width)
    n_strips: int = 11             # cross-flow stations x = -L/2 ... L/2, weight L/10
    Cd0: float = 0.00385           # axial drag / propulsion coefficient
    prop_k: float = 0.012          # m/rad: propeller speed ratio prop_k * n[rad/s] / u
    prop_ct: float = 0.008         # thrust coefficient of the slipstream correction
    # Validity guard (MSS npsauv.m): the propeller speed ratio prop_k n / u diverges as
    # u -> 0, so u is replaced by max(u, u_min_prop) inside the ratio and the slipstream factor.  The model is meant for forward flight, u in about [0.5, 3] m/s.
    u_min_prop: float = 0.1        # m/s
    Kdd: float = field(default_factory=_default_kdd)   # ASSUMPTION, see _default_kdd
    coefficients: dict[str, float] = field(default_factory=lambda: dict(NPS_AUV_COEFFICIENTS))  # non-dimensional, by name
    limits: InputLimits = field(default_factory=InputLimits)   # actuator limits

    @property
    def mass(self) -> float:
        """kg, W/g as in the current MSS file."""
        return self.W / self.g

    def with_coefficients(self, **scaled: float) -> "VehicleParams":
        """A copy with named hydrodynamic coefficients replaced, e.g. ``Zds=-0.08``."""
        unknown = set(scaled) - set(self.coefficients)
        if unknown:
            raise KeyError(f"unknown hydrodynamic coefficient(s): {sorted(unknown)}")
        return dataclasses.replace(self, coefficients={**self.coefficients, **scaled})


NPS_AUV = VehicleParams()


def vehicle_digest(params: VehicleParams = NPS_AUV) -> str:
    """SHA-256 of every field of the vehicle data (a gain table records the one it was
    designed for).

    Parameters
    ----------
    params : VehicleParams
        The vehicle's constants.

    Returns
    -------
    str
        Hex digest.
    """
    data = json.dumps(dataclasses.asdict(params), sort_keys=True, default=repr)
    return hashlib.sha256(data.encode()).hexdigest()


# Relative perturbations of the plant (robustness campaigns): "mass" scales the weight W
# and the buoyancy B together (m = W / g; the vehicle stays neutrally buoyant, so the
# perturbation is one of inertia, not of ballast), "buoyancy" scales B alone (a heavy or
# light vehicle), the inertias scale one entry of the inertia tensor, and any name of
# NPS_AUV_COEFFICIENTS scales that hydrodynamic coefficient.
RIGID_BODY_FACTORS = ("mass", "buoyancy", "Ix", "Iy", "Iz")
PERTURBABLE = RIGID_BODY_FACTORS + tuple(NPS_AUV.coefficients)


def perturbed_params(factors: dict, base: VehicleParams = NPS_AUV) -> VehicleParams:
    """The vehicle parameters with relative factors applied.

    Parameters
    ----------
    factors : dict
        Name of :data:`PERTURBABLE` -> factor (> 0, 1 = nominal): a hydrodynamic
        coefficient, or one of :data:`RIGID_BODY_FACTORS`.
    base : VehicleParams
        The nominal parameters.

    Returns
    -------
    VehicleParams
    """
    coeffs = {k: base.coefficients[k] * f for k, f in factors.items() if k in base.coefficients}
    params = base.with_coefficients(**coeffs) if coeffs else base
    m, b = factors.get("mass", 1.0), factors.get("buoyancy", 1.0)
    return dataclasses.replace(params, W=base.W * m, B=base.B * m * b, Ix=base.Ix * factors.get("Ix", 1.0),
                               Iy=base.Iy * factors.get("Iy", 1.0), Iz=base.Iz * factors.get("Iz", 1.0))
