"""A primal-dual interior-point method for small dense LMI problems (the design's two stages).

Problem (the conic form cvxpy gives Clarabel, here with dense blocks):

    minimise c'x  subject to  s = h - G x,  s in K = S+^{n_1} x ... x S+^{n_p} x R+^l,

x free (the entries of X, Y and gamma or t).  Dual: z in K with G'z + c = 0.

Why not Clarabel here: Clarabel factors the KKT matrix [[0, G'], [G, -W'W]] with a sparse
LDL' whose AMD ordering treats the rows of the large PSD blocks as dense and orders them
last; since every entry of X and Y appears in every LMI, the factor is then dense in the
~2000 cone rows (~2.2 M entries, ~3e9 flops per iteration).  Eliminating the cone blocks
first instead gives the m x m Schur complement M = G' (W'W)^-1 G (m = 239 variables) at
~3e8 flops (the classical SDPT3 / CVXOPT route); that is all this solver does differently.

Algorithm: infeasible-start path following with Nesterov-Todd scaling and Mehrotra's
predictor-corrector, as in CVXOPT's ``coneqp`` (Vandenberghe, "The CVXOPT linear and
quadratic cone program solvers", 2010, sections 3-5).  Per PSD block the scaling is
R = L_s V diag(lambda)^-1/2 from the SVD L_z' L_s = U diag(lambda) V' of the Cholesky
factors of s and z, so that R^-1 s R^-T = R' z R = diag(lambda) (W z = R' z R).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.sparse


REDUCED = 100.0      # "optimal_inaccurate": residuals and gap within 100 x the tolerances


@dataclass
class LMIProblem:
    """min c'x s.t. h_j - sum_i x_i G_j[i] >= 0 (PSD, dense n_j x n_j), h_lp - G_lp x >= 0."""
    c: np.ndarray
    G: list          # per PSD block: array (m, n_j, n_j), symmetric slices
    h: list          # per PSD block: array (n_j, n_j)
    G_lp: np.ndarray  # (m, l)
    h_lp: np.ndarray  # (l,)


@dataclass
class LMIResult:
    x: np.ndarray
    status: str          # "optimal", "optimal_inaccurate" or "failed: ..."
    iterations: int
    primal: float
    gap: float
    pres: float
    dres: float


def affine_problem(funcs, n_vars: int, c) -> LMIProblem:
    """Build an :class:`LMIProblem` from ``funcs(x) -> (psd_blocks, lp_vector)`` that is affine
    in x (each block must be symmetric, s = funcs(x) >= 0): evaluated at 0 and at the unit
    vectors."""
    s0, l0 = funcs(np.zeros(n_vars))
    G = [np.empty((n_vars, b.shape[0], b.shape[0])) for b in s0]
    G_lp = np.empty((n_vars, len(l0)))
    for i in range(n_vars):
        e = np.zeros(n_vars)
        e[i] = 1.0
        s, l = funcs(e)
        for j, b in enumerate(s):
            G[j][i] = s0[j] - b
        G_lp[i] = l0 - l
    return LMIProblem(np.asarray(c, float), G, [np.asarray(b, float) for b in s0], G_lp, np.asarray(l0, float))


class _Block:
    """NT scaling of one PSD block: R with R^-1 s R^-T = R' z R = diag(lam)."""

    def __init__(self, s, z):
        Ls = np.linalg.cholesky(s)
        Lz = np.linalg.cholesky(z)
        U, lam, Vt = np.linalg.svd(Lz.T @ Ls)
        self.lam = lam
        self.R = (Ls @ Vt.T) / np.sqrt(lam)[None, :]
        self.Rinv = scipy.linalg.solve_triangular(Ls, np.eye(len(lam)), lower=True)  # Ls^-1
        self.Rinv = (np.sqrt(lam)[:, None] * Vt) @ self.Rinv                          # R^-1

    def scale_primal(self, M):
        """W^-T M = R^-1 M R^-T."""
        return self.Rinv @ M @ self.Rinv.T

    def unscale_primal(self, M):
        """W' M = R M R'."""
        return self.R @ M @ self.R.T

    def unscale_dual(self, M):
        """W^-1 M = R^-T M R^-1."""
        return self.Rinv.T @ M @ self.Rinv


def _jordan(a, b):
    """Symmetrised product (a b + b a) / 2 of PSD-block matrices, elementwise for LP."""
    return 0.5 * (a @ b + b @ a) if a.ndim == 2 else a * b


def _jordan_div(lam, d):
    """Solve lam o u = d for u, with lam the diagonal (as a vector) of a scaled point."""
    if d.ndim == 2:
        return 2.0 * d / (lam[:, None] + lam[None, :])
    return d / lam


