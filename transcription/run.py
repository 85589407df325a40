"""From a RunConfig to a solved orbit: guess, NLP solve(s), refinement and the summary.

Every NLP of a run solves one scaled problem (scaling.py: the scales are fixed from the
first guess and kept for the later stages, refinement passes included).  Every run
estimates its mesh error and refines until it meets mesh.tolerance (unless mesh.refine is
false), and the status says what was achieved (summary.py).  With phases: auto, every
structure tried is a candidate and the best one is returned.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from problems import identity
from core.mesh import OrbitGrid, PhaseMesh
from core.records import RunRecord
from core.solution import OrbitSolution, orbit_end
from .config import RunConfig
from .first_guess import first_guess, initial_guess
from .guess import guess_from_solution, merged_bounds
from .nlp import HOMOTOPY_MU, Guess, NLPResult, PeriodicCollocationNLP
from .refine import refine, segment_errors
from .structure import rotated_guess, structure_from_solution
from .summary import (arcs_at_floor, degenerate_reasons, make_summary, orbit_scale, period_bounds,
                      qualifications, reported_active_bounds, run_status)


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


@dataclass
class Attempt:
    """One arc structure tried: where it came from, its mesh and its outcome."""

    levels: list
    source: str
    grid: OrbitGrid
    values: np.ndarray
    result: NLPResult
    history: list = field(default_factory=list)
    degenerate: bool = False
    scaling: object = None           # the scales its NLPs were solved in

    @property
    def mesh_error(self) -> float:
        return self.history[-1]["max_error"] if self.history else float("nan")


class Session:
    """The NLP solves of one run: their stages, build time and the one scaling they share."""

    def __init__(self, cfg: RunConfig):
        self.cfg, self.stages, self.build = cfg, [], 0.0
        self.scaling = None if cfg.scaling is None else dict(cfg.scaling)
        # The NLP's expressions and Hessian, built once per mesh, structure and scales and
        # shared by every solve there (the fixed- and free-period stages, the widened boxes)
        self.shared = {}

    def solve(self, grid, values, guess: Guess, stage: str, bounds=None, max_iter=None,
              tol=None, **kw) -> NLPResult:
        """One NLP solve; max_iter and tol, if given, only tighten and loosen the config's."""
        solver = dict(self.cfg.solver)
        if max_iter is not None:
            solver["max_iter"] = min(int(solver.get("max_iter", max_iter)), max_iter)
        if tol is not None:
            solver["tol"] = max(float(solver.get("tol", tol)), tol)
        nlp = PeriodicCollocationNLP(self.cfg.problem, grid, values,
                                     self.cfg.bounds if bounds is None else bounds,
                                     solver, scaling=self.scaling,
                                     piecewise_constant=self.cfg.mesh_controls == "piecewise_constant",
                                     shared=self.shared, **kw)
        result = nlp.solve(guess)
        self.scaling = nlp.scaling          # from the first solve on: the scales in full
        self.build += nlp.build_seconds
        self.stages.append((stage, result))
        return result

    def scales(self, scaling=None) -> dict:
        scaling = self.scaling if scaling is None else scaling
        return scaling.as_dict() if hasattr(scaling, "as_dict") else {}

    def fresh_scaling(self) -> None:
        """The next solve picks its own scales (a candidate started from another guess)."""
        self.scaling = None if self.cfg.scaling is None else dict(self.cfg.scaling)


def grid_of(cfg: RunConfig) -> OrbitGrid:
    if cfg.mesh_breaks:
        ph = cfg.phases[0]
        return OrbitGrid((PhaseMesh.with_breaks(ph.segments, ph.degree, cfg.mesh_breaks),))
    return OrbitGrid(tuple(PhaseMesh.uniform(ph.segments, ph.degree) for ph in cfg.phases))


def uniform_grid(cfg: RunConfig, n_arcs: int) -> OrbitGrid:
    return OrbitGrid(tuple(PhaseMesh.uniform(cfg.mesh_segments, cfg.mesh_degree) for _ in range(n_arcs)))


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
    excursion = np.ptp(guess.X, axis=1)
    if np.all(excursion <= 1e-9 * np.maximum(np.max(np.abs(guess.X), axis=1), 1.0)):
        # A steady guess has no phase to fix: pinning a state at s = 0 would fix its level
        # (the optimum of a problem whose answer is steady moved with the guess).
        return None
    s = grid.ranges(guess.durations)
    rate = np.abs(guess.X[:, 1] - guess.X[:, 0]) / (s[1] - s[0])
    excursion = excursion + 1e-300
    k = int(np.argmax(rate / excursion))
    return (k, float(guess.X[k, 0]))


