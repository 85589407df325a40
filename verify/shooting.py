"""Multi-arc shooting on the Hamiltonian system (Sec. IV), for any problem's boundary conditions.

Unknowns w = [y(0), Delta_0, ..., Delta_{P-1}]: the state-costate at the
switch into the first arc and the arc lengths.  Conditions:

    bc(y(0), y(s_p), s_p) = 0             boundary rows (boundary.py; y(s_p) - y(0)
                                          for a periodic problem)
    H_T(y at the start of arc k) = 0      switches (every arc that starts with a change of
                                          level: all P when P > 1, one fewer for a wrapped
                                          list whose last arc continues the first)
    H(y(0)) - H_free = 0   (free period, H_free = J without a Mayer term)
           or  H(y(0)) - H_target = 0,  or  s_p - period_target = 0
    y_k(0) - value = 0                    phase anchor (one arc, no fixed start)

For a periodic orbit the closure block alone is rank deficient (the two
unity eigenvalues of the monodromy); the switching condition at r = 0 fixes
the point on the orbit and the H condition fixes the orbit in its family, so
the stacked Jacobian has full column rank and the system is solved in the
least-squares sense (pseudo-inverse, as in the paper) by Gauss-Newton on
exact sensitivities from the variational equation.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.interrupt import check as check_interrupt
from .boundary import boundary_conditions
from .flow import integrate_arc
from .hamiltonian import HamiltonianSystem


@dataclass
class Orbit:
    """A closed extremal of the Hamiltonian system.

    Attributes
    ----------
    y0 : ndarray, shape (n_y,)
        State-costate at s = 0, just after the switch into arc 0.
    durations : ndarray, shape (P,)
        Arc lengths.
    level_values : ndarray, shape (P,)
        The switched symbol on each arc.
    levels : list of str
    J : float
        The objective.
    H : float
        Hamiltonian, constant along the orbit.
    """

    y0: np.ndarray
    durations: np.ndarray
    level_values: np.ndarray
    levels: list
    J: float = float("nan")
    H: float = float("nan")
    nodes: np.ndarray | None = None   # (P*K, n_y) node states of multiple shooting, or None
    nodes_per_arc: int = 1

    @property
    def period(self) -> float:
        return float(np.sum(self.durations))

    @property
    def switch_ranges(self) -> np.ndarray:
        """Ranges of the switches at the ends of arcs 0..P-2, shape (P-1,)."""
        return np.cumsum(self.durations)[:-1]


@dataclass
class Propagation:
    """One pass around the orbit: arc-start points, transitions and costs."""

    y_starts: list          # y at the start of each arc, plus y(s_p) last
    Phis: list              # arc transition matrices (None without variational)
    costs: list
    cost_ys: list
    nfev: int
    dJ: np.ndarray | None = None       # dJ/dw, set with the Jacobian
    dH_free: np.ndarray | None = None  # d(H_free)/dw, likewise


@dataclass
class ShootingResult:
    """Outcome of shooting (SciPy-style result object)."""

    success: bool
    message: str
    orbit: Orbit
    iterations: int
    residual_norm: float
    history: list = field(default_factory=list)
    nfev: int = 0
    jacobian: np.ndarray | None = None
    residual: np.ndarray | None = None
    dJ_dw: np.ndarray | None = None
    H_target: float | None = None
    dH_free_dw: np.ndarray | None = None
    n_y: int = 6

    @property
    def H_row(self) -> int:
        """Row of the H condition in the residual."""
        n_nodes = self.orbit.nodes.shape[0] if self.orbit.nodes is not None else 1
        return self.n_y * n_nodes + len(switch_arcs(self.orbit.level_values))

    def fixed_H_jacobian(self) -> np.ndarray:
        """Jacobian of the fixed-H system (H(y0) - H_target) at the solution."""
        Jac = self.jacobian.copy()
        if self.H_target is None:
            Jac[self.H_row] += self.dH_free_dw
        return Jac


def propagate(hs: HamiltonianSystem, y0, durations, values, variational: bool, **tol) -> Propagation:
    y = np.asarray(y0, float)
    ys, Phis, costs, cost_ys, nfev = [y], [], [], [], 0
    for length, T in zip(durations, values):
        arc = integrate_arc(hs, y, T, length, variational=variational, **tol)
        y = arc.y
        ys.append(y)
        Phis.append(arc.Phi)
        costs.append(arc.cost)
        cost_ys.append(arc.cost_y)
        nfev += arc.nfev
    return Propagation(ys, Phis, costs, cost_ys, nfev)


def switch_arcs(values) -> list:
    """The arcs that start with a switch: where the level changes from the previous arc
    (cyclically).  None for one arc; all but the first for a wrapped list."""
    P = len(values)
    return [k for k in range(P) if P > 1 and values[k] != values[k - 1]]


def switch_scale(values) -> float:
    """H_T scaled by the level jump is the jump in H across a switch, so its rows weigh like
    the others (for the cruise, unscaled, the Jacobian's condition number grows by 1e4 and
    Gauss-Newton stalls near 1e-6)."""
    return float(np.ptp(values)) if len(values) > 1 else 1.0


def default_anchor(hs: HamiltonianSystem, y0, values):
    """(index, value) fixing the phase of a single-arc orbit with no fixed start, or None."""
    if len(values) > 1 or boundary_conditions(hs).fixes_phase:
        return None
    rate = np.abs(hs.dy(y0, values[0])[:hs.problem.n_x]) / np.maximum(np.abs(y0[:hs.problem.n_x]), 1.0)
    k = int(np.argmax(rate))
    return (k, float(y0[k]))


def _sensitivities(prop: Propagation, hs, values, P: int):
    """G[k] = dy_start[k]/dy0 and a function dy_start[k]/dDelta_j."""
    G = [np.eye(hs.n_y)]
    for k in range(P):
        G.append(prop.Phis[k] @ G[-1])
    ydot_end = [hs.dy(prop.y_starts[k + 1], values[k]) for k in range(P)]

    def dy_dDelta(k, j):
        """d y_start[k] / d Delta_j (zero unless j < k)."""
        if j >= k:
            return np.zeros(hs.n_y)
        v = ydot_end[j]
        for m in range(j + 1, k):
            v = prop.Phis[m] @ v
        return v
    return G, dy_dDelta


def _cost_derivatives(prop, hs, values, G, dy_dDelta, P, Q, period, mayer):
    """dJ/dw and dH_free/dw, with J = mayer + Q/s_p and H_free = Q/s_p - psi."""
    n = hs.n_y + P
    dQ = np.zeros(n)
    for k in range(P):
        dQ[:hs.n_y] += prop.cost_ys[k] @ G[k]
        for j in range(P):
            dQ[hs.n_y + j] += prop.cost_ys[k] @ dy_dDelta(k, j)
    for j in range(P):
        dQ[hs.n_y + j] += float(hs.ell(prop.y_starts[j + 1], values[j]))
    return _mayer_derivatives(dQ, Q, period, mayer, hs.n_y, hs.n_y)


def _mayer_derivatives(dQ, Q, period, mayer, n_y, first_arc) -> tuple:
    """dJ/dw and dH_free/dw from dQ/dw: J = mayer + Q/s_p, H_free = Q/s_p - psi; y(0) is
    w[:n_y] and the arc lengths start at w[first_arc]."""
    d_avg = dQ / period
    d_avg[first_arc:] -= Q / period**2
    dJ, dH = d_avg.copy(), d_avg.copy()
    dJ[:n_y] += mayer["phi_y"]
    dJ[first_arc:] += mayer["phi_s"]
    dH[:n_y] -= mayer["psi_y"]
    dH[first_arc:] -= mayer["psi_s"]
    return dJ, dH


def residual_and_jacobian(hs: HamiltonianSystem, w: np.ndarray, values, H_target=None,
                          anchor=None, want_jacobian=True, period_target=None, **tol):
    """Shooting residual R(w) and its exact Jacobian dR/dw.

    The last condition is H(y0) = H_free (free period), H(y0) = H_target, or, with
    period_target, the sum of the arc lengths equal to it (a fixed-period orbit).
    Returns (R, Jac, prop, J, H0).
    """
    n_y = hs.n_y
    y0, durations = w[:n_y], w[n_y:]
    if np.any(durations <= 0):
        raise ValueError("non-positive arc length")
    bc = boundary_conditions(hs)
    prop = propagate(hs, y0, durations, values, want_jacobian, **tol)
    period = durations.sum()
    Q = sum(prop.costs)
    mayer = bc.mayer(y0, period)
    J = mayer["phi"] + Q / period
    H0 = hs.hamiltonian(y0, values[0])
    sw = switch_scale(values)
    r_bc, B0, BE, Bs = bc.evaluate(y0, prop.y_starts[-1], period)
    R = [r_bc, np.array([sw * hs.switching(prop.y_starts[k], values[k]) for k in switch_arcs(values)])]
    if period_target is not None:
        R.append(np.array([period - period_target]))
    else:
        R.append(np.array([H0 - (Q / period - mayer["psi"] if H_target is None else H_target)]))
    if anchor is not None:
        R.append(np.array([y0[anchor[0]] - anchor[1]]))
    R = np.concatenate(R)
    if not want_jacobian:
        return R, None, prop, J, H0
    Jac = _jacobian(hs, prop, values, (B0, BE, Bs), sw, y0, Q, period, mayer, H_target,
                    period_target, anchor)
    return R, Jac, prop, J, H0


def _jacobian(hs, prop, values, bc_jac, sw, y0, Q, period, mayer, H_target, period_target, anchor):
    """dR/dw from the arc transitions: boundary rows, switch rows, the H row, the anchor."""
    P, n_y = len(values), hs.n_y
    B0, BE, Bs = bc_jac
    G, dy_dDelta = _sensitivities(prop, hs, values, P)

    def row_of(grad_y_at_k, k):
        return np.concatenate([grad_y_at_k @ G[k], [grad_y_at_k @ dy_dDelta(k, j) for j in range(P)]])

    rows = [np.hstack([B0 + BE @ G[P], np.column_stack([BE @ dy_dDelta(P, j) for j in range(P)])
                       + Bs[:, None]])]
    rows += [row_of(sw * hs.switching_gradient(prop.y_starts[k], values[k]), k)[None, :]
             for k in switch_arcs(values)]
    prop.dJ, prop.dH_free = _cost_derivatives(prop, hs, values, G, dy_dDelta, P, Q, period, mayer)
    rows.append(_H_row(hs, y0, values[0], prop.dH_free, n_y, P, H_target, period_target)[None, :])
    if anchor is not None:
        r = np.zeros((1, n_y + P))
        r[0, anchor[0]] = 1.0
        rows.append(r)
    return np.vstack(rows)


def _H_row(hs, y0, T0, dH, n_y, P, H_target, period_target) -> np.ndarray:
    """The gradient of the last condition: the period, H - H_target, or H - H_free."""
    row = np.zeros(n_y + P)
    if period_target is not None:
        row[n_y:] = 1.0
        return row
    row[:n_y] = np.asarray(hs.H_y(y0, T0)).ravel()
    if H_target is None:
        row -= dH
    return row


def shoot(hs: HamiltonianSystem, y0, durations, values, levels=None, H_target=None,
          tol: float = 1e-13, max_iter: int = 40, period_target=None, progress=None,
          **int_tol) -> ShootingResult:
    """Close an extremal by Gauss-Newton shooting.

    Parameters
    ----------
    y0 : array_like, shape (n_y,)
        Guess of y at the switch into arc 0 (e.g. from the direct solution).
    durations : array_like, shape (P,)
        Guess of the arc lengths.
    values : array_like, shape (P,)
        The switched symbol on each arc.
    H_target : float, optional
        Solve for the orbit with this H instead of the free-period one.
    period_target : float, optional
        Solve for the orbit of this period instead (H is then whatever it is).
    tol : float
        Stop when the largest residual is below tol (scaled by the size of y).
    """
    values = np.asarray(values, float)
    levels = list(levels) if levels is not None else [str(t) for t in values]
    P, n_y = values.size, hs.n_y
    w = np.concatenate([np.asarray(y0, float), np.asarray(durations, float)])
    anchor = default_anchor(hs, w[:n_y], values)

    def evaluate(v, jacobian):
        R, Jac, prop, J, H0 = residual_and_jacobian(hs, v, values, H_target, anchor, jacobian,
                                                    period_target, **int_tol)
        return R, Jac, {"J": J, "H": H0, "dJ": prop.dJ, "dH": prop.dH_free, "nfev": prop.nfev}

    gn = gauss_newton(evaluate, w, P, max(1.0, np.max(np.abs(w[:n_y]))), tol, max_iter, progress)
    w, extra = gn["w"], gn["extra"]
    orbit = Orbit(w[:n_y].copy(), w[n_y:].copy(), values.copy(), levels, J=float(extra["J"]),
                  H=float(extra["H"]))
    return ShootingResult(gn["success"], gn["message"], orbit, len(gn["history"]) - 1,
                          gn["history"][-1], gn["history"], gn["nfev"], gn["jacobian"],
                          gn["residual"], extra["dJ"], H_target, extra.get("dH"), n_y)


def gauss_newton(evaluate, w, n_arcs: int, scale: float, tol: float, max_iter: int,
                 progress=None) -> dict:
    """Gauss-Newton with a pseudo-inverse step, shared by single and multiple shooting.

    evaluate(w, jacobian) -> (R, Jac or None, extra dict); it may raise RuntimeError or
    ValueError when the flow cannot be integrated from w.  The last n_arcs entries of w
    are arc lengths and must stay positive.  Full steps are taken, since they converge
    even when the first one raises the residual (the family direction is curved);
    a step is halved only when it cannot be integrated or blows the residual up.
    progress(text), if given, hears of every iteration.
    """
    history, nfev = [], 0
    R = Jac = None
    extra = {"J": float("nan"), "H": float("nan"), "dJ": None, "dH": None}
    message, success = "maximum iterations reached", False
    for it in range(max_iter + 1):
        check_interrupt()
        try:
            R, Jac, extra = evaluate(w, True)
        except (RuntimeError, ValueError) as exc:
            check_interrupt()
            message = f"diverged: {exc}"
            history.append(float("inf"))
            break
        nfev += extra.get("nfev", 0)
        norm = float(np.max(np.abs(R)))
        history.append(norm)
        if it > 1 and norm > history[-2] > history[-3]:
            # A full step may raise the residual once (the family direction is curved: an H
            # target 5e-4 away on the cruise goes 5e-4 -> 0.16 -> converged), not twice in a
            # row: then the flow from y(0) is too unstable for one pass (the glider's loiter:
            # 0.78 -> 7.7 -> 650 -> ..., minutes of runaway arcs), and multiple shooting is
            # the caller's next try.
            message = f"diverging: residual {norm:.2e} after {history[-3]:.2e}, {history[-2]:.2e}"
            break
        if progress is not None:
            progress(f"shooting iteration {it}: residual {norm:.2e} (tolerance {tol * scale:.1e})")
        if norm <= tol * scale:
            success, message = True, "converged"
            break
        if it == max_iter:
            break
        step = -np.linalg.lstsq(Jac, R, rcond=None)[0]
        alpha, accepted = 1.0, False
        for _ in range(12):
            trial = w + alpha * step
            if np.all(trial[-n_arcs:] > 0):
                try:
                    Rt = evaluate(trial, False)[0]
                    if np.all(np.isfinite(Rt)) and np.max(np.abs(Rt)) < max(1e3 * norm, 1e-8):
                        accepted = True
                        break
                except (RuntimeError, ValueError):
                    check_interrupt()
            alpha *= 0.5
        if not accepted:
            message = "no step along the Gauss-Newton direction could be integrated"
            break
        w = trial
        if np.max(np.abs(alpha * step)) <= 1e-15 * scale:
            message = "step below round-off before the residual met the tolerance"
            R, Jac, extra = evaluate(w, True)
            history.append(float(np.max(np.abs(R))))
            break
    return {"w": w, "success": success, "message": message, "history": history, "nfev": nfev,
            "jacobian": Jac, "residual": R, "extra": extra}


def multiple_residual_and_jacobian(hs: HamiltonianSystem, w: np.ndarray, values, K: int,
                                   H_target=None, period_target=None):
    """Multiple shooting: K nodes per arc, w = [node states (P*K x n_y, row-major), arc lengths].

    Conditions: continuity from each node to the next, the boundary rows between the
    first node and the end of the last piece, H_T = 0 at the node that starts each arc,
    and the H (or period) condition.  Returns (R, Jac, J, H0, dJ, dH_free).
    """
    values = np.asarray(values, float)
    P, n_y = values.size, hs.n_y
    N = P * K
    Y = w[:n_y * N].reshape(N, n_y)
    D = w[n_y * N:]
    if np.any(D <= 0):
        raise ValueError("non-positive arc length")
    bc = boundary_conditions(hs)
    switches = switch_arcs(values)
    rows = n_y * N + len(switches) + 1
    R, Jac = np.zeros(rows), np.zeros((rows, w.size))
    Q, dQ = 0.0, np.zeros(w.size)
    period = D.sum()
    for j in range(N):
        k = j // K
        arc = integrate_arc(hs, Y[j], values[k], D[k] / K, variational=True)
        blk = slice(n_y * j, n_y * j + n_y)
        d_len = hs.dy(arc.y, values[k]) / K
        if j < N - 1:
            R[blk] = arc.y - Y[j + 1]
            Jac[blk, blk] += arc.Phi
            Jac[blk, n_y * (j + 1):n_y * (j + 2)] -= np.eye(n_y)
            Jac[blk, n_y * N + k] = d_len
        else:
            r_bc, B0, BE, Bs = bc.evaluate(Y[0], arc.y, period)
            R[blk] = r_bc
            Jac[blk, blk] += BE @ arc.Phi
            Jac[blk, 0:n_y] += B0
            Jac[blk, n_y * N + k] += BE @ d_len
            Jac[blk, n_y * N:] += Bs[:, None]
        Q += arc.cost
        dQ[blk] += arc.cost_y
        dQ[n_y * N + k] += float(hs.ell(arc.y, values[k])) / K
    r = n_y * N
    sw = switch_scale(values)
    for i, k in enumerate(switches):
        j = k * K
        R[r + i] = sw * hs.switching(Y[j], values[k])
        Jac[r + i, n_y * j:n_y * j + n_y] = sw * hs.switching_gradient(Y[j], values[k])
    r += len(switches)
    mayer = bc.mayer(Y[0], period)
    J = mayer["phi"] + Q / period
    dJ, dH = _mayer_derivatives(dQ, Q, period, mayer, n_y, n_y * N)
    H0 = hs.hamiltonian(Y[0], values[0])
    if period_target is not None:
        R[r] = period - period_target
        Jac[r, n_y * N:] = 1.0
    else:
        R[r] = H0 - (Q / period - mayer["psi"] if H_target is None else H_target)
        Jac[r, :n_y] = np.asarray(hs.H_y(Y[0], values[0])).ravel()
        if H_target is None:
            Jac[r] -= dH
    return R, Jac, J, H0, dJ, dH


def shoot_multiple(hs: HamiltonianSystem, nodes, durations, values, levels=None, K: int = 8,
                   H_target=None, period_target=None, tol: float = 1e-13,
                   max_iter: int = 30, progress=None) -> ShootingResult:
    """Gauss-Newton multiple shooting, for orbits too unstable for one pass per arc.

    nodes : array_like, shape (P*K, n_y)
        Guess of y at the K equally spaced nodes of every arc (the first is the switch).
    """
    values = np.asarray(values, float)
    levels = list(levels) if levels is not None else [str(t) for t in values]
    nodes = np.asarray(nodes, float)
    n_y = hs.n_y
    w = np.concatenate([nodes.ravel(), np.asarray(durations, float)])

    def evaluate(v, jacobian):
        R, Jac, J, H0, dJ, dH = multiple_residual_and_jacobian(hs, v, values, K, H_target,
                                                               period_target)
        return R, Jac, {"J": J, "H": H0, "dJ": dJ, "dH": dH}

    gn = gauss_newton(evaluate, w, values.size, max(1.0, np.max(np.abs(nodes))), tol, max_iter,
                      progress)
    w, extra = gn["w"], gn["extra"]
    N = values.size * K
    Y = w[:n_y * N].reshape(N, n_y)
    orbit = Orbit(Y[0].copy(), w[n_y * N:].copy(), values.copy(), levels, J=float(extra["J"]),
                  H=float(extra["H"]), nodes=Y.copy(), nodes_per_arc=K)
    return ShootingResult(gn["success"], gn["message"] + f" (multiple shooting, {K} nodes per arc)",
                          orbit, len(gn["history"]) - 1, gn["history"][-1], gn["history"], 0,
                          gn["jacobian"], gn["residual"], extra["dJ"], H_target, extra.get("dH"), n_y)
