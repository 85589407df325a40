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
# DOP853 is the default everywhere.  CVODES (Adams) integrates the variational
# equation 8x faster, y to 2e-14 and Phi to 1e-12 on the flat optimum's first
# arc (benchmarks/bench_integrators.py), but over whole families its closure
# scatters up to 1e-10, so it is opt-in: set hs.integrator = "cvodes".
CVODES_TOL = 1e-14


def _cvodes_variational(hs: HamiltonianSystem):
    """A cached CasADi CVODES integrator of the augmented variational system."""
    I = getattr(hs, "_cvodes_variational", None)
    if I is None:
        import casadi as ca
        z = ca.SX.sym("z", 2 * N_Y + N_Y * N_Y + 1)
        p = ca.SX.sym("p", 2)            # (T, arc length): integrate over [0, 1]
        ode = p[1] * hs.variational_with_cost(z, p[0])
        I = ca.integrator("variational", "cvodes", {"x": z, "p": p, "ode": ode}, 0.0, 1.0,
                          {"abstol": CVODES_TOL, "reltol": CVODES_TOL,
                           "linear_multistep_method": "adams", "max_num_steps": 20000,
                           "disable_internal_warnings": True})
        hs._cvodes_variational = I
    return I


def sample_arc(hs: HamiltonianSystem, y0, T: float, length: float, samples: int,
               method: str = "dop853") -> np.ndarray:
    """y at `samples` equally spaced ranges of an arc (ends included), by DOP853 or CVODES.

    Returns
    -------
    ndarray, shape (6, samples)
    """
    if method == "dop853":
        t = np.linspace(0.0, float(length), samples)
        return integrate_arc(hs, y0, T, length, t_eval=t).samples[:N_Y]
    cache = hs.__dict__.setdefault("_cvodes_samplers", {})
    I = cache.get(samples)
    if I is None:
        import casadi as ca
        y = ca.SX.sym("y", N_Y)
        p = ca.SX.sym("p", 2)
        grid = list(np.linspace(0.0, 1.0, samples)[1:])
        I = ca.integrator("sampler", "cvodes", {"x": y, "p": p, "ode": p[1] * hs.rhs(y, p[0])},
                          0.0, grid, {"abstol": CVODES_TOL, "reltol": CVODES_TOL,
                                      "linear_multistep_method": "adams", "max_num_steps": 20000,
                                      "disable_internal_warnings": True})
        cache[samples] = I
    try:
        out = np.asarray(I(x0=np.asarray(y0, float), p=[float(T), float(length)])["xf"])
    except RuntimeError as exc:
        raise RuntimeError(f"arc integration failed: {exc}") from None
    return np.hstack([np.asarray(y0, float)[:, None], out])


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
                  t_eval=None, method: str | None = None) -> ArcResult:
    """Integrate y' = K H_y over an arc of constant thrust T and given length.

    method: "cvodes" or "dop853"; by default hs.integrator ("dop853" unless
    set) for a plain variational pass, and DOP853 whenever samples or dense
    output are asked for.
    """
    y0 = np.asarray(y0, dtype=float)
    if method is None:
        wants_cvodes = getattr(hs, "integrator", "dop853") == "cvodes"
        method = "cvodes" if wants_cvodes and variational and not dense and t_eval is None \
            else "dop853"
    if method == "cvodes":
        if not variational or dense or t_eval is not None:
            raise ValueError("the CVODES path integrates the variational system end to end only")
        if length <= 0:
            raise ValueError(f"arc length must be positive, got {length}")
        z0 = np.concatenate([y0, np.eye(N_Y).ravel(order="F"), [0.0], np.zeros(N_Y)])
        try:
            z = np.asarray(_cvodes_variational(hs)(x0=z0, p=[float(T), float(length)])["xf"]).ravel()
        except RuntimeError as exc:
            raise RuntimeError(f"arc integration failed: {exc}") from None
        return ArcResult(z[:N_Y], float(z[N_Y + N_Y * N_Y]),
                         z[N_Y:N_Y + N_Y * N_Y].reshape((N_Y, N_Y), order="F"),
                         z[N_Y + N_Y * N_Y + 1:], 0)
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


class DenseOrbit:
    """The orbit's DOP853 dense output, arc by arc, integrated once and reused.

    Calling it with ranges r in [0, r_p] gives y(r), shape (6, len(r)); at a
    switch the value of the arc that starts there is returned.
    """

    def __init__(self, hs: HamiltonianSystem, orbit):
        self.starts = np.concatenate([[0.0], np.cumsum(orbit.durations)])
        self.durations = np.asarray(orbit.durations, float)
        self.arcs, self.costs, self.ends = [], [], []
        y = orbit.y0
        for k in range(len(self.durations)):
            arc = integrate_arc(hs, y, orbit.thrust[k], self.durations[k], dense=True)
            self.arcs.append(arc.dense)
            self.costs.append(arc.cost)
            y = arc.y
            self.ends.append(y)
        self.y_end = y

    def __call__(self, r) -> np.ndarray:
        r = np.atleast_1d(np.asarray(r, float))
        out = np.empty((N_Y, r.size))
        P = len(self.arcs)
        for k in range(P):
            upper = (r <= self.starts[k + 1]) if k == P - 1 else (r < self.starts[k + 1])
            mask = (r >= self.starts[k]) & upper
            if np.any(mask):
                out[:, mask] = self.arcs[k](np.clip(r[mask] - self.starts[k], 0.0,
                                                    self.durations[k]))[:N_Y]
        return out
