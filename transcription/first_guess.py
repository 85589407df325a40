"""The guess a run starts from: a stored solution, the steady state's orbit (guess.steady)
or the config's guess keys.  Apart from guess.py because the steady state starts from that
module's guess."""
from __future__ import annotations

from core.checks import ConfigError
from core.mesh import OrbitGrid
from core.solution import OrbitSolution, SolutionFileError, load_solution
from .analysis import check_shapes
from .config import RunConfig
from .guess import build_guess, guess_from_solution, merged_bounds


def first_guess(cfg: RunConfig, grid: OrbitGrid, levels: list, bounds: dict,
                detection: bool = False) -> tuple:
    """(Guess, fraction of the period on the highest level): build_guess, or with
    guess.steady the orbit guess around the optimal steady state."""
    if cfg.guess.steady:
        from .steady import steady_orbit_guess
        return steady_orbit_guess(cfg, grid, levels, bounds)
    return build_guess(cfg, grid, levels, bounds, detection=detection)


def initial_guess(cfg: RunConfig, grid: OrbitGrid, levels: list) -> tuple:
    """(Guess, what it came from, fraction on the highest level)."""
    if cfg.guess.source:
        try:
            stored = load_solution(cfg.guess.source)
        except SolutionFileError as exc:
            raise ConfigError(cfg.path, "guess.from", "a readable stored solution", str(exc)) from None
        pr = cfg.problem
        # Parameters may differ (a warm start across a sweep); the problem's shape may not.
        try:
            if stored.problem.get("name") != pr.name:
                raise SolutionFileError(f"{cfg.guess.source}: a solution of the problem "
                                        f"{stored.problem.get('name')!r}")
            check_shapes(pr, stored, cfg.guess.source)
        except SolutionFileError as exc:
            raise ConfigError(cfg.path, "guess.from", f"a solution of the problem {pr.name!r} (same "
                              "states, controls and design parameters)", str(exc)) from None
        if stored.levels != levels:
            raise ConfigError(cfg.path, "guess.from", f"a solution with the arcs {levels}",
                              stored.levels)
        return guess_from_solution(grid, stored, cfg.problem), _stored_guess_name(stored, pr), 0.5
    guess, fraction = first_guess(cfg, grid, levels, merged_bounds(cfg))
    return guess, "problem guess" if cfg.problem.guess_hook else "generic guess", fraction


def _stored_guess_name(stored: OrbitSolution, problem) -> str:
    """What the guess came from, saying when the stored solution is of another version of the
    problem's code (a guess only: harmless, but worth a word)."""
    from problems import identity
    now, then = identity(problem), stored.problem
    same = all(now.get(k) == then.get(k) for k in ("builtin", "options", "sha256"))
    return "stored solution" if same else "stored solution (of another version of the problem's code)"
