"""gsfmu.lmi_solver on problems with known answers (the design's use is checked in test_synthesis)."""
import numpy as np
import pytest

from gsfmu.lmi_solver import affine_problem, solve


def _lambda_max_problem(mats, floor=None):
    """min t s.t. t I - A_j >= 0 for every A_j (and t >= floor): t* = max(lambda_max(A_j), floor)."""
    def cones(x):
        t = x[0]
        return [t * np.eye(len(A)) - A for A in mats], (np.array([t - floor]) if floor is not None else np.zeros(0))
    return affine_problem(cones, 1, [1.0])


@pytest.mark.parametrize("seed", range(3))
def test_largest_eigenvalue_of_two_blocks(seed):
    rng = np.random.default_rng(seed)
    mats = [0.5 * (B + B.T) for B in (rng.standard_normal((n, n)) for n in (7, 12))]
    res = solve(_lambda_max_problem(mats))
    want = max(np.linalg.eigvalsh(A)[-1] for A in mats)
    assert res.status == "optimal" and res.x[0] == pytest.approx(want, abs=1e-7)


def test_an_active_linear_constraint_decides():
    A = np.diag([1.0, -2.0, 0.5])
    res = solve(_lambda_max_problem([A], floor=3.0))
    assert res.status == "optimal" and res.x[0] == pytest.approx(3.0, abs=1e-7)


def test_matrix_variable_lyapunov_bound():
    """min trace(P) s.t. A'P + PA + I <= 0 (P symmetric 2 x 2, A stable): the answer is
    trace of the Lyapunov solution (the LMI is tight at the optimum)."""
    import scipy.linalg
    A = np.array([[-1.0, 2.0], [0.0, -3.0]])

    def cones(x):
        P = np.array([[x[0], x[1]], [x[1], x[2]]])
        return [-(A.T @ P + P @ A + np.eye(2))], np.zeros(0)
    res = solve(affine_problem(cones, 3, [1.0, 0.0, 1.0]))
    P = scipy.linalg.solve_continuous_lyapunov(A.T, -np.eye(2))
    assert res.status in ("optimal", "optimal_inaccurate")
    assert res.x[0] + res.x[2] == pytest.approx(np.trace(P), abs=1e-6)
