"""Integration of the Hamiltonian flow along bang-bang arcs (DOP853).

The right-hand sides are CasADi Functions generated from the one symbolic
model; DOP853 (an explicit 8th-order Runge-Kutta method with error control)
integrates them at tight tolerances, compiled to C where a compiler is at hand
(compiled.py), else one CasADi call per step (dop853.py).
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import casadi as ca
import numpy as np

from core.interrupt import check as check_interrupt
from .hamiltonian import HamiltonianSystem

DEFAULT_RTOL = 3e-14
DEFAULT_ATOL = 3e-14
# DOP853 is the default everywhere.  CVODES (Adams) integrates the variational
# equation with y to 1e-13 and Phi to 1e-12 on the flat optimum's first arc, 18x
# slower than compiled DOP853 (benchmarks/bench_integrators.py), and over whole
# families its closure scatters up to 1e-10, so it is opt-in: hs.integrator = "cvodes".
CVODES_TOL = 1e-14


def _cvodes_variational(hs: HamiltonianSystem):
    """A cached CasADi CVODES integrator of the augmented variational system."""
    I = getattr(hs, "_cvodes_variational", None)
    if I is None:
        N_Y = hs.n_y
        z = ca.SX.sym("z", 2 * N_Y + N_Y * N_Y + 1 + hs.n_aux)
        p = ca.SX.sym("p", 2)            # (T, arc length): integrate over [0, 1]
        ode = p[1] * hs.variational_with_cost(z, p[0])
        I = ca.integrator("variational", "cvodes", {"x": z, "p": p, "ode": ode}, 0.0, 1.0,
                          {"abstol": CVODES_TOL, "reltol": CVODES_TOL,
                           "linear_multistep_method": "adams", "max_num_steps": 20000,
                           "disable_internal_warnings": True})
        hs._cvodes_variational = I
    return I


@dataclass
class ArcResult:
    """Flow of one arc.

    Attributes
    ----------
    y : ndarray, shape (n_y,)
        State-costate at the end of the arc.
    cost : float
        Integral of the running cost over the arc (lb/ft times scaled range).
    Phi : ndarray, shape (n_y, n_y) or None
        Transition matrix of the arc (no jumps inside an arc).
    cost_y : ndarray, shape (n_y,) or None
        Sensitivity of `cost` to the arc's initial y.
    aux : ndarray, shape (n_aux,)
        The carried states at the arc's end (the implicit control u*; empty in closed form).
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
    aux: np.ndarray | None = None


def _wrap(fun, T):
    call = fun.call
    Tv = float(T)

    def rhs(_r, z):
        check_interrupt()
        return np.asarray(call([z, Tv])[0]).ravel()

    return rhs


def initial_z(hs: HamiltonianSystem, y0, T, variational: bool, aux_guess=None) -> np.ndarray:
    """The integrator's start: y, (Phi = I, the cost 0 and its sensitivity 0,) and last the
    carried states (u*(y0) for an implicit control)."""
    N_Y = hs.n_y
    head = [y0, np.eye(N_Y).ravel(order="F"), [0.0], np.zeros(N_Y)] if variational else [y0, [0.0]]
    return np.concatenate(head + [hs.initial_aux(y0, T, aux_guess)])


def arc_result(hs: HamiltonianSystem, z: np.ndarray, variational: bool, nfev: int, dense=None,
               samples=None) -> ArcResult:
    """Split the integrator's end state into its parts (the layout of initial_z)."""
    N_Y = hs.n_y
    if variational:
        k = N_Y + N_Y * N_Y
        return ArcResult(z[:N_Y], float(z[k]), z[N_Y:k].reshape((N_Y, N_Y), order="F"),
                         z[k + 1:k + 1 + N_Y], nfev, dense, samples, z[k + 1 + N_Y:])
    return ArcResult(z[:N_Y], float(z[N_Y]), None, None, nfev, dense, samples, z[N_Y + 1:])


def integrate_arc(hs: HamiltonianSystem, y0, T: float, length: float, *, variational: bool = False,
                  dense: bool = False, rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
                  t_eval=None, method: str | None = None, aux_guess=None) -> ArcResult:
    """Integrate y' = K H_y over an arc of constant thrust T and given length.

    aux_guess: where the implicit control's Newton solve at y0 starts (by default the
    nearest known control).

    method: "cvodes", "dop853" (the one-call-per-step stepper of dop853.py) or "scipy"
    (solve_ivp's DOP853, the reference); by default hs.integrator ("dop853" unless
    set) for a plain variational pass, and DOP853 whenever samples or dense
    output are asked for.
    """
    check_interrupt()
    y0 = np.asarray(y0, dtype=float)
    if method is None:
        wants_cvodes = getattr(hs, "integrator", "dop853") == "cvodes"
        method = "cvodes" if wants_cvodes and variational and not dense and t_eval is None \
            else "dop853"
    if length <= 0:
        raise ValueError(f"arc length must be positive, got {length}")
    z0 = initial_z(hs, y0, T, variational, aux_guess)
    if method == "cvodes":
        if not variational or dense or t_eval is not None:
            raise ValueError("the CVODES path integrates the variational system end to end only")
        try:
            z = np.asarray(_cvodes_variational(hs)(x0=z0, p=[float(T), float(length)])["xf"]).ravel()
        except RuntimeError as exc:
            check_interrupt()
            raise RuntimeError(f"arc integration failed: {exc}") from None
        return arc_result(hs, z, True, 0)
    if t_eval is not None and t_eval[-1] != length:
        raise ValueError("t_eval must end at the arc length, so the last sample is the arc's end")
    if method == "dop853" and os.environ.get("PERIODIC_OC_DOP853") == "scipy":
        method = "scipy"        # the pre-compiled reference path, for the benchmarks
    if method == "scipy":
        z, nfev, dense_out = _scipy_dop853(hs, z0, T, length, variational, dense or t_eval is not None,
                                           rtol, atol)
    else:
        try:
            z, nfev, dense_out = _stepper(hs, variational).integrate(
                z0, float(T), float(length), rtol, atol, dense=dense or t_eval is not None)
        except RuntimeError as exc:
            check_interrupt()
            raise RuntimeError(f"arc integration failed: {exc}") from None
    samples = None
    if t_eval is not None:
        samples = dense_out(np.asarray(t_eval, float))
        samples[:, -1] = z
    return arc_result(hs, z, variational, nfev, dense_out if dense else None, samples)


