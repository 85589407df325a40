"""Past a fold of the optimum in a parameter: pseudo-arclength continuation of the KKT
conditions of the collocation NLP.

At a fold the optimum meets another extremal of the NLP (a saddle) and the two disappear
as the parameter moves on; solves at fixed values then fail or jump.  The extremals form one
smooth curve through the fold in (solution, parameter), so the curve is followed by its
arclength instead.  On the last member's mesh and arc structure, with its active set held
(equality constraints and active bounds as equalities; inactive ones dropped and watched),
the unknowns are w = (free variables z_F, active multipliers lam_A, u) with u the
parameter in the scale's coordinate, and the equations are

    grad_z (f + lam' g)[F] = 0,    g_A(z) = b_A,    t' (w - w_k) = ds,

solved by Newton's method.  CasADi gives the Hessian of the Lagrangian (assembled node by
node, transcription/hessian.py) and the constraint Jacobian at each value of the parameter;
the parameter enters the problem as a number, so dR/du is a difference of the residuals of
the NLPs built at u and u + eps.  The tangent t solves the same linearization with
t_u = 1 (then normalized, weighted by the NLP's variable scales and with the multipliers
left out); the fold is where t_u changes sign, located by a parabola through u(s) at the
three members around it.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

NEWTON_ITERATIONS = 10
CACHED_NLPS = 6                 # the NLPs at the last few values (u and u + eps per iteration)
ARCLENGTH_MEMBERS = 24          # at most, before and after the fold together
MEMBERS_PAST_FOLD = 4


def _csc(dm) -> sp.csc_matrix:
    r, c = dm.sparsity().get_triplet()
    return sp.csc_matrix((np.asarray(dm.nonzeros(), float), (r, c)), shape=dm.shape)


class KKTCurve:
    """The KKT conditions of one mesh and arc structure as a function of the parameter."""

    def __init__(self, solver, member, scale_coordinate, scale_value):
        from transcription.guess import guess_from_solution
        from transcription.nlp import PeriodicCollocationNLP
        from transcription.run import phase_anchor
        self.solver, self.u_of, self.value_of = solver, scale_coordinate, scale_value
        sol = member.solution
        self.grid, self.levels = sol.grid, list(sol.levels)
        self.values = np.asarray(sol.level_values, float)
        cfg = solver.config(member.value, sol)
        guess = guess_from_solution(self.grid, sol, cfg.problem)
        self.anchor = phase_anchor(cfg.problem, self.grid, guess)
        nlp = PeriodicCollocationNLP(cfg.problem, self.grid, self.values, cfg.bounds,
                                     dict(cfg.solver), warm_start=True, anchor=self.anchor)
        res = nlp.solve(guess)     # this NLP's own multipliers at the member
        if not res.success:
            raise RuntimeError(f"the member's NLP did not solve again on its mesh ({res.status})")
        self.z_scale = np.asarray(nlp.z_scale, float)
        self._cache = {}
        self._active_set(nlp, res)
        self.start = (res.z.copy(), res.lam_g.copy(), self.u_of(member.value))

    def _active_set(self, nlp, res, tol=1e-7) -> None:
        lbx, ubx, lbg, ubg = nlp.lbx, nlp.ubx, nlp.lbg, nlp.ubg
        z, g = res.z, nlp.g_values(res.z)
        sx = np.maximum(np.abs(lbx), 1.0), np.maximum(np.abs(ubx), 1.0)
        at_lo = (np.abs(z - lbx) <= tol * sx[0]) & (res.lam_x < 0)
        at_hi = (np.abs(z - ubx) <= tol * sx[1]) & (res.lam_x > 0)
        self.fixed = (lbx == ubx) | at_lo | at_hi
        self.F = np.nonzero(~self.fixed)[0]
        eq = lbg == ubg
        g_lo = (np.abs(g - lbg) <= tol * np.maximum(np.abs(lbg), 1.0)) & (res.lam_g < 0)
        g_hi = (np.abs(g - ubg) <= tol * np.maximum(np.abs(ubg), 1.0)) & (res.lam_g > 0)
        self.A = np.nonzero(eq | g_lo | g_hi)[0]
        self.upper_g = g_hi[self.A]          # which side of each active row binds
        self.upper_x = at_hi & ~(lbx == ubx)
        self.bounds = (lbx, ubx, lbg, ubg)

    def targets(self, u: float) -> tuple:
        """(the active rows' right-hand sides, the fixed variables' values) of the NLP built at
        u: a parameter may move a bound (a forcing period, a default box)."""
        nlp = self.functions(u)[3]
        b = np.where(self.upper_g, nlp.ubg[self.A], nlp.lbg[self.A])
        x_fixed = np.where(self.upper_x, nlp.ubx, nlp.lbx)[self.fixed]
        return b, x_fixed

    def functions(self, u: float):
        """(f and grad f, g and its Jacobian, triu Hessian of the Lagrangian) at u."""
        key = float(u)
        if key not in self._cache:
            import casadi as ca
            from transcription.hessian import lagrangian_hessian
            from transcription.nlp import PeriodicCollocationNLP
            # Only the problem and the bounds at u are needed: no warm-start file to write.
            cfg = self.solver.config(self.value_of(u), None)
            nlp = PeriodicCollocationNLP(cfg.problem, self.grid, self.values, cfg.bounds,
                                         build_solver=False, scaling=None, anchor=self.anchor)
            N, M = nlp.z.shape[0], nlp.g.shape[0]
            fz = ca.Function("kkt_f", [nlp.z], [nlp.f, ca.gradient(nlp.f, nlp.z)])
            fg = ca.Function("kkt_g", [nlp.z], [nlp.g, ca.jacobian(nlp.g, nlp.z)])
            hess = lagrangian_hessian(nlp, np.ones(N), np.ones(M), 1.0)
            while len(self._cache) >= CACHED_NLPS:      # the oldest first (dicts keep order)
                self._cache.pop(next(iter(self._cache)))
            self._cache[key] = (fz, fg, hess, nlp, cfg)
        return self._cache[key]

    def residual(self, z, lam_A, u, jacobian: bool):
        fz, fg, hess, _, _ = self.functions(u)
        lam = np.zeros(self.bounds[2].size)
        lam[self.A] = lam_A
        f, gf = fz(z)
        g, Jg = fg(z)
        Jg = _csc(Jg)
        grad = np.asarray(gf, float).ravel() + Jg.T @ lam
        b, _ = self.targets(u)
        r = np.concatenate([grad[self.F], np.asarray(g, float).ravel()[self.A] - b])
        if not jacobian:
            return r, float(f)
        Ht = _csc(hess(z, [], 1.0, lam))
        H = (Ht + Ht.T - sp.diags(Ht.diagonal())).tocsc()
        JA = Jg[self.A][:, self.F]
        K = sp.bmat([[H[self.F][:, self.F], JA.T], [JA, None]], format="csc")
        return r, float(f), K

    def negative_curvature(self, z, lam_A, u) -> int | None:
        """Directions of negative curvature of the NLP's reduced Hessian at a KKT point: the
        negative eigenvalues of the KKT matrix less the active constraints (Sylvester's law of
        inertia; the active Jacobian has full row rank).  None for a matrix too large to
        factor densely."""
        _, _, K = self.residual(z, lam_A, u, jacobian=True)
        if K.shape[0] > 4000:
            return None
        ev = np.linalg.eigvalsh(K.toarray())
        tol = 1e-10 * max(np.max(np.abs(ev)), 1.0)
        return int(np.sum(ev < -tol)) - int(self.A.size)

    def dr_du(self, z, lam_A, u, r):
        eps = 1e-7 * max(1.0, abs(u))
        r2, _ = self.residual(z, lam_A, u + eps, jacobian=False)
        return (r2 - r) / eps

    def weights(self) -> np.ndarray:
        """The arclength's metric: free variables in their scales, multipliers left out."""
        return np.concatenate([1.0 / self.z_scale[self.F], np.zeros(self.A.size), [1.0]])

    def tangent(self, z, lam_A, u, direction: float) -> np.ndarray:
        r, _, K = self.residual(z, lam_A, u, jacobian=True)
        ru = self.dr_du(z, lam_A, u, r)
        t = np.concatenate([-spla.spsolve(K, ru), [1.0]])
        t /= np.linalg.norm(self.weights() * t)
        return t * (1.0 if t[-1] * direction > 0 else -1.0)

    def pack(self, z, lam_g, u) -> np.ndarray:
        return np.concatenate([z[self.F], lam_g[self.A], [u]])

    def unpack(self, w, z_ref):
        z, u = z_ref.copy(), float(w[-1])
        z[self.F] = w[:self.F.size]
        z[self.fixed] = self.targets(u)[1]
        return z, w[self.F.size:-1], u

    def correct(self, w_pred, w_k, t, ds, z_ref):
        """Newton on the KKT conditions and the arclength row; (w, iterations) or None."""
        W = self.weights()
        w = w_pred.copy()
        for it in range(1, NEWTON_ITERATIONS + 1):
            z, lam_A, u = self.unpack(w, z_ref)
            r, f, K = self.residual(z, lam_A, u, jacobian=True)
            ru = self.dr_du(z, lam_A, u, r)
            arc = float(np.dot(W * t, W * (w - w_k)) - ds)
            scale = 1.0 + np.max(np.abs(r[:self.F.size])) if it == 1 else scale
            if max(np.max(np.abs(r), initial=0.0), abs(arc)) <= 1e-10 * scale and it > 1:
                return w, it
            M = sp.bmat([[K, sp.csc_matrix(ru[:, None])],
                         [sp.csc_matrix((W * W * t)[None, :-1]), sp.csc_matrix([[W[-1] ** 2 * t[-1]]])]],
                        format="csc")
            step = spla.spsolve(M, -np.concatenate([r, [arc]]))
            if not np.all(np.isfinite(step)):
                return None
            w = w + step
        z, lam_A, u = self.unpack(w, z_ref)
        r, _ = self.residual(z, lam_A, u, jacobian=False)
        return (w, NEWTON_ITERATIONS) if np.max(np.abs(r)) <= 1e-8 * scale else None

    def feasible(self, z, lam_A, u) -> str:
        """'' while the held active set is the right one: inactive bounds hold, active
        inequality multipliers keep their sign (bounds of the NLP built at u)."""
        _, fg, _, nlp, _ = self.functions(u)
        lbx, ubx, lbg, ubg = nlp.lbx, nlp.ubx, nlp.lbg, nlp.ubg
        tol = 1e-9
        if np.any(z[self.F] < lbx[self.F] - tol * np.maximum(np.abs(lbx[self.F]), 1)) or \
                np.any(z[self.F] > ubx[self.F] + tol * np.maximum(np.abs(ubx[self.F]), 1)):
            return "a variable left its bounds (the active set changes)"
        g = np.asarray(fg(z)[0], float).ravel()
        inactive = np.setdiff1d(np.arange(g.size), self.A)
        if np.any(g[inactive] < lbg[inactive] - 1e-9) or np.any(g[inactive] > ubg[inactive] + 1e-9):
            return "an inactive constraint became active"
        ineq = lbg[self.A] != ubg[self.A]
        if np.any(ineq & (lam_A * np.where(self.upper_g, 1, -1) < 0)):
            return "an active constraint's multiplier changed sign"
        return ""