def _guess_of(first: NLPResult, n_defects: int, free_switched: bool, problem) -> Guess:
    U = first.U
    if free_switched:
        lo, hi = (problem.levels[k] for k in problem.extreme_levels)
        U = np.vstack([first.U, (first.T_nodes[None, :] - lo) / (hi - lo)])
    return Guess(first.durations, first.X, U, X_end=first.X_end, p=first.p,
                 lam_g=first.lam_g[:n_defects], lam_x=first.lam_x)


def _solve_free_period(session: Session, grid, values, guess: Guess, label: str = "",
                       free_switched: bool = False, anchor=None, levels=None) -> tuple:
    """The period homotopy (if asked for) and the free-period solve: (result, grid).

    The homotopy's fixed-period orbit is refined to the mesh tolerance before the period is
    freed (with levels given; not for the relaxed stage): on too coarse a mesh the free
    period runs to where the discretization error flatters J most (the glider at delta =
    1/64 from 40 segments: to its upper bound 60, with a third of the true w0).
    """
    cfg, problem = session.cfg, session.cfg.problem
    suffix = label + (", free switched" if free_switched else "")
    # Multipliers from another problem (a stored solution at other parameter values, the
    # relaxed stage) are a start, not a solution of this one: the homotopy's barrier.
    warm = HOMOTOPY_MU if guess.lam_g is not None else False
    if cfg.guess.fix_period_first and not warm and not problem.forced:   # forced: held already
        # Period homotopy: a free-period NLP started far from an orbit tends to
        # collapse the period (ever faster switching); with the period held at the
        # guess's value it first finds an orbit of that period.
        period = float(np.sum(guess.durations))
        fixed = dict(cfg.bounds, period=(period, period))
        first = session.solve(grid, values, guess, "fixed period" + suffix, bounds=fixed,
                              free_switched=free_switched, anchor=anchor, tol=HOMOTOPY_TOL)
        if first.success:
            if levels is not None:
                first, grid, _ = _refine(session, grid, values, levels, first, anchor,
                                         " (fixed period)" + suffix, bounds=fixed)
            guess = _guess_of(first, problem.n_x * grid.n, free_switched, problem)
        return _free_within_trust(session, grid, values, guess, period, suffix, free_switched,
                                  anchor), grid
    # A warm start that needs more iterations than this is not near the answer: the caller
    # starts again through the homotopy (the glider's jump to delta = 1/64 spent 9 s in 575
    # iterations before a restoration failure).
    result = session.solve(grid, values, guess, ("the forcing's period" if problem.forced else
                                                 "free period") + suffix, warm_start=warm,
                           free_switched=free_switched, anchor=anchor,
                           max_iter=WARM_MAX_ITER if warm else None)
    return result, grid


WARM_MAX_ITER = 200
# The homotopy's fixed-period orbit is a start for the free-period solve, which brings the
# answer to solver.tol: it needs no more than this (the cruise: 15 -> 12 iterations there).
HOMOTOPY_TOL = 1e-8
TRUST_FACTOR = 2.0      # the freed period may first move by this factor either way
TRUST_WIDENINGS = 4


def _free_within_trust(session: Session, grid, values, guess: Guess, period: float, suffix: str,
                       free_switched: bool, anchor) -> NLPResult:
    """Free the period from the homotopy's orbit within a box around it, widened while the
    period ends on the box and not on the config's own bounds: a local optimum near the
    orbit is found before any far one (where a coarse mesh can flatter J)."""
    cfg = session.cfg
    lo, hi = cfg.bounds.get("period", (0.0, np.inf))
    factor, warm = TRUST_FACTOR, HOMOTOPY_MU if guess.lam_g is not None else False
    for _ in range(TRUST_WIDENINGS + 1):
        box = (max(lo, period / factor), min(hi, period * factor))
        result = session.solve(grid, values, guess, "free period" + suffix,
                               bounds=dict(cfg.bounds, period=box), warm_start=warm,
                               free_switched=free_switched, anchor=anchor)
        on_box = result.success and box != (lo, hi) and (
            (box[0] > lo and "period lower" in result.active_bounds)
            or (box[1] < hi and "period upper" in result.active_bounds))
        if not on_box:
            break
        guess = _guess_of(result, cfg.problem.n_x * grid.n, free_switched, cfg.problem)
        period, factor, warm = float(np.sum(result.durations)), factor * 2, True
    # Off the box, the orbit is a KKT point of the config's problem as well (the box's
    # period row has a zero multiplier), and the refinement passes go on from it there.
    return result


