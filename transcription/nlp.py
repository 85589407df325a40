"""The multiple-phase LGR collocation NLP of a free-period periodic problem.

Decision variables: the phase durations, the states at every state point,
the end state of every state whose end is not tied to its start (free or
initial-only boundary), the controls at every collocation point and the
design parameters.  The dynamics are imposed in differential form,

    D X - (ds/dtau) f(X, U, p, T) = 0,

vectorized over all points with ``Function.map``.  For a periodic state the
end of the last phase is the start of the first (the cyclic D of the grid);
a shifted state ends at x(0) + c, a free one at its own end variable.  Path
constraints hold at every collocation point.  The objective is

    J = mayer(p, s_p) + (1/s_p) * sum of the quadrature of the running cost.

A phase is one arc of the switched symbol at a fixed level; a problem
without one has a single phase.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from problems import PeriodicProblem
from core.interrupt import check as check_interrupt
from core.mesh import OrbitGrid
from .hessian import lagrangian_hessian
from .scaling import Scaling, automatic_scaling, objective_scale

DEFAULT_PHASE_DURATION = (1e-4, 1e3)
FREE = (-np.inf, np.inf)


@dataclass
class Guess:
    """An initial guess on the NLP grid.

    Attributes
    ----------
    durations : ndarray, shape (P,)
    X : ndarray, shape (n_x, n)
        States at the state points.
    U : ndarray, shape (n_u, n)
        Controls at the collocation points (plus the switched fraction row in the
        structure-detection problem).
    X_end : ndarray, shape (n_open,)
        End values of the states with an open end; default: the start values.
    p : ndarray, shape (n_p,)
        Design parameters.
    lam_g, lam_x : ndarray or None
        Multipliers for a warm start (lam_g: the defects only).
    """

    durations: np.ndarray
    X: np.ndarray
    U: np.ndarray
    X_end: np.ndarray | None = None
    p: np.ndarray | None = None
    lam_g: np.ndarray | None = None
    lam_x: np.ndarray | None = None


@dataclass
class NLPResult:
    """Outcome of one NLP solve, with costates in the paper's convention.

    Attributes
    ----------
    success : bool
    status : str
        "optimal" on Ipopt success, otherwise a failure word.
    message : str
        Ipopt's return status.
    J : float
        The objective (Mayer term plus the period average of the running cost).
    durations, level_values : ndarray, shape (P,)
    X : ndarray, shape (n_x, n)
    X_end : ndarray, shape (n_open,)
    U : ndarray, shape (n_u, n)
    p : ndarray, shape (n_p,)
    lam : ndarray, shape (n_x, n)
        Costate estimates lam_k = -s_p mu_k / w_k from the defect multipliers.
    lam_g, lam_x : ndarray
        Raw multipliers, for warm starts and the second-order checks.
    active_bounds : list of str
    iterations : int
    build_seconds, solve_seconds : float
    T_nodes : ndarray, shape (n,)
        The switched symbol at every point.
    z : ndarray
        The decision vector.
    achieved : dict
        Ipopt's last primal and dual infeasibility (of the scaled NLP).
    """

    success: bool
    status: str
    message: str
    J: float
    durations: np.ndarray
    level_values: np.ndarray
    X: np.ndarray
    X_end: np.ndarray
    U: np.ndarray
    p: np.ndarray
    lam: np.ndarray
    lam_g: np.ndarray
    lam_x: np.ndarray
    active_bounds: list
    iterations: int
    build_seconds: float
    solve_seconds: float
    T_nodes: np.ndarray | None = None
    z: np.ndarray | None = None
    achieved: dict = field(default_factory=dict)


_IPOPT_WORDS = {
    "Solved_To_Acceptable_Level": "acceptable",
    "Infeasible_Problem_Detected": "infeasible",
    "Maximum_Iterations_Exceeded": "max_iterations",
    "Maximum_CpuTime_Exceeded": "max_time",
    "Restoration_Failed": "restoration_failed",
    "Diverging_Iterates": "diverging",
    "Search_Direction_Becomes_Too_Small": "step_too_small",
    "Error_In_Step_Computation": "step_error",
    "Invalid_Number_Detected": "invalid_number",
    "User_Requested_Stop": "interrupted",
}


def _status_word(return_status: str) -> str:
    return "optimal" if return_status == "Solve_Succeeded" else _IPOPT_WORDS.get(return_status, "failed")


def _achieved(stats: dict) -> dict:
    it = stats.get("iterations") or {}
    last = lambda key: float(it[key][-1]) if it.get(key) else float("nan")
    return {"primal_infeasibility": last("inf_pr"), "dual_infeasibility": last("inf_du")}


# The barrier parameter of a warm start (used by the monotone strategy; the adaptive one,
# the default, chooses its own from the point's complementarity): near the solution of the
# same problem (a refined mesh) Ipopt should not push the point back into the interior; from
# the fixed-period orbit to the free-period problem the period's multiplier is dropped, the
# point is not near that problem's solution, and too small a barrier can leave Ipopt stuck
# (measured on the cruise with monotone: 1e-8 stalled where 1e-6 and 1e-4 took 48 iterations).
WARM_MU = 1e-8
HOMOTOPY_MU = 1e-5


def merged_ipopt_options(extra: dict | None, warm_start) -> dict:
    """Ipopt's options; warm_start is False, True (barrier WARM_MU) or the barrier to start at."""
    opts = {
        "ipopt.hessian_approximation": "exact",
        "ipopt.linear_solver": "mumps",
        # On the scaled NLP (scaling.py) every variable and constraint is of order one, so
        # these are relative: 1e-10 is reached in a few iterations past the solution's own
        # accuracy, and acceptable_tol only ends a solve that cannot get there.
        "ipopt.tol": 1e-10,
        "ipopt.acceptable_tol": 1e-6,
        "ipopt.max_iter": 1000,
        # The adaptive barrier update: Zhao's soaring from the YAPSS guess takes 49 Ipopt
        # iterations with it, 236 (and 35 s) with the monotone one, which stalls at the
        # first barrier value with huge inertia corrections.
        "ipopt.mu_strategy": "adaptive",
        "ipopt.print_level": 5,
        "ipopt.sb": "yes",
        "print_time": False,
        # Ipopt cuts its step where the model is not finite; CasADi's warning for each such
        # evaluation (thousands of lines) is noise, and where it matters the run says which
        # expression it was (PeriodicCollocationNLP.nonfinite).
        "show_eval_warnings": False,
    }
    if warm_start:
        # Start from the given primal-dual point with a small barrier, so that
        # Ipopt does not push a converged solution back into the interior.
        mu = WARM_MU if warm_start is True else float(warm_start)
        opts.update({"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": mu,
                     "ipopt.warm_start_bound_push": 1e-9,
                     "ipopt.warm_start_mult_bound_push": 1e-9})
    for key, value in (extra or {}).items():
        opts[key if key.startswith("ipopt.") or key in ("print_time", "show_eval_warnings")
             else "ipopt." + key] = value
    return opts


