"""Integration of the Hamiltonian flow along bang-bang arcs (SciPy DOP853).

The right-hand sides are CasADi Functions generated from the one symbolic
model; DOP853 (an explicit 8th-order Runge-Kutta method with error control)
integrates them at tight tolerances.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from .hamiltonian import HamiltonianSystem, N_Y

DEFAULT_RTOL = 3e-14
DEFAULT_ATOL = 3e-14


@dataclass
class ArcResult:
    """Flow of one arc.

    Attributes
    ----------
    y : ndarray, shape (6,)
        State-costate at the end of the arc.
    cost : float
        Integral of the running cost over the arc (lb/ft times scaled range).
    Phi : ndarray, shape (6, 6) or None
        Transition matrix of the arc (no jumps inside an arc).
    cost_y : ndarray, shape (6,) or None
        Sensitivity of `cost` to the arc's initial y.
    nfev : int
    dense : callable or None
        Dense output r -> z(r) of the integrator, r from 0 to the arc length.
    samples : ndarray, shape (len(z), len(t_eval)) or None
        The augmented state at the requested t_eval points.
    """

    y: np.ndarray
    cost: float
    Phi: np.ndarray | None
    cost_y: np.ndarray | None
    nfev: int
    dense: object = None
    samples: np.ndarray | None = None


def _wrap(fun, T):
    call = fun.call
    Tv = float(T)

    def rhs(_r, z):
        return np.asarray(call([z, Tv])[0]).ravel()

    return rhs


def integrate_arc(hs: HamiltonianSystem, y0, T: float, length: float, *, variational: bool = False,
                  dense: bool = False, rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
                  t_eval=None) -> ArcResult:
    """Integrate y' = K H_y over an arc of constant thrust T and given length."""
    y0 = np.asarray(y0, dtype=float)
    if variational:
        z0 = np.concatenate([y0, np.eye(N_Y).ravel(order="F"), [0.0], np.zeros(N_Y)])
        fun = _wrap(hs.variational_with_cost, T)
    else:
        z0 = np.concatenate([y0, [0.0]])
        fun = _wrap(hs.rhs_with_cost, T)
    if length <= 0:
        raise ValueError(f"arc length must be positive, got {length}")
    if t_eval is not None and t_eval[-1] != length:
        raise ValueError("t_eval must end at the arc length, so the last sample is the arc's end")
    sol = solve_ivp(fun, (0.0, float(length)), z0, method="DOP853", rtol=rtol, atol=atol,
                    dense_output=dense, t_eval=t_eval)
    if not sol.success:
        raise RuntimeError(f"arc integration failed: {sol.message}")
    end = sol.y[:, -1]
    samples = sol.y if t_eval is not None else None
    dense_out = sol.sol if dense else None
    z = end
    if variational:
        return ArcResult(z[:N_Y], float(z[N_Y + N_Y * N_Y]), z[N_Y:N_Y + N_Y * N_Y].reshape(
            (N_Y, N_Y), order="F"), z[N_Y + N_Y * N_Y + 1:], sol.nfev, dense_out, samples)
    return ArcResult(z[:N_Y], float(z[N_Y]), None, None, sol.nfev, dense_out, samples)


def split_variational(z: np.ndarray):
    """Split an augmented variational vector (or array of them, shape (49, k))."""
    y = z[:N_Y]
    Phi = z[N_Y:N_Y + N_Y * N_Y]
    return y, Phi
