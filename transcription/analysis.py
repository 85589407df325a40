"""Figures of merit of a collocation solution: the quantities of the summary.

These read an OrbitSolution and evaluate the problem's CasADi functions at
the grid points; they never re-derive the physics.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from problems import OrbitView, PeriodicProblem, ProblemIdentityError, rebuild
from core.mesh import interpolate_collocated
from core.solution import OrbitSolution, orbit_end

ModelIdentityError = ProblemIdentityError     # the name the commands catch


@lru_cache(maxsize=32)
def _rebuild_cached(identity_json: str, what: str, problem_file: str | None,
                    trust_source: bool) -> PeriodicProblem:
    return rebuild(json.loads(identity_json), what, problem_file, trust_source)


def problem_of(sol: OrbitSolution, what: str = "solution", problem_file: str | None = None,
               trust_source: bool = False) -> PeriodicProblem:
    """The problem a stored solution was computed with, rebuilt and checked (its file's
    sha256 and the fingerprint of the symbolic problem); ProblemIdentityError if not.

    A problem file's code runs only when the user chose it (problems/sources.py):
    `problem_file` names a copy of it, `trust_source` confirms the source stored in the
    solution; otherwise that source must be one already run on this machine."""
    problem = _rebuild_cached(json.dumps(sol.problem, sort_keys=True), what, problem_file,
                              bool(trust_source))
    check_shapes(problem, sol, what)
    return problem


def check_shapes(problem: PeriodicProblem, sol: OrbitSolution, what: str) -> None:
    """A stored solution whose arrays fit its problem (rows of states, controls and
    costates, the design parameters, the open ends, the arcs' levels)."""
    from core.solution import SolutionFileError
    n_open = sum(1 for n in problem.state_names if not problem.boundary[n].closes)
    rows = {"states": (sol.X.shape[0], problem.n_x), "controls": (sol.U.shape[0], problem.n_u),
            "costates": (sol.lam.shape[0], problem.n_x), "X_end": (sol.X_end.size, n_open)}
    for name, (got, want) in rows.items():
        if got != want:
            raise SolutionFileError(f"{what}: {got} rows of {name}, its problem {problem.name!r} "
                                    f"has {want}")
    if sorted(sol.design) != sorted(problem.design_names):
        raise SolutionFileError(f"{what}: design parameters {sorted(sol.design)}, its problem has "
                                f"{sorted(problem.design_names)}")
    unknown = [lv for lv in sol.levels if lv and lv not in problem.levels]
    if unknown:
        raise SolutionFileError(f"{what}: arcs at levels {unknown} its problem does not have "
                                f"({sorted(problem.levels)})")


def node_levels(sol: OrbitSolution) -> np.ndarray:
    """The switched symbol at every grid point, shape (n,)."""
    return np.asarray(sol.level_values)[sol.grid.phase_index]


def design_vector(problem: PeriodicProblem, sol: OrbitSolution) -> np.ndarray:
    return np.array([sol.design[n] for n in problem.design_names], dtype=float)


def _mapped(fun, n, *args):
    return np.array(fun.map(n)(*args)).reshape(-1, n)


def node_arguments(problem, sol):
    """(X, U, P, T) at the grid points, ready for a mapped problem function."""
    n = sol.grid.n
    P = np.repeat(design_vector(problem, sol)[:, None], n, axis=1)
    return sol.X, sol.U, P, node_levels(sol)[None, :]


def hamiltonian_values(problem: PeriodicProblem, sol: OrbitSolution):
    """H, H_T and the smallest eigenvalue of H_uu at the grid points."""
    n = sol.grid.n
    X, U, P, T = node_arguments(problem, sol)
    H = _mapped(problem.hamiltonian, n, X, U, sol.lam, P, T)[0]
    H_T = _mapped(problem.switching_function, n, X, U, sol.lam, P, T)[0]
    if problem.n_u:
        Huu = np.array(problem.control_hessian.map(n)(X, U, sol.lam, P, T)).reshape(
            problem.n_u, n, problem.n_u)        # map stacks the n_u x n_u blocks side by side
        lc = np.linalg.eigvalsh(np.transpose(Huu, (1, 0, 2))).min(axis=1)
    else:
        lc = np.full(n, np.inf)
    return H, H_T, lc


def expected_H(problem: PeriodicProblem, sol: OrbitSolution) -> float:
    """The free-period transversality value of H: J - mayer - s_p d(mayer)/ds_p."""
    import casadi as ca
    p, s = problem.p, problem.period_symbol
    fun = ca.Function("mayer_terms", [p, s], [problem.mayer, ca.jacobian(problem.mayer, s)])
    phi, dphi = (float(v) for v in fun(design_vector(problem, sol), sol.period))
    return sol.J - phi - sol.period * dphi


def solution_view(problem: PeriodicProblem, sol: OrbitSolution, samples_per_segment: int = 30,
                  inside: bool = True) -> OrbitView:
    """The orbit sampled on its collocation polynomials, phase by phase.

    inside=True keeps the samples strictly inside each phase, so each one lands
    on its own arc (an arc's end and the next arc's start both appear).
    """
    grid = sol.grid
    starts = np.concatenate([[0.0], np.cumsum(sol.durations)])
    end = orbit_end(problem, sol)
    s_all, arcs = [], []
    for ph in range(grid.n_phases):
        n_seg = grid.phases[ph].fractions.size
        r = np.linspace(starts[ph], starts[ph + 1], samples_per_segment * n_seg + 1)
        if inside:
            r = np.clip(r, starts[ph] + 1e-12 * sol.period, starts[ph + 1] - 1e-12 * sol.period)
        s_all.append(r)
        arcs.append(np.full(r.size, ph))
    s = np.concatenate(s_all)
    X = grid.interpolate(sol.X, sol.durations, s, end=end)
    U = interpolate_collocated(grid, sol.U, sol.durations, s)
    lam = interpolate_collocated(grid, sol.lam, sol.durations, s)
    return OrbitView(problem, s, X, U, lam, np.concatenate(arcs), sol.period,
                     np.asarray(sol.durations, float), list(sol.levels),
                     np.asarray(sol.level_values, float), dict(sol.design), sol.J,
                     dense=lambda q: grid.interpolate(sol.X, sol.durations, q, end=end),
                     lam_nodes=sol.lam)


@dataclass
class OrbitDiagnostics:
    """Along-orbit values at the grid points (shape (n,) each) and derived scalars."""

    r: np.ndarray
    H: np.ndarray
    H_T: np.ndarray
    H_uu_min: np.ndarray
    H_minus_J: float
    H_variation: float
    switching_sign_ok: bool
    switching_at_switches: list
    outputs: dict


def switching_law(problem, sol, H_T) -> tuple:
    """Pontryagin on every arc (the level minimizes H, which is affine in the switched
    symbol: the highest level needs H_T <= 0, the lowest H_T >= 0), and H_T at the switches."""
    grid = sol.grid
    if not problem.switched or grid.n_phases < 2:
        return True, []
    lo, hi = problem.extreme_levels
    levels = np.array(sol.levels)[grid.phase_index]
    starts = np.concatenate([[0], np.cumsum([ph.n_points for ph in grid.phases])[:-1]])
    interior = np.ones(grid.n, dtype=bool)
    interior[starts] = False   # the switch points themselves, where H_T = 0
    ok = np.where(levels == hi, H_T <= 0, np.where(levels == lo, H_T >= 0, True))
    return bool(np.all(ok[interior])), [float(H_T[k]) for k in starts]


def hamiltonian_terms(problem: PeriodicProblem, sol: OrbitSolution) -> float:
    """The largest |ell| + sum_i |lam_i f_i| over the nodes: the size of what H sums, against
    which its variation is measured (J itself may be ~0)."""
    n = sol.grid.n
    X, U, P, T = node_arguments(problem, sol)
    ell = np.abs(_mapped(problem.running_cost, n, X, U, P, T)[0])
    f = _mapped(problem.dynamics, n, X, U, P, T)
    return float(np.max(ell + np.sum(np.abs(sol.lam * f), axis=0)))


def diagnostics(problem: PeriodicProblem, sol: OrbitSolution) -> OrbitDiagnostics:
    H, H_T, lc = hamiltonian_values(problem, sol)
    H_ref = expected_H(problem, sol)
    dev = H - H_ref
    worst = int(np.argmax(np.abs(dev)))
    sign_ok, at_switch = switching_law(problem, sol, H_T)
    X, U, P, T = node_arguments(problem, sol)
    Y = _mapped(problem.outputs_function, sol.grid.n, X, U, P, T) if problem.output_names else None
    outputs = {n: Y[i] for i, n in enumerate(problem.output_names)} if Y is not None else {}
    scale = max(abs(sol.J), abs(H_ref), hamiltonian_terms(problem, sol),
                float(sol.record.scaling.get("objective", 0.0)), 1e-300)
    return OrbitDiagnostics(
        r=sol.grid.ranges(sol.durations), H=H, H_T=H_T, H_uu_min=lc,
        H_minus_J=float(dev[worst]), H_variation=float((H.max() - H.min()) / scale),
        switching_sign_ok=sign_ok, switching_at_switches=at_switch, outputs=outputs)
