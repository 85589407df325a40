"""LGR nodes, weights and differentiation matrices against exact properties."""
import numpy as np
import pytest
from numpy.polynomial import legendre as L

from core.lgr import (interpolation_matrix, lgr_differentiation_matrix, lgr_nodes,
                               state_points)
from core.mesh import OrbitGrid, PhaseMesh


def test_three_point_rule_matches_closed_form():
    tau, w = lgr_nodes(3)
    s6 = np.sqrt(6.0)
    np.testing.assert_allclose(tau, [-1.0, (1 - s6) / 5, (1 + s6) / 5], rtol=0, atol=1e-15)
    np.testing.assert_allclose(w, [2 / 9, (16 + s6) / 18, (16 - s6) / 18], rtol=0, atol=1e-15)


@pytest.mark.parametrize("N", range(1, 26))
def test_nodes_are_roots_and_rule_has_degree_2N_minus_2(N):
    tau, w = lgr_nodes(N)
    assert tau[0] == -1.0 and np.all(np.diff(tau) > 0) and tau[-1] < 1.0
    c = np.zeros(N + 1)
    c[N - 1:] = 1.0
    assert np.max(np.abs(L.legval(tau[1:], c))) < 1e-13 if N > 1 else True
    # Legendre polynomials: integral 2 for P_0, 0 for the others.
    for k in range(2 * N - 1):
        ck = np.zeros(k + 1)
        ck[k] = 1.0
        assert abs(w @ L.legval(tau, ck) - (2.0 if k == 0 else 0.0)) < 1e-14 * max(1, N)
    # One degree more is not integrated exactly: the rule is sharp.
    ck = np.zeros(2 * N)
    ck[-1] = 1.0
    assert abs(w @ L.legval(tau, ck)) > 1e-3


@pytest.mark.parametrize("N", [1, 2, 4, 7, 12])
def test_differentiation_matrix_exact_for_degree_N(N):
    D = lgr_differentiation_matrix(N)
    s = state_points(N)
    tau = lgr_nodes(N)[0]
    assert D.shape == (N, N + 1)
    for k in range(N + 1):
        deriv = k * tau ** (k - 1) if k else np.zeros(N)
        assert np.max(np.abs(D @ s**k - deriv)) < 1e-12 * max(1, k) ** 2


def test_interpolation_exact_for_polynomials():
    pts = state_points(6)
    x = np.linspace(-1, 1, 37)
    P = interpolation_matrix(pts, x)
    for k in range(7):
        assert np.max(np.abs(P @ pts**k - x**k)) < 1e-13
    np.testing.assert_allclose(interpolation_matrix(pts, pts), np.eye(pts.size), atol=0)


def test_orbit_grid_cyclic_derivative_converges_spectrally():
    durations = np.array([0.8, 1.7])
    period = durations.sum()
    errors = []
    for N in (4, 8, 12):
        g = OrbitGrid((PhaseMesh.uniform(3, N), PhaseMesh.uniform(5, N)))
        r = g.ranges(durations)
        x = np.sin(2 * np.pi * r / period) + 0.3 * np.cos(4 * np.pi * r / period)
        dx = (2 * np.pi / period) * (np.cos(2 * np.pi * r / period)
                                     - 0.6 * np.sin(4 * np.pi * r / period))
        errors.append(np.max(np.abs(g.D @ x / g.dtau_scale(durations) - dx)))
    assert errors[0] > 1e3 * errors[2] and errors[2] < 1e-9


def test_phase_mesh_rejects_bad_input():
    with pytest.raises(ValueError):
        PhaseMesh.uniform(0, 4)
    with pytest.raises(ValueError):
        PhaseMesh.uniform(2, 0)
    with pytest.raises(ValueError):
        PhaseMesh(np.array([0.5, 0.6]), np.array([3, 3]))
    with pytest.raises(ValueError):
        lgr_nodes(0)
