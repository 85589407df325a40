"""Convergence order of LGR collocation on ODEs with known solutions."""
import numpy as np
import pytest

from core.lgr import lgr_differentiation_matrix
from core.mesh import OrbitGrid, PhaseMesh


def lgr_ivp_end_error(a: float, segments: int, N: int) -> float:
    """Solve x' = a x, x(0) = 1 on [0, 1] by LGR collocation; error of x(1)."""
    D = lgr_differentiation_matrix(N)
    h = 1.0 / segments
    x0 = 1.0
    for _ in range(segments):
        # Unknowns: the N state points after the segment start.
        # D[:, 0] x0 + D[:, 1:] x - (h/2) a x_col = 0, with x_col = [x0, x_1..x_{N-1}].
        A = D[:, 1:].copy()
        b = -D[:, 0] * x0
        A[:, :N - 1] -= 0.5 * h * a * np.eye(N)[:, 1:N]
        b += 0.5 * h * a * np.eye(N)[:, 0] * x0
        x = np.linalg.solve(A, b)
        x0 = x[-1]
    return abs(x0 - np.exp(a))


@pytest.mark.parametrize("N", [2, 3, 4])
def test_radau_superconvergence_order_2N_minus_1(N):
    """LGR collocation is Radau IIA: order 2N - 1 at the segment ends."""
    e1 = lgr_ivp_end_error(-2.0, 4, N)
    e2 = lgr_ivp_end_error(-2.0, 8, N)
    e3 = lgr_ivp_end_error(-2.0, 16, N)
    orders = np.log2([e1 / e2, e2 / e3])
    assert np.all(np.abs(orders - (2 * N - 1)) < 0.15), orders


def test_periodic_grid_solves_forced_linear_ode_spectrally():
    """x' = -x + cos(w r) on a two-phase cyclic grid; exact periodic solution known."""
    durations = np.array([1.1, 2.0])
    w = 2 * np.pi / durations.sum()
    errs = []
    for N in (3, 5, 7, 9):
        g = OrbitGrid((PhaseMesh.uniform(2, N), PhaseMesh.uniform(3, N)))
        r = g.ranges(durations)
        s = g.dtau_scale(durations)
        A = g.D / s[:, None] + np.eye(g.n)
        x = np.linalg.solve(A, np.cos(w * r))
        exact = (np.cos(w * r) + w * np.sin(w * r)) / (1 + w**2)
        errs.append(np.max(np.abs(x - exact)))
    errs = np.array(errs)
    assert np.all(errs[1:] < errs[:-1] * 0.05) and errs[-1] < 1e-10, errs