def _max_step(lam, ds):
    """Largest alpha with diag(lam) + alpha ds >= 0 (inf if any alpha is)."""
    if ds.ndim == 2:
        isq = 1.0 / np.sqrt(lam)
        ev = np.linalg.eigvalsh(isq[:, None] * ds * isq[None, :])[0]
    else:
        ev = np.min(ds / lam) if len(ds) else 0.0
    return math.inf if ev >= 0 else -1.0 / ev


def _shift_into_cone(blocks, lp):
    """CVXOPT's start: unchanged if strictly inside K, else x + (1 + a) e with a = -lambda_min
    over all blocks."""
    a = max([-np.linalg.eigvalsh(b)[0] for b in blocks] + ([-lp.min()] if len(lp) else []))
    if a < 0:
        return blocks, lp
    return [b + (1 + a) * np.eye(len(b)) for b in blocks], lp + (1 + a)


def _factor(M):
    """Cholesky factor of the Schur complement; near the optimum of a degenerate problem (the
    minimum-gamma stage: X and Y are not unique there) M loses rank, so retry with a diagonal
    regularization of 1e-14 ... 1e-8 of its largest diagonal entry."""
    scale = float(np.max(np.diag(M)))
    for reg in (0.0, 1e-14, 1e-12, 1e-10, 1e-8):
        try:
            return scipy.linalg.cho_factor(M + reg * scale * np.eye(len(M)))
        except np.linalg.LinAlgError:
            continue
    return None