def solution_of(cfg: RunConfig, grid: OrbitGrid, levels, values, result: NLPResult,
                record: RunRecord | None = None) -> OrbitSolution:
    problem = cfg.problem
    return OrbitSolution(
        problem=identity(problem), levels=list(levels), level_values=np.asarray(values, float),
        durations=result.durations, meshes=list(grid.phases), X=result.X, U=result.U,
        lam=result.lam, J=result.J, X_end=result.X_end,
        design={n: float(v) for n, v in zip(problem.design_names, result.p)},
        status=result.status, record=record or RunRecord(), config_text=cfg.text)


# -- the mesh error and refinement ----------------------------------------------------------

def mesh_errors(session: Session, grid, values, result: NLPResult) -> list:
    cfg = session.cfg
    scales = [session.scaling.of(n) for n in cfg.problem.state_names] \
        if hasattr(session.scaling, "of") else None
    return segment_errors(cfg.problem, grid, result.durations, result.X, result.U,
                          np.asarray(values)[grid.phase_index], result.p,
                          end=orbit_end(cfg.problem, result), scales=scales)   # X, X_end are its


def _refine(session: Session, grid, values, levels, result: NLPResult, anchor, label: str,
            bounds=None):
    """The mesh error of the solution and, unless refinement is off, hp passes until it
    meets the tolerance (bounds: those of the NLPs, by default the config's).  Returns
    (result, grid, history)."""
    cfg, settings = session.cfg, session.cfg.refinement
    history = []
    passes = settings.max_passes if settings.refine else 0
    for k in range(passes + 1):
        t0 = time.perf_counter()
        errors = mesh_errors(session, grid, values, result)
        history.append({
            "pass": k, "segments": [int(ph.fractions.size) for ph in grid.phases],
            "degrees": [[int(v) for v in ph.degrees] for ph in grid.phases],
            "n_points": int(grid.n), "max_error": float(max(errors)), "J": result.J,
            "solve_seconds": result.solve_seconds, "error_seconds": time.perf_counter() - t0,
        })
        if max(errors) <= settings.tolerance or k == passes:
            break
        phases, changed = refine(grid, errors, settings)
        if not changed:
            break
        new_grid = OrbitGrid(phases)
        guess = guess_from_solution(new_grid, solution_of(cfg, grid, levels, values, result),
                                    cfg.problem)
        new = session.solve(new_grid, values, guess, f"refinement pass {k + 1}{label}",
                            bounds=bounds, warm_start=True, anchor=anchor)
        if not new.success:
            break               # keep the last good solution and its error
        result, grid = new, new_grid
    history[-1]["converged"] = bool(history[-1]["max_error"] <= settings.tolerance)
    return result, grid, history


# -- structures ---------------------------------------------------------------------------

def attempt(session: Session, levels, grid, guess: Guess, source: str, label: str = "") -> Attempt:
    """Solve one arc structure from a guess: free period, then the mesh to its tolerance."""
    problem = session.cfg.problem
    values = level_values(problem, levels)
    anchor = phase_anchor(problem, grid, guess)
    first_grid = grid
    result, grid = _solve_free_period(session, grid, values, guess, label, anchor=anchor, levels=levels)
    if guess.lam_g is not None and (not result.success or _at_period_bound(session.cfg, result)
                                    or _degenerate(session.cfg, grid, levels, values, result)):
        # A warm start from another problem's multipliers (the relaxed stage, another
        # parameter value) can lead Ipopt astray: start again from the primal guess alone,
        # through the period homotopy.
        cold = Guess(guess.durations, guess.X, guess.U, X_end=guess.X_end, p=guess.p)
        result, grid = _solve_free_period(session, first_grid, values, cold, label + ", cold",
                                          anchor=anchor, levels=levels)
    history = []
    if result.success:
        result, grid, history = _refine(session, grid, values, levels, result, anchor, label)
    out = Attempt(list(levels), source, grid, values, result, history, scaling=session.scaling)
    out.degenerate = result.success and _degenerate(session.cfg, grid, levels, values, result)
    return out


