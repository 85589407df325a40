"""The summary of a run and its status: what was achieved, in words a user can act on.

A run's status says what was achieved, never more:

  optimal          Ipopt converged to its tolerance, the estimated mesh error is below
                   mesh.tolerance, and neither the period nor a design parameter sits on
                   a bound of its box;
  acceptable       Ipopt stopped at its acceptable level (acceptable_tol);
  mesh_too_coarse  the estimated mesh error is above mesh.tolerance (refinement off, or
                   out of passes);
  at_bound         the period or a design parameter sits on a bound (the optimum of the
                   problem without that box may lie beyond it), or an arc has shrunk to the
                   minimum phase duration (the orbit has fewer arcs than configured);
  degenerate       the period collapsed: no orbit;
  any other word   Ipopt failed (max_iterations, infeasible, ...).

The first three qualified results are stored like an optimal one (and verified), with
every reason in `qualifications`; the command exits 3 for them (cli.py).
"""
from __future__ import annotations

import numpy as np

from core.solution import OrbitSolution, orbit_end
from .analysis import diagnostics, expected_H, solution_view


# An orbit whose period is below this fraction of the system's shortest natural
# period cannot move its states (they change by ~ period * |f|): the limit of ever
# faster switching, not an orbit.  The flat cruise optimum has period / natural
# period = 0.84, the collapsed T_max = 45000 lb run 5e-4.
MIN_PERIOD_RATIO = 1e-2
# States that change by less than this (relative) over the period are frozen.
MIN_STATE_EXCURSION = 1e-6


def reported_active_bounds(active: list, period_fixed: bool) -> list:
    """The active bounds a run reports: a period fixed by the config (lower = upper) binds by
    design and is reported as period_fixed, not as an active bound."""
    return [b for b in active if not (period_fixed and b.startswith("period"))]


def orbit_scale(problem, sol: OrbitSolution) -> dict:
    """The natural period 2 pi / rho(df/dx) of the dynamics linearized at the orbit's mean
    state, control and level, and each state's excursion ptp(x) / max(|x|, 1)."""
    import casadi as ca
    grid = sol.grid
    w = grid.weights * grid.dtau_scale(sol.durations)
    w = w / w.sum()
    A = ca.Function("f_x", [problem.x, problem.u, problem.p, problem.T],
                    [ca.jacobian(problem.f, problem.x)])
    T_mean = float(np.asarray(sol.level_values)[grid.phase_index] @ w)
    p = np.array([sol.design[n] for n in problem.design_names])
    jac = np.array(A(sol.X @ w, sol.U @ w, p, T_mean))
    rho = float(np.max(np.abs(np.linalg.eigvals(jac)))) if np.all(np.isfinite(jac)) else 0.0
    X = np.hstack([sol.X, orbit_end(problem, sol)[:, None]])
    excursion = np.ptp(X, axis=1) / np.maximum(np.max(np.abs(X), axis=1), 1.0)
    return {"natural_period": 2 * np.pi / rho if rho > 0 else float("inf"),
            "state_excursion": [float(v) for v in excursion]}


def degenerate_reasons(sol: OrbitSolution, at_floor, scale: dict, period_lo) -> list:
    """Why the solution is not an orbit (empty when it is one)."""
    reasons = []
    if np.all(at_floor):
        reasons.append("every arc is at the minimum phase duration")
    if period_lo is not None and sol.period <= period_lo * (1 + 1e-6):
        reasons.append(f"the period is at its lower bound {period_lo:g}")
    ratio = sol.period / scale["natural_period"]
    if ratio < MIN_PERIOD_RATIO:
        reasons.append(f"the period {sol.period:.3g} is {ratio:.1e} of the natural period "
                       f"{scale['natural_period']:.3g} of the dynamics (below {MIN_PERIOD_RATIO:g})")
    if max(scale["state_excursion"]) < MIN_STATE_EXCURSION:
        reasons.append(f"no state moves by more than {MIN_STATE_EXCURSION:g} (relative) over the period")
    return reasons


def period_bounds(cfg) -> tuple:
    """(lower bound of the period or None, whether the config fixes the period)."""
    lo, hi = cfg.bounds.get("period", (None, None))
    return lo, lo is not None and lo == hi


def arcs_at_floor(cfg, sol) -> np.ndarray:
    """Arcs whose duration sits at the minimum (to 1e-6 of the period: Ipopt ends a barrier
    distance from a bound, which is relative to the variable's scale, not to the bound)."""
    lower = cfg.bounds.get("phase_duration", (1e-4, 0))[0]
    return sol.durations <= lower + 1e-6 * max(lower, sol.period)


