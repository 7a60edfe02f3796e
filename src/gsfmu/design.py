"""The gain table: the H-infinity design (:mod:`gsfmu.synthesis`) at every node of a grid of
eta = [V, yaw rate, gamma], in worker processes, with each point's posterior checks, h_max and
command responses (:mod:`gsfmu.analysis`)."""
from __future__ import annotations

import math
import platform
import time

import numpy as np
from threadpoolctl import threadpool_info

from .params import NPS_AUV, vehicle_digest
from .synthesis import N_IN, N_X, S1, S2, DesignSpec, GainResult, SynthesisError, synthesize_hinf


def _point_record(eta, trim, res: GainResult) -> dict:
    ev = res.eigenvalues
    return {
        "eta": [eta.speed, eta.yaw_rate, eta.gamma],
        "trim_inputs": [float(x) for x in trim.inputs],
        "gamma_bound": res.gamma_bound, "gamma_min": res.gamma_min, "hinf_norm": res.hinf_norm,
        "eigenvalues": {"re": ev.real.tolist(), "im": ev.imag.tolist()},
        "min_damping": res.min_damping, "slowest_pole": float(-ev.real.max()),
        "fastest_pole": float(np.abs(ev).max()), "cond_K3": res.cond_K3,
        "status": res.status, "solve_time": res.solve_time, "solver": res.solver,
        **({} if res.fallback is None else {"fallback": res.fallback}), **res.info,
    }


def design_point(eta, spec: DesignSpec = DesignSpec(), vehicle=None, servos=None):
    """Trim, linearize (eq. 59 coordinates) and synthesize at one eta; returns (trim, lin, result).

    Parameters
    ----------
    eta : Eta
        [V (m/s), yaw rate (rad/s), gamma (rad)].
    spec : DesignSpec
        The design specification.
    vehicle : Vehicle, optional
        The plant (default: ``Vehicle()``).
    servos : ActuatorParams, optional
        Its actuator dynamics (default: none, the paper's plant).

    Returns
    -------
    trim : Trim
    lin : ErrorLinearization
    result : GainResult
    """
    from .linearize import error_linearization
    from .trim import trim_eta
    trim = trim_eta(eta, vehicle)
    lin = error_linearization(trim, vehicle, coords="eq59")
    return trim, lin, synthesize_hinf(lin, spec, servos=servos)


