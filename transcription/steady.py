"""The optimal steady state (OSS) of a periodic problem: the best constant operation.

    minimize  ell(x, u, p, T) + mayer(p)    over constant x, u, design p (and the switched
    subject to f_k(x, u, p, T) = 0           symbol T, relaxed to [lowest, highest] level)
              for every state that closes,  with the problem's and the config's bounds.

A state pinned at s = 0 is held at its pin; a state with no condition at the end (free, or
fixed only at the start) may drift and gets no f_k = 0, and so does a shifted state (a heading
that turns once a period): in steady operation it moves at a constant rate, any rate, the
period being free.  Ipopt's multipliers of f = 0 are
the steady costates (H = ell + lam' f: the Lagrangian's stationarity is H_x = H_u = 0).
The steady states form a continuum when the Lagrangian's Hessian has a null direction on
the tangent space of the active constraints (the flat-Earth cruise's line of constant
dynamic pressure).  Not defined for a forced problem (nothing is constant there) or a Mayer
term that uses the period.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np


@dataclass
class SteadyState:
    """The OSS: J (the cost rate, plus the Mayer term), x, u, p (design), T (the switched
    symbol's steady value or None), lam (its costates), continuum, the solver's status."""

    J: float
    x: np.ndarray
    u: np.ndarray
    p: np.ndarray
    T: float | None
    lam: np.ndarray
    continuum: bool
    status: str
    message: str = ""
    names: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        n = self.names
        out = {"J": self.J, "status": self.status, "continuum": self.continuum,
               "states": dict(zip(n["states"], map(float, self.x))),
               "controls": dict(zip(n["controls"], map(float, self.u))),
               "design": dict(zip(n["design"], map(float, self.p))),
               "costates": dict(zip(n["states"], map(float, self.lam)))}
        if self.T is not None:
            out["switched"] = {n["switched"]: self.T}
        if self.message:
            out["message"] = self.message
        return out


def steady_applicability(problem) -> list:
    """Why a problem has no steady state in this sense (empty when it has)."""
    out = []
    if getattr(problem, "forced", False):
        out.append(f"the problem is forced by {problem.clock_name}: nothing is constant")
    if problem.period_symbol.element_hash() in {s.element_hash() for s in ca.symvar(problem.mayer)}:
        out.append("the Mayer term depends on the period")
    return out


def _box(problem, bounds: dict, name: str, default=(-np.inf, np.inf)) -> tuple:
    lo, hi = bounds.get(name, problem.default_bounds.get(name, problem.design_bounds.get(name, default)))
    return float(lo), float(hi)


def optimal_steady_state(problem, bounds: dict | None = None, guess: dict | None = None) -> SteadyState:
    """The OSS of `problem` within `bounds` (a run config's, by name), from `guess` (name ->
    value: a point of a continuum is picked by its states' guessed values)."""
    bounds, guess = dict(bounds or {}), dict(guess or {})
    why = steady_applicability(problem)
    if why:
        raise ValueError("; ".join(why))
    pr = problem
    T = ca.SX.sym("T_steady") if pr.switched else ca.SX(0)
    w = ca.vertcat(pr.x, pr.u, pr.p, T if pr.switched else ca.SX(0, 1))
    f = ca.substitute(pr.f, pr.T, T) if pr.switched else pr.f
    ell = ca.substitute(pr.ell, pr.T, T) if pr.switched else pr.ell
    J = ell + ca.substitute(pr.mayer, pr.period_symbol, ca.SX(1.0))
    closes = [i for i, n in enumerate(pr.state_names)
              if pr.boundary[n].closes and pr.boundary[n].kind != "shift"]
    g = f[closes] if closes else ca.SX(0, 1)
    lbw, ubw, w0 = [], [], []
    for i, n in enumerate(pr.state_names):
        lo, hi = _box(pr, bounds, n)
        bc = pr.boundary[n]
        if bc.fixes_start:
            lo = hi = bc.initial
        if bc.initial_range is not None:        # a steady x is its own start
            lo, hi = max(lo, bc.initial_range[0]), min(hi, bc.initial_range[1])
        lbw.append(lo), ubw.append(hi)
        w0.append(guess.get(n, _inside(lo, hi)))
    for n in pr.control_names + pr.design_names:
        lo, hi = _box(pr, bounds, n)
        lbw.append(lo), ubw.append(hi)
        w0.append(guess.get(n, _inside(lo, hi)))
    if pr.switched:
        lo_name, hi_name = pr.extreme_levels
        lbw.append(pr.levels[lo_name]), ubw.append(pr.levels[hi_name])
        w0.append(guess.get("__switched__", 0.5 * (pr.levels[lo_name] + pr.levels[hi_name])))
    lbw, ubw = np.asarray(lbw, float), np.asarray(ubw, float)
    w0 = np.clip(np.asarray(w0, float), lbw, ubw)
    # Each unknown in units of its size (the cruise's thrust is 5e4, its altitude 0.2), each
    # equation in units of its own gradient's size at the start.
    sw = np.maximum(np.abs(w0), 1e-3 * np.maximum(np.where(np.isfinite(ubw - lbw), ubw - lbw, 1.0), 1e-12))
    sw = np.where(sw > 0, sw, 1.0)
    ws = ca.SX.sym("ws", w.numel())
    f_s, g_s = ca.substitute([J, g], [w], [ws * ca.DM(sw)])
    jac = np.asarray(ca.Function("jg", [ws], [ca.jacobian(g_s, ws)])(w0 / sw)) if g.numel() else None
    sg = np.maximum(np.max(np.abs(jac), axis=1), 1e-12) if jac is not None else np.ones(0)
    grad = np.asarray(ca.Function("gf", [ws], [ca.gradient(f_s, ws)])(w0 / sw)).ravel()
    sf = max(float(np.max(np.abs(grad), initial=0.0)), 1e-12)
    solver = ca.nlpsol("steady", "ipopt", {"x": ws, "f": f_s / sf, "g": g_s / ca.DM(sg)},
                       {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
                        "ipopt.tol": 1e-12, "ipopt.max_iter": 1000})
    sol = solver(x0=w0 / sw, lbx=lbw / sw, ubx=ubw / sw, lbg=0, ubg=0)
    stats = solver.stats()
    z = np.asarray(sol["x"]).ravel() * sw
    lam = np.zeros(pr.n_x)
    lam_g = np.asarray(sol["lam_g"]).ravel() * sf / sg if sg.size else np.zeros(0)
    lam[closes] = lam_g
    nx, nu, npar = pr.n_x, pr.n_u, pr.n_p
    status = "optimal" if stats.get("success") else str(stats.get("return_status"))
    continuum = _continuum(w, J, g, z, lam_g, np.asarray(sol["lam_x"]).ravel(), lbw, ubw, sw)
    J_value = float(ca.Function("J", [w], [J])(z))
    return SteadyState(J_value, z[:nx], z[nx:nx + nu], z[nx + nu:nx + nu + npar],
                       float(z[-1]) if pr.switched else None, lam, continuum, status,
                       names={"states": pr.state_names, "controls": pr.control_names,
                              "design": pr.design_names, "switched": pr.switched_name})


def _inside(lo: float, hi: float) -> float:
    if np.isfinite(lo) and np.isfinite(hi):
        return 0.5 * (lo + hi)
    return lo if np.isfinite(lo) else (hi if np.isfinite(hi) else 0.0)


def _continuum(w, J, g, z, lam_g, lam_x, lbw, ubw, sw, tol=1e-7) -> bool:
    """A null direction of the Lagrangian's Hessian on the active constraints' tangent space
    (in the unknowns' scales; lam_x are the scaled NLP's bound multipliers)."""
    L = J + ca.dot(ca.DM(lam_g), g) if lam_g.size else J
    D = np.diag(sw)
    H = D @ np.asarray(ca.Function("H", [w], [ca.hessian(L, w)[0]])(z)) @ D
    A = [np.asarray(ca.Function("Jg", [w], [ca.jacobian(g, w)])(z)) @ D] if g.numel() else []
    fixed = (np.abs(lam_x) > 1e-9) | (lbw == ubw)
    rows = A + [np.eye(z.size)[fixed]] if fixed.any() else A
    if rows:
        C = np.vstack(rows)
        _, s, Vt = np.linalg.svd(C) if C.size else (None, np.array([]), np.eye(z.size))
        rank = int(np.sum(s > 1e-10 * max(s.max(initial=0.0), 1.0)))
        Z = Vt[rank:].T
    else:
        Z = np.eye(z.size)
    if Z.shape[1] == 0:
        return False
    ev = np.linalg.eigvalsh(Z.T @ H @ Z)
    return bool(np.min(np.abs(ev)) <= tol * max(np.max(np.abs(H)), 1.0))


def steady_report(cfg) -> dict:
    """The `steady` section: the OSS of the config's problem within its bounds (its guess's
    constant state values pick a point of a continuum) and the π-test there."""
    from .pi_test import pi_test
    ss = optimal_steady_state(cfg.problem, cfg.bounds, steady_guess(cfg))
    out = ss.as_dict()
    if ss.status == "optimal":
        out["pi_test"] = pi_test(cfg.problem, ss, bounds=cfg.bounds).as_dict()
    return out


def steady_guess(cfg) -> dict:
    """Where the steady-state NLP starts: the period average of the run's own first guess
    (states, controls, design, and the switched symbol's mean level), so that the config's
    guess picks the point of a continuum."""
    import dataclasses
    from .guess import build_guess, merged_bounds
    from core.mesh import OrbitGrid, PhaseMesh
    pr = cfg.problem
    cfg = dataclasses.replace(cfg, guess=dataclasses.replace(cfg.guess, steady=False))
    levels = cfg.levels if cfg.phases else [pr.extreme_levels[1]] if pr.switched else [""]
    grid = OrbitGrid(tuple(PhaseMesh.uniform(4, 4) for _ in levels))
    g, fraction = build_guess(cfg, grid, levels, merged_bounds(cfg))
    w = grid.weights * np.asarray(g.durations)[grid.phase_index]
    mean = lambda rows: (rows @ w) / w.sum()
    out = dict(zip(pr.state_names, mean(g.X)))
    out.update(zip(pr.control_names, mean(g.U[:pr.n_u])))
    out.update(zip(pr.design_names, g.p))
    if pr.switched:
        values = np.array([pr.level_value(lv) for lv in levels])[grid.phase_index]
        out["__switched__"] = float(mean(values[None, :])[0])
    return out


def steady_section(cfg, J: float) -> dict:
    """summary.json's `steady`: the optimal steady state, the π-test at it (without its
    frequency grid, which `steady CONFIG` stores) and the periodic orbit's saving against it;
    {"applies": false, "reason": ...} for a problem without one."""
    why = steady_applicability(cfg.problem)
    if why:
        return {"applies": False, "reason": "; ".join(why)}
    try:
        rep = steady_report(cfg)
    except (RuntimeError, ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        return {"applies": True, "status": "error", "message": f"{type(exc).__name__}: {exc}"}
    pi = rep.get("pi_test")
    if pi:
        pi.pop("omega", None)
        pi.pop("min_eigenvalue_at_omega", None)
    if rep["status"] == "optimal" and abs(rep["J"]) > 1e-12:
        rep["periodic_saving_percent"] = 100.0 * (rep["J"] - J) / abs(rep["J"])
    return rep


def steady_orbit_guess(cfg, grid, levels: list, bounds: dict, size: float = 0.05) -> tuple:
    """guess: {steady: true}: (Guess, fraction on the highest level) from the optimal steady
    state, perturbed along the π-test's most negative direction at its period.

    The states the config's guess gives a constant for are held there (they pick the point
    of a continuum); the rest is the OSS.  The perturbation du = Re(v e^{i w s}), dx =
    Re(G(i w) B v e^{i w s}) is scaled so that the state that moves most relative to its
    size moves by `size` of it.  The switched symbol's share of the period is its steady
    value's place between its lowest and highest level."""
    from core.checks import ConfigError
    from .nlp import Guess
    from .pi_test import control_scales, linearization, pi_test
    pr = cfg.problem
    pins = {n: w["mean"] for n, w in cfg.guess.states.items() if set(w) == {"mean"}}
    start = dict(steady_guess(cfg), **pins)
    ss = optimal_steady_state(pr, dict(cfg.bounds, **{n: (v, v) for n, v in pins.items()}), start)
    if ss.status != "optimal":
        raise ConfigError(cfg.path, "guess.steady", "a problem with an optimal steady state (its "
                          f"NLP ended {ss.status})", show_got=False)
    test = pi_test(pr, ss, bounds=cfg.bounds)
    if test.verdict != "proper":
        raise ConfigError(cfg.path, "guess.steady", "a steady state that the π-test shows proper "
                          "(here it is not: no periodic direction to start along; give a periodic "
                          "guess)", show_got=False)
    if test.omega_most_negative is None or test.direction is None:
        raise ConfigError(cfg.path, "guess.steady", "a steady state that the π-test shows proper at "
                          "a finite frequency (here only ever faster switching gains: no period to "
                          "start at)", show_got=False)
    period = cfg.guess.period or 2 * np.pi / test.omega_most_negative
    lo, hi = cfg.bounds.get("period", (0.0, np.inf))
    period = float(np.clip(period, lo, hi))
    omega = 2 * np.pi / period
    A, B, _, _, _, names = linearization(pr, ss)
    v = np.array([complex(re, im) for re, im in test.direction]) * control_scales(pr, names, cfg.bounds)
    gx = np.linalg.solve(1j * omega * np.eye(pr.n_x) - A, B @ v)
    sizes = np.maximum(np.abs(ss.x), 1e-3)
    eps = size / max(float(np.max(np.abs(gx) / sizes)), 1e-300)
    durations = np.full(len(levels), period / len(levels))
    s = grid.ranges(durations)
    phase = np.exp(1j * omega * np.asarray(s))
    X = ss.x[:, None] + eps * np.real(gx[:, None] * phase[None, :])
    U = ss.u[:, None] + eps * np.real(v[:pr.n_u, None] * phase[None, :])
    open_states = [i for i, n in enumerate(pr.state_names) if not pr.boundary[n].closes]
    fraction = 0.5
    if pr.switched and ss.T is not None:
        lo, hi = (pr.levels[k] for k in pr.extreme_levels)
        fraction = float(np.clip((ss.T - lo) / (hi - lo), 0.05, 0.95))
    return Guess(durations, X, U, X_end=X[open_states, 0], p=ss.p.copy()), fraction
