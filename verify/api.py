"""`verify_solution`: a stored direct solution in, a Verification out.

The choices a user should not have to make live here, not in the command:
the period mode (fixed when the run that wrote the solution held the
period), the fall-back from one pass per arc to multiple shooting for
strongly unstable orbits, and, when a constraint is active at the solution,
the direct verification that replaces the indirect one (the paper's
conditions assume unconstrained smooth controls).
"""
from __future__ import annotations

import dataclasses
import os
import time

import numpy as np

from transcription.analysis import diagnostics, expected_H, problem_of
from core.records import VerificationReport
from core.solution import OrbitSolution, load_solution
from .compare import direct_vs_indirect
from .hamiltonian import HamiltonianSystem
from transcription.second_variation import solution_second_variation
from .shooting import ShootingResult, shoot, shoot_multiple
from .sufficiency import Verification, indirect_applicability, verify_orbit
from .verdict import verdict_of

PERIOD_MODES = ("auto", "free", "fixed")
DEFAULT_NODES = 8          # multiple-shooting nodes per arc when single shooting fails


def direct_nodes(sol: OrbitSolution, K: int, problem) -> np.ndarray:
    """y at K equally spaced nodes of every arc of a stored solution, shape (P*K, n_y)."""
    from core.solution import orbit_end
    from core.mesh import interpolate_collocated
    starts = np.concatenate([[0.0], np.cumsum(sol.durations)])
    r = np.concatenate([starts[k] + sol.durations[k] * np.arange(K) / K
                        for k in range(len(sol.durations))])
    X = sol.grid.interpolate(sol.X, sol.durations, r, end=orbit_end(problem, sol))
    lam = interpolate_collocated(sol.grid, sol.lam, sol.durations, r)
    return _augment(problem, sol, X, lam, r).T


def _augment(problem, sol, X, lam, r):
    """Stack (x, p, lam, lam_p) rows; lam_p from its boundary value and lam_p' = -H_p."""
    if not problem.n_p:
        return np.vstack([X, lam])
    p = np.array([sol.design[n] for n in problem.design_names])
    P = np.repeat(p[:, None], np.size(r), axis=1)
    lam_p = _design_costates(problem, sol, r)
    return np.vstack([X, P, lam, lam_p])


def _design_costates(problem, sol, r) -> np.ndarray:
    """lam_p(s) = -s_p mayer_p - integral_0^s H_p: from the direct solution's quadrature."""
    import casadi as ca
    from transcription.analysis import node_arguments
    grid = sol.grid
    H_p = ca.Function("H_p", [problem.x, problem.u, problem.lam, problem.p, problem.T],
                      [ca.jacobian(problem.H, problem.p).T])
    X, U, P, T = node_arguments(problem, sol)
    vals = np.asarray(H_p.map(grid.n)(X, U, sol.lam, P, T)).reshape(problem.n_p, grid.n)
    s_nodes = grid.ranges(sol.durations)
    w = grid.weights * grid.dtau_scale(sol.durations)
    mayer_p = ca.Function("m_p", [problem.p, problem.period_symbol],
                          [ca.jacobian(problem.mayer, problem.p).T])
    start = -sol.period * np.asarray(mayer_p(P[:, 0], sol.period)).ravel()
    out = np.empty((problem.n_p, np.size(r)))
    for k, s in enumerate(np.atleast_1d(r)):
        out[:, k] = start - (vals[:, s_nodes < s] @ w[s_nodes < s])
    return out


def system_for(problem, sol: OrbitSolution) -> HamiltonianSystem:
    """The Hamiltonian system of a stored solution's problem; an implicit control starts its
    Newton solves from the solution's own controls (the branch the direct solve found)."""
    samples = None
    if problem.n_u:
        r = sol.grid.ranges(sol.durations)
        samples = (_augment(problem, sol, sol.X, sol.lam, r), sol.U)
    hs = HamiltonianSystem(problem, control_guess=np.mean(sol.U, axis=1) if problem.n_u else None,
                           control_samples=samples)
    hs.J_scale = float(sol.record.scaling.get("objective", 0.0))
    return hs