def _versions() -> dict:
    import importlib.metadata as md
    out = {}
    for pkg in ("gsfmu", "numpy", "scipy", "cvxpy", "cvxopt", "clarabel", "control", "slycot"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            out[pkg] = None
    return out


def _machine() -> dict:
    """Where a table was designed: the CPU, the BLAS library and kernel numpy used (the
    solutions differ between machines at the solver's accuracy: gsfmu.reference_tables)."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next((line.split(":", 1)[1].strip() for line in fh if line.startswith("model name")), cpu)
    except OSError:
        pass
    blas = [{k: i.get(k) for k in ("internal_api", "version", "architecture")}
            for i in threadpool_info() if i.get("user_api") == "blas"]
    return {"cpu": cpu, "system": f"{platform.system()} {platform.machine()}",
            "python": platform.python_version(), "blas": blas}


def _design_node(args):
    from .analysis import point_analysis
    idx, eta, spec, vehicle, servos = args
    trim, lin, res = design_point(eta, spec, vehicle, servos)
    try:
        analysis = point_analysis(lin, res.K, spec, servos)
    except ValueError as exc:          # the sampled loop misses the margin at any step
        raise SynthesisError(f"at V={eta.speed:g} m/s, yaw rate={math.degrees(eta.yaw_rate):.4g} deg/s, "
                             f"gamma={math.degrees(eta.gamma):.4g} deg: {exc}") from None
    return idx, res.K, {"index": list(idx), **_point_record(eta, trim, res), **analysis}


def design_table(speeds, yaw_rates, gammas, spec: DesignSpec = DesignSpec(), vehicle=None,
                 progress=None, workers: int = 1, servos=None):
    """Gain table over the rectangular grid speeds x yaw_rates x gammas (SI units).

    ``progress(i, n, eta, record)`` is called after each point; ``workers > 1`` designs
    points in that many processes.  A point that fails raises :class:`SynthesisError` (or
    :class:`gsfmu.trim.TrimError`) naming it; no table is returned then.

    Parameters
    ----------
    speeds : array_like
        Grid speeds, m/s.
    yaw_rates : array_like
        Grid yaw rates, rad/s.
    gammas : array_like
        Grid flight-path angles, rad.
    spec : DesignSpec
        The design specification.
    vehicle : Vehicle, optional
        The plant (default: ``Vehicle()``).
    progress : callable, optional
        ``progress(i, n, eta, record)``.
    workers : int
        Processes.
    servos : ActuatorParams, optional
        Design for the plant with these actuator dynamics (the table records them; h_max
        but no command responses then, see docs/design.md "Actuator dynamics").

    Returns
    -------
    GainTable
        K of shape (nV, nY, nG, 5, 17), (..., 5, 22) with ``servos``, axes sorted.
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    from datetime import datetime, timezone

    from .schedule import GainTable
    from .trim import Eta
    speeds, yaw_rates, gammas = (np.sort(np.asarray(a, float)) for a in (speeds, yaw_rates, gammas))
    K = np.zeros((len(speeds), len(yaw_rates), len(gammas), N_IN, N_X + (0 if servos is None else N_IN)))
    jobs = [(idx, Eta(speeds[idx[0]], yaw_rates[idx[1]], gammas[idx[2]]), spec, vehicle, servos)
            for idx in np.ndindex(*K.shape[:3])]
    records = {}
    t0 = time.perf_counter()
    if workers > 1 and len(jobs) > 1:
        # "spawn": forking a process whose Clarabel thread pool is running can deadlock.
        with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            results = pool.map(_design_node, jobs)
            for done, (idx, Ki, rec) in enumerate(results, 1):
                K[idx], records[idx] = Ki, rec
                if progress:
                    progress(done, len(jobs), jobs[done - 1][1], rec)
    else:
        for done, job in enumerate(jobs, 1):
            idx, Ki, rec = _design_node(job)
            K[idx], records[idx] = Ki, rec
            if progress:
                progress(done, len(jobs), job[1], rec)
    meta = {"created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "design_time_s": time.perf_counter() - t0, "workers": workers, "coordinates": "eq59",
            "state_order": "[du dv dw dp dq dr | px_E py_E pz_E phi_E theta_E psi_E | "
                           "int px_E, int py_E, int pz_E, int phi_E, int delta_b"
                           + ("]" if servos is None else " | actual delta_d delta_b delta_s delta_r n]"),
            "input_order": "[delta_d delta_b delta_s delta_r n]",
            "S1": S1.tolist(), "S2": S2.tolist(), "versions": _versions(), "machine": _machine(),
            "vehicle": vehicle_digest(NPS_AUV if vehicle is None else vehicle.params),
            "h_max": {"unit": "s", "couplings": {"held": "input.extrapolation = 0 (commands held)",
                                                 "extrapolated": "input.extrapolation = 1 (commands ramped)"},
                      "criterion": "spectral radius of the linearized sampled loop <= exp(-sigma h), "
                                   "sigma = sampled_decay_fraction * decay_min (gsfmu.analysis)",
                      "sigma": spec.sampled_decay_fraction * spec.decay_min},
            "command_response": {"channels": "zeta [x, y, z, phi] -> [p_E, phi_E], diagonal",
                                 "bandwidth": "rad/s, -3 dB from the DC gain", "peak": "max |T_ii(j omega)|",
                                 "operators": "implemented: eq. 57 with -K2 zeta; lmi: zeta through the "
                                              "integrators only (the operator the LMIs shape)"}}
    points = [records[job[0]] for job in jobs]
    return GainTable(speeds, yaw_rates, gammas, K, points, spec.to_dict(), meta,
                     None if servos is None else servos.to_dict())
