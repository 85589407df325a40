"""From a RunConfig to a solved orbit: guess, NLP solve(s) and the summary."""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from problems import CruiseModel, steady_cruise
from .analysis import diagnostics, steady_reference
from .config import ConfigError, RunConfig
from .mesh import OrbitGrid, PhaseMesh, interpolate_collocated
from .nlp import Guess, NLPResult, PeriodicCollocationNLP
from .refine import refine, segment_errors
from .solution import OrbitSolution, SolutionFileError, load_solution
from .structure import rotated_guess, structure_from_solution


def grid_of(cfg: RunConfig) -> OrbitGrid:
    return OrbitGrid(tuple(PhaseMesh.uniform(ph.segments, ph.degree) for ph in cfg.phases))


def thrust_values(model: CruiseModel, levels) -> np.ndarray:
    return np.array([model.thrust_levels[level] for level in levels], dtype=float)


def steady_guess(model: CruiseModel, grid: OrbitGrid, levels, mach: float, period: float,
                 amplitude: float, thrust_fraction: float, phase: float = 0.0) -> Guess:
    """A guess built around the optimal steady cruise at Mach `mach`.

    The altitude oscillates as h_ss + amplitude*sin(2 pi r/period + phase) at
    constant specific energy (so M follows from energy conservation), gamma
    is the slope of that path and C_L the steady value.  The max-thrust arcs
    share `thrust_fraction` of the period, the min-thrust arcs the rest.
    """
    p = model.params
    ss = steady_cruise(model, mach)
    n_max = sum(1 for lv in levels if lv == "max")
    n_min = len(levels) - n_max
    durations = np.array([
        period * (thrust_fraction / n_max if lv == "max" else (1 - thrust_fraction) / max(n_min, 1))
        for lv in levels])
    if n_max == 0 or n_min == 0:
        durations = np.full(len(levels), period / len(levels))
    r = grid.ranges(durations)
    theta = 2 * np.pi * r / period + phase
    h = ss.h_bar + amplitude * np.sin(theta)
    c = p.a**2 / (2 * p.g * p.F)
    M = np.sqrt(np.maximum(ss.energy_bar - h, 1e-12) / c)
    gamma = np.arctan(amplitude * 2 * np.pi / period * np.cos(theta))
    X = np.vstack([h, M, gamma])
    U = np.full((1, grid.n), ss.C_L)
    return Guess(durations, X, U)


def guess_from_solution(model: CruiseModel, grid: OrbitGrid, levels, stored: OrbitSolution,
                        weights: np.ndarray) -> Guess:
    """Interpolate a stored orbit, with its multipliers, onto a new grid."""
    durations = np.asarray(stored.durations, float)
    old = stored.grid
    r_new = grid.ranges(durations)
    X = old.interpolate(stored.X, durations, r_new)
    # Controls and costates live at collocation points; within a phase they are smooth.
    U = interpolate_collocated(old, stored.U, durations, r_new)
    lam = interpolate_collocated(old, stored.lam, durations, r_new)
    mu = -lam * weights[None, :] / durations.sum()
    return Guess(durations, X, U, lam_g=np.asarray(mu).ravel(order="F"))


@dataclass
class RunResult:
    """What `optimize` produced: the orbit, the NLP outcome and the summary."""

    solution: OrbitSolution
    nlp: NLPResult
    summary: dict


def initial_guess(cfg: RunConfig, model: CruiseModel, grid: OrbitGrid) -> tuple[Guess, str]:
    levels = cfg.thrust_sequence
    if cfg.guess.source:
        try:
            stored = load_solution(cfg.guess.source)
        except SolutionFileError as exc:
            raise ConfigError(cfg.path, "guess.from", "a readable stored solution",
                              str(exc)) from None
        if stored.thrust_levels != levels:
            raise ConfigError(cfg.path, "guess.from",
                              f"a solution with the thrust sequence {levels}",
                              stored.thrust_levels)
        return guess_from_solution(model, grid, levels, stored, grid.weights), "stored solution"
    g = cfg.guess
    return (steady_guess(model, grid, levels, g.mach, g.period, g.amplitude, g.thrust_fraction,
                         g.phase), "steady cruise")