def _at_period_bound(cfg, result: NLPResult) -> bool:
    """The free period ended on a bound of its box (not one the config fixes)."""
    _, fixed = period_bounds(cfg)
    return result.success and not fixed and any(b.startswith("period ") for b in result.active_bounds)


def _degenerate(cfg, grid, levels, values, result: NLPResult) -> bool:
    sol = solution_of(cfg, grid, levels, values, result)
    period_lo, fixed = period_bounds(cfg)
    return bool(degenerate_reasons(sol, arcs_at_floor(cfg, sol), orbit_scale(cfg.problem, sol),
                                   None if fixed else period_lo))


def detect(session: Session):
    """Structure detection: the single-phase free-switched NLP and its arcs."""
    cfg = session.cfg
    problem, sc = cfg.problem, cfg.structure
    grid = OrbitGrid((PhaseMesh.uniform(sc.segments, sc.degree),))
    high = problem.extreme_levels[1]
    guess, fraction = first_guess(cfg, grid, [high], merged_bounds(cfg), detection=True)
    guess.U = np.vstack([guess.U, np.full((1, grid.n), fraction)])
    anchor = phase_anchor(problem, grid, guess)
    result, _ = _solve_free_period(session, grid, [np.nan], guess, free_switched=True, anchor=anchor)
    structure = structure_from_solution(problem, grid, result, sc.min_arc_fraction) \
        if result.success else None
    return grid, result, structure


def auto_attempts(session: Session) -> tuple:
    """(attempts, structure, detection result) of phases: auto.

    The candidates: the structure read off the relaxed (free-switched) solution, started
    from it, and the two-arc alternation of the extreme levels started from the config's
    guess; the best is returned by `best_attempt`.
    """
    cfg = session.cfg
    det_grid, det, structure = detect(session)
    attempts = []
    if structure is not None:
        grid = uniform_grid(cfg, len(structure.levels))
        guess = rotated_guess(cfg.problem, det_grid, det, structure, grid)
        attempts.append(attempt(session, structure.levels, grid, guess, "structure detection",
                                " (detected structure)"))
    low, high = cfg.problem.extreme_levels
    levels = [high, low]
    grid = uniform_grid(cfg, 2)
    guess, _ = first_guess(cfg, grid, levels, merged_bounds(cfg))
    # Solved exactly as `phases: [high, low]` would be, in the scales of its own first NLP.
    session.fresh_scaling()
    attempts.append(attempt(session, levels, grid, guess, "guess", f" ({high}, {low} from the guess)"))
    return attempts, structure, det


def best_attempt(attempts: list, slack: float = 0.0) -> Attempt:
    """The converged orbit of least J (an earlier candidate wins a tie within `slack`); a
    degenerate one only where nothing else converged."""
    ok = [a for a in attempts if a.result.success]
    orbits = [a for a in ok if not a.degenerate] or ok
    if not orbits:
        return attempts[-1]
    best = orbits[0]
    for a in orbits[1:]:
        if a.result.J < best.result.J - slack:
            best = a
    return best


def solve(cfg: RunConfig, log=print) -> RunResult:
    """Build and solve the NLP of a config; return the solution and its summary."""
    t_start = time.perf_counter()
    session = Session(cfg)
    structure = det = None
    if cfg.auto_structure:
        attempts, structure, det = auto_attempts(session)
    else:
        grid = grid_of(cfg)
        guess, kind, _ = initial_guess(cfg, grid, cfg.levels)
        attempts = [attempt(session, cfg.levels, grid, guess, kind)]
    # Candidates that found the same orbit differ in J by the NLP's tolerance only.
    objective = getattr(session.scaling, "objective", None) or 1.0
    best = best_attempt(attempts, slack=1e-8 * objective)
    return _package(session, best, attempts, structure, det, t_start)


# -- the result ---------------------------------------------------------------------------

def _record(session: Session, best, result) -> RunRecord:
    """How the run's answer was computed (what verify needs to judge it as computed)."""
    cfg, stages = session.cfg, session.stages
    period_fixed = bool("period" in cfg.bounds and cfg.bounds["period"][0] == cfg.bounds["period"][1])
    return RunRecord(
        source="collocation", guess=best.source,
        iterations=int(sum(s.iterations for _, s in stages)),
        solve_seconds=float(sum(s.solve_seconds for _, s in stages)),
        build_seconds=float(session.build),
        stages=tuple({"stage": name, "status": s.status, "iterations": s.iterations,
                      "solve_seconds": s.solve_seconds, "J": s.J} for name, s in stages),
        ipopt_status=result.message, scaling=session.scales(best.scaling),
        period_fixed=period_fixed, mesh_controls=cfg.mesh_controls,
        active_bounds=tuple(reported_active_bounds(result.active_bounds, period_fixed)),
        bounds={k: tuple(v) for k, v in cfg.bounds.items()}, solver=dict(cfg.solver),
        mesh_error=best.mesh_error)


