"""From a RunConfig to a solved orbit: guess, NLP solve(s), refinement and the summary."""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from problems import identity
from .analysis import diagnostics, expected_H, solution_view
from .config import RunConfig
from .guess import build_guess, guess_from_solution, initial_guess, merged_bounds
from .solution import orbit_end
from .mesh import OrbitGrid, PhaseMesh
from .nlp import Guess, NLPResult, PeriodicCollocationNLP
from .refine import refine, segment_errors
from .solution import OrbitSolution
from .structure import rotated_guess, structure_from_solution


@dataclass
class RunResult:
    """What `optimize` produced: the orbit, the NLP outcome and the summary."""

    solution: OrbitSolution
    nlp: NLPResult
    summary: dict

    @property
    def success(self) -> bool:
        return self.summary["status"] == "optimal"

    def to_dict(self) -> dict:
        """The summary (plain numbers, lists and strings: what summary.json holds)."""
        return self.summary


def grid_of(cfg: RunConfig) -> OrbitGrid:
    return OrbitGrid(tuple(PhaseMesh.uniform(ph.segments, ph.degree) for ph in cfg.phases))


def level_values(problem, levels) -> np.ndarray:
    return np.array([problem.level_value(level) for level in levels], dtype=float)


def phase_anchor(problem, grid: OrbitGrid, guess: Guess):
    """(state, value) that fixes the phase of a single-arc orbit, or None.

    An autonomous single-arc orbit with no fixed start can slide along itself; the
    state that moves fastest at s = 0 (relative to its excursion) is held at its
    guessed value there.
    """
    if grid.n_phases > 1 or any(b.fixes_start for b in problem.boundary.values()):
        return None
    s = grid.ranges(guess.durations)
    rate = np.abs(guess.X[:, 1] - guess.X[:, 0]) / (s[1] - s[0])
    excursion = np.ptp(guess.X, axis=1) + 1e-300
    k = int(np.argmax(rate / excursion))
    return (k, float(guess.X[k, 0]))


def _solve_free_period(problem, grid, values, cfg: RunConfig, guess: Guess, stages: list,
                       free_switched: bool = False, anchor=None) -> tuple:
    """The period homotopy (if asked for) and the free-period solve."""
    solver_opts = dict(cfg.solver)
    build = 0.0
    if cfg.guess.fix_period_first and guess.lam_g is None:
        # Period homotopy: a free-period NLP started far from an orbit tends to
        # collapse the period (chattering towards steady cruise); with the period
        # held at the guess's value it first finds an orbit of that period.
        period = float(np.sum(guess.durations))
        fixed = PeriodicCollocationNLP(problem, grid, values, dict(cfg.bounds, period=(period, period)),
                                       solver_opts, free_switched=free_switched, anchor=anchor)
        build += fixed.build_seconds
        first = fixed.solve(guess)
        stages.append(("fixed period", first))
        if first.success:
            U = first.U
            if free_switched:
                lo, hi = (problem.levels[k] for k in problem.extreme_levels)
                U = np.vstack([first.U, (first.T_nodes[None, :] - lo) / (hi - lo)])
            guess = Guess(first.durations, first.X, U, X_end=first.X_end, p=first.p,
                          lam_g=first.lam_g[:fixed.n_defects], lam_x=first.lam_x)
    nlp = PeriodicCollocationNLP(problem, grid, values, cfg.bounds, solver_opts,
                                 warm_start=guess.lam_g is not None, free_switched=free_switched,
                                 anchor=anchor)
    build += nlp.build_seconds
    result = nlp.solve(guess)
    stages.append(("free period" + (", free switched" if free_switched else ""), result))
    return result, build


def detect(cfg: RunConfig, stages: list):
    """Structure detection: the single-phase free-switched NLP and its arcs."""
    problem, sc = cfg.problem, cfg.structure
    grid = OrbitGrid((PhaseMesh.uniform(sc.segments, sc.degree),))
    high = problem.extreme_levels[1]
    guess, fraction = build_guess(cfg, grid, [high], merged_bounds(cfg), detection=True)
    guess.U = np.vstack([guess.U, np.full((1, grid.n), fraction)])
    anchor = phase_anchor(problem, grid, guess)
    result, build = _solve_free_period(problem, grid, [np.nan], cfg, guess, stages,
                                       free_switched=True, anchor=anchor)
    structure = structure_from_solution(problem, grid, result, sc.min_arc_fraction)
    return grid, result, structure, build