def _stepper(hs: HamiltonianSystem, variational: bool):
    """The system's DOP853 integrator (cached): compiled to C where a compiler is at hand
    (verify/compiled.py), else one CasADi call per step (verify/dop853.py)."""
    cache = hs.__dict__.setdefault("_dop853", {})
    if variational not in cache:
        from .compiled import compiled_steppers
        from .dop853 import Dop853
        # Both at once: every verification and family uses both, and their libraries then
        # compile side by side (0.8 s instead of 1.5 s on first use of a problem).
        funs = {True: hs.variational_with_cost, False: hs.rhs_with_cost}
        specs = [(funs[v], funs[v].size1_in(0), not v) for v in (True, False)]
        built = compiled_steppers(specs)
        for v, spec, stepper in zip((True, False), specs, built):
            cache.setdefault(v, stepper or Dop853(spec[0], spec[1], kind=ca.MX, dense_always=spec[2]))
    return cache[variational]


def _scipy_dop853(hs, z0, T, length, variational, dense, rtol, atol):
    """SciPy's solve_ivp DOP853 with the RHS called from Python (the reference of the
    stepper above; 8x slower)."""
    from scipy.integrate import solve_ivp
    fun = _wrap(hs.variational_with_cost if variational else hs.rhs_with_cost, T)
    sol = solve_ivp(fun, (0.0, float(length)), z0, method="DOP853", rtol=rtol, atol=atol,
                    dense_output=dense)
    if not sol.success:
        raise RuntimeError(f"arc integration failed: {sol.message}")
    return sol.y[:, -1], sol.nfev, sol.sol


class DenseOrbit:
    """The orbit's DOP853 dense output, integrated once and reused.

    Without multiple-shooting nodes each arc is one piece, integrated from the
    end of the previous arc.  With nodes (orbit.nodes, K per arc) every piece
    starts at its own node, so a strongly unstable orbit is never integrated
    over more than 1/K of an arc.  Calling it with ranges r in [0, r_p] gives
    y(r), shape (n_y, len(r)); at a piece boundary the piece that starts there wins.

    Attributes
    ----------
    pieces : list of dict
        arc, r0, length, dense, y_start, y_end, cost.
    ends : list of ndarray (n_y,)
        y at the end of each arc (its last piece).
    costs : list of float
        Integral of the running cost over each arc.
    continuity_defect : float
        max |y_end of a piece - y_start of the next| around the orbit (the closure; the
        last piece ends at y(0) plus the shift of the shifted states).
    """

    def __init__(self, hs: HamiltonianSystem, orbit):
        self.n_y = hs.n_y
        durations = np.asarray(orbit.durations, float)
        P = durations.size
        starts = np.concatenate([[0.0], np.cumsum(durations)])
        has_nodes = getattr(orbit, "nodes", None) is not None
        K = orbit.nodes_per_arc if has_nodes else 1
        self.pieces = []
        y = orbit.y0
        for j in range(P * K):
            k, i = divmod(j, K)
            L = durations[k] / K
            y_start = orbit.nodes[j] if has_nodes else y
            arc = integrate_arc(hs, y_start, orbit.level_values[k], L, dense=True)
            self.pieces.append({"arc": k, "r0": starts[k] + i * L, "length": L, "dense": arc.dense,
                                "y_start": np.asarray(y_start, float), "y_end": arc.y,
                                "cost": arc.cost})
            y = arc.y
        self.durations, self.starts = durations, starts
        self.ends = [p["y_end"] for j, p in enumerate(self.pieces)
                     if j == len(self.pieces) - 1 or self.pieces[j + 1]["arc"] != p["arc"]]
        self.costs = [sum(p["cost"] for p in self.pieces if p["arc"] == k) for k in range(P)]
        nxt = [p["y_start"] for p in self.pieces[1:]] + [np.asarray(orbit.y0, float) + hs.y_shift]
        self.continuity_defect = float(max(np.max(np.abs(p["y_end"] - q))
                                           for p, q in zip(self.pieces, nxt)))
        self.y_end = self.pieces[-1]["y_end"]

    def __call__(self, r) -> np.ndarray:
        r = np.atleast_1d(np.asarray(r, float))
        out = np.empty((self.n_y, r.size))
        # Each range goes to the last piece starting at or before it (so the end of the
        # period, and any rounding past it, lands on the last piece).
        r0 = np.array([p["r0"] for p in self.pieces])
        which = np.clip(np.searchsorted(r0, r, side="right") - 1, 0, len(self.pieces) - 1)
        for j in np.unique(which):
            p = self.pieces[j]
            mask = which == j
            out[:, mask] = p["dense"](np.clip(r[mask] - p["r0"], 0.0, p["length"]))[:self.n_y]
        return out
