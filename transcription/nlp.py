"""The multiple-phase LGR collocation NLP of a free-period periodic orbit.

Decision variables: the phase durations, the states at every state point
and the control C_L at every collocation point.  The dynamics are imposed
in differential form, D X - (dr/dtau) f(X, U, T) = 0, vectorized over all
points with ``Function.map``; the path is closed by identifying the end of
the last phase with the start of the first.  The objective is the range
average of the running cost, J = (1/r_p) * integral(ell), in lb/ft.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from problems import CruiseModel
from .interrupt import check as check_interrupt
from .mesh import OrbitGrid

# Variable names that a config may bound, with their index in the state or control.
STATE_BOUND_KEYS = {"h_bar": 0, "M": 1, "gamma": 2}
CONTROL_BOUND_KEYS = {"C_L": 0}
# Safety bounds: wide enough never to bind at a cruise orbit, tight enough
# to keep Ipopt away from cos(gamma) = 0 and M = 0.
DEFAULT_BOUNDS = {
    "h_bar": (-1.0, 3.0),
    "M": (0.5, 40.0),
    "gamma": (-1.2, 1.2),
    "C_L": (-2.0, 2.0),
    "phase_duration": (1e-4, 1e3),
}


@dataclass
class Guess:
    """An initial guess on the NLP grid.

    Attributes
    ----------
    durations : ndarray, shape (P,)
    X : ndarray, shape (3, n)
        States at the state points.
    U : ndarray, shape (1, n)
        Controls at the collocation points.
    lam_g, lam_x : ndarray or None
        Multipliers for a warm start.
    """

    durations: np.ndarray
    X: np.ndarray
    U: np.ndarray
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
        Fuel per range (lb/ft).
    durations : ndarray, shape (P,)
    thrust : ndarray, shape (P,)
        Thrust of each phase (lb).
    X : ndarray, shape (3, n)
    U : ndarray, shape (1, n)
    lam : ndarray, shape (3, n)
        Costate estimates lam_k = -r_p mu_k / w_k from the defect multipliers.
    lam_g, lam_x : ndarray
        Raw multipliers, for warm starts.
    active_bounds : list of str
    iterations : int
    build_seconds, solve_seconds : float
    """

    success: bool
    status: str
    message: str
    J: float
    durations: np.ndarray
    thrust: np.ndarray
    X: np.ndarray
    U: np.ndarray
    lam: np.ndarray
    lam_g: np.ndarray
    lam_x: np.ndarray
    active_bounds: list
    iterations: int
    build_seconds: float
    solve_seconds: float
    T_nodes: np.ndarray | None = None