@dataclass
class Layout:
    """Where each block of the decision vector z lives."""

    P: int
    n: int
    n_x: int
    n_u: int
    n_open: int
    n_p: int
    slices: dict = field(default_factory=dict)

    def __post_init__(self):
        sizes = [("durations", self.P), ("X", self.n_x * self.n), ("U", self.n_u * self.n),
                 ("X_end", self.n_open), ("p", self.n_p)]
        k = 0
        for name, size in sizes:
            self.slices[name] = slice(k, k + size)
            k += size
        self.size = k


class PeriodicCollocationNLP:
    """Free-period multiple-phase LGR transcription of a PeriodicProblem.

    Parameters
    ----------
    problem : PeriodicProblem
    grid : OrbitGrid
    level_values : array_like, shape (P,)
        The switched symbol's value on each phase (ignored with free_switched).
    bounds : dict, optional
        Overrides of the default bounds, keyed by state, control, design or path
        name, or phase_duration and period; each a (lo, hi) pair.
    ipopt_options : dict, optional
    warm_start : bool or float
        Use Ipopt's warm-start settings (the guess carries multipliers); a number is the
        barrier parameter to start at (merged_ipopt_options).
    free_switched : bool
        The switched symbol becomes a bounded control between its lowest and
        highest level at every point (the structure-detection problem); its
        variable is the fraction of the way from the lowest to the highest level.
    anchor : (state index, value), optional
        x_k(0) = value: fixes the phase of a single-phase orbit, which is otherwise
        free (the problem is autonomous).
    build_solver : bool
        False builds only the symbolic problem (z, f, g), without Ipopt.
    scaling : "auto", dict, Scaling or None
        The scales Ipopt solves in (scaling.py): "auto" computes them from the bounds and
        the first guess solved, a dict likewise with its entries overriding them by name;
        a Scaling fixes them; None solves the unscaled NLP.  z, f, g, the
        bounds and every result stay in the problem's own units.
    """

    def __init__(self, problem: PeriodicProblem, grid: OrbitGrid, level_values, bounds=None,
                 ipopt_options=None, warm_start: bool = False, free_switched: bool = False,
                 anchor=None, build_solver: bool = True, scaling="auto",
                 piecewise_constant: bool = False, shared: dict | None = None):
        t0 = time.perf_counter()
        self._shared = {} if shared is None else shared
        level_values = np.full(grid.n_phases, np.nan) if free_switched else \
            np.asarray(level_values, dtype=float)
        if level_values.shape != (grid.n_phases,):
            raise ValueError(f"need one level per phase ({grid.n_phases}), got {level_values.shape}")
        self.problem, self.grid, self.level_values = problem, grid, level_values
        self.free_switched, self.anchor = free_switched, anchor
        self.piecewise_constant = piecewise_constant and problem.n_u > 0
        self.bounds = self._merged_bounds(bounds or {})
        self.open_states = [i for i, n in enumerate(problem.state_names)
                            if not problem.boundary[n].closes]
        self.layout = Layout(grid.n_phases, grid.n, problem.n_x, problem.n_u + int(free_switched),
                             len(self.open_states), problem.n_p)
        self.z, self.f, self.g, self.lbg, self.ubg = self._symbolic_problem()
        self.lbx, self.ubx = self._variable_bounds()
        self.n_defects = problem.n_x * grid.n
        self.n_path = problem.g_path.numel() * grid.n
        self.scaling = scaling
        self._options = merged_ipopt_options(ipopt_options, warm_start)
        self._build_solver = build_solver
        self.solver = None
        self.build_seconds = time.perf_counter() - t0

    # -- construction ----------------------------------------------------------------------
    def _merged_bounds(self, overrides: dict) -> dict:
        pr = self.problem
        b = {n: FREE for n in pr.state_names + pr.control_names}
        b.update(pr.default_bounds)
        b.update(pr.design_bounds)
        b.update(pr.path_bounds)
        b["phase_duration"] = DEFAULT_PHASE_DURATION
        allowed = pr.bound_names() | {"phase_duration", "period"}
        for key, value in overrides.items():
            if key not in allowed:
                raise ValueError(f"unknown bound {key!r}")
            lo, hi = float(value[0]), float(value[1])
            if not lo <= hi:
                raise ValueError(f"bound {key!r} needs lower <= upper, got {value!r}")
            b[key] = (lo, hi)
        return b

    def _symbols(self, z_scale=None):
        """The decision vector and its blocks; with z_scale the vector is the scaled one and
        the blocks are its entries times their scales (the expressions stay in the problem's
        units).  One symbol per block: slicing a single vector symbol costs each Ipopt
        iteration ~20 % more."""
        L, sl = self.layout, self.layout.slices
        syms = {"durations": ca.MX.sym("durations", L.P), "X": ca.MX.sym("X", L.n_x, L.n),
                "U": ca.MX.sym("U", L.n_u, L.n), "X_end": ca.MX.sym("X_end", L.n_open),
                "p": ca.MX.sym("p", L.n_p)}
        z = ca.vertcat(*(ca.vec(syms[k]) for k in ("durations", "X", "U", "X_end", "p")))
        if z_scale is None:
            blocks = syms
        else:
            blocks = {k: v * ca.DM(np.asarray(z_scale[sl[k]]).reshape(v.shape, order="F"))
                      for k, v in syms.items()}
        return z, blocks["durations"], blocks["X"], blocks["U"], blocks["X_end"], blocks["p"]

    def _switched_row(self, U):
        grid, pr = self.grid, self.problem
        if self.free_switched:
            lo, hi = (pr.levels[k] for k in pr.extreme_levels)
            return lo + (hi - lo) * U[pr.n_u, :]
        return ca.DM(self.level_values[grid.phase_index]).T

    def _defects(self, X, X_end, F, dr_dtau):
        """D X - (ds/dtau) F, with the end of each state as its boundary says."""
        grid, pr = self.grid, self.problem
        if getattr(self, "_Dt", None) is None:         # D^T, once per NLP (it is built twice)
            rows, cols, vals = grid.D_triplets
            self._Dt = ca.DM(ca.Sparsity.triplet(grid.n, grid.n, list(cols), list(rows)), vals)
        defects = ca.mtimes(X, self._Dt)
        wrap = ca.DM(grid.wrap).T                                      # (1, n)
        shift = pr.shift_vector()
        if np.any(shift):
            defects = defects + ca.mtimes(ca.DM(shift), wrap)
        if self.open_states:
            # The cyclic D ties the end to X[:, 0]; an open state ends at X_end instead.
            rows = [ca.mtimes(X_end[j] - X[i, 0], wrap) for j, i in enumerate(self.open_states)]
            correction = ca.MX.zeros(pr.n_x, grid.n)
            for j, i in enumerate(self.open_states):
                correction[i, :] = rows[j]
            defects = defects + correction
        return defects - F * ca.repmat(dr_dtau, pr.n_x, 1)

    def _symbolic_problem(self, z_scale=None):
        """(z, J, g, lbg, ubg); the expressions are built once per structure and scales and
        shared through the run's cache (the stages of a run solve the same NLP with other
        bounds and Ipopt options)."""
        key = self._structure_key(z_scale)
        if key not in self._shared:
            self._forget_other_meshes(key)
            self._shared[key] = self._expressions(z_scale)
        z, J, g = self._shared[key]
        lbg, ubg = self._constraint_bounds()
        return z, J, g, lbg, ubg

    def _structure_key(self, z_scale=None, *more) -> tuple:
        """What the expressions depend on: the grid, the levels, the switched symbol free or
        not, the piecewise-constant controls, a period row, and the scales of z."""
        grid = tuple((ph.fractions.tobytes(), ph.degrees.tobytes()) for ph in self.grid.phases)
        structure = (id(self.problem), grid, np.asarray(self.level_values).tobytes(),
                     self.free_switched, self.piecewise_constant, "period" in self.bounds)
        return (structure, None if z_scale is None else np.asarray(z_scale).tobytes()) + more

    def _forget_other_meshes(self, key: tuple) -> None:
        """Keep the shared expressions of one mesh and structure only: a refined mesh never
        comes back, and the graphs of 4096 points weigh tens of MB."""
        for old in [k for k in self._shared if k[0] != key[0]]:
            del self._shared[old]

    def _expressions(self, z_scale=None) -> tuple:
        grid, pr, L = self.grid, self.problem, self.layout
        z, durations, X, U, X_end, p = self._symbols(z_scale)
        selector = np.zeros((L.n, L.P))
        selector[np.arange(L.n), grid.phase_index] = 0.5 * grid.segment_fraction
        dr_dtau = ca.mtimes(ca.DM(selector), durations).T              # (1, n)
        T_row = self._switched_row(U)
        U_smooth = U[:pr.n_u, :]
        P_rep = ca.repmat(p, 1, L.n)
        F = pr.dynamics.map(L.n)(X, U_smooth, P_rep, T_row)
        ell = pr.running_cost.map(L.n)(X, U_smooth, P_rep, T_row)
        period = ca.sum1(durations)
        J = pr.mayer_function(p, period) + ca.sum2(dr_dtau * ca.DM(grid.weights).T * ell) / period
        g = [ca.vec(self._defects(X, X_end, F, dr_dtau))]
        if pr.path_names:
            g.append(ca.vec(pr.path_function.map(L.n)(X, U_smooth, P_rep, T_row)))
        if "period" in self.bounds:
            g.append(period)
        if self.piecewise_constant:
            g.append(ca.vec(ca.mtimes(U_smooth, self._segment_differences().T)))
        return z, J, ca.vertcat(*g)

    def _constraint_bounds(self) -> tuple:
        """lbg, ubg in the order of g's rows (_expressions)."""
        pr, L = self.problem, self.layout
        lbg, ubg = [np.zeros(pr.n_x * L.n)], [np.zeros(pr.n_x * L.n)]
        if pr.path_names:
            lo = np.array([self.bounds[n][0] for n in pr.path_names])
            hi = np.array([self.bounds[n][1] for n in pr.path_names])
            lbg.append(np.tile(lo, L.n))
            ubg.append(np.tile(hi, L.n))
        if "period" in self.bounds:
            self.period_row = int(sum(np.size(v) for v in lbg))
            lbg.append([self.bounds["period"][0]])
            ubg.append([self.bounds["period"][1]])
        if self.piecewise_constant:
            n_diff = pr.n_u * self._segment_differences().shape[0]
            lbg.append(np.zeros(n_diff))
            ubg.append(np.zeros(n_diff))
        return np.concatenate(lbg), np.concatenate(ubg)

    def _segment_differences(self) -> ca.DM:
        """Rows u_k - u_first(k) for every point k after the first of its segment: the
        smooth controls held constant on each segment (mesh.controls: piecewise_constant, the
        cure for the chattering that collocation finds on singular arcs)."""
        seg = np.asarray(self.grid.segment_index)
        first = np.r_[True, seg[1:] != seg[:-1]]
        starts = np.maximum.accumulate(np.where(first, np.arange(seg.size), 0))
        ks = np.nonzero(~first)[0]
        rows = np.arange(ks.size)
        return ca.DM.triplet(list(rows) + list(rows), list(ks) + list(starts[ks]),
                             ca.DM(np.concatenate([np.ones(ks.size), -np.ones(ks.size)])),
                             ks.size, seg.size)

    def _variable_bounds(self):
        pr, L, b = self.problem, self.layout, self.bounds
        lo_x = np.array([b[n][0] for n in pr.state_names])[:, None] * np.ones((1, L.n))
        hi_x = np.array([b[n][1] for n in pr.state_names])[:, None] * np.ones((1, L.n))
        for i, n in enumerate(pr.state_names):
            bc = pr.boundary[n]
            if bc.fixes_start:
                lo_x[i, 0] = hi_x[i, 0] = bc.initial
            if bc.initial_range is not None:
                lo_x[i, 0] = max(lo_x[i, 0], bc.initial_range[0])
                hi_x[i, 0] = min(hi_x[i, 0], bc.initial_range[1])
        if self.anchor is not None:
            k, value = self.anchor
            lo_x[k, 0] = hi_x[k, 0] = value
        lo_u = np.array([b[n][0] for n in pr.control_names] + [0.0] * self.free_switched)
        hi_u = np.array([b[n][1] for n in pr.control_names] + [1.0] * self.free_switched)
        lo_e = np.array([lo_x[i, 1 % L.n] for i in self.open_states])
        hi_e = np.array([hi_x[i, 1 % L.n] for i in self.open_states])
        lo_p = np.array([b[n][0] for n in pr.design_names])
        hi_p = np.array([b[n][1] for n in pr.design_names])
        lo_d = np.full(L.P, b["phase_duration"][0])
        hi_d = np.full(L.P, b["phase_duration"][1])
        return (self.pack(lo_d, lo_x, lo_u[:, None] * np.ones((1, L.n)), lo_e, lo_p),
                self.pack(hi_d, hi_x, hi_u[:, None] * np.ones((1, L.n)), hi_e, hi_p))

    # -- layout ------------------------------------------------------------------------------
    def pack(self, durations, X, U, X_end=None, p=None) -> np.ndarray:
        L = self.layout
        X = np.asarray(X, float)
        X_end = np.asarray(X[self.open_states, 0] if X_end is None else X_end, float).ravel()
        p = np.zeros(L.n_p) if p is None else np.asarray(p, float).ravel()
        return np.concatenate([np.asarray(durations, float).ravel(), X.ravel(order="F"),
                               np.asarray(U, float).reshape(L.n_u, L.n).ravel(order="F"),
                               X_end, p])

    def unpack(self, z):
        L, s = self.layout, self.layout.slices
        z = np.asarray(z, dtype=float).ravel()
        return (z[s["durations"]], z[s["X"]].reshape((L.n_x, L.n), order="F"),
                z[s["U"]].reshape((L.n_u, L.n), order="F"), z[s["X_end"]], z[s["p"]])

    # -- solve -------------------------------------------------------------------------------
    def initial_point(self, guess: Guess) -> dict:
        U = guess.U
        if U.shape[0] < self.layout.n_u:       # a detection guess without the switched row
            U = np.vstack([U, np.full((self.layout.n_u - U.shape[0], self.grid.n), 0.5)])
        z0 = np.clip(self.pack(guess.durations, guess.X, U, guess.X_end, guess.p), self.lbx, self.ubx)
        args = dict(x0=z0, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
        if guess.lam_g is not None and np.size(guess.lam_g) == self.n_defects:
            # Multipliers of the defects; any further constraints start at zero.
            args["lam_g0"] = np.concatenate([np.ravel(guess.lam_g),
                                             np.zeros(self.lbg.size - self.n_defects)])
        if guess.lam_x is not None and np.size(guess.lam_x) == z0.size:
            args["lam_x0"] = guess.lam_x
        return args

    def solve(self, guess: Guess) -> NLPResult:
        if not self._build_solver:
            raise RuntimeError("this NLP was built without a solver (build_solver=False)")
        args = self.initial_point(guess)
        where = self.nonfinite(args["x0"])
        if where is not None:
            raise ValueError(f"the initial guess is not finite in the model: {where}")
        self._prepare_solver(guess, args["x0"])
        zs, gs, fs = self.z_scale, self.g_scale, self.f_scale
        scaled = dict(x0=args["x0"] / zs, lbx=self.lbx / zs, ubx=self.ubx / zs,
                      lbg=self.lbg / gs, ubg=self.ubg / gs)
        if "lam_g0" in args:
            scaled["lam_g0"] = args["lam_g0"] * gs / fs
        if "lam_x0" in args:
            scaled["lam_x0"] = args["lam_x0"] * zs / fs
        t0 = time.perf_counter()
        try:
            sol = self.solver(**scaled)
        except RuntimeError:
            check_interrupt()
            raise
        check_interrupt()     # Ipopt turns Ctrl-C into User_Requested_Stop; stop the run too
        solve_seconds = time.perf_counter() - t0
        stats = self.solver.stats()
        z = np.asarray(sol["x"]).ravel() * zs
        lam_g = np.asarray(sol["lam_g"]).ravel() * fs / gs
        lam_x = np.asarray(sol["lam_x"]).ravel() * fs / zs
        out = self.result(z, lam_g, lam_x, float(sol["f"]) * fs, stats, solve_seconds)
        if out.status == "invalid_number":
            where = self.nonfinite(z)
            out.message += f" ({where})" if where else \
                " (the model is finite at the last iterate: a derivative is not)"
        return out

    # -- scaling ------------------------------------------------------------------------------
    def _prepare_solver(self, guess: Guess, z0: np.ndarray) -> None:
        """Fix the scales (from the first guess, unless given) and build Ipopt on the
        scaled problem, once."""
        if self.solver is not None:
            return
        t0 = time.perf_counter()
        if self.scaling is None:
            self.z_scale, self.g_scale, self.f_scale = np.ones(z0.size), np.ones(self.lbg.size), 1.0
        else:
            if not isinstance(self.scaling, Scaling):
                overrides = {} if self.scaling == "auto" else dict(self.scaling)
                self.scaling = automatic_scaling(self.problem, self.bounds, guess,
                                                 self._path_values(z0), overrides=overrides)
            self.z_scale, self.g_scale = self.vector_scales(self.scaling)
            self.f_scale = self.scaling.objective if self.scaling.objective is not None else \
                objective_scale(self._objective_gradient(z0) * self.z_scale)
            # The scales in full, so that the next NLP of a run solves the same scaled problem.
            self.scaling = Scaling(dict(self.scaling.values), self.f_scale)
        # The same expressions built again on the scaled variables (composing z, f, g with a
        # Function call instead costs Ipopt's derivative generation twice the time).
        zs, f, g, _, _ = self._symbolic_problem(self.z_scale)
        options = dict(self._options)
        if options.get("ipopt.hessian_approximation") == "exact":
            # Assembled node by node (hessian.py): CasADi's own grows with the square of the mesh.
            key = self._structure_key(self.z_scale, "hessian", np.asarray(self.g_scale).tobytes(),
                                      float(self.f_scale))
            if key not in self._shared:
                self._shared[key] = lagrangian_hessian(self, self.z_scale, self.g_scale, self.f_scale)
            options["hess_lag"] = self._shared[key]
        self.solver = ca.nlpsol("periodic_" + self.problem.name, "ipopt",
                                {"x": zs, "f": f / self.f_scale, "g": g / ca.DM(self.g_scale)},
                                options)
        self.build_seconds += time.perf_counter() - t0

    def vector_scales(self, scaling: Scaling) -> tuple:
        """(scale of every entry of z, scale of every row of g) from the per-name scales."""
        pr, L = self.problem, self.layout
        s_x = np.array([scaling.of(n) for n in pr.state_names])
        s_u = np.array([scaling.of(n) for n in pr.control_names] + [1.0] * self.free_switched)
        z = np.concatenate([np.full(L.P, scaling.of("time")), np.tile(s_x, L.n), np.tile(s_u, L.n),
                            s_x[self.open_states], [scaling.of(n) for n in pr.design_names]])
        g = [np.tile(s_x, L.n)]
        if pr.path_names:
            g.append(np.tile([scaling.of(n) for n in pr.path_names], L.n))
        if "period" in self.bounds:
            g.append([scaling.of("time")])
        if self.piecewise_constant:
            g.append(np.tile(s_u[:pr.n_u], self._segment_differences().shape[0]))
        return z, np.concatenate(g)

    def _objective_gradient(self, z0) -> np.ndarray:
        fun = ca.Function("grad_f", [self.z], [ca.gradient(self.f, self.z)])
        return np.asarray(fun(z0)).ravel()

    def _path_values(self, z0):
        if not self.n_path:
            return None
        g = self.g_values(z0)
        k0 = self.n_defects
        return g[k0:k0 + self.n_path].reshape((len(self.problem.path_names), self.grid.n), order="F")

    def result(self, z, lam_g, lam_x, J, stats, solve_seconds) -> NLPResult:
        pr, grid = self.problem, self.grid
        durations, X, U_all, X_end, p = self.unpack(z)
        U = U_all[:pr.n_u]
        T_nodes = self.level_nodes(U_all)
        mu = lam_g[: self.n_defects].reshape((pr.n_x, grid.n), order="F")
        lam = -durations.sum() * mu / grid.weights[None, :]
        return NLPResult(
            success=bool(stats.get("success", False)),
            status=_status_word(stats.get("return_status", "")),
            message=str(stats.get("return_status", "")), J=J,
            durations=durations, level_values=self.level_values.copy(), X=X, X_end=X_end, U=U,
            p=p, lam=lam, lam_g=lam_g, lam_x=lam_x, T_nodes=T_nodes,
            active_bounds=self.active_bounds(z, lam_x, lam_g),
            # Ipopt stopped before its first iteration (a linear solver that does not load)
            # records none, and its iter_count is then uninitialized memory.
            iterations=int(stats.get("iter_count", -1)) if stats.get("iterations") else 0,
            build_seconds=self.build_seconds, solve_seconds=solve_seconds, z=z,
            achieved=_achieved(stats))

    def level_nodes(self, U_all) -> np.ndarray:
        """The switched symbol at every point: the phase's level, or (relaxed) the fraction row
        of U mapped between the lowest and highest level."""
        pr = self.problem
        if self.free_switched:
            lo, hi = (pr.levels[k] for k in pr.extreme_levels)
            return lo + (hi - lo) * U_all[pr.n_u]
        return self.level_values[self.grid.phase_index]

    def g_values(self, z) -> np.ndarray:
        """The constraint rows at z, in the problem's units."""
        return np.asarray(ca.Function("g", [self.z], [self.g])(z)).ravel()

    def nonfinite(self, z) -> str | None:
        """Where the problem's expressions stop being finite at z: the first dynamics entry,
        the running cost or path constraint that is NaN or infinite, with its node; None if
        all are finite."""
        pr, grid = self.problem, self.grid
        durations, X, U_all, _, p = self.unpack(z)
        args = (X, U_all[:pr.n_u], np.repeat(p[:, None], grid.n, axis=1), self.level_nodes(U_all)[None, :])
        s = grid.ranges(durations)
        checks = [("dynamics", pr.dynamics, list(pr.state_names)),
                  ("running_cost", pr.running_cost, [None]),
                  ("path", pr.path_function, list(pr.path_names))]
        for kind, fun, names in checks:
            if not names:
                continue
            vals = np.asarray(fun.map(grid.n)(*args)).reshape(len(names), grid.n)
            bad = np.argwhere(~np.isfinite(vals))
            if bad.size:
                i, k = bad[0]
                where = kind if names[i] is None else f"{kind}[{names[i]!r}]"
                return (f"{where} is {vals[i, k]} at node {k} ({pr.independent} = {s[k]:.6g}, "
                        f"phase {grid.phase_index[k]}): "
                        + ", ".join(f"{n} = {X[j, k]:.6g}" for j, n in enumerate(pr.state_names)))
        return None

    def variable_names(self) -> list:
        """A bound name for every entry of z (None where no bound is reported)."""
        pr, L = self.problem, self.layout
        names = ["phase_duration"] * L.P + [n for _ in range(L.n) for n in pr.state_names]
        u_names = list(pr.control_names) + [None] * self.free_switched   # switched: bang-bang by design
        names += [n for _ in range(L.n) for n in u_names]
        names += [pr.state_names[i] for i in self.open_states] + list(pr.design_names)
        return names

    def active_bounds(self, z, lam_x, lam_g, tol=1e-7) -> list:
        """Names of the bounds and path constraints that bind at z (value at the bound,
        multiplier not zero).  Fixed variables (initial values, the anchor) are left out."""
        active = []
        scale = max(1.0, np.max(np.abs(lam_x)) if lam_x.size else 1.0)

        def note(name, value, lo, hi, mult, mult_scale):
            span = hi - lo if np.isfinite(hi - lo) else 1.0
            at_lo = np.isfinite(lo) and value - lo <= tol * max(1.0, span)
            at_hi = np.isfinite(hi) and hi - value <= tol * max(1.0, span)
            if (at_lo or at_hi) and abs(mult) > 1e-10 * mult_scale:
                label = f"{name} {'lower' if at_lo else 'upper'}"
                if label not in active:
                    active.append(label)
        for i, name in enumerate(self.variable_names()):
            if name is not None and self.lbx[i] < self.ubx[i]:
                note(name, z[i], self.lbx[i], self.ubx[i], lam_x[i], scale)
        g_val = self.g_values(z) if (self.n_path or "period" in self.bounds) else None
        g_scale = max(1.0, np.max(np.abs(lam_g)) if lam_g.size else 1.0)
        k0 = self.n_defects
        for k in range(self.n_path):
            name = self.problem.path_names[k % len(self.problem.path_names)]
            note(name, g_val[k0 + k], self.lbg[k0 + k], self.ubg[k0 + k], lam_g[k0 + k], g_scale)
        if "period" in self.bounds:
            k = self.period_row
            if self.lbg[k] < self.ubg[k]:
                note("period", g_val[k], self.lbg[k], self.ubg[k], lam_g[k], 1.0)
        return active
