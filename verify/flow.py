"""Integration of the Hamiltonian flow along bang-bang arcs (DOP853).

The right-hand sides are CasADi Functions generated from the one symbolic
model; DOP853 (an explicit 8th-order Runge-Kutta method with error control)
integrates them at tight tolerances, compiled to C where a compiler is at hand
(compiled.py), else one CasADi call per step (dop853.py).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from core.interrupt import check as check_interrupt
from .hamiltonian import HamiltonianSystem

DEFAULT_RTOL = 3e-14
DEFAULT_ATOL = 3e-14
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

    method: a name of verify/integrators.py's METHODS; by default the system's
    (hs.integrator), on DOP853 where that method cannot give samples or dense output.
    """
    check_interrupt()
    y0 = np.asarray(y0, dtype=float)
    wants_samples = dense or t_eval is not None
    name = hs.integrators.for_pass(variational, wants_samples, method)
    if length <= 0:
        raise ValueError(f"arc length must be positive, got {length}")
    if t_eval is not None and t_eval[-1] != length:
        raise ValueError("t_eval must end at the arc length, so the last sample is the arc's end")
    z0 = initial_z(hs, y0, T, variational, aux_guess)
    try:
        z, nfev, dense_out = hs.integrators.get(name).integrate(z0, T, length, variational,
                                                                wants_samples, rtol, atol)
    except RuntimeError as exc:
        check_interrupt()
        raise RuntimeError(f"arc integration failed: {exc}") from None
    if name == "cvodes":
        return arc_result(hs, z, True, 0)
    samples = None
    if t_eval is not None:
        samples = dense_out(np.asarray(t_eval, float))
        samples[:, -1] = z
    return arc_result(hs, z, variational, nfev, dense_out if dense else None, samples)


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
