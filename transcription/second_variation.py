"""An independent test of the second variation: the direct (collocation) reduced Hessian.

The Hessian of the NLP Lagrangian is projected onto the null space of the
Jacobian of the equality constraints and of the active inequalities (bounds
and path constraints at their limits with a nonzero multiplier); its inertia
does not depend on the basis of the null space.  A negative eigenvalue is an
admissible direction (controls, states, arc lengths, period, design) along
which the cost decreases to second order: if it persists, scaled by the
number of points, on two meshes, the orbit is not a local minimum.  Positive
definite on two meshes: the NLP's second-order sufficient conditions hold.

Two sources of the NLP point: an orbit sampled onto an LGR grid with its costates
(sampled_second_variation: the verifier samples its indirect orbit, and the multipliers
follow from the costates, mu = -w lam / s_p), or a stored direct solution re-solved
(warm) on its own mesh and on a refined one (solution_second_variation), for problems
the indirect theory does not cover (active constraints).  The verifier calls these
functions; it does not build NLPs itself.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from core import interrupt
from core.mesh import OrbitGrid, PhaseMesh
from .nlp import PeriodicCollocationNLP


def piecewise(sol) -> bool:
    """The run held its controls constant on each segment (mesh.controls): so do the NLPs
    built again from its solution."""
    return sol.record.mesh_controls == "piecewise_constant"


MESHES = ((5, 7), (10, 7))
ACTIVE_TOL = 1e-8       # a multiplier above this (relative) makes its constraint active


def _active_rows(nlp: PeriodicCollocationNLP, z, lam_g, lam_x):
    """Rows of g and variables whose constraints hold as equalities at z."""
    g_scale = max(1.0, np.max(np.abs(lam_g)) if lam_g.size else 1.0)
    x_scale = max(1.0, np.max(np.abs(lam_x)) if lam_x.size else 1.0)
    eq_g = (nlp.lbg == nlp.ubg) | (np.abs(lam_g) > ACTIVE_TOL * g_scale)
    fixed = (nlp.lbx == nlp.ubx) | (np.abs(lam_x) > ACTIVE_TOL * x_scale)
    return eq_g, fixed


DENSE_LIMIT = 2000      # below this many variables a dense copy is cheaper than scipy.sparse


def _sparse(dm):
    """A CasADi DM as a scipy sparse matrix for a large problem (its dense conversion costs
    seconds at 4000^2), as a dense array for a small one (no scipy.sparse import)."""
    if dm.size1() * dm.size2() <= DENSE_LIMIT**2:
        # From the nonzeros and their triplets: DM.full() goes through a Python list of all
        # n^2 entries (36 ms at 560^2).
        out = np.zeros((dm.size1(), dm.size2()))
        rows, cols = dm.sparsity().get_triplet()
        out[np.asarray(rows, dtype=int), np.asarray(cols, dtype=int)] = np.asarray(dm.nonzeros())
        return _Dense(out)
    import scipy.sparse as sp
    return sp.csc_matrix(dm.sparse())


class _Dense(np.ndarray):
    """A dense array with the one sparse-matrix method the code below uses."""

    def __new__(cls, a):
        return np.asarray(a).view(cls)

    def toarray(self):
        return np.asarray(self)


def null_space(A: np.ndarray) -> np.ndarray:
    """Orthonormal basis of the null space of A (dense, rows ~ constraints).

    Householder QR of A^T is three times cheaper than an SVD; when its R shows a rank
    deficiency (a tiny diagonal entry: a constraint active twice over, such as a bound at
    a node whose state is also pinned), QR with column pivoting decides the rank (the SVD
    took 9 s at 1900 x 1500 where the pivoted QR takes a third of that).
    """
    m, n = A.shape
    if m == 0 or n == 0:
        return np.eye(n)
    # The factorizations are the longest single calls of a verification (a second at 300
    # points): in a thread, so that Ctrl-C or SIGTERM stops them within 0.1 s.
    Q, R = interrupt.call(np.linalg.qr, A.T, mode="complete")
    d = np.abs(np.diag(R))
    if d.size and d.min() > 1e-10 * d.max():
        return Q[:, m:]
    import scipy.linalg as sla       # 0.14 s of imports, paid only for a rank-deficient A
    Q, R, _ = interrupt.call(sla.qr, A.T, mode="full", pivoting=True)
    d = np.abs(np.diag(R))
    rank = int(np.sum(d > 1e-10 * d[0]))
    return Q[:, rank:]


def reduced_hessian(nlp: PeriodicCollocationNLP, z, lam_g, lam_x=None) -> dict:
    """Lowest eigenvalues of the reduced Hessian at (z, lam_g), scaled by the grid size.

    Fixed variables and variables at an active bound are held (their columns are dropped);
    the other active constraints and every equality form the rows of A.
    """
    lam_x = np.zeros(z.size) if lam_x is None else np.asarray(lam_x, float)
    lam_g = np.asarray(lam_g, float)
    lam = ca.MX.sym("lam_g", nlp.g.shape[0])
    L = nlp.f + ca.dot(lam, nlp.g)
    fun = ca.Function("second_order", [nlp.z, lam], [ca.hessian(L, nlp.z)[0], ca.jacobian(nlp.g, nlp.z),
                                                     ca.gradient(nlp.f, nlp.z)])
    interrupt.check()
    H, Jg, gf = fun(z, lam_g)
    interrupt.check()
    H, Jg, gf = _sparse(H), _sparse(Jg), np.asarray(gf).ravel()
    eq_g, fixed = _active_rows(nlp, z, lam_g, lam_x)
    free = ~fixed
    # Stationarity in the variables that are free to move (a held variable's gradient is
    # taken up by its bound multiplier).
    kkt = float(np.max(np.abs((gf + Jg.T @ lam_g + lam_x)[free]), initial=0.0))
    A = Jg[eq_g][:, free].toarray()
    Z = null_space(A)
    interrupt.check()
    HZ = interrupt.call(lambda: Z.T @ (H[free][:, free] @ Z))
    ev = interrupt.call(np.linalg.eigvalsh, HZ) if Z.shape[1] else np.array([np.inf])
    n = nlp.grid.n
    return {"n_points": int(n), "null_space_dimension": int(Z.shape[1]), "kkt_residual": kkt,
            "active_inequalities": int(np.sum(eq_g & (nlp.lbg < nlp.ubg)) + np.sum(fixed & (nlp.lbx < nlp.ubx))),
            "lowest_scaled": [float(v * n) for v in ev[:3]],
            "negative_count": int(np.sum(ev < -1e-9 * np.max(np.abs(ev))))}


def sampled_second_variation(problem, sol, fixed_period: bool, period_multiplier: float,
                             anchor=None) -> dict:
    """The reduced Hessian at a sampled orbit (states, controls and costates on the grid of
    `sol`), with the defect multipliers from its costates.  With fixed_period the NLP also
    holds sum(durations) = s_p, whose multiplier is `period_multiplier`; `anchor` holds the
    phase of a single-arc orbit with no fixed start (its sliding costs nothing)."""
    grid = sol.grid
    bounds = {"period": (sol.period, sol.period)} if fixed_period else {}
    nlp = PeriodicCollocationNLP(problem, grid, sol.level_values, bounds, build_solver=False,
                                 anchor=anchor, piecewise_constant=piecewise(sol))
    p = [sol.design[n] for n in problem.design_names]
    z = nlp.pack(sol.durations, sol.X, sol.U, sol.X_end, p)
    mu = np.concatenate([(-sol.lam * grid.weights[None, :] / sol.period).ravel(order="F"),
                         np.zeros(nlp.lbg.size - nlp.n_defects)])
    if fixed_period:
        mu[-1] = period_multiplier
    return reduced_hessian(nlp, z, mu)


def two_mesh_summary(results: list) -> dict:
    lows = [r["lowest_scaled"][0] for r in results]
    agree = abs(lows[0] - lows[1]) <= 0.2 * max(abs(lows[0]), abs(lows[1]))
    return {"negative": bool(all(v < 0 for v in lows) and agree),
            "positive": bool(all(v > 0 for v in lows)),
            "lowest_scaled_eigenvalue": lows, "meshes": results, "converged": bool(agree)}


def refined_grid(grid: OrbitGrid) -> OrbitGrid:
    """Every segment's degree raised by two (p-refinement: a third more points at degree 6,
    where splitting every segment doubles them and the dense reduced Hessian's cost grows
    eightfold)."""
    return OrbitGrid(tuple(PhaseMesh(ph.fractions, ph.degrees + 2) for ph in grid.phases))


def solution_second_variation(problem, sol, bounds: dict, solver: dict | None = None,
                              progress=None) -> dict:
    """The reduced-Hessian test of a stored direct solution: re-solved on its own mesh and on
    a finer one, the active constraints taken from each solve.  A single-arc orbit with no
    fixed start has its phase held, as in the run (its sliding is not a zero of curvature).
    A mesh whose re-solve does not come back to the stored orbit gives no curvature (the
    test is then neither positive nor negative)."""
    say = progress or (lambda text: None)
    results, resolves = [], []
    for grid in (sol.grid, refined_grid(sol.grid)):
        say(f"re-solving the solution on {grid.n} points")
        nlp, res, status, starts = _resolve(problem, sol, grid, bounds, solver)
        resolves.append({"n_points": int(grid.n), "status": status, "J": res.J,
                         "active_bounds": res.active_bounds, "starts": starts})
        if status == "optimal":
            say(f"the reduced Hessian on {grid.n} points")
            r = reduced_hessian(nlp, res.z, res.lam_g, res.lam_x)
        else:
            r = {"n_points": int(grid.n), "kkt_residual": float("nan"), "lowest_scaled": [float("nan")],
                 "negative_count": 0, "null_space_dimension": 0, "active_inequalities": 0}
        r["status"] = status
        results.append(r)
    out = two_mesh_summary(results)
    out["resolves"] = resolves
    return out


def _resolve(problem, sol, grid, bounds, solver) -> tuple:
    """(nlp, result, status, starts) of the stored solution solved again on `grid`: from a cold
    barrier first (the multipliers found afresh), and where that ends elsewhere or fails, from
    the stored point with a small barrier (a cold barrier can push an orbit that rides a bound
    off it and on to another optimum: the flat cruise at T_max = 58000 lb, K = 0.6 went to
    steady cruise)."""
    from .guess import guess_from_solution
    from .nlp import HOMOTOPY_MU
    from .run import phase_anchor
    guess = guess_from_solution(grid, sol, problem)
    tried = []
    for warm, start in ((False, "cold"), (HOMOTOPY_MU, "warm")):
        nlp = PeriodicCollocationNLP(problem, grid, sol.level_values, bounds,
                                     dict(solver or {}, print_level=0), warm_start=warm,
                                     anchor=phase_anchor(problem, grid, guess),
                                     piecewise_constant=piecewise(sol))
        res = nlp.solve(guess)
        status = _resolve_status(res, sol)
        tried.append(f"{start}: {status} (J = {res.J:.12g})")
        if status == "optimal":
            break
    return nlp, res, status, "; ".join(tried)


def _resolve_status(res, sol) -> str:
    """The re-solve's status, "another_orbit" where it converged away from the stored one."""
    return "another_orbit" if res.status == "optimal" and not _same_orbit(res, sol) else res.status


def _same_orbit(res, sol) -> bool:
    """The re-solve's J is the stored orbit's: to 1e-4 relative, or a hundred times the mesh
    error the run estimated (a refined mesh moves J by about that much; another local optimum,
    such as the steady cruise a failed re-solve found, differs by percents)."""
    tol = max(1e-4, 100.0 * float(sol.record.mesh_error or 0.0))
    return abs(res.J - sol.J) <= tol * abs(sol.J) + 1e-12