def _member_from_kkt(curve: KKTCurve, z, lam_A, u, index: int, ds: float, iterations: int):
    """A ParameterMember (status stationary) from a KKT point of the curve."""
    from core.records import RunRecord
    from transcription.run import solution_of
    from .members import ParameterMember
    fz, fg, _, nlp, cfg = curve.functions(u)
    lam_g = np.zeros(curve.bounds[2].size)
    lam_g[curve.A] = lam_A
    f, gf = fz(z)
    Jg = _csc(fg(z)[1])
    lam_x = np.zeros(z.size)
    lam_x[curve.fixed] = -(np.asarray(gf, float).ravel() + Jg.T @ lam_g)[curve.fixed]
    res = nlp.result(z, lam_g, lam_x, float(f), {"success": True, "return_status":
                                                 "KKT point by pseudo-arclength"}, 0.0)
    res.status, res.iterations = "stationary", iterations
    period_fixed = "period" in cfg.bounds and cfg.bounds["period"][0] == cfg.bounds["period"][1]
    record = RunRecord(source="pseudo-arclength", guess="pseudo-arclength", iterations=iterations,
                       period_fixed=bool(period_fixed), mesh_controls=cfg.mesh_controls,
                       active_bounds=tuple(res.active_bounds),
                       bounds={k: tuple(v) for k, v in cfg.bounds.items()}, solver=dict(cfg.solver))
    sol = solution_of(cfg, curve.grid, curve.levels, curve.values, res, record)
    design = {n: float(v) for n, v in zip(cfg.problem.design_names, res.p)}
    from .members import structure_of
    structure = structure_of({"structure": [{"level": lv} for lv in curve.levels],
                              "active_bounds": res.active_bounds})
    return ParameterMember(index, float(curve.value_of(u)), float(f), float(np.sum(res.durations)),
                           design, "stationary", structure, list(res.active_bounds),
                           int(curve.grid.n), float("nan"), float(ds), "arclength",
                           solution=sol, problem=cfg.problem)


