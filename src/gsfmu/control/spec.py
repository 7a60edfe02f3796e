"""What a design is asked for: the integrator selections S1, S2 and the state and input
dimensions of the synthesis model (paper section 7.1), the measurement sets of the
output-feedback case (section 5.1), and :class:`DesignSpec`, the weights and pole region of
the LMIs (docs/design.md, "Synthesis model and weights").

State order of the synthesis model: ``[dx_dyn (6), dx_kinE (6), x_I (5)]``;
``x_I' = S1 dx_kinE + S2 du`` integrates ``[px_E, py_E, pz_E, phi_E, delta_b]``.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

# Integrator selections (section 7.1): rows = [x, y, z, phi, delta_b].
S1 = np.zeros((5, 6))
S1[0, 0] = S1[1, 1] = S1[2, 2] = S1[3, 3] = 1.0
S2 = np.zeros((5, 5))
S2[4, 1] = 1.0

N_DYN, N_KIN, N_INT, N_IN = 6, 6, 5, 5

# The LMI solvers (cvxpy interfaces): the default first, then the reference solver.
SOLVERS = ("cvxopt", "clarabel")
N_X = N_DYN + N_KIN + N_INT

# The components of the synthesis model's state, by name.
STATE_NAMES = ("u", "v", "w", "p", "q", "r",
               "px_E", "py_E", "pz_E", "phi_E", "theta_E", "psi_E",
               "int_px_E", "int_py_E", "int_pz_E", "int_phi_E", "int_delta_b")
INTEGRATOR_NAMES = STATE_NAMES[12:]

# Measurement sets: the state components a set of sensors gives, in state order.
# "no_body_velocities": an acoustic position fix with a pressure sensor (the position error
#   p_E, resolved in the body frame (eq. 59), whose depth component comes from the pressure
#   sensor), an attitude and heading reference (attitude error and the angular rates p, q, r),
#   no Doppler log (no u, v, w); plus the controller's own integrators.
# "full_state": every state, the cross-check against the state-feedback design.
MEASUREMENT_SETS = {
    "no_body_velocities": ("p", "q", "r", "px_E", "py_E", "pz_E", "phi_E", "theta_E", "psi_E") + INTEGRATOR_NAMES,
    "full_state": STATE_NAMES,
}


def measurement_matrix(measurement: str) -> np.ndarray:
    """C_y of a measurement set: y = C_y x selects its components of the 17-state x.

    Parameters
    ----------
    measurement : str
        A key of :data:`MEASUREMENT_SETS`.

    Returns
    -------
    (p, 17) array
        Rows of the identity, in state order.
    """
    if measurement not in MEASUREMENT_SETS:
        raise ValueError(f"measurement must be one of {', '.join(MEASUREMENT_SETS)}, got {measurement!r}")
    rows = [STATE_NAMES.index(name) for name in MEASUREMENT_SETS[measurement]]
    return np.eye(N_X)[sorted(rows)]



@dataclass(frozen=True)
class DesignSpec:
    """Weights and pole region of the design; every number of the synthesis lives here.

    Scaling: the LMI data are expressed in normalised units so they are O(1): states are
    divided by ``state_scale`` and inputs by ``input_scale`` (rad for the four surfaces,
    rpm for the propeller), and the weights act on those normalised signals.

    Weights (adapted from the paper's section 7.1, see docs/design.md for why):
      W1 (6) on the command zeta, W2 (6) on the dynamic states [u v w p q r],
      W3 (5) on the inputs [delta_d delta_b delta_s delta_r n], W4 (5) on the integrators.
    """
    W1: tuple[float, ...] = (0.01,) * 6                    # (6,) on the command zeta
    W2: tuple[float, ...] = (0.01, 0.01, 0.01, 0.01, 1.5, 2.0)   # (6,) on [u v w p q r]
    W3: tuple[float, ...] = (2.0, 1.0, 2.0, 5.0, 4.0)      # (5,) on the inputs, > 0
    W4: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0, 1.0)      # (5,) on the integrators
    zeta_min: float = 0.7          # minimum damping ratio (conic sector)
    decay_min: float = 0.35        # rad/s, Re(lambda) <= -decay_min (docs/design.md: the 20 s segments)
    radius_max: float = 8.0        # rad/s, |lambda| <= radius_max (keeps gains sane)
    backoff: float = 1.05          # stage-2 gamma_d = backoff * gamma_1
    x_max: float = 1e3             # stage-2 bound diag(X) <= x_max (scaled units)
    eps: float = 1e-7              # strictness of the stage-1 LMIs (scaled units)
    solver: str = "cvxopt"         # LMI solver (SOLVERS; gsfmu.control.synthesis): "clarabel" is CVXOPT's fallback
    solver_tol: float = 1e-7       # Clarabel gap/feasibility tolerance (gains are checked a posteriori)
    cvxopt_tol: float = 1e-6       # CVXOPT abstol (absolute duality gap)
    cvxopt_reltol: float = 1e-4    # CVXOPT reltol (relative duality gap; in effect stage 1's: stage 2's t is ~1e-4)
    cvxopt_feastol: float = 1e-6   # CVXOPT feastol (relative primal and dual residuals)
    cvxopt_max_iters: int = 100    # CVXOPT iteration cap (a point needs ~30 per stage); beyond it: Clarabel
    cvxopt_refinement: int = 2     # CVXOPT iterative-refinement steps per KKT solve (1: the residual grows near the optimum)
    state_scale: tuple[float, ...] = (1.0, 0.2, 0.2, 0.05, 0.05, 0.05,   # m/s, rad/s
                                      1.0, 1.0, 1.0, 0.1, 0.1, 0.1,      # m, rad
                                      1.0, 1.0, 1.0, 0.1, 0.1)           # m s, rad s
    input_scale: tuple[float, ...] = (math.radians(20.0),) * 4 + (1000.0,)   # (5,) rad x 4, rpm
    sampled_decay_fraction: float = 0.5   # h_max: the sampled loop keeps this share of decay_min (gsfmu.control.analysis)
    # Bound on each input's gain over the Lyapunov ellipsoid, scaled units: K_i X K_i^T <= input_peak_i^2
    # by [[input_peak_i^2, Y_i], [Y_i^T, X]] >= 0 (inf: no constraint on that input; docs/design.md).
    input_peak: tuple[float, ...] = (math.inf,) * 5   # (5,) scaled units, > 0; inf: unbounded

    def __post_init__(self):
        for name, n in (("W1", 6), ("W2", 6), ("W3", 5), ("W4", 5), ("state_scale", N_X), ("input_scale", N_IN)):
            v = getattr(self, name)
            if len(v) != n or not all(isinstance(a, (int, float)) and math.isfinite(a) and a >= 0 for a in v):
                raise ValueError(f"DesignSpec.{name} must be {n} finite non-negative numbers, got {v!r}")
        if len(self.input_peak) != N_IN or not all(isinstance(a, (int, float)) and a > 0 for a in self.input_peak):
            raise ValueError(f"DesignSpec.input_peak must be {N_IN} numbers > 0 (inf: unbounded), got {self.input_peak!r}")
        if any(a == 0 for a in self.W3):
            raise ValueError("DesignSpec.W3 must be > 0 on every input (D12 full column rank)")
        if any(a == 0 for a in self.state_scale + self.input_scale):
            raise ValueError("DesignSpec.state_scale and input_scale must be > 0")
        if not 0 <= self.zeta_min < 1:
            raise ValueError(f"DesignSpec.zeta_min must be in [0, 1), got {self.zeta_min}")
        if self.decay_min < 0 or self.radius_max <= self.decay_min:
            raise ValueError("DesignSpec needs 0 <= decay_min < radius_max")
        if not 0 < self.sampled_decay_fraction <= 1:
            raise ValueError(f"DesignSpec.sampled_decay_fraction must be in (0, 1], got {self.sampled_decay_fraction}")
        if self.backoff < 1:
            raise ValueError(f"DesignSpec.backoff must be >= 1, got {self.backoff}")
        if self.solver not in SOLVERS:
            raise ValueError(f"DesignSpec.solver must be one of {', '.join(SOLVERS)}, got {self.solver!r}")
        if not (self.solver_tol > 0 and self.cvxopt_tol > 0 and self.cvxopt_reltol > 0 and self.cvxopt_feastol > 0):
            raise ValueError("DesignSpec solver tolerances must be > 0")
        if not (isinstance(self.cvxopt_max_iters, int) and self.cvxopt_max_iters >= 1):
            raise ValueError(f"DesignSpec.cvxopt_max_iters must be an integer >= 1, got {self.cvxopt_max_iters!r}")
        if not (isinstance(self.cvxopt_refinement, int) and self.cvxopt_refinement >= 0):
            raise ValueError(f"DesignSpec.cvxopt_refinement must be an integer >= 0, got {self.cvxopt_refinement!r}")

    def to_dict(self) -> dict:
        # JSON has no infinity: an unbounded input_peak entry is written as null.
        return {k: ([None if isinstance(a, float) and math.isinf(a) else a for a in v] if isinstance(v, tuple) else v)
                for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> DesignSpec:
        # A specification without a "solver" entry is Clarabel's (that of the shipped reference tables).
        d = {"solver": "clarabel", **d}
        return cls(**{k: (tuple(math.inf if a is None else a for a in v) if isinstance(v, list) else v)
                      for k, v in d.items()})

    def physical_weights(self) -> dict[str, tuple[float, ...]]:
        """W1-W4 as they act on the signals in physical units (rad, rad/s, m, m/s, rpm, and
        their integrals): the normalised weights divided by the scales (W1, on the command,
        is not scaled).

        Returns
        -------
        dict
            ``W1`` (6), ``W2`` (6), ``W3`` (5), ``W4`` (5).
        """
        sx, su = self.state_scale, self.input_scale
        return {"W1": tuple(self.W1), "W2": tuple(w / s for w, s in zip(self.W2, sx[:6])),
                "W3": tuple(w / s for w, s in zip(self.W3, su)), "W4": tuple(w / s for w, s in zip(self.W4, sx[12:]))}

    @classmethod
    def from_physical_weights(cls, W1, W2, W3, W4, **kw) -> DesignSpec:
        """The spec whose weights act on the physical signals as ``W1``-``W4`` do (the inverse of
        :meth:`physical_weights`); other fields from ``kw`` or the defaults.

        Parameters
        ----------
        W1, W2, W3, W4 : sequence of float
            Physical weights on the command (6), [u v w p q r] (6), the inputs (5) and the
            integrators (5).
        **kw
            Other DesignSpec fields.

        Returns
        -------
        DesignSpec
        """
        sx = kw.get("state_scale", cls.state_scale)
        su = kw.get("input_scale", cls.input_scale)
        return cls(W1=tuple(float(w) for w in W1), W2=tuple(float(w) * s for w, s in zip(W2, sx[:6])),
                   W3=tuple(float(w) * s for w, s in zip(W3, su)), W4=tuple(float(w) * s for w, s in zip(W4, sx[12:])),
                   **kw)


# The paper's design (section 7.1): W1 = 0.01 I6, W2 = diag(0.01 I4, 15, 20), W3 = diag(2, 1, 2, 5,
# 0.02), W4 = 10 I5 on the signals in physical units, and the damping requirement (>= 0.7) as
# the only pole region.  No decay bound; the disk of radius 1000 rad/s lies far outside the
# poles this gives (fastest about 27 rad/s at V = 2 m/s, yaw rate = gamma = 0), but without it
# the strictness stage (two_stage, :func:`gsfmu.control.synthesis.synthesize_hinf`) fails there.
# Solved by Clarabel: without the disk the strictness stage is flat, and the point CVXOPT ends
# on has its fastest pole at 366 rad/s there (Clarabel's: 27 rad/s).
PAPER_SPEC = DesignSpec.from_physical_weights(
    W1=(0.01,) * 6, W2=(0.01,) * 4 + (15.0, 20.0), W3=(2.0, 1.0, 2.0, 5.0, 0.02), W4=(10.0,) * 5,
    zeta_min=0.7, decay_min=0.0, radius_max=1000.0, solver="clarabel")

# Named specifications (gsfmu design --spec): the project's tuning (docs/design.md, "Synthesis
# model and weights") and the paper's own.
SPECS = {"project": DesignSpec(), "paper": PAPER_SPEC}
