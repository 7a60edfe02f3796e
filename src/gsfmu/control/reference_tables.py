"""The reference gain tables shipped with gsfmu: the default grid ("envelope"), the paper's, and
the paper's designed for the default actuator dynamics.

Why they exist: the LMIs are solved to the solver's tolerance, not exactly, and which point
of the tolerance ball an interior-point solver ends on depends on the machine's floating-point
arithmetic (the BLAS kernel: a design on another CPU gives gains that differ by about the
solver's accuracy).  The stepped S-manoeuvre saturates its rudder at the first turn entry and
turns such differences into millimetres at the segment ends.  So ``make main``, a scenario's
``gain_table = "auto"`` and the tests use these tables, designed once and committed with their
provenance (``meta.machine``, ``meta.versions``); the numbers the README quotes are theirs and
do not depend on the machine that reproduces them.  ``gsfmu design`` always designs afresh
and says how far its table is from the reference of the same grid (:func:`compare_tables`).

A reference table stands for a design only if it was made from the same inputs: the grid, the
design specification, the plant (actuators) and the vehicle data (:func:`design_inputs`).  The
specification's solver settings (:data:`SOLVER_SETTINGS`: which solver, its tolerances) are
not inputs: they say how the LMIs were solved, not which LMIs, and a design by the other solver
lies from the reference about as far as a design on another machine (docs/design.md "The
solver").  The shipped references were made by Clarabel (their ``spec`` has no ``solver``
entry); the default design, by CVXOPT, is matched to them all the same.
:func:`reference_for` returns None otherwise, and the caller designs.  docs/design.md
("Reference gain tables") says how they are remade and how far a fresh design may lie from
them.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from gsfmu.control.schedule import GainTable
from gsfmu.model.params import NPS_AUV, vehicle_digest

DATA = Path(__file__).resolve().parents[1] / "data"
# name -> file: the default grid, the paper's grid, and the paper's grid designed for the
# default actuator dynamics (gsfmu.model.actuators.ActuatorParams(), what `gsfmu run` designs for
# scenarios/s_manoeuvre_actuators.toml).
REFERENCE_FILES = {"envelope": "gain_table_envelope.json", "paper": "gain_table_paper.json",
                   "paper_actuators": "gain_table_paper_actuators.json"}


# The DesignSpec fields that choose how the LMIs are solved (gsfmu.control.synthesis), left out of
# the design inputs.
SOLVER_SETTINGS = ("solver", "solver_tol", "cvxopt_tol", "cvxopt_reltol", "cvxopt_feastol", "cvxopt_max_iters",
                   "cvxopt_refinement")


def _problem(spec: dict) -> dict:
    return {k: v for k, v in spec.items() if k not in SOLVER_SETTINGS}


def design_inputs(table: GainTable) -> dict:
    """What a table was designed from: grid (SI), specification, plant and vehicle digest.

    Parameters
    ----------
    table : GainTable
        A designed table.

    Returns
    -------
    dict
        JSON-like; two tables with equal inputs are designs of the same problem (the
        specification without its :data:`SOLVER_SETTINGS`).
    """
    return {"grid": [list(map(float, a)) for a in (table.speeds, table.yaw_rates, table.gammas)],
            "spec": _problem(table.spec), "actuators": table.actuators, "vehicle": table.meta.get("vehicle")}


def reference_path(name: str) -> Path:
    """The file of the shipped reference table of that name ("envelope", "paper",
    "paper_actuators").

    Parameters
    ----------
    name : str
        A key of :data:`REFERENCE_FILES`.

    Returns
    -------
    Path
    """
    if name not in REFERENCE_FILES:
        raise KeyError(f"no reference gain table named {name!r} (there are: {', '.join(REFERENCE_FILES)})")
    return DATA / REFERENCE_FILES[name]


def reference_table(name: str) -> GainTable:
    """The shipped reference table of that name, loaded.

    Parameters
    ----------
    name : str
        A key of :data:`REFERENCE_FILES`.

    Returns
    -------
    GainTable
    """
    return GainTable.load(reference_path(name))


def reference_for(speeds, yaw_rates, gammas, spec_dict: dict, actuators=None, vehicle=NPS_AUV) -> Path | None:
    """The shipped reference table designed from exactly these inputs, or None.

    Parameters
    ----------
    speeds, yaw_rates, gammas : sequence of float
        The grid, SI (m/s, rad/s, rad).
    spec_dict : dict
        ``DesignSpec.to_dict()`` of the design (its :data:`SOLVER_SETTINGS` are not compared).
    actuators : dict, optional
        ``ActuatorParams.to_dict()`` of the plant's servos (None: none).
    vehicle : VehicleParams
        The vehicle data.

    Returns
    -------
    Path or None
    """
    wanted = {"grid": [sorted(map(float, a)) for a in (speeds, yaw_rates, gammas)], "spec": _problem(spec_dict),
              "actuators": actuators, "vehicle": vehicle_digest(vehicle)}
    for name in REFERENCE_FILES:
        path = reference_path(name)
        if path.is_file() and _same(design_inputs(GainTable.load(path)), wanted):
            return path
    return None


def _same(a, b) -> bool:
    """Equality of JSON-like values, floats compared to 1e-12 relative (a grid in degrees
    converted to radians may differ from the stored one in the last bit)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) or isinstance(b, float):
        return (isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool)
                and math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-300))
    return a == b


