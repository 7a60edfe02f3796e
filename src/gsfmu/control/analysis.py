"""Linear analysis of a designed point: the sampled loop (h_max) and the command responses (Figure 10).

Sampled loop.  The controller FMU samples the plant at t_k and applies the incremental law

    u_k = u_{k-1} + K1 (nu_k - nu_{k-1}) + K2 (x_kinE,k - x_kinE,k-1) + h K3 (S1 x_kinE,k + S2 u_{k-1})

(:class:`gsfmu.control.controller.DiscreteController`, linearized about a trim: the attitude
increment Q^-1(lambda_mid)(Delta lambda - [0, 0, Delta I_R]) is Delta lambda_E to first
order).  The plant FMU is driven over [t_k, t_k + h] either by u_k held (zero-order hold,
``input.extrapolation = 0``) or by the ramp u_k + (u_k - u_{k-1}) tau / h extrapolated from
the last two communication points (``input.extrapolation = 1``, see
:meth:`gsfmu.model.vehicle.Vehicle.integrate`).  With P_L(eta_C) = (A, B) of eq. (35):

    x_{k+1} = Phi x_k + Gamma_0 u_k + c Gamma_1 (u_k - u_{k-1}) / h,
    Phi = e^{A h},  Gamma_0 = int_0^h e^{A s} ds B,  Gamma_1 = int_0^h e^{A (h - s)} B s ds,

c = 0 (held) or 1 (extrapolated), in the state [x_k; x_{k-1}; u_{k-1}] (29 states).
For a table designed with actuator dynamics (:mod:`gsfmu.model.actuators`, ``servos``) the plant
is :func:`servo_plant`, x = [x_E (12); a (5)] driven by the command, and the law adds
Ka (a_k - a_{k-1}) (44 states); the servos' rate limits are left out (linear analysis).

Margin.  The continuous design places every pole at Re(lambda) <= -decay_min; a mode
decaying at that rate has the sampled radius exp(-decay_min h).  h_max is the largest step
up to which the sampled loop's spectral radius stays below exp(-f decay_min h), f =
``DesignSpec.sampled_decay_fraction`` (1/2): whatever the step, the loop keeps at least half
the decay rate the design guarantees.  A fixed radius (0.9, say) cannot be used: the slow
design modes alone sit at exp(-0.37 h) > 0.9 for every h < 0.28 s.  What ends the range is a
real mode that moves out along the negative axis as h grows (the period-2 oscillation of
the commands) and leaves the unit circle a few per cent beyond h_max.

Command responses.  Two operators from the commands zeta = [x, y, z, phi] to [p_E, phi_E]:
``"lmi"``, the one the H-infinity LMIs shape (w = zeta enters through the integrators only,
x_I' = S1 (x_kinE - zeta) + S2 u, u = K x), and ``"implemented"``, the law of eq. (57) / (58)
as the controller runs it, u = K1 x_dyn + K2 (x_kinE - zeta) + K3 x_I (the command also
enters through -K2 zeta).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from threadpoolctl import threadpool_limits

from gsfmu.control.margins import input_margins, json_margins
from gsfmu.control.plant import augmented_plant, feedback_plant
from gsfmu.control.spec import N_X, S1, S2

# Couplings of the controller's commands into the plant FMU: name -> input.extrapolation.
COUPLINGS = {"held": 0, "extrapolated": 1}
# Command channels of Figure 10: zeta components [x, y, z, phi] -> [p_E, phi_E].
CHANNELS = ("x", "y", "z", "phi")
OPERATORS = ("implemented", "lmi")
H_SEARCH_MAX = 2.0          # s: h_max is reported as this when the margin holds up to it
H_SEARCH_MIN = 1e-3         # s: the plant FMU's smallest RK4 substep (gsfmu.fmu.interface.MIN_SUBSTEP)


@dataclass(frozen=True)
class LinearPlant:
    """x' = A x + B u.

    Attributes
    ----------
    A : (n, n) array
    B : (n, m) array
    """
    A: np.ndarray
    B: np.ndarray


def servo_plant(lin, servos) -> LinearPlant:
    """P_L(eta_C) with first-order actuators: x = [x_E (12); a (5)], x_E' = A x_E + B a,
    a' = T^-1 (u - a), input the command u (the servos' rate limits left out).

    Parameters
    ----------
    lin : ErrorLinearization
        P_L(eta_C), eq. 59 coordinates (12 states, 5 inputs).
    servos : ActuatorParams
        The actuators' time constants.

    Returns
    -------
    LinearPlant
        17 states, 5 inputs.
    """
    n, m = lin.A.shape[0], lin.B.shape[1]
    inv_t = np.diag(1.0 / np.asarray(servos.time_constants, float))
    A = np.zeros((n + m, n + m))
    A[:n, :n], A[:n, n:], A[n:, n:] = lin.A, lin.B, -inv_t
    return LinearPlant(A, np.vstack([np.zeros((n, m)), inv_t]))


def discretized_plant(lin, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Phi, Gamma_0, Gamma_1) of the module docstring, by one matrix exponential.

    Parameters
    ----------
    lin : ErrorLinearization or LinearPlant
        P_L(eta_C), eq. 59 coordinates (12 states, 5 inputs), or :func:`servo_plant`.
    h : float
        Sampling period, s.

    Returns
    -------
    Phi : (n, n) array
    Gamma_0, Gamma_1 : (n, 5) arrays
    """
    n, m = lin.A.shape[0], lin.B.shape[1]
    M = np.zeros((n + 2 * m, n + 2 * m))
    M[:n, :n], M[:n, n:n + m], M[n:n + m, n + m:] = lin.A, lin.B, np.eye(m)
    E = scipy.linalg.expm(M * h)
    return E[:n, :n], E[:n, n:n + m], E[:n, n + m:]