def is_fixed_period(sol: OrbitSolution, period: str) -> bool:
    if period not in PERIOD_MODES:
        raise ValueError(f"period must be one of {PERIOD_MODES}, got {period!r}")
    return period == "fixed" or (period == "auto" and sol.record.period_fixed)


def close_orbit(hs: HamiltonianSystem, sol: OrbitSolution, fixed: bool, nodes: int = 0,
                progress=None) -> ShootingResult:
    """Shoot from the direct solution: per arc first, then with nodes inside the arcs."""
    pr = hs.problem
    y0 = _augment(pr, sol, sol.X[:, :1], sol.lam[:, :1], np.array([0.0]))[:, 0]
    period_target = sol.period if fixed else None
    shot = None
    if nodes < 2:
        shot = shoot(hs, y0, sol.durations, sol.level_values, sol.levels, period_target=period_target,
                     progress=progress)
        if shot.success:
            return shot
    K = nodes if nodes >= 2 else DEFAULT_NODES
    first = shot
    if progress is not None:
        progress(f"multiple shooting with {K} nodes per arc")
    shot = shoot_multiple(hs, direct_nodes(sol, K, pr), sol.durations, sol.level_values, sol.levels,
                          K=K, period_target=period_target, progress=progress)
    if not shot.success and first is not None:
        shot.message = f"single shooting: {first.message}; {shot.message}"
    return shot


def _interrupted(shot: ShootingResult) -> Verification:
    """What is known when Ctrl-C stops the tests: the closed orbit, no verdict."""
    from core import interrupt
    o = shot.orbit
    report = {"converged": True, "interrupted": True, "message": shot.message,
              "shooting_history": shot.history, "shooting_iterations": shot.iterations,
              "J": o.J, "H": o.H, "period": o.period, "arcs": list(o.levels),
              "arc_lengths": [float(v) for v in o.durations], "y0": [float(v) for v in o.y0],
              "verdict": "inconclusive",
              "reason": f"{interrupt.name()} after the orbit was closed: the sufficiency tests "
                        "did not run"}
    return Verification(True, shot.message, o, VerificationReport.from_dict(report))


def linear_controls(problem) -> list:
    """The smooth controls that enter H linearly (d2H/du2 is structurally zero)."""
    import casadi as ca
    out = []
    for i, name in enumerate(problem.control_names):
        ui = problem.u[i]
        if ca.jacobian(ca.jacobian(problem.H, ui), ui).is_zero():
            out.append(name)
    return out


def _declined(reason: str) -> Verification:
    report = {"converged": False, "message": reason, "declined": True,
              "verdict": "inconclusive", "reason": reason}
    return Verification(False, reason, None, VerificationReport.from_dict(report))


def _not_converged(shot: ShootingResult) -> Verification:
    report = {"converged": False, "message": shot.message, "shooting_history": shot.history,
              "residual_norm": shot.residual_norm, "shooting_iterations": shot.iterations,
              "verdict": "inconclusive", "reason": f"shooting did not converge: {shot.message}"}
    return Verification(False, shot.message, shot.orbit, VerificationReport.from_dict(report))


def active_intervals(problem, sol: OrbitSolution, name: str, side: str, tol: float = 1e-7) -> dict:
    """Where a path constraint or state bound sits at its limit: the fraction of the
    period and the intervals [s0, s1] of grid points there."""
    from transcription.analysis import node_arguments
    bounds = sol.record.bounds
    lo, hi = bounds.get(name, problem.path_bounds.get(name, problem.default_bounds.get(name, (None, None))))
    limit = lo if side == "lower" else hi
    X, U, P, T = node_arguments(problem, sol)
    if name in problem.path_names:
        G = np.asarray(problem.path_function.map(sol.grid.n)(X, U, P, T)).reshape(-1, sol.grid.n)
        values = G[problem.path_names.index(name)]
    elif name in problem.state_names:
        values = X[problem.state_names.index(name)]
    elif name in problem.control_names:
        values = U[problem.control_names.index(name)]
    else:
        return {"name": f"{name} {side}"}
    span = hi - lo if lo is not None and hi is not None and np.isfinite(hi - lo) else 1.0
    at = np.abs(values - limit) <= tol * max(1.0, span)     # the NLP's own activity test
    s = sol.grid.ranges(sol.durations)
    w = sol.grid.weights * sol.grid.dtau_scale(sol.durations)
    runs, start = [], None
    for k in range(s.size):
        if at[k] and start is None:
            start = k
        if start is not None and (k == s.size - 1 or not at[k + 1]):
            runs.append([float(s[start]), float(s[k])])
            start = None
    return {"name": f"{name} {side}", "fraction_of_period": float(w[at].sum() / sol.period),
            "intervals": runs}