def posterior_checks(table: GainTable) -> list[str]:
    """What fails of the design's posterior checks, point by point (empty: all pass): the
    closed loop's H-infinity norm at or below the LMI bound, its damping at or above
    ``zeta_min`` and its slowest pole at or faster than ``decay_min`` (1e-6 relative slack
    for the solver's accuracy).

    Parameters
    ----------
    table : GainTable
        A designed table.

    Returns
    -------
    list of str
    """
    spec, out = table.spec, []
    for rec in table.points:
        where = f"point {rec['index']}"
        if not rec["hinf_norm"] <= rec["gamma_bound"] * (1 + 1e-6):
            out.append(f"{where}: H-infinity norm {rec['hinf_norm']:.6g} above the bound {rec['gamma_bound']:.6g}")
        if not rec["min_damping"] >= spec["zeta_min"] * (1 - 1e-6):
            out.append(f"{where}: damping {rec['min_damping']:.4g} below {spec['zeta_min']}")
        if not rec["slowest_pole"] >= spec["decay_min"] * (1 - 1e-6):
            out.append(f"{where}: slowest pole {rec['slowest_pole']:.4g} slower than {spec['decay_min']}")
    return out


def compare_tables(fresh: GainTable, reference: GainTable) -> dict:
    """How far a fresh design lies from a reference of the same grid.

    Parameters
    ----------
    fresh, reference : GainTable
        Tables over the same grid.

    Returns
    -------
    dict
        ``max_rel_gain_difference``: over the points, max |K - K_ref| / max |K_ref| (one
        point's gain matrix scaled by its largest entry); ``max_rel_h_max_difference``: of
        h_max (both couplings); ``checks``: {"fresh": [...], "reference": [...]} as
        :func:`posterior_checks`.
    """
    if fresh.K.shape != reference.K.shape or not _same(design_inputs(fresh)["grid"],
                                                         design_inputs(reference)["grid"]):
        raise ValueError("the tables are not designs over the same grid")
    diff = [float(np.max(np.abs(a - b)) / np.max(np.abs(b)))
            for a, b in zip(fresh.K.reshape(-1, *fresh.K.shape[3:]), reference.K.reshape(-1, *reference.K.shape[3:]))]
    h = [abs(p["h_max"][c] - q["h_max"][c]) / q["h_max"][c]
         for p, q in zip(fresh.points, reference.points) for c in q.get("h_max", {})]
    return {"max_rel_gain_difference": max(diff), "max_rel_h_max_difference": max(h, default=0.0),
            "checks": {"fresh": posterior_checks(fresh), "reference": posterior_checks(reference)}}