def solve(p: LMIProblem, feastol: float = 1e-9, abstol: float = 1e-9, reltol: float = 1e-9,
          max_iter: int = 100, verbose: bool = False) -> LMIResult:
    """Solve :class:`LMIProblem`; ``status`` is "optimal" when the scaled residuals are below
    ``feastol`` and the gap below ``abstol`` or ``reltol`` (relative to the objective),
    "optimal_inaccurate" when the iteration stopped within :data:`REDUCED` times them.

    Each G_i is sparse (1-5 % of a block), so the Schur complement is formed as
    M_ik = <G_i, T G_k T>, T = (R R')^-1: one sparse product and one (m n) x n GEMM per block,
    and every scaled quantity the Newton step needs is an n x n transform (no scaled G_i)."""
    m = len(p.c)
    Gf = [scipy.sparse.csr_matrix(Gj.reshape(m, -1)) for Gj in p.G]        # m x n^2
    Gs = [scipy.sparse.csr_matrix(Gj.reshape(m * len(h), len(h))) for Gj, h in zip(p.G, p.h)]  # (m n) x n
    nu = sum(len(h) for h in p.h) + len(p.h_lp)          # degree of the cone

    def G_apply(x):
        return [(Gfj.T @ x).reshape(len(h), len(h)) for Gfj, h in zip(Gf, p.h)], x @ p.G_lp

    def GT_apply(zb, zl):
        return sum(Gfj @ z.ravel() for Gfj, z in zip(Gf, zb)) + p.G_lp @ zl

    # Start (CVXOPT coneqp): x least squares, s = h - G x and z = G (G'G)^-1 (-c) shifted into K.
    GtG = sum((Gfj @ Gfj.T).toarray() for Gfj in Gf) + p.G_lp @ p.G_lp.T
    cf = scipy.linalg.cho_factor(GtG)
    x = scipy.linalg.cho_solve(cf, GT_apply(p.h, p.h_lp))
    gb, gl = G_apply(x)
    s, sl = _shift_into_cone([h - g for h, g in zip(p.h, gb)], p.h_lp - gl)
    zb, zl = G_apply(scipy.linalg.cho_solve(cf, -p.c))
    z, zl = _shift_into_cone([0.5 * (a + a.T) for a in zb], zl)
    hnorm = max(1.0, math.sqrt(sum(np.sum(h * h) for h in p.h) + p.h_lp @ p.h_lp))
    cnorm = max(1.0, float(np.linalg.norm(p.c)))
    status = "failed: iteration limit"
    best = None
    for it in range(max_iter + 1):
        gb, gl = G_apply(x)
        r_z = [g + a - h for g, a, h in zip(gb, s, p.h)]                  # G x + s - h
        r_zl = gl + sl - p.h_lp
        r_x = p.c + GT_apply(z, zl)                                        # c + G' z
        gap = sum(np.sum(a * b) for a, b in zip(s, z)) + sl @ zl
        pcost = float(p.c @ x)
        pres = math.sqrt(sum(np.sum(r * r) for r in r_z) + r_zl @ r_zl) / hnorm
        dres = float(np.linalg.norm(r_x)) / cnorm
        if verbose:
            print(f"{it:3d} pcost {pcost:+.8e} gap {gap:.2e} pres {pres:.2e} dres {dres:.2e}")
        if pres <= feastol and dres <= feastol and (gap <= abstol or gap <= reltol * abs(pcost)):
            status = "optimal"
            break
        # Reduced accuracy (as Clarabel's "almost solved"): kept if the iteration cannot go on.
        if (max(pres, dres) <= REDUCED * feastol
                and (gap <= REDUCED * abstol or gap <= REDUCED * reltol * abs(pcost))):
            best = (x.copy(), it, pcost, gap, pres, dres)
        if it == max_iter:
            break
        try:
            W = [_Block(a, b) for a, b in zip(s, z)]
        except np.linalg.LinAlgError:                   # rounding took s or z out of the cone
            status = "failed: lost positive definiteness"
            break
        dl = np.sqrt(sl / zl)                                              # LP scaling
        lam = [w.lam for w in W]
        laml = np.sqrt(sl * zl)
        Ghl = p.G_lp / dl[None, :]
        M = Ghl @ Ghl.T
        for w, Gfj, Gsj, h in zip(W, Gf, Gs, p.h):
            n = len(h)
            T = w.Rinv.T @ w.Rinv
            V = (Gsj @ T).reshape(m, n, n)                                 # G_k T
            U = (V.transpose(0, 2, 1).reshape(m * n, n) @ T).reshape(m, n * n)   # T G_k T
            M += (Gfj @ U.T).T
        M = 0.5 * (M + M.T)
        Mf = _factor(M)
        if Mf is None:
            status = "failed: singular Newton system"
            break
        mu = gap / nu

        def newton(ds, dsl):
            """Solve G'dz = -r_x, G dx + ds_ = -r_z, lam o (W dz + W^-T ds_) = ds; returns dx
            and the scaled W dz, W^-T ds_ per block and for the LP part."""
            q = [_jordan_div(lb, d) for lb, d in zip(lam, ds)]
            ql = _jordan_div(laml, dsl)
            wz = [w.scale_primal(-r) for w, r in zip(W, r_z)]              # W^-T d_z, d_z = -r_z
            wzl = -r_zl / dl
            # G_i' W^-1 (q - wz): the scaled G_i never formed.
            rhs = -r_x - GT_apply([w.unscale_dual(a - b) for w, a, b in zip(W, q, wz)], (ql - wzl) / dl)
            dx = scipy.linalg.cho_solve(Mf, rhs)
            dx += scipy.linalg.cho_solve(Mf, rhs - M @ dx)                  # one refinement step
            gdx, gdxl = G_apply(dx)
            zh = [w.scale_primal(g) - b + a for w, g, a, b in zip(W, gdx, q, wz)]   # W dz
            zhl = gdxl / dl - wzl + ql
            sh = [a - b for a, b in zip(q, zh)]                                        # W^-T ds
            shl = ql - zhl
            return dx, zh, zhl, sh, shl

        def step_to_boundary(zh, zhl, sh, shl):
            """Largest alpha keeping s + alpha ds and z + alpha dz in K (in the scaled space)."""
            steps = [_max_step(lb, d) for lb, a, b in zip(lam, sh, zh) for d in (a, b)]
            return min(steps + [_max_step(laml, shl), _max_step(laml, zhl)])

        # Predictor (affine scaling), then Mehrotra's corrector with sigma = (1 - alpha)^3.
        dx, zh, zhl, sh, shl = newton([-np.diag(lb ** 2) for lb in lam], -laml ** 2)
        alpha = min(1.0, step_to_boundary(zh, zhl, sh, shl))
        sigma = (1.0 - alpha) ** 3
        ds = [-np.diag(lb ** 2) - _jordan(a, b) + sigma * mu * np.eye(len(lb)) for lb, a, b in zip(lam, sh, zh)]
        dsl = -laml ** 2 - shl * zhl + sigma * mu
        dx, zh, zhl, sh, shl = newton(ds, dsl)
        alpha = min(1.0, 0.99 * step_to_boundary(zh, zhl, sh, shl))
        x = x + alpha * dx
        s = [a + alpha * w.unscale_primal(d) for a, w, d in zip(s, W, sh)]
        z = [a + alpha * w.unscale_dual(d) for a, w, d in zip(z, W, zh)]
        s = [0.5 * (a + a.T) for a in s]
        z = [0.5 * (a + a.T) for a in z]
        sl = sl + alpha * dl * shl
        zl = zl + alpha * zhl / dl
    if status != "optimal" and best is not None:
        x, it, pcost, gap, pres, dres = best
        status = "optimal_inaccurate"
    return LMIResult(x=x, status=status, iterations=it, primal=float(p.c @ x), gap=float(gap), pres=pres, dres=dres)