def _package(session: Session, best: Attempt, attempts: list, structure, det, t_start) -> RunResult:
    """The stored solution and the summary of a finished (or failed) run."""
    cfg = session.cfg
    levels, values, result = best.levels, best.values, best.result
    if not cfg.problem.switched:
        levels, values = [""] * best.grid.n_phases, np.zeros(best.grid.n_phases)
    sol = solution_of(cfg, best.grid, levels, values, result, _record(session, best, result))
    summary = make_summary(cfg, sol, result)
    settings = cfg.refinement
    quals = qualifications(summary, result.status, best.mesh_error, settings.tolerance, cfg.problem) \
        if result.success and not summary["degenerate_period"] else []
    sol.status = summary["status"] = run_status(result.status, summary["degenerate_period"], quals)
    summary.update(qualifications=quals, mesh_error=best.mesh_error, mesh_tolerance=settings.tolerance,
                   mesh_refine=settings.refine, scaling=session.scales(best.scaling),
                   achieved=result.achieved)
    _structure_summary(summary, structure, det, best, attempts, sol)
    if best.history:
        summary["mesh_history"] = best.history
    summary["total_seconds"] = time.perf_counter() - t_start
    return RunResult(sol, result, summary)


def _candidates(attempts: list, best: Attempt) -> list:
    return [{"source": a.source, "arcs": a.levels, "status": a.result.status,
             "J": a.result.J if a.result.success else None, "degenerate": a.degenerate,
             "mesh_error": a.mesh_error, "chosen": a is best} for a in attempts]


def _structure_summary(summary, structure, det, best: Attempt, attempts: list, sol) -> None:
    if det is None:
        summary["structure"] = [{"level": lv, "duration": float(d), "switch_located_by": "config"}
                                for lv, d in zip(sol.levels, sol.durations)]
        return
    if best.source == "structure detection":
        summary["structure"] = structure.as_summary(sol.durations)
    else:
        summary["structure"] = [{"level": lv, "duration": float(d), "switch_located_by": best.source}
                                for lv, d in zip(sol.levels, sol.durations)]
    summary["structure_candidates"] = _candidates(attempts, best)
    detection = {"J": det.J, "status": det.status}
    if structure is not None:
        detection.update(period=structure.period, arcs=structure.levels,
                         dropped_arcs=structure.dropped_arcs, rapid_switching=structure.rapid_switching,
                         interior_switched_points=structure.interior_switched_points,
                         switched_agrees_with_switching_function=structure.switched_agrees)
        if structure.rapid_switching:
            summary.setdefault("warnings", []).append(
                "rapid switching found: a singular arc is possible (see structure_detection)")
    summary["structure_detection"] = detection
    _compare_with_candidates(summary, det, best, attempts)


def _compare_with_candidates(summary, det, best: Attempt, attempts: list) -> None:
    """Say so when the structure returned costs more than the relaxed stage (a relaxation:
    its J is a lower bound on every structure's, up to its coarser mesh, on which a switch
    smeared over one segment gains it ~1e-3: the pumped oscillator's relaxed J is 1.6e-3
    below its bang-bang optimum) or when a degenerate candidate (no orbit) is cheaper than
    the orbit returned."""
    if not best.result.success:
        return
    J, warn = best.result.J, summary.setdefault("warnings", [])
    slack = 1e-2 * max(abs(J), abs(det.J), 1e-8)
    if det.success and J - det.J > slack:
        warn.append(f"the structure returned ({', '.join(best.levels)}) has J = {J:.6g}, above the "
                    f"relaxed stage's {det.J:.6g}: a singular arc or a structure none of the "
                    "candidates has (see structure_candidates)")
    cheaper = [a for a in attempts if a.degenerate and a.result.J < J - slack]
    if cheaper and not best.degenerate:
        warn.append(f"a candidate that collapsed to no orbit ({cheaper[0].source}) has a lower J = "
                    f"{cheaper[0].result.J:.6g}: steady operation may beat the orbit returned")
    if not warn:
        summary.pop("warnings")