def _fold_location(us: list, ss: list) -> float:
    """The turning point of u(s): u at the vertex of the parabola through the last three
    points (the middle one's u if they are collinear)."""
    a, b, c = np.polyfit(np.asarray(ss[-3:]), np.asarray(us[-3:]), 2)
    if a == 0:
        return float(us[-2])
    s_star = -b / (2 * a)
    return float(np.polyval([a, b, c], s_star))


def pass_fold(solver, trace, direction: float, checkpoint, why: str) -> str:
    """Follow the branch by arclength from the last member; a stop reason if a fold was
    found and passed, '' if not (the caller then stops with its own reason)."""
    s, last = trace.settings, trace.members[-1]
    trace.log(f"    solves fail near {s.parameter} = {last.value:.10g} ({why}): following the "
              "branch by pseudo-arclength")
    try:
        curve = KKTCurve(solver, last, s.coordinate, s.value)
        z_ref, lam_g, u = curve.start
        last.negative_curvature = curve.negative_curvature(z_ref, lam_g[curve.A], u)
        w = curve.pack(z_ref, lam_g, u)
        t = curve.tangent(z_ref, lam_g[curve.A], u, direction)
    except (RuntimeError, ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        trace.log(f"    pseudo-arclength could not start: {exc}")
        return ""
    ds, arc, us, ss, t_signs, past = s.min_step * 4, 0.0, [u], [0.0], [np.sign(t[-1])], None
    fold, accepted = None, 0
    while accepted < ARCLENGTH_MEMBERS:
        got = curve.correct(w + ds * t, w, t, ds, z_ref)
        if got is None:
            ds /= 2
            if ds < s.min_step / 64:
                break
            continue
        accepted += 1
        w_new, iterations = got
        z, lam_A, u_new = curve.unpack(w_new, z_ref)
        bad = curve.feasible(z, lam_A, u_new)
        if bad:
            trace.log(f"    pseudo-arclength stops: {bad}")
            break
        arc += ds
        t_new = curve.tangent(z, lam_A, u_new, 1.0)
        if np.dot(curve.weights() ** 2 * t_new, t) < 0:
            t_new = -t_new            # keep going the same way along the curve
        m = _member_from_kkt(curve, z, lam_A, u_new, len(trace.members), ds, iterations)
        m.negative_curvature = curve.negative_curvature(z, lam_A, u_new)
        trace.add(m, checkpoint)
        if fold is None and (u_new - s.coordinate(s.to)) * direction >= 0:
            return (f"reached {s.parameter} = {s.to:g} by pseudo-arclength (to {s.parameter} = "
                    f"{m.value:.10g}: the members past the direct solves are stationary points)")
        us.append(u_new)
        ss.append(arc)
        if fold is None and np.sign(t_new[-1]) != t_signs[0] and len(us) >= 3:
            fold = s.value(_fold_location(us, ss))
            trace.folds.append(fold)
            trace.events.append({"kind": "fold", "between": [m.index - 1, m.index],
                                 "values": [trace.members[-2].value, m.value],
                                 "detail": f"the branch turns back at {s.parameter} = {fold:.10g}"})
            trace.log(f"    fold at {s.parameter} = {fold:.10g}")
            past = 0
        elif past is not None:
            past += 1
        if past is not None and past >= MEMBERS_PAST_FOLD:
            break
        w, t = w_new, t_new
        if iterations <= 3:
            ds = min(ds * 1.5, s.largest_step)
    if fold is None:
        return ""
    return (f"passed a fold at {s.parameter} = {fold:.10g}: the optimum turns back there, and "
            f"{s.parameter} = {s.to:g} is not reached on this branch (the members beyond the fold "
            "are stationary points of the NLP, verified as such)")
