"""The gain-scheduled dynamic (output-feedback) controller of the paper's section 5.1,
implemented with the D-methodology (eq. 43, Theorem 5.1).

Frozen design (eq. 42), in the synthesis model's state x = [dx_dyn, dx_kinE, x_I] with the
measurements y = C_y x of a set of sensors (:mod:`gsfmu.control.output_feedback`):

    x_K' = A_K x_K + B_K y,   du = C_K x_K + D_K y.

The columns of B_K and D_K split by what they multiply (:func:`controller_blocks`): the
measured plant components y_m = C_m [dx_dyn; dx_kinE] (B_m, D_m: eq. 42's B_c1 C_d and
B_c2) and the integrators x_I = x_c2 (B_I, D_I: B_c3, D_c3).  The gain-scheduled
implementation (eq. 43) moves the integrators to the plant input and the derivatives to the
controller input:

    x_c1' = A_K x_c1 + B_m d/dt y_m + B_I e_I,
    u'    = C_K x_c1 + D_m d/dt y_m + D_I e_I,      e_I = S1 x~_kinE + S2 u,

with every matrix at the scheduling variable eta.  The derivatives of the kinematic errors
are those of the state-feedback law (eq. 70, :mod:`gsfmu.control.controller`): e_p' and
tau = omega - Q^-1 [0, 0, psi_dot_R] for d/dt lambda_E.  No trim value enters: at a trim
x_c1 = 0 and the integrators hold u_C (Theorem 5.1, properties 4 and 7).

Scheduling is on the reference's eta_R (``schedule_on = "reference"``): eta from the state
(:func:`gsfmu.control.schedule.eta_from_state`) needs the body velocities, which an
output-feedback sensor set need not have.

Sampled form (:class:`DiscreteDynamicController`), at communication points t_k of any spacing
h: over [t_{k-1}, t_k] the derivative-path input is the constant Delta y_m / h (the
increments of the state-feedback law's "difference" form: Delta nu, Delta e_p and the
attitude increment Q^-1(lambda_mid)(Delta lambda - [0, 0, Delta I_R])) and e_I is held at its
value at t_k with u_{k-1}.  With g = B_m Delta y_m + h B_I e_I and g_u = D_m Delta y_m + h D_I e_I
the step is exact for that input:

    x_c1,k = Phi x_c1,k-1 + Gamma_1 g / h,
    u_k    = sat(u_{k-1} + C_K (Gamma_1 x_c1,k-1 + Gamma_2 g / h) + g_u),
    Phi = e^{A_K h},  Gamma_1 = int_0^h e^{A_K s} ds,  Gamma_2 = int_0^h int_0^s e^{A_K r} dr ds.

A measurement enters the commands only through its increments accumulated by the
integrators at the plant input and through the controller's filter: in the frozen linear
loop u = K(s) y, the transfer function of the design (Theorem 5.1 (ii)), so the
implementation adds no differentiation of its own to the loop (the paper's property 3).

Saturation.  The anti-windup saturates the accumulated commands at the actuator limits, as
the state-feedback law does, and tells the filter what was removed: x_c1' += B_u (u'_applied
- u'_law).  A command at its limit that the law pushes beyond it is held, so over that step
x_c1' = (A_K - B_u,s C_K,s) x_c1 + ... for the held set s (the same step formula with that
matrix: exact while the set does not change within the step); a command that reaches its limit
within the step adds Gamma_1 B_u (u_k,applied - u_k,law) / h.  For an observer-based controller
B_u = B2 keeps the estimator on the commands the plant actually gets; in the linear regime
these terms are zero (Theorem 5.1 is unaffected).

Tables (:class:`ControllerTable`) hold the realizations [[A_K, B_K, B_u], [C_K, D_K, 0]] at
the grid nodes, interpolated entry by entry like the state-feedback gains
(:class:`gsfmu.control.schedule.GainSchedule`).  Interpolating realizations between nodes needs
them in comparable state coordinates: the observer-based controllers of
:func:`gsfmu.control.dynamic_design.observer_table` have them (x_K is the estimate of the
synthesis state at every node); the LMI designs of :mod:`gsfmu.control.output_feedback` do not
yet (docs/design.md, "Output feedback").
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gsfmu.control.controller import DiscreteController, Reference, derivative_increments, tracking_errors
from gsfmu.control.schedule import FORMAT, FORMAT_VERSION, GainSchedule, GainTable, check_grid, read_table_file
from gsfmu.control.spec import MEASUREMENT_SETS, N_IN, N_X, STATE_NAMES, measurement_matrix
from gsfmu.model.kinematics import euler_rate_inv, rotation, skew
from gsfmu.model.params import InputLimits

KIND = "output_feedback"
N_PLANT = 12                      # [dx_dyn (6), dx_kinE (6)] of P_L(eta_C)


@dataclass(frozen=True)
class ControllerBlocks:
    """One frozen controller split as eq. (42) uses it (module docstring).

    Attributes
    ----------
    A, C : arrays
        A_K (n_K x n_K), C_K (5 x n_K).
    B_m, D_m : arrays
        Columns on the measured plant components y_m (n_K x p_m, 5 x p_m).
    B_I, D_I : arrays
        Columns on the integrators x_I (n_K x 5, 5 x 5).
    measured : tuple of int
        Indices of y_m in the plant state [dx_dyn (0-5), dx_kinE (6-11)], increasing.
    B_u : array
        n_K x 5: how the filter hears the part of the law's command rate that saturation
        removes, x_c1' += B_u (u'_applied - u'_law) (module docstring, "Saturation"); zero
        in the linear regime, so the frozen controller is (A, B, C, D) whatever B_u.
    """
    A: np.ndarray
    C: np.ndarray
    B_m: np.ndarray
    D_m: np.ndarray
    B_I: np.ndarray
    D_I: np.ndarray
    measured: tuple
    B_u: np.ndarray

    @property
    def n_K(self) -> int:
        return self.A.shape[0]

    def stacked(self) -> np.ndarray:
        """[[A_K, B_K, B_u], [C_K, D_K, 0]] with B_K = [B_m, B_I] in the measurement order."""
        return np.block([[self.A, self.B_m, self.B_I, self.B_u], [self.C, self.D_m, self.D_I, np.zeros((N_IN, N_IN))]])


def measured_components(measurement: str) -> tuple:
    """Indices into the synthesis state of a measurement set's components, increasing; every
    set measures the five integrators (the controller's own states) and the angular rates
    (the attitude increments of the sampled law).

    Parameters
    ----------
    measurement : str
        A key of :data:`gsfmu.control.spec.MEASUREMENT_SETS`.

    Returns
    -------
    tuple of int
    """
    rows = tuple(int(i) for i in np.flatnonzero(measurement_matrix(measurement).sum(axis=0)))
    if rows[-5:] != tuple(range(N_PLANT, N_X)):
        raise ValueError(f"measurement set {measurement!r} must include the five integrators")
    if not {3, 4, 5} <= set(rows):
        raise ValueError(f"measurement set {measurement!r} must include the angular rates p, q, r")
    return rows


def controller_blocks(A_K, B_K, C_K, D_K, measurement: str, B_u=None) -> ControllerBlocks:
    """Split a frozen controller of a measurement set (module docstring).

    Parameters
    ----------
    A_K, B_K, C_K, D_K : arrays
        x_K' = A_K x_K + B_K y, du = C_K x_K + D_K y, y = C_y x (physical units).
    measurement : str
        A key of :data:`gsfmu.control.spec.MEASUREMENT_SETS`.
    B_u : (n_K, 5) array, optional
        :attr:`ControllerBlocks.B_u` (default zero).

    Returns
    -------
    ControllerBlocks
    """
    rows = measured_components(measurement)
    A_K, B_K, C_K, D_K = (np.asarray(a, float) for a in (A_K, B_K, C_K, D_K))
    n = A_K.shape[0]
    p = len(rows)
    B_u = np.zeros((n, N_IN)) if B_u is None else np.asarray(B_u, float)
    for name, M, shape in (("A_K", A_K, (n, n)), ("B_K", B_K, (n, p)), ("C_K", C_K, (N_IN, n)),
                           ("D_K", D_K, (N_IN, p)), ("B_u", B_u, (n, N_IN))):
        if M.shape != shape:
            raise ValueError(f"{name} has shape {M.shape}, expected {shape} for measurement set {measurement!r}")
    pm = p - 5
    return ControllerBlocks(A=A_K, C=C_K, B_m=B_K[:, :pm], D_m=D_K[:, :pm], B_I=B_K[:, pm:], D_I=D_K[:, pm:],
                            measured=rows[:pm], B_u=B_u)


# ---------------------------------------------------------------- tables

@dataclass
class ControllerTable:
    """Dynamic controllers on the grid ``speeds x yaw_rates x gammas`` (SI units).

    Attributes
    ----------
    speeds, yaw_rates, gammas : (n,) arrays
        The grid axes, increasing.
    K : (nV, nY, nG, n_K + 5, n_K + p + 5) array
        The stacked realizations [[A_K, B_K, B_u], [C_K, D_K, 0]] (the name the interpolation reads).
    n_K : int
        Controller order.
    measurement : str
        The measurement set.
    points, spec, meta : list, dict, dict
        Per-node records (``index``, ``eta``, ``h_max``, ``design_time_s``, ...), the design
        specification, provenance.
    """
    speeds: np.ndarray
    yaw_rates: np.ndarray
    gammas: np.ndarray
    K: np.ndarray
    n_K: int
    measurement: str
    points: list[dict] = field(default_factory=list)
    spec: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)
    actuators = None                  # the 17-state plant only
    feedback = "output"               # the kind of controller (GainTable: "state")

    def __post_init__(self):
        self.speeds, self.yaw_rates, self.gammas = (np.asarray(a, float) for a in (self.speeds, self.yaw_rates,
                                                                                   self.gammas))
        self.K = np.asarray(self.K, float)
        if self.measurement not in MEASUREMENT_SETS:
            raise ValueError(f"measurement must be one of {', '.join(MEASUREMENT_SETS)}, got {self.measurement!r}")
        p = len(measured_components(self.measurement))
        shape = (len(self.speeds), len(self.yaw_rates), len(self.gammas), self.n_K + N_IN, self.n_K + p + N_IN)
        if self.K.shape != shape:
            raise ValueError(f"controller table K has shape {self.K.shape}, expected {shape}")
        check_grid(self, "controller table")

    axes = GainTable.axes
    bounds = GainTable.bounds
    h_max_grid = GainTable.h_max_grid

    def to_dict(self) -> dict:
        return {"format": FORMAT, "version": FORMAT_VERSION, "kind": KIND,
                "measurement": self.measurement, "n_K": self.n_K,
                "measured": [STATE_NAMES[i] for i in measured_components(self.measurement)],
                "grid": {"speeds": self.speeds.tolist(), "yaw_rates": self.yaw_rates.tolist(),
                         "gammas": self.gammas.tolist()},
                "K": self.K.tolist(), "points": self.points, "spec": self.spec, "meta": self.meta}

    save = GainTable.save

    @classmethod
    def from_dict(cls, d: dict) -> "ControllerTable":
        if d.get("format") != FORMAT:
            raise ValueError(f"not a gsfmu gain table (format={d.get('format')!r})")
        if d.get("kind", "state_feedback") != KIND:
            raise ValueError(f"the gain table holds a {d.get('kind', 'state_feedback')} controller, "
                             f"not an {KIND} one")
        g = d["grid"]
        return cls(g["speeds"], g["yaw_rates"], g["gammas"], np.array(d["K"]), int(d["n_K"]), d["measurement"],
                   d.get("points", []), d.get("spec", {}), d.get("meta", {}))

    @classmethod
    def load(cls, path) -> "ControllerTable":
        return cls.from_dict(read_table_file(path))


class ControllerSchedule(GainSchedule):
    """Multilinear interpolation of a :class:`ControllerTable`'s realizations; ``blocks(eta)``
    gives the frozen controller at eta, split as :attr:`ControllerTable.K` stacks it (without
    checking the shapes again: the table's were checked when it was made).

    Parameters
    ----------
    table : ControllerTable
        The realizations to interpolate.
    """

    def __init__(self, table: ControllerTable):
        super().__init__(table)
        self._measured = measured_components(table.measurement)[:-N_IN]

    def blocks(self, eta) -> ControllerBlocks:
        G = self.gains(eta)
        n = self.table.n_K
        m = n + len(self._measured)
        return ControllerBlocks(A=G[:n, :n], C=G[n:, :n], B_m=G[:n, n:m], D_m=G[n:, n:m], B_I=G[:n, m:-N_IN],
                                D_I=G[n:, m:-N_IN], measured=self._measured, B_u=G[:n, -N_IN:])


# ---------------------------------------------------------------- the laws

class _DynamicLaw:
    def __init__(self, schedule: ControllerSchedule, limits: InputLimits = InputLimits(), anti_windup: bool = True):
        self.schedule = schedule
        self.lower = np.asarray(limits.lower, float)
        self.upper = np.asarray(limits.upper, float)
        self.anti_windup = anti_windup
        self.n_K = schedule.table.n_K
        self.measured = list(measured_components(schedule.table.measurement)[:-5])

    @staticmethod
    def eta(ref: Reference):
        if ref.eta is None:
            raise ValueError("the dynamic controller schedules on the reference: it needs Reference.eta")
        return ref.eta


class ContinuousDynamicController(_DynamicLaw):
    """Eq. (43) in continuous time with exact derivatives (the analysis form); its state is
    c = [x_c1 (n_K); u (5)].

    Parameters
    ----------
    schedule : ControllerSchedule
        The frozen controllers.
    limits : InputLimits, optional
        Actuator limits for the anti-windup.
    anti_windup : bool, optional
        Stop integrating a command at its limit.
    """

    @property
    def n_state(self) -> int:
        return self.n_K + N_IN

    def rate(self, x, c, nu_dot, ref: Reference) -> np.ndarray:
        """c' given the plant state x (12), the controller state c, the exact nu' of the plant
        and the reference (with p_dot)."""
        x, c = np.asarray(x, float), np.asarray(c, float)
        nu, p, lam = x[0:6], x[6:9], x[9:12]
        x_c1, u = c[:self.n_K], c[self.n_K:]
        e_p, e_phi = tracking_errors(p, lam, ref.p, ref.psi)
        e_p_dot = -skew(nu[3:]) @ e_p + nu[:3] - rotation(lam).T @ np.asarray(ref.p_dot, float)
        tau = nu[3:] - euler_rate_inv(lam) @ np.array([0.0, 0.0, ref.yaw_rate])
        dy = np.concatenate([np.asarray(nu_dot, float), e_p_dot, tau])[self.measured]
        b = self.schedule.blocks(self.eta(ref))
        e_I = np.array([e_p[0], e_p[1], e_p[2], e_phi, u[1]])
        dx_c1 = b.A @ x_c1 + b.B_m @ dy + b.B_I @ e_I
        du = b.C @ x_c1 + b.D_m @ dy + b.D_I @ e_I
        if self.anti_windup:
            held = np.where((u >= self.upper) & (du > 0) | (u <= self.lower) & (du < 0), 0.0, du)
            dx_c1 = dx_c1 + b.B_u @ (held - du)
            du = held
        return np.concatenate([dx_c1, du])


def step_matrices(A, h: float):
    """(Phi, Gamma_1, Gamma_2) of the module docstring, by one matrix exponential of the block
    matrix [[A, I, 0], [0, 0, I], [0, 0, 0]] h (:func:`expm`).

    Parameters
    ----------
    A : (n, n) array
        A_K.
    h : float
        Step, s.

    Returns
    -------
    Phi, Gamma_1, Gamma_2 : (n, n) arrays
    """
    n = A.shape[0]
    M = np.zeros((3 * n, 3 * n))
    M[:n, :n], M[:n, n:2 * n], M[n:2 * n, 2 * n:] = A, np.eye(n), np.eye(n)
    E = expm(M * h)
    return E[:n, :n], E[:n, n:2 * n], E[:n, 2 * n:]


def expm(M) -> np.ndarray:
    """e^M by scaling and squaring with a Taylor series: numpy only, because the controller FMU
    loads no scipy (tests/fmu/test_fmus.py, test_modules_do_not_import).  M is scaled by 2^-s so that
    ||M 2^-s||_1 <= 1/2, where 18 terms leave a truncation error below 1e-21 relative, then
    squared s times; tests/control/test_dynamic_controller.py holds it to scipy.linalg.expm.

    Parameters
    ----------
    M : (n, n) array

    Returns
    -------
    (n, n) array
    """
    M = np.asarray(M, float)
    norm = np.abs(M).sum(axis=0).max()
    s = max(0, int(np.ceil(np.log2(norm / 0.5)))) if norm > 0.5 else 0
    X = M / 2.0 ** s
    E = term = np.eye(M.shape[0])
    for k in range(1, 19):
        term = term @ X / k
        E = E + term
    for _ in range(s):
        E = E @ E
    return E


class DiscreteDynamicController(_DynamicLaw):
    """The sampled form of eq. (43) (module docstring), at communication points of any spacing.

    ``reset(u0)`` sets the commands it starts from (x_c1 = 0); the first ``step`` only records
    the measurements, then each ``step(t_k, ...)`` returns u_k.  Only the measured components of
    ``nu`` are read (the others may be NaN).

    Parameters
    ----------
    schedule : ControllerSchedule
        The frozen controllers.
    limits : InputLimits, optional
        Actuator limits: the accumulated commands are saturated there (the anti-windup).
    anti_windup : bool, optional
        Saturate the commands.
    u0 : (5,) array_like, optional
        Initial commands.
    """

    def __init__(self, schedule: ControllerSchedule, limits: InputLimits = InputLimits(), anti_windup: bool = True,
                 u0=(0.0, 0.0, 0.0, 0.0, 0.0)):
        super().__init__(schedule, limits, anti_windup)
        self._steps = {}
        self._nu_measured = np.isin(np.arange(6), self.measured)      # the components of nu it reads
        self.reset(u0)

    def reset(self, u0) -> None:
        self.u = np.array(u0, dtype=float)
        if self.anti_windup:
            self.u = np.clip(self.u, self.lower, self.upper)
        self.x_c1 = np.zeros(self.n_K)
        self._prev = None             # (t, nu, e_p, lam, p_R, I_R) of the previous sample
        self.out_of_envelope_time = 0.0
        self.e_p = np.zeros(3)        # last body-frame position error (diagnostic)
        self.eta_k = (0.0, 0.0, 0.0)  # last scheduling variable (diagnostic)

    def _step_matrices(self, A, h: float, held: tuple = ()):
        key = (self.eta_k, h, held)
        if key not in self._steps:
            if len(self._steps) > 256:
                self._steps.clear()
            self._steps[key] = step_matrices(A, h)
        return self._steps[key]

    def step(self, t: float, nu, p, lam, ref: Reference) -> np.ndarray:
        """Sample the measurements at time t; returns u_k."""
        nu = np.where(self._nu_measured, np.asarray(nu, float), 0.0)
        lam = np.asarray(lam, float)
        e_p, e_phi = tracking_errors(p, lam, ref.p, ref.psi)
        self.e_p = e_p
        self.eta_k = tuple(float(a) for a in self.eta(ref))
        if ref.yaw_integral is None:
            raise ValueError("the discrete law needs the reference's yaw_integral (int psi_dot_R dt)")
        prev = self._prev
        if prev is not None and not t > prev[0]:
            raise ValueError(f"controller sampled at t = {t} s, not after the previous sample ({prev[0]} s)")
        cur = (nu, e_p, lam, np.array(ref.p, dtype=float), float(ref.yaw_integral))
        self._prev = (float(t),) + cur
        if prev is None:
            return self.u.copy()
        h = float(t) - prev[0]
        d_e_p, d_att = derivative_increments("difference", h, prev[1:], cur)
        dy = np.concatenate([nu - prev[1], d_e_p, d_att])[self.measured]
        b = self.schedule.blocks(self.eta_k)
        if self.schedule.clamped:
            self.out_of_envelope_time += h
        e_I = np.array([e_p[0], e_p[1], e_p[2], e_phi, self.u[1]])
        g = b.B_m @ dy + h * (b.B_I @ e_I)
        g_u = b.D_m @ dy + h * (b.D_I @ e_I)
        Phi, G1, G2 = self._step_matrices(b.A, h)
        u = self.u + b.C @ (G1 @ self.x_c1 + G2 @ g / h) + g_u
        x_c1 = Phi @ self.x_c1 + G1 @ g / h
        if self.anti_windup:
            # Commands at a limit that the law pushes beyond it stay there for the whole step, and
            # the filter hears that they do: the step of A - B_u,s C_s (module docstring, "Saturation").
            held = (self.u >= self.upper) & (u > self.u) | (self.u <= self.lower) & (u < self.u)
            if held.any():
                Bs = b.B_u[:, held]
                A_s, g_s = b.A - Bs @ b.C[held], g - Bs @ g_u[held]
                Phi, G1, G2 = self._step_matrices(A_s, h, tuple(np.flatnonzero(held)))
                u = self.u + b.C @ (G1 @ self.x_c1 + G2 @ g_s / h) + g_u
                u[held] = self.u[held]
                x_c1 = Phi @ self.x_c1 + G1 @ g_s / h
            applied = np.clip(u, self.lower, self.upper)
            x_c1 += G1 @ (b.B_u @ (applied - u)) / h          # a command that reaches its limit in the step
            u = applied
        self.x_c1 = x_c1
        self.u = u
        return u.copy()

    max_step = DiscreteController.max_step

    def state(self) -> dict:
        """Everything the controller remembers, as JSON-safe plain values."""
        pr = self._prev
        prev = None if pr is None else [pr[0], *(list(map(float, a)) for a in pr[1:5]), pr[5]]
        return {"u": [float(a) for a in self.u], "x_c1": [float(a) for a in self.x_c1], "prev": prev,
                "out_of_envelope_time": self.out_of_envelope_time, "clamp_count": self.schedule.clamp_count,
                "e_p": [float(a) for a in self.e_p], "eta_k": list(self.eta_k)}

    def set_state(self, st: dict) -> None:
        """Restore what :meth:`state` returned.

        Parameters
        ----------
        st : dict
            A :meth:`state` of a controller of the same table.
        """
        self.u = np.array(st["u"], dtype=float)
        self.x_c1 = np.array(st["x_c1"], dtype=float)
        p = st["prev"]
        self._prev = None if p is None else (float(p[0]), *(np.array(a, dtype=float) for a in p[1:5]), float(p[5]))
        self.out_of_envelope_time = float(st["out_of_envelope_time"])
        self.schedule.clamp_count = int(st["clamp_count"])
        self.e_p = np.array(st["e_p"], dtype=float)
        self.eta_k = tuple(st["eta_k"])
