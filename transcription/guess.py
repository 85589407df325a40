"""Initial guesses on a collocation grid: generic waves, a problem's own hook, or a stored
solution interpolated onto a new mesh (with its multipliers)."""
from __future__ import annotations

import numpy as np

from core.checks import ConfigError
from core.mesh import OrbitGrid, interpolate_collocated
from core.solution import OrbitSolution, orbit_end
from .config import GuessConfig, RunConfig
from .nlp import Guess


def _midpoint(bounds, fallback: float = 0.0) -> float:
    lo, hi = bounds
    if np.isfinite(lo) and np.isfinite(hi):
        return 0.5 * (lo + hi)
    return lo if np.isfinite(lo) else (hi if np.isfinite(hi) else fallback)


def wave(spec: dict, s, period: float) -> np.ndarray:
    """mean + amplitude cos(2 pi s / s_p + phase[deg]) + drift s / s_p."""
    s = np.asarray(s, float)
    if spec.get("clock"):
        return s.copy()
    return (spec.get("mean", 0.0)
            + spec.get("amplitude", 0.0) * np.cos(2 * np.pi * s / period + np.radians(spec.get("phase", 0.0)))
            + spec.get("drift", 0.0) * s / period)


def default_state_wave(problem, name: str, bounds: dict) -> dict:
    if name == problem.clock_name:      # a forced problem's clock: t = s
        return {"mean": 0.0, "clock": True}
    bc = problem.boundary[name]
    spec = {"mean": bc.initial if bc.fixes_start else _midpoint(bounds.get(name, (-np.inf, np.inf)))}
    if bc.kind == "shift":
        spec["drift"] = bc.shift
    return spec


def guess_period(cfg: RunConfig) -> float:
    g = cfg.guess
    if g.period is not None:
        return g.period
    if "period" in cfg.bounds:
        return float(np.mean(cfg.bounds["period"]))
    if cfg.problem.guess_hook is not None:
        return None      # the hook has its own default
    raise ConfigError(cfg.path, "guess.period", "a period (or bounds.period) for the initial guess",
                      show_got=False)


def arc_durations(g: GuessConfig, period: float, n_phases: int) -> np.ndarray:
    fractions = g.phase_fractions or [1.0 / n_phases] * n_phases
    return period * np.asarray(fractions, float)


def build_guess(cfg: RunConfig, grid: OrbitGrid, levels: list, bounds: dict,
                detection: bool = False) -> tuple:
    """(Guess, fraction of the period on the highest level) from the config's guess keys.

    The problem's guess hook, if any, gives the base; generic entries for states
    and controls override its rows.  (guess.steady is first_guess's: this is the guess
    the steady state itself starts from.)
    """
    problem, g = cfg.problem, cfg.guess
    period = guess_period(cfg)
    high_fraction = 0.5
    if problem.guess_hook is not None:
        settings = dict(g.extra, **({"period": period} if period is not None else {}))
        if detection:
            settings["detection"] = True
        durations, states, controls, high_fraction = problem.guess_hook(settings, levels)
        if g.phase_fractions is not None:
            durations = arc_durations(g, float(np.sum(durations)), len(levels))
    else:
        durations = arc_durations(g, period, len(levels))
        states = controls = None
    period = float(np.sum(durations))
    s = grid.ranges(durations)
    X = states(s) if states is not None else np.zeros((problem.n_x, grid.n))
    U = controls(s) if controls is not None else np.zeros((problem.n_u, grid.n))
    for i, n in enumerate(problem.state_names):
        if n in g.states or states is None:
            X[i] = wave(g.states.get(n) or default_state_wave(problem, n, bounds), s, period)
    for i, n in enumerate(problem.control_names):
        if n in g.controls or controls is None:
            U[i] = wave(g.controls.get(n) or {"mean": _midpoint(bounds.get(n, (-np.inf, np.inf)))},
                        s, period)
    open_states = [i for i, n in enumerate(problem.state_names) if not problem.boundary[n].closes]
    X_end = np.array([wave(g.states.get(problem.state_names[i])
                           or default_state_wave(problem, problem.state_names[i], bounds), period, period)
                      for i in open_states])
    p = np.array([g.design.get(n, _midpoint(bounds.get(n, problem.design_bounds[n])))
                  for n in problem.design_names])
    return Guess(np.asarray(durations, float), X, U, X_end=X_end, p=p), high_fraction


def guess_from_solution(grid: OrbitGrid, stored: OrbitSolution, problem) -> Guess:
    """Interpolate a stored orbit, with its multipliers, onto a new grid."""
    durations = np.asarray(stored.durations, float)
    old = stored.grid
    r_new = grid.ranges(durations)
    X = old.interpolate(stored.X, durations, r_new, end=orbit_end(problem, stored))
    # Controls and costates live at collocation points; within a phase they are smooth.
    U = interpolate_collocated(old, stored.U, durations, r_new)
    lam = interpolate_collocated(old, stored.lam, durations, r_new)
    mu = -lam * grid.weights[None, :] / durations.sum()
    p = np.array([stored.design[n] for n in problem.design_names])
    return Guess(durations, X, U, X_end=np.asarray(stored.X_end, float), p=p,
                 lam_g=np.asarray(mu).ravel(order="F"))


def merged_bounds(cfg: RunConfig) -> dict:
    b = dict(cfg.problem.default_bounds)
    b.update(cfg.problem.design_bounds)
    b.update(cfg.bounds)
    return b
