"""hp mesh refinement: error per segment and the ph update of Patterson, Hager and Rao.

The error of a segment is measured against an accurate integration of the
dynamics (SciPy DOP853) from the segment's first state point, under the
collocation interpolant of the control.  It is taken relative to the size
of each state, |x_colloc - x_ode| / (1 + |x|), at the segment's state points
and midway between them.  Where it exceeds the tolerance the degree is
raised by P = ceil(log(e/tol) / log(N)) (a smooth solution converges like
N^-P); past the maximum degree the segment is split into pieces of the
minimum degree.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from problems import CruiseModel
from .lgr import interpolation_matrix, lgr_nodes, state_points
from .mesh import OrbitGrid, PhaseMesh


@dataclass
class RefinementSettings:
    tolerance: float = 1e-9
    min_degree: int = 3
    max_degree: int = 12
    max_passes: int = 8


def segment_errors(model: CruiseModel, grid: OrbitGrid, durations, X, U, thrust_nodes,
                   rtol: float = 1e-13) -> list:
    """Estimated relative state error of every segment, in grid order.

    Returns
    -------
    list of float, one per segment.
    """
    durations = np.asarray(durations, float)
    starts = np.concatenate([[0.0], np.cumsum(durations)])
    f = model.dynamics
    errors = []
    for p, k0, N, frac, start in grid.segments():
        a = starts[p] + start * durations[p]
        length = frac * durations[p]
        tau_c, _ = lgr_nodes(N)
        u_nodes = U[:, k0:k0 + N]
        T = float(thrust_nodes[k0])
        idx = [(k0 + j) % grid.n for j in range(N + 1)]
        x_pts = X[:, idx]
        sp = state_points(N)
        # Check at the state points and midway between them.
        tau_check = np.sort(np.concatenate([sp[1:], 0.5 * (sp[1:] + sp[:-1])]))

        def rhs(r, x):
            tau = 2.0 * r / length - 1.0
            u = u_nodes @ interpolation_matrix(tau_c, [tau]).T
            return np.asarray(f(x, u, T)).ravel()

        sol = solve_ivp(rhs, (0.0, length), x_pts[:, 0], method="DOP853", rtol=rtol, atol=rtol,
                        t_eval=(tau_check + 1.0) * 0.5 * length)
        x_poly = x_pts @ interpolation_matrix(sp, tau_check).T
        scale = 1.0 + np.max(np.abs(x_pts), axis=1, keepdims=True)
        errors.append(float(np.max(np.abs(x_poly - sol.y) / scale)))
    return errors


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
            P = int(np.ceil(np.log(e / settings.tolerance) / np.log(max(N, 2))))
            N_new = int(N) + max(P, 1)
            if N_new <= settings.max_degree:
                fr.append(frac)
                dg.append(N_new)
            else:
                pieces = max(int(np.ceil(N_new / settings.min_degree)), 2)
                fr += [frac / pieces] * pieces
                dg += [settings.min_degree] * pieces
        phases.append(PhaseMesh(np.array(fr), np.array(dg)))
    return tuple(phases), changed