def _solve_free_period(model, grid, thrust, cfg: RunConfig, guess: Guess, stages: list,
                       free_thrust: bool = False, anchor_gamma: bool = False) -> tuple:
    """The period homotopy (if asked for) and the free-period solve."""
    solver_opts = dict(cfg.solver)
    build = 0.0
    if cfg.guess.fix_period_first and guess.lam_g is None:
        # Period homotopy: a free-period NLP started far from an orbit tends to
        # collapse the period (chattering towards steady cruise); with the period
        # held at the guess's value it first finds an orbit of that period.
        period = float(np.sum(guess.durations))
        fixed = PeriodicCollocationNLP(model, grid, thrust, dict(cfg.bounds, period=(period, period)),
                                       solver_opts, free_thrust=free_thrust,
                                       anchor_gamma=anchor_gamma)
        build += fixed.build_seconds
        first = fixed.solve(guess)
        stages.append(("fixed period", first))
        if first.success:
            U = first.U if not free_thrust else np.vstack([first.U, first.T_nodes[None, :]
                                                           / model.params.T_max])
            guess = Guess(first.durations, first.X, U, lam_g=first.lam_g[:fixed.n_defects],
                          lam_x=first.lam_x)
    nlp = PeriodicCollocationNLP(model, grid, thrust, cfg.bounds, solver_opts,
                                 warm_start=guess.lam_g is not None, free_thrust=free_thrust,
                                 anchor_gamma=anchor_gamma)
    build += nlp.build_seconds
    result = nlp.solve(guess)
    stages.append(("free period" + (", free thrust" if free_thrust else ""), result))
    return result, build


def detect(cfg: RunConfig, model: CruiseModel, stages: list):
    """Structure detection: the single-phase free-thrust NLP and its arcs."""
    sc = cfg.structure
    grid = OrbitGrid((PhaseMesh.uniform(sc.segments, sc.degree),))
    g = cfg.guess
    # gamma(0) = 0 anchors the phase: put the crest of the guess at r = 0.
    base = steady_guess(model, grid, ["max"], g.mach, g.period, g.amplitude, g.thrust_fraction,
                        g.phase + np.pi / 2)
    p = model.params
    share = p.T_min / p.T_max + g.thrust_fraction * (1 - p.T_min / p.T_max)
    guess = Guess(base.durations, base.X, np.vstack([base.U, np.full((1, grid.n), share)]))
    result, build = _solve_free_period(model, grid, [np.nan], cfg, guess, stages,
                                       free_thrust=True, anchor_gamma=True)
    structure = structure_from_solution(model, grid, result, sc.min_arc_fraction)
    return grid, result, structure, build


def solve(cfg: RunConfig, log=print) -> RunResult:
    """Build and solve the NLP of a config; return the solution and its summary."""
    t_start = time.perf_counter()
    model = CruiseModel(cfg.parameters, cfg.earth)
    stages = []
    build = 0.0
    structure = None
    history = []
    if cfg.auto_structure:
        det_grid, det, structure, b = detect(cfg, model, stages)
        build += b
        if not det.success:
            # No structure to build on: report the detection failure itself.
            return _package(model, cfg, det_grid, ["max"], [model.params.T_max], det, stages,
                            build, "steady cruise", t_start, structure, history)
        levels = structure.levels
        grid = OrbitGrid(tuple(PhaseMesh.uniform(cfg.mesh_segments, cfg.mesh_degree) for _ in levels))
        guess = rotated_guess(det_grid, det, structure, grid)
        guess_kind = "structure detection"
    else:
        levels = cfg.thrust_sequence
        grid = grid_of(cfg)
        guess, guess_kind = initial_guess(cfg, model, grid)
    thrust = thrust_values(model, levels)
    result, b = _solve_free_period(model, grid, thrust, cfg, guess, stages)
    build += b
    if cfg.refinement is not None and result.success:
        result, grid, history, b = _refine(model, grid, thrust, levels, cfg, result, stages)
        build += b
    return _package(model, cfg, grid, levels, thrust, result, stages, build, guess_kind, t_start,
                    structure, history)