def verify_direct(problem, sol: OrbitSolution, active: list, progress=None) -> Verification:
    """The verification of a solution with active constraints: the indirect conditions do
    not apply; the necessary conditions and the reduced Hessian on the active-constraint
    null space, on the stored mesh and a refined one, are what is left."""
    bounds = dict(sol.record.bounds)
    d = diagnostics(problem, sol)
    where = [active_intervals(problem, sol, *a.rsplit(" ", 1)) for a in active]
    sv = solution_second_variation(problem, sol, bounds, sol.record.solver or None, progress=progress)
    resolved = all(r["status"] == "optimal" for r in sv["resolves"])
    # The first-order conditions are the re-solves' KKT conditions (Ipopt's, to its tolerance);
    # H from the multiplier costates is accurate only to the mesh near constraint junctions,
    # so its constancy is reported, not used as a test.
    necessary = []
    if not d.switching_sign_ok:
        necessary.append("the switching function changes sign inside an arc (Pontryagin)")
    if sv["negative"]:
        necessary.append("the direct second variation on the active-constraint null space has a "
                         f"descent direction (scaled eigenvalue {sv['lowest_scaled_eigenvalue'][-1]:.3e}, "
                         "converged on two meshes)")
    why = [f"{a['name']} is active ({100 * a['fraction_of_period']:.1f} % of the period)"
           if "fraction_of_period" in a else f"{a['name']} is active (on its bound)"
           for a in where] + ["the paper's conditions assume smooth unconstrained controls and "
                              "bang-bang switches"]
    failed = ", ".join(f"{r['status']} on {r['n_points']} points" for r in sv["resolves"]
                       if r["status"] != "optimal")
    verdict, reason = verdict_of(resolved, failed, necessary, [], why, sv["positive"],
                                 closed_by="the direct re-solve")
    kkt = max((m["kkt_residual"] for m in sv["meshes"] if np.isfinite(m["kkt_residual"])),
              default=float("nan"))     # a mesh whose re-solve failed has none
    report = {"converged": resolved, "message": "direct verification (active constraints)",
              "kkt_residual": kkt, "first_order": {"pass": bool(resolved), "kkt_residual": kkt,
                                                   "resolves": sv["resolves"]},
              "basis": "direct", "indirect_conditions_apply": False, "not_applicable": why,
              "active_constraints": where, "J": sol.J, "period": sol.period, "design": dict(sol.design),
              "H_minus_J": d.H_minus_J, "H_expected": expected_H(problem, sol),
              "H_variation": d.H_variation, "switching_law_holds": d.switching_sign_ok,
              "direct_second_variation": sv, "verdict": verdict, "reason": reason}
    return Verification(resolved, report["message"], None, VerificationReport.from_dict(report))


