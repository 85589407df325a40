"""`verify_solution`: a stored direct solution in, a Verification out.

The choices a user should not have to make live here, not in the command:
the period mode (fixed when the run that wrote the solution held the period)
and the fall-back from one pass per arc to multiple shooting for strongly
unstable orbits.
"""
from __future__ import annotations

import os
import time

import numpy as np

from transcription.analysis import model_of
from transcription.solution import OrbitSolution, load_solution
from .compare import direct_vs_indirect
from .hamiltonian import HamiltonianSystem
from .shooting import ShootingResult, shoot, shoot_multiple
from .sufficiency import Verification, verify_orbit

PERIOD_MODES = ("auto", "free", "fixed")
DEFAULT_NODES = 8          # multiple-shooting nodes per arc when single shooting fails


def direct_nodes(sol: OrbitSolution, K: int) -> np.ndarray:
    """y at K equally spaced nodes of every arc of a stored solution, shape (P*K, 2n)."""
    from transcription.mesh import interpolate_collocated
    starts = np.concatenate([[0.0], np.cumsum(sol.durations)])
    r = np.concatenate([starts[k] + sol.durations[k] * np.arange(K) / K
                        for k in range(len(sol.durations))])
    X = sol.grid.interpolate(sol.X, sol.durations, r)
    lam = interpolate_collocated(sol.grid, sol.lam, sol.durations, r)
    return np.vstack([X, lam]).T


def is_fixed_period(sol: OrbitSolution, period: str) -> bool:
    if period not in PERIOD_MODES:
        raise ValueError(f"period must be one of {PERIOD_MODES}, got {period!r}")
    return period == "fixed" or (period == "auto" and bool(sol.stats.get("period_fixed")))


def close_orbit(hs: HamiltonianSystem, sol: OrbitSolution, fixed: bool, nodes: int = 0) -> ShootingResult:
    """Shoot from the direct solution: per arc first, then with nodes inside the arcs."""
    y0 = np.concatenate([sol.X[:, 0], sol.lam[:, 0]])
    period_target = sol.period if fixed else None
    shot = None
    if nodes < 2:
        shot = shoot(hs, y0, sol.durations, sol.thrust, sol.thrust_levels,
                     period_target=period_target)
        if shot.success:
            return shot
    K = nodes if nodes >= 2 else DEFAULT_NODES
    first = shot
    shot = shoot_multiple(hs, direct_nodes(sol, K), sol.durations, sol.thrust, sol.thrust_levels,
                          K=K, period_target=period_target)
    if not shot.success and first is not None:
        shot.message = f"single shooting: {first.message}; {shot.message}"
    return shot


def _not_converged(shot: ShootingResult) -> Verification:
    report = {"converged": False, "message": shot.message, "shooting_history": shot.history,
              "residual_norm": shot.residual_norm, "shooting_iterations": shot.iterations,
              "verdict": "inconclusive", "reason": f"shooting did not converge: {shot.message}"}
    return Verification(False, shot.message, shot.orbit, report)


def verify_solution(solution, *, nodes: int = 0, period: str = "auto",
                    direct_check: bool = True) -> Verification:
    """Close a stored orbit by shooting and run the sufficiency tests on it.

    Parameters
    ----------
    solution : OrbitSolution or path of a solution.npz
    nodes : int
        Multiple shooting with this many nodes per arc from the start (0: per arc,
        falling back to 8 nodes per arc when that fails).
    period : {"auto", "free", "fixed"}
        Verify as a free-period orbit (H = J) or at the stored period; auto is fixed
        when the run that wrote the solution held the period.
    direct_check : bool
        Also run the direct second-variation test.

    Raises SolutionFileError or ModelIdentityError for a file that cannot be read or
    whose model cannot be rebuilt exactly.
    """
    t0 = time.perf_counter()
    path = os.fspath(solution) if isinstance(solution, (str, os.PathLike)) else None
    sol = load_solution(path) if path is not None else solution
    fixed = is_fixed_period(sol, period)
    hs = HamiltonianSystem(model_of(sol, path or "solution"))
    shot = close_orbit(hs, sol, fixed, nodes)
    if not shot.success:
        return _not_converged(shot)
    ver = verify_orbit(hs, shot, free_period=not fixed, direct_check=direct_check)
    rep = ver.report
    rep["period_mode"] = "fixed" if fixed else "free"
    if fixed:
        rep["reason"] += " (as a fixed-period orbit: H = J is not required)"
    d = rep["direct_vs_indirect"] = direct_vs_indirect(hs, sol, shot.orbit, rep["J"], dense=ver.dense)
    if d["states"] > 1e-3 or d["costates"] > 1e-1:
        # Shooting may converge to another extremal than the one stored; say so.
        rep.setdefault("warnings", []).append(
            f"the verified orbit is not the stored one (relative differences: states "
            f"{d['states']:.2e}, costates {d['costates']:.2e}); the verdict is about the verified orbit")
    rep["seconds"] = time.perf_counter() - t0
    if path is not None:
        rep["solution"] = os.path.abspath(path)
    return ver