def _package(model, cfg, grid, levels, thrust, result, stages, build, guess_kind, t_start,
             structure, history) -> RunResult:
    """The stored solution and the summary of a finished (or failed) run."""
    stats = {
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
    sol = OrbitSolution(
        earth=cfg.earth, parameters=cfg.parameters.as_dict(), thrust_levels=list(levels),
        thrust=np.asarray(thrust, float), durations=result.durations, meshes=list(grid.phases),
        X=result.X, U=result.U, lam=result.lam, J=result.J, status=result.status, stats=stats,
        config_text=cfg.text, model=model.identity())
    summary = make_summary(model, sol, result, cfg)
    if summary["degenerate_period"] and summary["status"] in ("optimal", "acceptable"):
        summary["status"] = "degenerate"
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
    if cfg.earth == "spherical" and not summary["period_fixed"]:
        summary.setdefault("warnings", []).append(
            "free period over a spherical Earth: the infimum is at orbital speed (J -> 0); fix the "
            "period or bound the Mach number (see configs/spherical_direct.yaml)")
    if structure is not None:
        summary["structure"] = structure.as_summary(sol.durations if len(levels) == len(
            structure.levels) else None)
        summary["structure_detection"] = {
            "J": [s.J for name, s in stages if "free thrust" in name][-1],
            "period": structure.period,
            "dropped_arcs": structure.dropped_arcs, "rapid_switching": structure.rapid_switching,
            "interior_thrust_points": structure.interior_thrust_points,
            "thrust_agrees_with_switching_function": structure.thrust_agrees,
        }
        if structure.rapid_switching:
            summary.setdefault("warnings", []).append(
                "rapid switching found: a singular thrust arc is possible (see structure_detection)")
    else:
        summary["structure"] = [{"thrust": lv, "duration": float(d), "switch_located_by": "config"}
                                for lv, d in zip(levels, sol.durations)]
    if history:
        summary["mesh_history"] = history
    summary["total_seconds"] = time.perf_counter() - t_start
    return RunResult(sol, result, summary)


def _refine(model, grid, thrust, levels, cfg: RunConfig, result: NLPResult, stages: list):
    """hp refinement passes until the state error estimate meets the tolerance."""
    settings = cfg.refinement
    history = []
    build = 0.0
    for k in range(settings.max_passes + 1):
        t0 = time.perf_counter()
        errors = segment_errors(model, grid, result.durations, result.X, result.U,
                                np.asarray(thrust)[grid.phase_index])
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
        stored = OrbitSolution(cfg.earth, cfg.parameters.as_dict(), list(levels), thrust,
                               result.durations, list(grid.phases), result.X, result.U, result.lam,
                               result.J, model=model.identity())
        guess = guess_from_solution(model, new_grid, levels, stored, new_grid.weights)
        nlp = PeriodicCollocationNLP(model, new_grid, thrust, cfg.bounds, dict(cfg.solver),
                                     warm_start=True)
        build += nlp.build_seconds
        new = nlp.solve(guess)
        stages.append((f"refinement pass {k + 1}", new))
        if not new.success:
            result = new
            grid = new_grid
            break
        result, grid = new, new_grid
    history[-1]["converged"] = bool(history[-1]["max_error"] <= settings.tolerance)
    return result, grid, history, build


# An orbit whose period is below this fraction of the system's shortest natural
# period cannot move its states (they change by ~ period * |f|): it is chattering
# steady cruise.  The flat optimum has period / natural period = 0.84, the
# collapsed T_max = 45000 lb run 5e-4.
MIN_PERIOD_RATIO = 1e-2
# States that change by less than this (relative) over the period are frozen.
MIN_STATE_EXCURSION = 1e-6


def orbit_scale(model: CruiseModel, sol: OrbitSolution) -> dict:
    """The natural period 2 pi / rho(df/dx) of the dynamics linearized at the orbit's mean
    state, control and thrust, and each state's excursion ptp(x) / max(|x|, 1)."""
    import casadi as ca
    grid = sol.grid
    w = grid.weights * grid.dtau_scale(sol.durations)
    w = w / w.sum()
    A = ca.Function("f_x", [model.x, model.u, model.T], [ca.jacobian(model.f, model.x)])
    T_mean = float(np.asarray(sol.thrust)[grid.phase_index] @ w)
    rho = float(np.max(np.abs(np.linalg.eigvals(np.array(A(sol.X @ w, sol.U @ w, T_mean))))))
    excursion = np.ptp(sol.X, axis=1) / np.maximum(np.max(np.abs(sol.X), axis=1), 1.0)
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


def make_summary(model: CruiseModel, sol: OrbitSolution, result: NLPResult, cfg: RunConfig) -> dict:
    """The summary of a run; also stores the along-orbit values of it in sol.along."""
    d = diagnostics(model, sol)
    sol.along = {"H": d.H, "H_T": d.H_T, "H_CL_CL": d.H_uu, "lambda_M": sol.lam[1].copy()}
    ref = steady_reference(model, sol)
    lower = cfg.bounds.get("phase_duration", (1e-4, 0))[0]
    period_lo = cfg.bounds.get("period", (None, None))[0]
    # The period collapsing onto its lower limit is chattering, not an orbit.
    period_hi = cfg.bounds.get("period", (None, None))[1]
    period_fixed = period_lo is not None and period_lo == period_hi
    at_floor = sol.durations <= lower * (1 + 1e-6)
    scale = orbit_scale(model, sol)
    reasons = degenerate_reasons(sol, at_floor, scale, period_lo if not period_fixed else None)
    degenerate = bool(reasons)
    vanishing = [int(k) for k in np.nonzero(at_floor)[0]] if not degenerate else []
    return {
        "status": sol.status,
        "message": result.message,
        "earth": sol.earth,
        "J": sol.J,
        "J_steady": ref,
        "saving_percent": 100.0 * (1.0 - sol.J / ref),
        "period": sol.period,
        "phase_durations": [float(v) for v in sol.durations],
        "thrust_sequence": list(sol.thrust_levels),
        "peak_altitude_mach": d.peak_altitude_mach,
        "min_specific_energy_bar": d.min_energy_bar,
        "lambda_M_range": list(d.lambda_M_range),
        "max_load_factor": d.max_load_factor,
        "H_minus_J": d.H_minus_J,
        "H_variation": d.H_variation,
        "legendre_clebsch_min": float(d.H_uu.min()),
        "switching_sign_consistent": d.switching_sign_ok,
        "switching_function_at_switches": d.switching_at_switches,
        # A period fixed by the config (lower = upper) binds by design: it is
        # reported as period_fixed, not as an active bound.
        "active_bounds": [b for b in result.active_bounds
                          if not (period_fixed and b.startswith("period"))],
        "period_fixed": bool(period_fixed),
        "degenerate_period": degenerate,
        "degenerate_reasons": reasons,
        "natural_period": scale["natural_period"],
        "state_excursion": scale["state_excursion"],
        "vanishing_arcs": vanishing,
        "iterations": sol.stats["iterations"],
        "solve_seconds": sol.stats["solve_seconds"],
        "build_seconds": sol.stats["build_seconds"],
        "stages": sol.stats["stages"],
        "n_points": int(sol.grid.n),
        "mesh": [{"segments": int(ph.fractions.size), "degree": [int(v) for v in ph.degrees]}
                 for ph in sol.grid.phases],
    }