def _status_word(return_status: str) -> str:
    if return_status == "Solve_Succeeded":
        return "optimal"
    words = {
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
    return words.get(return_status, "failed")


class PeriodicCollocationNLP:
    """Free-period multiple-phase LGR transcription of the cruise problem.

    Parameters
    ----------
    model : CruiseModel
    grid : OrbitGrid
    thrust : array_like, shape (P,)
        Thrust of each phase (lb).
    bounds : dict, optional
        Overrides of DEFAULT_BOUNDS: keys h_bar, M, gamma, C_L,
        phase_duration (each a (lo, hi) pair) and period (lo, hi).
    ipopt_options : dict, optional
        Extra Ipopt options.
    warm_start : bool
        Use Ipopt's warm-start settings (the guess carries multipliers).
    free_thrust : bool
        Thrust becomes a bounded control T_min <= T <= T_max at every point
        (the structure-detection problem); `thrust` is then ignored.  Its
        variable is the fraction T/T_max, so that it is of order one.
    anchor_gamma : bool
        Impose gamma = 0 at the first point.  Fixes the phase of a
        single-phase orbit, which is otherwise free (range invariance).
    build_solver : bool
        False builds only the symbolic problem (z, f, g), without Ipopt.
    """

    def __init__(self, model: CruiseModel, grid: OrbitGrid, thrust, bounds=None,
                 ipopt_options=None, warm_start: bool = False, free_thrust: bool = False,
                 anchor_gamma: bool = False, build_solver: bool = True):
        t0 = time.perf_counter()
        if free_thrust:
            thrust = np.full(grid.n_phases, np.nan)
        thrust = np.asarray(thrust, dtype=float)
        if thrust.shape != (grid.n_phases,):
            raise ValueError(f"need one thrust per phase ({grid.n_phases}), got {thrust.shape}")
        self.model, self.grid, self.thrust = model, grid, thrust
        self.free_thrust = free_thrust
        self.bounds = dict(DEFAULT_BOUNDS)
        for key, value in (bounds or {}).items():
            if key not in DEFAULT_BOUNDS and key != "period":
                raise ValueError(f"unknown bound {key!r}")
            lo, hi = float(value[0]), float(value[1])
            if not lo <= hi:
                raise ValueError(f"bound {key!r} needs lower < upper, got {value!r}")
            self.bounds[key] = (lo, hi)
        P, n = grid.n_phases, grid.n

        n_u = 2 if free_thrust else 1
        durations = ca.MX.sym("durations", P)
        X = ca.MX.sym("X", 3, n)
        U = ca.MX.sym("U", n_u, n)
        z = ca.vertcat(durations, ca.vec(X), ca.vec(U))
        self._sizes = (P, n)
        self.n_u = n_u

        # Per-point constants: the phase selector maps durations to dr/dtau.
        selector = np.zeros((n, P))
        selector[np.arange(n), grid.phase_index] = 0.5 * grid.segment_fraction
        dr_dtau = ca.mtimes(ca.DM(selector), durations).T          # (1, n)
        if free_thrust:
            T_row = model.params.T_max * U[1, :]
        else:
            T_row = ca.DM(thrust[grid.phase_index]).T               # (1, n)
        f_map = model.dynamics.map(n)
        ell_map = model.running_cost.map(n)
        F = f_map(X, U[0, :], T_row)                                 # (3, n)
        ell = ell_map(X, U[0, :], T_row)                             # (1, n)
        Dt = ca.DM(grid.D.T.tocsc())                                # sparse (n, n)
        defects = ca.mtimes(X, Dt) - F * ca.repmat(dr_dtau, 3, 1)   # (3, n)
        period = ca.sum1(durations)
        quad = ca.sum2(dr_dtau * ca.DM(grid.weights).T * ell)
        J = quad / period

        g = [ca.vec(defects)]
        lbg = [np.zeros(3 * n)]
        ubg = [np.zeros(3 * n)]
        if "period" in self.bounds:
            lo, hi = self.bounds["period"]
            g.append(period)
            lbg.append([lo])
            ubg.append([hi])
        if anchor_gamma:
            g.append(X[2, 0])
            lbg.append([0.0])
            ubg.append([0.0])
        self._g_names = ["defects"] + (["period"] if "period" in self.bounds else [])
        self.n_defects = 3 * n

        lbx, ubx = self._variable_bounds()
        self.lbx, self.ubx = lbx, ubx
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        opts = {
            "ipopt.hessian_approximation": "exact",
            "ipopt.linear_solver": "mumps",
            "ipopt.tol": 1e-12,
            "ipopt.acceptable_tol": 1e-8,
            "ipopt.max_iter": 1000,
            "ipopt.print_level": 5,
            "ipopt.sb": "yes",
            "print_time": False,
        }
        if warm_start:
            # Start from the given primal-dual point with a small barrier, so that
            # Ipopt does not push a converged solution back into the interior.
            opts.update({"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-8,
                         "ipopt.warm_start_bound_push": 1e-9,
                         "ipopt.warm_start_mult_bound_push": 1e-9})
        for key, value in (ipopt_options or {}).items():
            opts[key if key.startswith("ipopt.") or key in ("print_time",) else "ipopt." + key] = value
        # The symbolic problem, also used without Ipopt (second-variation checks).
        self.z, self.f, self.g = z, J, ca.vertcat(*g)
        self.solver = ca.nlpsol("periodic_cruise", "ipopt",
                                {"x": z, "f": J, "g": self.g}, opts) if build_solver else None
        self.build_seconds = time.perf_counter() - t0

    # -- layout helpers ---------------------------------------------------
    def pack(self, durations, X, U) -> np.ndarray:
        return np.concatenate([np.asarray(durations, float).ravel(),
                               np.asarray(X, float).ravel(order="F"),
                               np.asarray(U, float).ravel(order="F")])

    def unpack(self, z):
        P, n = self._sizes
        z = np.asarray(z, dtype=float).ravel()
        durations = z[:P]
        X = z[P:P + 3 * n].reshape((3, n), order="F")
        U = z[P + 3 * n:].reshape((self.n_u, n), order="F")
        return durations, X, U

    def _variable_bounds(self):
        P, n = self._sizes
        b = self.bounds
        lo_x = np.array([b[k][0] for k in STATE_BOUND_KEYS])[:, None] * np.ones((1, n))
        hi_x = np.array([b[k][1] for k in STATE_BOUND_KEYS])[:, None] * np.ones((1, n))
        lo_u = np.full((self.n_u, n), b["C_L"][0])
        hi_u = np.full((self.n_u, n), b["C_L"][1])
        if self.free_thrust:
            p = self.model.params
            lo_u[1], hi_u[1] = p.T_min / p.T_max, 1.0
        lo_d = np.full(P, b["phase_duration"][0])
        hi_d = np.full(P, b["phase_duration"][1])
        return self.pack(lo_d, lo_x, lo_u), self.pack(hi_d, hi_x, hi_u)

    # -- solve ---------------------------------------------------------------
    def solve(self, guess: Guess) -> NLPResult:
        z0 = self.pack(guess.durations, guess.X, guess.U)
        z0 = np.clip(z0, self.lbx, self.ubx)
        args = dict(x0=z0, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
        if guess.lam_g is not None and np.size(guess.lam_g) == self.n_defects:
            # Multipliers of the defects; any further constraints start at zero.
            args["lam_g0"] = np.concatenate([np.ravel(guess.lam_g),
                                             np.zeros(self.lbg.size - self.n_defects)])
        if guess.lam_x is not None and np.size(guess.lam_x) == z0.size:
            args["lam_x0"] = guess.lam_x
        t0 = time.perf_counter()
        try:
            sol = self.solver(**args)
        except RuntimeError:
            check_interrupt()
            raise
        check_interrupt()     # Ipopt turns Ctrl-C into User_Requested_Stop; stop the run too
        solve_seconds = time.perf_counter() - t0
        stats = self.solver.stats()
        z = np.asarray(sol["x"]).ravel()
        lam_g = np.asarray(sol["lam_g"]).ravel()
        lam_x = np.asarray(sol["lam_x"]).ravel()
        durations, X, U_all = self.unpack(z)
        U = U_all[:1]
        T_nodes = (self.model.params.T_max * U_all[1] if self.free_thrust
                   else self.thrust[self.grid.phase_index])
        period = durations.sum()
        mu = lam_g[: self.n_defects].reshape((3, self.grid.n), order="F")
        lam = -period * mu / self.grid.weights[None, :]
        return NLPResult(
            success=bool(stats.get("success", False)),
            status=_status_word(stats.get("return_status", "")),
            message=str(stats.get("return_status", "")),
            J=float(sol["f"]),
            durations=durations, thrust=self.thrust.copy(), X=X, U=U, lam=lam,
            lam_g=lam_g, lam_x=lam_x, T_nodes=T_nodes,
            active_bounds=self.active_bounds(z, lam_x, lam_g),
            iterations=int(stats.get("iter_count", -1)),
            build_seconds=self.build_seconds, solve_seconds=solve_seconds,
        )

    def active_bounds(self, z, lam_x, lam_g, tol=1e-7) -> list:
        """Names of the bounds that bind at z (multiplier not zero, value at the bound)."""
        P, n = self._sizes
        # Thrust at its bounds is the expected bang-bang behaviour, not a path bound.
        u_names = ["C_L", "thrust"] if self.free_thrust else ["C_L"]
        names = (["phase_duration"] * P + [k for _ in range(n) for k in STATE_BOUND_KEYS]
                 + [k for _ in range(n) for k in u_names])
        active = []
        scale = max(1.0, np.max(np.abs(lam_x)))
        for i, name in enumerate(names):
            if name == "thrust":
                continue
            span = self.ubx[i] - self.lbx[i]
            at_lo = z[i] - self.lbx[i] <= tol * max(1.0, span)
            at_hi = self.ubx[i] - z[i] <= tol * max(1.0, span)
            if (at_lo or at_hi) and abs(lam_x[i]) > 1e-10 * scale:
                label = f"{name} {'lower' if at_lo else 'upper'}"
                if label not in active:
                    active.append(label)
        if "period" in self.bounds:
            lo, hi = self.bounds["period"]
            r = z[:P].sum()
            if abs(lam_g[self.n_defects]) > 1e-10 and (r - lo <= tol * max(1, hi - lo) or hi - r <= tol * max(1, hi - lo)):
                active.append(f"period {'lower' if r - lo <= tol * max(1, hi - lo) else 'upper'}")
        return active