def sampled_loop_matrix(lin, K, h: float, extrapolation: int = 0, servos=None) -> np.ndarray:
    """Transition matrix of the linearized sampled loop in [x_k; x_{k-1}; u_{k-1}] (29 x 29;
    44 x 44 with ``servos``, x then including the actuator positions).

    ``extrapolation`` 0: u_k held over the step; 1: ramped from u_{k-1} and u_k.

    Parameters
    ----------
    lin : ErrorLinearization
        P_L(eta_C), eq. 59 coordinates (12 states, 5 inputs).
    K : (5, 17) array
        State-feedback gain of the integrator-augmented plant ((5, 22) [K1 K2 K3 Ka] with
        ``servos``).
    h : float
        Sampling period, s.
    extrapolation : int
        0: u_k held over the step; 1: ramped from u_{k-1} and u_k.
    servos : ActuatorParams, optional
        The actuators the gain was designed for (:func:`servo_plant`).

    Returns
    -------
    (29, 29) or (44, 44) array
    """
    if extrapolation not in (0, 1):
        raise ValueError(f"extrapolation must be 0 or 1, got {extrapolation!r}")
    Phi, G0, G1 = discretized_plant(lin if servos is None else servo_plant(lin, servos), h)
    n, m = Phi.shape[0], G0.shape[1]
    K = np.asarray(K, float)
    Kx, K3 = np.hstack([K[:, :12], K[:, N_X:]]), K[:, 12:N_X]       # on the plant's states; on x_I
    S1e = np.hstack([np.zeros((m, 6)), S1, np.zeros((m, n - 12))])
    Ga, Gb, Gc = Kx + h * K3 @ S1e, -Kx, np.eye(m) + h * K3 @ S2      # u_k = Ga x_k + Gb x_k-1 + Gc u_k-1
    Gu = G0 + extrapolation * G1 / h                                  # plant: Phi x_k + Gu u_k + Gp u_k-1
    Gp = -extrapolation * G1 / h
    return np.block([[Phi + Gu @ Ga, Gu @ Gb, Gu @ Gc + Gp],
                     [np.eye(n), np.zeros((n, n)), np.zeros((n, m))],
                     [Ga, Gb, Gc]])


def spectral_radius(M) -> float:
    """rho(M), the spectral radius.

    Parameters
    ----------
    M : (n, n) array

    Returns
    -------
    float
        max |eigenvalue|.
    """
    return float(np.abs(np.linalg.eigvals(M)).max())


def sampled_margin_ok(lin, K, h: float, extrapolation: int, sigma: float, servos=None) -> bool:
    """rho(sampled loop at h) <= exp(-sigma h): the loop decays at least at the rate sigma.

    Parameters
    ----------
    lin : ErrorLinearization
        P_L(eta_C), eq. 59 coordinates (12 states, 5 inputs).
    K : (5, 17) array
        State-feedback gain of the integrator-augmented plant.
    h : float
        Sampling period, s.
    extrapolation : int
        0: u_k held over the step; 1: ramped from u_{k-1} and u_k.
    sigma : float
        Required decay rate, 1/s.
    servos : ActuatorParams, optional
        The actuators the gain was designed for.

    Returns
    -------
    bool
    """
    return spectral_radius(sampled_loop_matrix(lin, K, h, extrapolation, servos)) <= math.exp(-sigma * h)