def make_summary(cfg, sol: OrbitSolution, result) -> dict:
    """The summary of a run; also stores the along-orbit values of it in sol.along."""
    problem = cfg.problem
    d = diagnostics(problem, sol)
    sol.along = {"H": d.H, "H_T": d.H_T, "H_uu_min": d.H_uu_min}
    period_lo, period_fixed = period_bounds(cfg)
    at_floor = arcs_at_floor(cfg, sol)
    scale = orbit_scale(problem, sol)
    reasons = degenerate_reasons(sol, at_floor, scale, None if period_fixed else period_lo)
    degenerate = bool(reasons)
    summary = {
        "status": sol.status, "message": result.message, "problem": problem.name,
        "J": sol.J, "period": sol.period,
        "phase_durations": [float(v) for v in sol.durations],
        "arcs": list(sol.levels) if problem.switched else [],
        "design": dict(sol.design),
        "outputs": {n: [float(v.min()), float(v.max())] for n, v in d.outputs.items()},
        "H_expected": expected_H(problem, sol),
        "H_minus_J": d.H_minus_J, "H_variation": d.H_variation,
        "legendre_clebsch_min": float(d.H_uu_min.min()),
        "switching_sign_consistent": d.switching_sign_ok,
        "switching_function_at_switches": d.switching_at_switches,
        "active_bounds": reported_active_bounds(result.active_bounds, period_fixed),
        "period_fixed": bool(period_fixed),
        "degenerate_period": degenerate, "degenerate_reasons": reasons,
        "natural_period": scale["natural_period"], "state_excursion": scale["state_excursion"],
        "vanishing_arcs": [int(k) for k in np.nonzero(at_floor)[0]] if not degenerate else [],
        "iterations": sol.record.iterations, "solve_seconds": sol.record.solve_seconds,
        "build_seconds": sol.record.build_seconds, "stages": list(sol.record.stages),
        "n_points": int(sol.grid.n),
        "mesh": [{"segments": int(ph.fractions.size), "degree": [int(v) for v in ph.degrees]}
                 for ph in sol.grid.phases],
    }
    _add_extras(summary, problem, sol, period_fixed)
    if summary["vanishing_arcs"]:
        hint = ("the structure found has arcs that vanish" if cfg.auto_structure else
                "drop them from phases, or let phases: auto find the arcs")
        summary.setdefault("warnings", []).append(
            f"arcs {summary['vanishing_arcs']} shrank to the minimum phase duration: the orbit has "
            f"fewer arcs than configured ({hint})")
    return summary


def _add_extras(summary, problem, sol, period_fixed) -> None:
    """The problem's own summary values (the cruise: saving, peak-altitude Mach, ...)."""
    if problem.summary_hook is None and problem.family_label is None:
        return
    view = solution_view(problem, sol, samples_per_segment=40, inside=False)
    view.period_fixed = period_fixed
    extras = dict(problem.summary_hook(view)) if problem.summary_hook else {}
    warnings = extras.pop("warnings", [])
    if problem.family_label is not None and problem.family_label[0] not in extras:
        extras[problem.family_label[0]] = float(problem.family_label[1](view))
    summary.update(extras)
    summary["extras"] = sorted(extras)
    if problem.family_label is not None:
        summary["family_label"] = problem.family_label[0]
    if warnings:
        summary.setdefault("warnings", []).extend(warnings)


def qualifications(summary: dict, nlp_status: str, mesh_error: float, tolerance: float,
                   problem) -> list:
    """Why a converged run is not plainly optimal: [{"status", "reason"}], empty if it is."""
    out = []
    if nlp_status == "acceptable":
        out.append({"status": "acceptable", "reason": "Ipopt stopped at its acceptable level "
                    "(solver.acceptable_tol), not at solver.tol"})
    if not mesh_error <= tolerance:
        out.append({"status": "mesh_too_coarse", "reason": f"the estimated mesh error "
                    f"{mesh_error:.1e} is above mesh.tolerance = {tolerance:.1e}"})
    if summary["vanishing_arcs"]:
        out.append({"status": "at_bound", "reason": f"arcs {summary['vanishing_arcs']} sit at the "
                    "minimum phase duration: the orbit has fewer arcs than configured"})
    design = set(problem.design_names)
    for bound in summary["active_bounds"]:
        name, side = bound.rsplit(" ", 1)
        if name == "period" or name in design:
            what = "the period" if name == "period" else f"the design parameter {name}"
            out.append({"status": "at_bound", "reason": f"{what} sits at its {side} bound: the "
                        "optimum without that bound may lie beyond it (widen bounds."
                        f"{name})"})
    return out


def run_status(nlp_status: str, degenerate: bool, quals: list) -> str:
    """The one status word of a run (see the module docstring)."""
    if degenerate:
        return "degenerate"      # whatever Ipopt said; its own word stays in `message`
    if nlp_status not in ("optimal", "acceptable"):
        return nlp_status
    return quals[0]["status"] if quals else "optimal"