def solve(cfg: RunConfig, log=print) -> RunResult:
    """Build and solve the NLP of a config; return the solution and its summary."""
    t_start = time.perf_counter()
    problem = cfg.problem
    stages, build, structure, history = [], 0.0, None, []
    if cfg.auto_structure:
        det_grid, det, structure, b = detect(cfg, stages)
        build += b
        if not det.success:
            # No structure to build on: report the detection failure itself.
            high = problem.extreme_levels[1]
            return _package(cfg, det_grid, [high], [np.nan], det, stages, build, "problem guess",
                            t_start, structure, history)
        levels = structure.levels
        grid = OrbitGrid(tuple(PhaseMesh.uniform(cfg.mesh_segments, cfg.mesh_degree) for _ in levels))
        guess = rotated_guess(problem, det_grid, det, structure, grid)
        guess_kind = "structure detection"
    else:
        levels = cfg.levels
        grid = grid_of(cfg)
        guess, guess_kind, _ = initial_guess(cfg, grid, levels)
    values = level_values(problem, levels)
    anchor = phase_anchor(problem, grid, guess)
    result, b = _solve_free_period(problem, grid, values, cfg, guess, stages, anchor=anchor)
    build += b
    if cfg.refinement is not None and result.success:
        result, grid, history, b = _refine(cfg, grid, values, levels, result, stages, anchor)
        build += b
    return _package(cfg, grid, levels, values, result, stages, build, guess_kind, t_start,
                    structure, history)


def solution_of(cfg: RunConfig, grid: OrbitGrid, levels, values, result: NLPResult,
                stats=None) -> OrbitSolution:
    problem = cfg.problem
    return OrbitSolution(
        problem=identity(problem), levels=list(levels), level_values=np.asarray(values, float),
        durations=result.durations, meshes=list(grid.phases), X=result.X, U=result.U,
        lam=result.lam, J=result.J, X_end=result.X_end,
        design={n: float(v) for n, v in zip(problem.design_names, result.p)},
        status=result.status, stats=stats or {}, config_text=cfg.text)


def _stats(cfg, result, stages, build, guess_kind) -> dict:
    return {
        "iterations": int(sum(s.iterations for _, s in stages)),
        "solve_seconds": float(sum(s.solve_seconds for _, s in stages)),
        "build_seconds": float(build),
        "stages": [{"stage": name, "status": s.status, "iterations": s.iterations,
                    "solve_seconds": s.solve_seconds, "J": s.J} for name, s in stages],
        "ipopt_status": result.message,
        "guess": guess_kind,
        "period_fixed": bool("period" in cfg.bounds
                             and cfg.bounds["period"][0] == cfg.bounds["period"][1]),
    }


def _package(cfg, grid, levels, values, result, stages, build, guess_kind, t_start,
             structure, history) -> RunResult:
    """The stored solution and the summary of a finished (or failed) run."""
    if not cfg.problem.switched:
        levels, values = [""] * grid.n_phases, np.zeros(grid.n_phases)
    sol = solution_of(cfg, grid, levels, values, result,
                      _stats(cfg, result, stages, build, guess_kind))
    summary = make_summary(cfg, sol, result)
    if summary["degenerate_period"] and summary["status"] in ("optimal", "acceptable"):
        summary["status"] = "degenerate"
    # What verify needs to judge the solution as it was computed.
    sol.stats.update(active_bounds=list(summary["active_bounds"]),
                     bounds={k: list(v) for k, v in cfg.bounds.items()}, solver=dict(cfg.solver))
    _structure_summary(summary, structure, levels, sol, stages)
    if history:
        summary["mesh_history"] = history
    summary["total_seconds"] = time.perf_counter() - t_start
    return RunResult(sol, result, summary)


def _structure_summary(summary, structure, levels, sol, stages) -> None:
    if structure is not None:
        summary["structure"] = structure.as_summary(
            sol.durations if len(levels) == len(structure.levels) else None)
        summary["structure_detection"] = {
            "J": [s.J for name, s in stages if "free switched" in name][-1],
            "period": structure.period,
            "dropped_arcs": structure.dropped_arcs, "rapid_switching": structure.rapid_switching,
            "interior_switched_points": structure.interior_thrust_points,
            "switched_agrees_with_switching_function": structure.thrust_agrees,
        }
        if structure.rapid_switching:
            summary.setdefault("warnings", []).append(
                "rapid switching found: a singular arc is possible (see structure_detection)")
    else:
        summary["structure"] = [{"level": lv, "duration": float(d), "switch_located_by": "config"}
                                for lv, d in zip(levels, sol.durations)]