def h_max(lin, K, extrapolation: int, sigma: float, h_min: float = 0.02, ratio: float = 1.05,
          rtol: float = 1e-5, servos=None) -> float:
    """Largest step such that the margin of :func:`sampled_margin_ok` holds on (0, h_max].

    Scans h geometrically from ``h_min`` (ratio 1.05) up to the first failure, or, when it
    fails at ``h_min`` already, down to the first success, then bisects to ``rtol``; returns
    :data:`H_SEARCH_MAX` if the margin holds up to it.  Raises ValueError if it fails at every
    step down to :data:`H_SEARCH_MIN` (the continuous design itself is slower than sigma).

    Parameters
    ----------
    lin : ErrorLinearization
        P_L(eta_C), eq. 59 coordinates (12 states, 5 inputs).
    K : (5, 17) array
        State-feedback gain of the integrator-augmented plant.
    extrapolation : int
        0: u_k held over the step; 1: ramped from u_{k-1} and u_k.
    sigma : float
        Required decay rate, 1/s.
    h_min : float
        First step of the scan, s.
    ratio : float
        Growth factor of the scan.
    rtol : float
        Relative tolerance of the bisection.
    servos : ActuatorParams, optional
        The actuators the gain was designed for.

    Returns
    -------
    float
        h_max, s.
    """
    return search_h_max(lambda h: sampled_margin_ok(lin, K, h, extrapolation, sigma, servos), h_min, ratio, rtol)


def search_h_max(ok, h_min: float = 0.02, ratio: float = 1.05, rtol: float = 1e-5) -> float:
    """The search of :func:`h_max` for any margin test ``ok(h) -> bool`` (a sampled loop's).

    Parameters
    ----------
    ok : callable
        ``ok(h)``: whether the margin holds at the step h (s).
    h_min, ratio, rtol : float
        As for :func:`h_max`.

    Returns
    -------
    float
        h_max, s.
    """
    if ok(h_min):
        lo = h_min
        while lo < H_SEARCH_MAX:
            hi = min(lo * ratio, H_SEARCH_MAX)
            if not ok(hi):
                break
            lo = hi
        else:
            return H_SEARCH_MAX
    else:                   # a fast design (the paper's): scan down from h_min instead
        hi, lo = h_min, h_min / ratio
        while not ok(lo):
            if lo < H_SEARCH_MIN:
                raise ValueError(f"the sampled loop misses its decay margin at every step down to "
                                 f"h = {H_SEARCH_MIN:g} s")
            hi, lo = lo, lo / ratio
    while hi - lo > rtol * lo:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def command_loop(lin, K, operator: str = "implemented"):
    """(F, B_zeta, C) of the command response zeta[x, y, z, phi] -> [p_E, phi_E] (17 states).

    Parameters
    ----------
    lin : ErrorLinearization
        P_L(eta_C), eq. 59 coordinates (12 states, 5 inputs).
    K : (5, 17) array
        State-feedback gain of the integrator-augmented plant.
    operator : str
        "implemented" (the law with its -K2 zeta path) or "lmi" (the operator the LMIs shape).

    Returns
    -------
    F : (17, 17) array
    B_zeta : (17, 4) array
    C : (4, 17) array
    """
    if operator not in OPERATORS:
        raise ValueError(f"operator must be one of {OPERATORS}, got {operator!r}")
    A, B2 = augmented_plant(lin)
    F = A + B2 @ K
    B = np.zeros((F.shape[0], 6))
    B[12:] = -S1                                      # x_I' = S1 (x_kinE - zeta) + S2 u
    if operator == "implemented":                     # u = K x - K2 zeta (eq. 57)
        B -= B2 @ K[:, 6:12]
    C = np.zeros((4, F.shape[0]))
    C[:, 6:10] = np.eye(4)
    return F, B[:, :4], C


def frequency_response(lin, K, omega, operator: str = "implemented") -> np.ndarray:
    """T(j omega) for each omega: array (len(omega), 4, 4), rows [p_E, phi_E], columns zeta.

    Parameters
    ----------
    lin : ErrorLinearization
        P_L(eta_C), eq. 59 coordinates (12 states, 5 inputs).
    K : (5, 17) array
        State-feedback gain of the integrator-augmented plant.
    omega : (n,) array
        Frequencies, rad/s.
    operator : str
        "implemented" (the law with its -K2 zeta path) or "lmi" (the operator the LMIs shape).

    Returns
    -------
    (n, 4, 4) complex array
    """
    F, B, C = command_loop(lin, K, operator)
    s = 1j * np.atleast_1d(np.asarray(omega, float))[:, None, None]
    return C @ np.linalg.solve(s * np.eye(F.shape[0]) - F, B)          # one batched solve


