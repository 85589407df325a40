"""Branch switching at a period-doubling point: from a family to its two-period family.

Where a real pair of monodromy eigenvalues passes through -1, the orbit
traced twice has a monodromy Phi^2 with four unity eigenvalues, and the
fixed-H shooting Jacobian of the doubled (2P-arc) orbit has a two-dimensional
null space: the tangent of the old family (doubled) and the tangent of the
new two-period family.  The new branch leaves along the null vector that is
orthogonal to the old one; its members are asymmetric (the two halves of the
period differ), which is how they are told apart from the doubled old orbit.
"""
from __future__ import annotations

import numpy as np

from verify.hamiltonian import HamiltonianSystem
from .continuation import ContinuationSettings, correct, fixed_H_system, monodromy_from_prop, tangent


def _negative_pair_real(Phi: np.ndarray) -> bool:
    """True when the non-unity eigenvalue nearest -1 is real (past the -1 passage)."""
    e = np.linalg.eigvals(Phi)
    others = e[np.argsort(np.abs(e - 1.0))[2:]]
    mu = others[np.argmin(np.abs(others + 1.0))]
    return abs(mu.imag) < 1e-7 * max(1.0, abs(mu))


def locate_period_doubling(hs: HamiltonianSystem, va: np.ndarray, vb: np.ndarray, values,
                           settings: ContinuationSettings | None = None, iterations: int = 40):
    """Bisect between two family members for the orbit with an eigenvalue at -1.

    va, vb : (y0, arc lengths, H) of two neighbouring members on either side.
    Returns (v, Phi, mu) at the bifurcation.
    """
    settings = settings or ContinuationSettings(max_newton=10)
    t = (vb - va) / np.linalg.norm(vb - va)

    def at(alpha):
        v, its, Jac, prop, J = correct(hs, va + alpha * (vb - va), t, values, settings)
        if v is None:
            raise RuntimeError(f"the corrector failed at {alpha:.3g} between the two members")
        return v, monodromy_from_prop(hs, values, prop)

    side_a = _negative_pair_real(at(0.0)[1])
    lo, hi = 0.0, 1.0
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if _negative_pair_real(at(mid)[1]) == side_a:
            lo = mid
        else:
            hi = mid
    v, Phi = at(0.5 * (lo + hi))
    e = np.linalg.eigvals(Phi)
    return v, Phi, complex(e[np.argmin(np.abs(e + 1.0))])


def doubled(v: np.ndarray, P: int, n_y: int) -> np.ndarray:
    """(y0, arcs, H) of an orbit traced twice: the arcs repeated."""
    return np.concatenate([v[:n_y], v[n_y:n_y + P], v[n_y:n_y + P], v[-1:]])


def switch_to_two_period(hs: HamiltonianSystem, v_bif: np.ndarray, values, epsilon: float = 0.01,
                         settings: ContinuationSettings | None = None):
    """The first member of the two-period family next to a period-doubling point.

    Returns (v2, values2, t_new, asymmetry), with v2 = (y0, 2P arcs, H).
    """
    settings = settings or ContinuationSettings(max_newton=12)
    values = np.asarray(values, float)
    P = values.size
    values2 = np.concatenate([values, values])
    _, Jac1, _, _ = fixed_H_system(hs, v_bif, values)
    t1 = tangent(Jac1)
    t_old = doubled(t1, P, hs.n_y)
    t_old /= np.linalg.norm(t_old)
    v2 = doubled(v_bif, P, hs.n_y)
    _, Jac2, _, _ = fixed_H_system(hs, v2, values2)
    N = np.linalg.svd(Jac2)[2][-2:].T           # the two-dimensional null space
    c = N.T @ t_old
    t_new = N @ np.array([-c[1], c[0]])
    t_new /= np.linalg.norm(t_new)
    new, *_ = correct(hs, v2 + epsilon * t_new, t_new, values2, settings)
    if new is None:
        raise RuntimeError("the corrector did not reach the two-period branch")
    asym = float(np.max(np.abs(new[hs.n_y:hs.n_y + P] - new[hs.n_y + P:hs.n_y + 2 * P])))
    return new, values2, t_new, asym


def asymmetry(member_durations: np.ndarray) -> float:
    """How far a 2P-arc orbit is from an orbit traced twice (max arc-length difference)."""
    P = len(member_durations) // 2
    return float(np.max(np.abs(member_durations[:P] - member_durations[P:])))
