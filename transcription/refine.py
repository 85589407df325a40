"""hp mesh refinement: error per segment and the ph update of Patterson, Hager and Rao.

The error of a segment is measured against an accurate integration of the
dynamics (CVODES, Adams, rtol 1e-13) from the segment's first state point, under the
collocation interpolant of the control.  It is taken relative to each state's scale
(the NLP's: the width of its bounds, or how far it moves), |x_colloc - x_ode| / scale,
at the segment's state points and midway between them.  Where it exceeds the tolerance the degree is
raised by P = ceil(log(e/tol) / log(N)) (a smooth solution converges like
N^-P); past the maximum degree the segment is split into pieces of the
minimum degree.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.polynomial import legendre as npleg

from core.interrupt import check as check_interrupt
from core.lgr import interpolation_matrix, lgr_nodes, state_points
from core.mesh import OrbitGrid, PhaseMesh


DEFAULT_TOLERANCE = 1e-6


@dataclass
class RefinementSettings:
    """The mesh error every run is judged against, and how the mesh is refined to meet it.

    tolerance : the largest estimated state error, relative to each state's scale
    refine : False keeps the given mesh (its error is still estimated and reported)
    """

    tolerance: float = DEFAULT_TOLERANCE
    refine: bool = True
    min_degree: int = 3
    max_degree: int = 12
    max_passes: int = 8


_MAX_CONTROL_TERMS = 24


def _check_points(N: int) -> np.ndarray:
    """The state points after tau = -1, and the midpoints between all of them."""
    sp = state_points(N)
    return np.sort(np.concatenate([sp[1:], 0.5 * (sp[1:] + sp[:-1])]))


_INTEGRATORS: dict = {}


def _segment_integrator(problem, N: int, rtol: float):
    """CVODES over tau in [-1, 1] under Legendre-series controls, cached per degree.

    Each control enters as the coefficients of its Legendre series, so one
    compiled integrator serves every segment of degree N; the whole
    integration runs inside CasADi (a Python right-hand side cost 0.4 s per
    refinement pass).
    """
    # Keyed on what the problem computes, never on id(): ids are reused after garbage
    # collection, which once handed a spherical model the flat model's integrator.
    key = (problem.fingerprint, N, rtol)
    if key not in _INTEGRATORS:
        x = ca.SX.sym("x", problem.n_x)
        tau = ca.SX.sym("tau")
        c = ca.SX.sym("c", _MAX_CONTROL_TERMS, max(problem.n_u, 1))
        half_length = ca.SX.sym("half_length")
        T = ca.SX.sym("T")
        p = ca.SX.sym("p", problem.n_p)
        # Legendre series by the three-term recurrence.
        basis = [ca.SX(1.0), tau]
        for k in range(1, _MAX_CONTROL_TERMS - 1):
            basis.append(((2 * k + 1) * tau * basis[-1] - k * basis[-2]) / (k + 1))
        u = ca.mtimes(ca.horzcat(*basis), c).T[:problem.n_u]
        ode = half_length * problem.dynamics(x, u, p, T)
        dae = {"x": x, "t": tau, "p": ca.vertcat(half_length, T, p, ca.vec(c)), "ode": ode}
        _INTEGRATORS[key] = ca.integrator(
            f"segment_{N}", "cvodes", dae, -1.0, list(_check_points(N)),
            {"abstol": rtol, "reltol": rtol, "linear_multistep_method": "adams",
             "max_num_steps": 100000, "disable_internal_warnings": True})
    return _INTEGRATORS[key]


def segment_errors(problem, grid: OrbitGrid, durations, X, U, level_nodes, p=None, end=None,
                   rtol: float = 1e-13, scales=None) -> list:
    """Estimated relative state error of every segment, in grid order.

    end : the state at s = s_p when it is not X[:, 0] (shifted or open states).
    scales : per state, what its error is relative to (the NLP's scales: how far the state
        may or does move); by default 1 + its largest size on the segment.

    Returns
    -------
    list of float, one per segment.
    """
    durations = np.asarray(durations, float)
    p = np.zeros(problem.n_p) if p is None else np.asarray(p, float)
    by_degree: dict = {}
    for i, (ph, k0, N, frac, start) in enumerate(grid.segments()):
        x_pts = X[:, [(k0 + j) % grid.n for j in range(N + 1)]]
        if end is not None and k0 + N == grid.n:
            x_pts = x_pts.copy()
            x_pts[:, -1] = end
        # Each control's collocation polynomial (degree N - 1) as a Legendre series.
        coeffs = np.zeros((_MAX_CONTROL_TERMS, max(problem.n_u, 1)))
        for j in range(problem.n_u):
            coeffs[:N, j] = npleg.legfit(lgr_nodes(N)[0], U[j, k0:k0 + N], N - 1)
        params = np.concatenate([[0.5 * frac * durations[ph], level_nodes[k0]], p, coeffs.ravel(order="F")])
        by_degree.setdefault(N, []).append((i, x_pts, params))
    errors = [0.0] * sum(len(v) for v in by_degree.values())
    for N, segs in by_degree.items():
        check_interrupt()
        x_ode = _integrate_segments(_segment_integrator(problem, N, rtol), segs)
        n_check = _check_points(N).size
        interp = interpolation_matrix(state_points(N), _check_points(N)).T
        for k, (i, x_pts, _) in enumerate(segs):
            if not np.all(np.isfinite(x_ode[:, k * n_check:(k + 1) * n_check])):
                # The dynamics cannot be integrated across the segment under its control (the
                # integrator failed, or ran into a non-finite model): its error is unknown,
                # so it is not within any tolerance (and is split).
                errors[i] = float("inf")
                continue
            x_poly = x_pts @ interp
            scale = np.asarray(scales, float)[:, None] if scales is not None else \
                1.0 + np.max(np.abs(x_pts), axis=1, keepdims=True)
            errors[i] = float(np.max(np.abs(x_poly - x_ode[:, k * n_check:(k + 1) * n_check]) / scale))
    return errors


def _integrate_segments(integrator, segs) -> np.ndarray:
    """The integrated states at the check points of every segment of one degree, side by
    side: all in one call, on both cores; where that call fails, segment by segment, a
    segment that fails giving NaN."""
    x0 = np.column_stack([x[:, 0] for _, x, _ in segs])
    params = np.column_stack([q for _, _, q in segs])
    try:
        return np.asarray(integrator.map(len(segs), "thread", 2)(x0=x0, p=params)["xf"])
    except RuntimeError:
        check_interrupt()
    columns = []
    for k in range(len(segs)):
        try:
            columns.append(np.asarray(integrator(x0=x0[:, k], p=params[:, k])["xf"]))
        except RuntimeError:
            check_interrupt()
            n_check = integrator.size_out("xf")[1]
            columns.append(np.full((x0.shape[0], n_check), np.nan))
    return np.hstack(columns)


def refine(grid: OrbitGrid, errors, settings: RefinementSettings) -> tuple:
    """The ph update of every segment; returns (new phases, changed?)."""
    it = iter(errors)
    phases, changed = [], False
    for ph in grid.phases:
        fr, dg = [], []
        for frac, N in zip(ph.fractions, ph.degrees):
            e = next(it)
            if e <= settings.tolerance:
                fr.append(frac)
                dg.append(int(N))
                continue
            changed = True
            if np.isfinite(e):
                P = int(np.ceil(np.log(e / settings.tolerance) / np.log(max(N, 2))))
                N_new = int(N) + max(P, 1)
            else:                       # not integrable across it: split it
                N_new = settings.max_degree + 1
            if N_new <= settings.max_degree:
                fr.append(frac)
                dg.append(N_new)
            else:
                pieces = max(int(np.ceil(N_new / settings.min_degree)), 2)
                fr += [frac / pieces] * pieces
                dg += [settings.min_degree] * pieces
        phases.append(PhaseMesh(np.array(fr), np.array(dg)))
    return tuple(phases), changed