def bandwidth_and_peak(lin, K, operator: str = "implemented", w_lo: float = 1e-3, w_hi: float = 1e3,
                       n: int = 1201) -> tuple[list[float], list[float]]:
    """Per channel (x, y, z, phi) of the diagonal T_ii: the -3 dB bandwidth (rad/s), the first
    omega where |T_ii| falls to |T_ii(0)| / sqrt(2), refined by bisection on log omega, and
    the peak max |T_ii(j omega)| on the grid (refined around the grid maximum).

    Parameters
    ----------
    lin : ErrorLinearization
        P_L(eta_C), eq. 59 coordinates (12 states, 5 inputs).
    K : (5, 17) array
        State-feedback gain of the integrator-augmented plant.
    operator : str
        "implemented" (the law with its -K2 zeta path) or "lmi" (the operator the LMIs shape).
    w_lo, w_hi : float
        Frequency grid bounds, rad/s.
    n : int
        Grid points (log spaced).

    Returns
    -------
    bandwidth : list of float
        Per channel x, y, z, phi, rad/s.
    peak : list of float
        Per channel, max |T_ii|.
    """
    F, B, C = command_loop(lin, K, operator)
    dc = np.abs(np.diag(-C @ np.linalg.solve(F, B)))
    w = np.logspace(math.log10(w_lo), math.log10(w_hi), n)

    def mag(c, wi):
        return abs((C[c] @ np.linalg.solve(1j * wi * np.eye(F.shape[0]) - F, B[:, c])))

    H = np.abs(np.diagonal(frequency_response(lin, K, w, operator), axis1=1, axis2=2))
    bws, peaks = [], []
    for c in range(4):
        below = np.nonzero(H[:, c] < dc[c] / math.sqrt(2))[0]
        if len(below) == 0 or below[0] == 0:
            bws.append(math.nan)
        else:
            lo, hi = math.log(w[below[0] - 1]), math.log(w[below[0]])
            for _ in range(30):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if mag(c, math.exp(mid)) >= dc[c] / math.sqrt(2) else (lo, mid)
            bws.append(math.exp(lo))
        k = int(np.argmax(H[:, c]))
        a, b = w[max(k - 1, 0)], w[min(k + 1, n - 1)]
        peaks.append(max(H[k, c], *(mag(c, x) for x in np.geomspace(a, b, 41))))
    return bws, [float(p) for p in peaks]


def point_analysis(lin, K, spec, servos=None) -> dict:
    """What ``gsfmu design`` stores per point beside K: h_max per coupling and the command
    responses' bandwidths and peaks per operator (keys of the gain-table JSON); for a gain
    designed with actuators (``servos``) h_max only (the command responses are those of the
    17-state loop of Figure 10).

    Parameters
    ----------
    lin : ErrorLinearization
        P_L(eta_C), eq. 59 coordinates (12 states, 5 inputs).
    K : (5, 17) array
        State-feedback gain of the integrator-augmented plant.
    spec : DesignSpec
        The design's specification (decay_min, sampled_decay_fraction).
    servos : ActuatorParams, optional
        The actuators the gain was designed for.

    Returns
    -------
    dict
        ``h_max`` {coupling: s}, ``margins`` at the plant input
        (:func:`gsfmu.control.margins.input_margins`, infinite dB values as None) and
        (without ``servos``) ``command_response`` {operator: {bandwidth, peak}}.
    """
    sigma = spec.sampled_decay_fraction * spec.decay_min
    # One BLAS thread: these are hundreds of 22 x 22 to 29 x 29 problems, where OpenBLAS's
    # thread pool costs far more than it gives (expm 40x slower on a loaded 2-core machine).
    with threadpool_limits(limits=1, user_api="blas"):
        out = {"h_max": {name: h_max(lin, K, c, sigma, servos=servos) for name, c in COUPLINGS.items()}}
        out["margins"] = json_margins(input_margins(*feedback_plant(lin, spec, servos), K, spec.input_scale))
        if servos is not None:
            return out
        out["command_response"] = {op: dict(zip(("bandwidth", "peak"), bandwidth_and_peak(lin, K, op)))
                                   for op in OPERATORS}
    return out