def verify_solution(solution, *, nodes: int = 0, period: str = "auto",
                    direct_check: bool = True, progress=None, problem=None,
                    solution_path: str | None = None) -> Verification:
    """Close a stored orbit by shooting and run the sufficiency tests on it.

    Parameters
    ----------
    solution : OrbitSolution or path of a solution.npz
    nodes : int
        Multiple shooting with this many nodes per arc from the start (0: per arc,
        falling back to 8 nodes per arc when that fails).
    period : {"auto", "free", "fixed"}
        Verify as a free-period orbit (H = H_free) or at the stored period; auto is fixed
        when the run that wrote the solution held the period.
    direct_check : bool
        Also run the direct second-variation test.
    progress : callable(str), optional
        Hears what the verification is doing (each shooting iteration, each stage).
    problem : PeriodicProblem, optional
        The solution's problem, already rebuilt (transcription.analysis.problem_of, with the
        user's --problem or --trust-source); by default it is rebuilt here.
    solution_path : str, optional
        The file an already loaded solution came from (the report names it).

    Ctrl-C or SIGTERM (core.interrupt) after the orbit is closed returns the
    shooting result without the tests, with report["interrupted"] set.

    Raises SolutionFileError or ProblemIdentityError for a file that cannot be read or
    whose problem cannot be rebuilt exactly.
    """
    t0 = time.perf_counter()
    path = os.fspath(solution) if isinstance(solution, (str, os.PathLike)) else None
    sol = load_solution(path) if path is not None else solution
    path = path if path is not None else solution_path
    fixed = is_fixed_period(sol, period)
    problem = problem if problem is not None else problem_of(sol, path or "solution")
    if getattr(problem, "forced", False):
        if period == "free":
            raise ValueError("period='free': a forced problem's period is its forcing's")
        fixed = True
    active = list(sol.record.active_bounds)
    linear = linear_controls(problem)
    extra = {}
    if active:
        ver = verify_direct(problem, sol, active, progress=progress)
    elif linear:
        ver = _declined(f"the control{'s' if len(linear) > 1 else ''} {', '.join(linear)} "
                        "enter{} H linearly (H_uu = 0) and no bound is active: an interior arc of such "
                        "a control is singular, and verify does not treat singular arcs (the "
                        "generalized Legendre-Clebsch condition is not implemented; a bang-bang "
                        "control is declared `switched`)".format("" if len(linear) > 1 else "s"))
    else:
        hs = system_for(problem, sol)
        say = progress or (lambda text: None)
        say("closing the orbit by shooting from the direct solution")
        shot = close_orbit(hs, sol, fixed, nodes, progress=progress)
        if not shot.success:
            return _not_converged(shot)
        try:
            ver = verify_orbit(hs, shot, free_period=not fixed, direct_check=direct_check,
                               not_applicable=indirect_applicability(hs), progress=progress)
            extra = _compare(hs, sol, shot, ver)
        except KeyboardInterrupt:
            ver = _interrupted(shot)
    return dataclasses.replace(ver, report=_final_report(ver, sol, linear, active, fixed, extra,
                                                         time.perf_counter() - t0, path))


def _final_report(ver, sol, linear, active, fixed, extra: dict, seconds, path):
    """The route's report with what verify_solution adds: the caveats of the stored
    solution, the period mode, the time and the file."""
    suffix, warnings = "", list(extra.get("warnings", []))
    if linear and active:
        suffix += (f"; {', '.join(linear)} enter{'s' if len(linear) == 1 else ''} H linearly, so "
                   "an arc where no bound holds it is singular, which none of the tests "
                   "here covers")
    if sol.status != "optimal":
        warnings.append(
            f"the stored solution's status is {sol.status} (see its summary.json qualifications): "
            "the verdict is about the orbit verified, not a proof that the run met its tolerances")
    if fixed:
        suffix += " (as a fixed-period orbit: H = J is not required)"
    return ver.report.extended(reason_suffix=suffix, warnings=warnings,
                               details={k: v for k, v in extra.items() if k != "warnings"},
                               period_mode="fixed" if fixed else "free", seconds=seconds,
                               solution=os.path.abspath(path) if path is not None else None)


def _compare(hs, sol, shot, ver) -> dict:
    """The direct solution against the verified orbit, and the warnings that follow."""
    rep = ver.report
    d = direct_vs_indirect(hs, sol, shot.orbit, rep["J"], dense=ver.dense)
    warnings = []
    if d["J"] > 1e-6:
        # The stored J is not the J of the stored orbit (an edited or damaged file).
        warnings.append(
            f"the solution's stored J = {sol.J:.12g} is not its orbit's J = {rep['J']:.12g} "
            f"(relative difference {d['J']:.2e})")
    if d["states"] > 1e-3 or d["costates"] > 1e-1:
        # Shooting may converge to another extremal than the one stored; say so.
        warnings.append(
            f"the verified orbit is not the stored one (relative differences: states "
            f"{d['states']:.2e}, costates {d['costates']:.2e}); the verdict is about the verified orbit")
    return {"direct_vs_indirect": d, "warnings": warnings}
