"""Legendre-Gauss-Radau nodes, quadrature weights and differentiation matrices.

Everything here is plain numpy, independent of the problem and of CasADi.
The reference interval is tau in [-1, 1].  A segment of degree N has N
collocation points (the flipped-free LGR points, tau_0 = -1 included) and
N + 1 state points (the collocation points plus tau = +1).
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.polynomial import legendre as npleg


def _legendre_and_derivative(n: int, t: np.ndarray):
    """P_n(t) and P_n'(t) by the three-term recurrence."""
    p_prev, p = np.ones_like(t), t.copy()
    if n == 0:
        return p_prev, np.zeros_like(t)
    for k in range(1, n):
        p_prev, p = p, ((2 * k + 1) * t * p - k * p_prev) / (k + 1)
    dp = n * (t * p - p_prev) / (t**2 - 1.0)
    return p, dp


@lru_cache(maxsize=64)
def lgr_nodes(N: int) -> tuple[np.ndarray, np.ndarray]:
    """LGR points and weights.

    Parameters
    ----------
    N : int
        Number of points, N >= 1.

    Returns
    -------
    tau : ndarray, shape (N,)
        Roots of P_{N-1} + P_N in [-1, 1), ascending, tau[0] = -1.
    w : ndarray, shape (N,)
        Quadrature weights; the rule is exact for polynomials of degree 2N - 2.
    """
    if int(N) != N or N < 1:
        raise ValueError(f"LGR degree must be a positive integer, got {N!r}")
    N = int(N)
    if N == 1:
        return np.array([-1.0]), np.array([2.0])
    coeffs = np.zeros(N + 1)
    coeffs[N - 1] = 1.0
    coeffs[N] = 1.0
    tau = np.sort(np.real(npleg.legroots(coeffs)))
    tau[0] = -1.0
    # Polish the interior roots of g = P_{N-1} + P_N by Newton's method.
    inner = tau[1:]
    for _ in range(3):
        p1, dp1 = _legendre_and_derivative(N - 1, inner)
        p2, dp2 = _legendre_and_derivative(N, inner)
        inner = inner - (p1 + p2) / (dp1 + dp2)
    tau[1:] = inner
    p_prev, _ = _legendre_and_derivative(N - 1, tau[1:])
    w = np.empty(N)
    w[0] = 2.0 / N**2
    w[1:] = (1.0 - tau[1:]) / (N**2 * p_prev**2)
    tau.setflags(write=False)
    w.setflags(write=False)
    return tau, w


def barycentric_weights(points: np.ndarray) -> np.ndarray:
    """Barycentric weights 1 / prod_{j != i} (x_i - x_j), shape (n,)."""
    points = np.asarray(points, dtype=float)
    diff = points[:, None] - points[None, :]
    np.fill_diagonal(diff, 1.0)
    return 1.0 / np.prod(diff, axis=1)


def differentiation_matrix(points: np.ndarray) -> np.ndarray:
    """Derivative of the Lagrange interpolant at its own points, shape (n, n).

    (D @ y)[i] = p'(points[i]) where p interpolates y at the points.  The
    diagonal uses the negative-sum trick so that D annihilates constants
    exactly.
    """
    points = np.asarray(points, dtype=float)
    b = barycentric_weights(points)
    diff = points[:, None] - points[None, :]
    np.fill_diagonal(diff, 1.0)
    D = (b[None, :] / b[:, None]) / diff
    np.fill_diagonal(D, 0.0)
    np.fill_diagonal(D, -D.sum(axis=1))
    return D


def interpolation_matrix(points: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Matrix that evaluates the Lagrange interpolant at `targets`, shape (m, n)."""
    points = np.asarray(points, dtype=float)
    targets = np.atleast_1d(np.asarray(targets, dtype=float))
    b = barycentric_weights(points)
    diff = targets[:, None] - points[None, :]
    exact = np.isclose(diff, 0.0, atol=1e-15, rtol=0.0)
    diff[exact] = 1.0
    terms = b[None, :] / diff
    Lmat = terms / terms.sum(axis=1, keepdims=True)
    rows = np.any(exact, axis=1)
    Lmat[rows] = exact[rows].astype(float)
    return Lmat


@lru_cache(maxsize=64)
def lgr_differentiation_matrix(N: int) -> np.ndarray:
    """LGR differentiation matrix, shape (N, N + 1).

    Row i gives the derivative, at collocation point tau_i, of the polynomial
    of degree N through the N + 1 state points (tau_0..tau_{N-1}, +1).
    """
    tau, _ = lgr_nodes(N)
    D = differentiation_matrix(np.append(tau, 1.0))[:N, :]
    D.setflags(write=False)
    return D


def state_points(N: int) -> np.ndarray:
    """The N + 1 state points of a segment of degree N: LGR points and +1."""
    return np.append(lgr_nodes(N)[0], 1.0)