def _refine(cfg: RunConfig, grid, values, levels, result: NLPResult, stages: list, anchor):
    """hp refinement passes until the state error estimate meets the tolerance."""
    problem, settings = cfg.problem, cfg.refinement
    history, build = [], 0.0
    for k in range(settings.max_passes + 1):
        t0 = time.perf_counter()
        sol = solution_of(cfg, grid, levels, values, result)
        errors = segment_errors(problem, grid, result.durations, result.X, result.U,
                                np.asarray(values)[grid.phase_index], result.p,
                                end=orbit_end(problem, sol))
        history.append({
            "pass": k, "segments": [int(ph.fractions.size) for ph in grid.phases],
            "degrees": [[int(v) for v in ph.degrees] for ph in grid.phases],
            "n_points": int(grid.n), "max_error": float(max(errors)), "J": result.J,
            "solve_seconds": result.solve_seconds, "error_seconds": time.perf_counter() - t0,
        })
        if max(errors) <= settings.tolerance or k == settings.max_passes:
            break
        phases, changed = refine(grid, errors, settings)
        if not changed:
            break
        new_grid = OrbitGrid(phases)
        guess = guess_from_solution(new_grid, sol, problem)
        nlp = PeriodicCollocationNLP(problem, new_grid, values, cfg.bounds, dict(cfg.solver),
                                     warm_start=True, anchor=anchor)
        build += nlp.build_seconds
        new = nlp.solve(guess)
        stages.append((f"refinement pass {k + 1}", new))
        result, grid = new, new_grid
        if not new.success:
            break
    history[-1]["converged"] = bool(history[-1]["max_error"] <= settings.tolerance)
    return result, grid, history, build


# An orbit whose period is below this fraction of the system's shortest natural
# period cannot move its states (they change by ~ period * |f|): it is chattering
# steady cruise.  The flat optimum has period / natural period = 0.84, the
# collapsed T_max = 45000 lb run 5e-4.
MIN_PERIOD_RATIO = 1e-2
# States that change by less than this (relative) over the period are frozen.
MIN_STATE_EXCURSION = 1e-6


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


def _period_bounds(cfg) -> tuple:
    lo, hi = cfg.bounds.get("period", (None, None))
    fixed = lo is not None and lo == hi
    return lo, fixed


def make_summary(cfg: RunConfig, sol: OrbitSolution, result: NLPResult) -> dict:
    """The summary of a run; also stores the along-orbit values of it in sol.along."""
    problem = cfg.problem
    d = diagnostics(problem, sol)
    sol.along = {"H": d.H, "H_T": d.H_T, "H_uu_min": d.H_uu_min}
    period_lo, period_fixed = _period_bounds(cfg)
    lower = cfg.bounds.get("phase_duration", (1e-4, 0))[0]
    at_floor = sol.durations <= lower * (1 + 1e-6)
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
        # A period fixed by the config (lower = upper) binds by design: it is
        # reported as period_fixed, not as an active bound.
        "active_bounds": [b for b in result.active_bounds
                          if not (period_fixed and b.startswith("period"))],
        "period_fixed": bool(period_fixed),
        "degenerate_period": degenerate, "degenerate_reasons": reasons,
        "natural_period": scale["natural_period"], "state_excursion": scale["state_excursion"],
        "vanishing_arcs": [int(k) for k in np.nonzero(at_floor)[0]] if not degenerate else [],
        "iterations": sol.stats["iterations"], "solve_seconds": sol.stats["solve_seconds"],
        "build_seconds": sol.stats["build_seconds"], "stages": sol.stats["stages"],
        "n_points": int(sol.grid.n),
        "mesh": [{"segments": int(ph.fractions.size), "degree": [int(v) for v in ph.degrees]}
                 for ph in sol.grid.phases],
    }
    _add_extras(summary, problem, sol, period_fixed)
    _add_warnings(summary)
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


def _add_warnings(summary) -> None:
    if summary["vanishing_arcs"]:
        summary.setdefault("warnings", []).append(
            f"arcs {summary['vanishing_arcs']} shrank to the minimum phase duration: the orbit has "
            "fewer arcs than configured (try phases: auto, or drop them)")
    if summary["status"] == "optimal" and not summary["period_fixed"] and (
            abs(summary["H_minus_J"]) > 1e-6 or summary["H_variation"] > 1e-6):
        summary.setdefault("warnings", []).append(
            f"H is not constant to 1e-6 (H - J {summary['H_minus_J']:.1e}, variation "
            f"{summary['H_variation']:.1e}): the mesh is too coarse for accurate costates; refine it "
            "(mesh.tolerance) before verifying")
