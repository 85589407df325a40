"""Multi-arc periodic shooting on the Hamiltonian system (Sec. IV).

Unknowns w = [y(0), Delta_0, ..., Delta_{P-1}]: the state-costate at the
switch into the first arc and the arc lengths.  Conditions:

    y(r_p) - y(0) = 0                      closure (6)
    H_T(y at the start of arc k) = 0       switches (P)
    H(y(0)) - J = 0        (free period)   or  H(y(0)) - H_target = 0

The closure block alone is rank deficient (the two unity eigenvalues of the
monodromy); the switching condition at r = 0 fixes the point on the orbit
and the H condition fixes the orbit in its family, so the stacked Jacobian
has full column rank and the 2n+P+1 by 2n+P system is solved in the least
squares sense (pseudo-inverse, as in the paper) by Gauss-Newton on exact
sensitivities from the variational equation.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from transcription.interrupt import check as check_interrupt
from .flow import integrate_arc
from .hamiltonian import HamiltonianSystem, N_Y


@dataclass
class Orbit:
    """A closed bang-bang extremal of the Hamiltonian system.

    Attributes
    ----------
    y0 : ndarray, shape (6,)
        State-costate at r = 0, just after the switch into arc 0.
    durations : ndarray, shape (P,)
        Arc lengths (scaled range).
    thrust : ndarray, shape (P,)
        Thrust of each arc (lb).
    thrust_levels : list of str
    J : float
        Range-averaged cost (lb/ft).
    H : float
        Hamiltonian, constant along the orbit.
    """

    y0: np.ndarray
    durations: np.ndarray
    thrust: np.ndarray
    thrust_levels: list
    J: float = float("nan")
    H: float = float("nan")
    nodes: np.ndarray | None = None   # (P*K, 6) node states of multiple shooting, or None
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

    y_starts: list          # y at the start of each arc, plus y(r_p) last
    Phis: list              # arc transition matrices (None without variational)
    costs: list
    cost_ys: list
    nfev: int
    dJ: np.ndarray | None = None   # dJ/dw, set with the Jacobian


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

    @property
    def H_row(self) -> int:
        """Row of the H condition in the residual."""
        P = len(self.orbit.thrust)
        n_states = N_Y * (self.orbit.nodes.shape[0] if self.orbit.nodes is not None else 1)
        return n_states + (P if P > 1 else 0)

    def fixed_H_jacobian(self) -> np.ndarray:
        """Jacobian of the fixed-H system (H(y0) - H_target) at the solution."""
        Jac = self.jacobian.copy()
        if self.H_target is None:
            Jac[self.H_row] += self.dJ_dw
        return Jac


def propagate(hs: HamiltonianSystem, y0, durations, thrust, variational: bool, **tol) -> Propagation:
    y = np.asarray(y0, float)
    ys, Phis, costs, cost_ys, nfev = [y], [], [], [], 0
    for length, T in zip(durations, thrust):
        arc = integrate_arc(hs, y, T, length, variational=variational, **tol)
        y = arc.y
        ys.append(y)
        Phis.append(arc.Phi)
        costs.append(arc.cost)
        cost_ys.append(arc.cost_y)
        nfev += arc.nfev
    return Propagation(ys, Phis, costs, cost_ys, nfev)


def residual_and_jacobian(hs: HamiltonianSystem, w: np.ndarray, thrust, H_target=None,
                          anchor=None, want_jacobian=True, period_target=None, **tol):
    """Shooting residual R(w) and its exact Jacobian dR/dw.

    The last condition is H(y0) = J (free period), H(y0) = H_target, or, with
    period_target, the sum of the arc lengths equal to it (a fixed-period orbit).
    """
    P = len(thrust)
    y0, durations = w[:N_Y], w[N_Y:]
    if np.any(durations <= 0):
        raise ValueError("non-positive arc length")
    prop = propagate(hs, y0, durations, thrust, want_jacobian, **tol)
    period = durations.sum()
    Q = sum(prop.costs)
    J = Q / period
    H0 = hs.hamiltonian(y0, thrust[0])
    # H_T is O(nu/a) ~ 1e-4; scaled by the thrust jump it is the jump in H across
    # a switch, so its rows weigh like the others (unscaled, the Jacobian's
    # condition number grows by 1e4 and Gauss-Newton stalls near 1e-6).
    sw_scale = float(np.ptp(thrust)) if P > 1 else 1.0
    R = [prop.y_starts[-1] - y0]
    R.append(np.array([sw_scale * hs.switching(prop.y_starts[k]) for k in range(P)])
             if P > 1 else np.zeros(0))
    if period_target is not None:
        R.append(np.array([period - period_target]))
    else:
        R.append(np.array([H0 - (J if H_target is None else H_target)]))
    if anchor is not None:
        R.append(np.array([y0[anchor[0]] - anchor[1]]))
    R = np.concatenate(R)
    if not want_jacobian:
        return R, None, prop, J, H0
    # Sensitivities of y at each arc start to y0 (G) and to each arc length (S).
    n = N_Y + P
    G = [np.eye(N_Y)]
    for k in range(P):
        G.append(prop.Phis[k] @ G[-1])
    ydot_end = [hs.dy(prop.y_starts[k + 1], thrust[k]) for k in range(P)]

    def dy_dDelta(k, j):
        """d y_start[k] / d Delta_j (zero unless j < k)."""
        if j >= k:
            return np.zeros(N_Y)
        v = ydot_end[j]
        for m in range(j + 1, k):
            v = prop.Phis[m] @ v
        return v

    def row_of(grad_y_at_k, k):
        row = np.zeros(n)
        row[:N_Y] = grad_y_at_k @ G[k]
        for j in range(P):
            row[N_Y + j] = grad_y_at_k @ dy_dDelta(k, j)
        return row

    rows = []
    for i in range(N_Y):
        e = np.zeros(N_Y)
        e[i] = 1.0
        r = row_of(e, P)
        r[i] -= 1.0
        rows.append(r)
    if P > 1:
        for k in range(P):
            rows.append(row_of(sw_scale * hs.switching_gradient(prop.y_starts[k]), k))
    # H(y0) - J: dJ/dw from the quadrature sensitivities.
    dQ = np.zeros(n)
    for k in range(P):
        dQ[:N_Y] += prop.cost_ys[k] @ G[k]
        for j in range(P):
            dQ[N_Y + j] += prop.cost_ys[k] @ dy_dDelta(k, j)
    for j in range(P):
        dQ[N_Y + j] += float(hs.ell(prop.y_starts[j + 1], thrust[j]))
    dJ = dQ / period
    dJ[N_Y:] -= Q / period**2
    rowH = np.zeros(n)
    if period_target is not None:
        rowH[N_Y:] = 1.0
    else:
        rowH[:N_Y] = np.asarray(hs.H_y(y0, thrust[0])).ravel()
        if H_target is None:
            rowH -= dJ
    rows.append(rowH)
    prop.dJ = dJ
    if anchor is not None:
        r = np.zeros(n)
        r[anchor[0]] = 1.0
        rows.append(r)
    return R, np.array(rows), prop, J, H0


def shoot(hs: HamiltonianSystem, y0, durations, thrust, thrust_levels=None, H_target=None,
          tol: float = 1e-13, max_iter: int = 40, period_target=None, **int_tol) -> ShootingResult:
    """Close a bang-bang extremal by Gauss-Newton shooting.

    Parameters
    ----------
    y0 : array_like, shape (6,)
        Guess of y at the switch into arc 0 (e.g. from the direct solution).
    durations : array_like, shape (P,)
        Guess of the arc lengths.
    thrust : array_like, shape (P,)
    H_target : float, optional
        Solve for the orbit with this H instead of the free-period H = J.
    period_target : float, optional
        Solve for the orbit of this period instead (H is then whatever it is).
    tol : float
        Stop when the largest residual is below tol (scaled by the size of y).
    """
    thrust = np.asarray(thrust, float)
    levels = list(thrust_levels) if thrust_levels is not None else [str(t) for t in thrust]
    P = thrust.size
    w = np.concatenate([np.asarray(y0, float), np.asarray(durations, float)])
    anchor = (2, float(w[2])) if P == 1 else None

    def evaluate(v, jacobian):
        R, Jac, prop, J, H0 = residual_and_jacobian(hs, v, thrust, H_target, anchor, jacobian,
                                                    period_target, **int_tol)
        return R, Jac, {"J": J, "H": H0, "dJ": prop.dJ, "nfev": prop.nfev}

    gn = gauss_newton(evaluate, w, P, max(1.0, np.max(np.abs(w[:N_Y]))), tol, max_iter)
    w, extra = gn["w"], gn["extra"]
    orbit = Orbit(w[:N_Y].copy(), w[N_Y:].copy(), thrust.copy(), levels, J=float(extra["J"]),
                  H=float(extra["H"]))
    return ShootingResult(gn["success"], gn["message"], orbit, len(gn["history"]) - 1,
                          gn["history"][-1], gn["history"], gn["nfev"], gn["jacobian"],
                          gn["residual"], extra["dJ"], H_target)


def gauss_newton(evaluate, w, n_arcs: int, scale: float, tol: float, max_iter: int) -> dict:
    """Gauss-Newton with a pseudo-inverse step, shared by single and multiple shooting.

    evaluate(w, jacobian) -> (R, Jac or None, extra dict); it may raise RuntimeError or
    ValueError when the flow cannot be integrated from w.  The last n_arcs entries of w
    are arc lengths and must stay positive.  Full steps are taken, since they converge
    even when the first one raises the residual (the family direction is curved);
    a step is halved only when it cannot be integrated or blows the residual up.
    """
    history, nfev = [], 0
    R = Jac = None
    extra = {"J": float("nan"), "H": float("nan"), "dJ": None}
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


def multiple_residual_and_jacobian(hs: HamiltonianSystem, w: np.ndarray, thrust, K: int,
                                   H_target=None, period_target=None):
    """Multiple shooting: K nodes per arc, w = [node states (P*K x 6, row-major), arc lengths].

    Conditions: continuity from each node to the next (the last to the first closes the
    orbit), H_T = 0 at the node that starts each arc, and the H (or period) condition.
    """
    thrust = np.asarray(thrust, float)
    P = thrust.size
    N = P * K
    Y = w[:N_Y * N].reshape(N, N_Y)
    D = w[N_Y * N:]
    if np.any(D <= 0):
        raise ValueError("non-positive arc length")
    n = w.size
    rows = N_Y * N + (P if P > 1 else 0) + 1
    R = np.zeros(rows)
    Jac = np.zeros((rows, n))
    Q = 0.0
    dQ = np.zeros(n)
    sw_scale = float(np.ptp(thrust)) if P > 1 else 1.0
    for j in range(N):
        k = j // K
        arc = integrate_arc(hs, Y[j], thrust[k], D[k] / K, variational=True)
        jn = (j + 1) % N
        R[N_Y * j:N_Y * j + N_Y] = arc.y - Y[jn]
        Jac[N_Y * j:N_Y * j + N_Y, N_Y * j:N_Y * j + N_Y] += arc.Phi
        Jac[N_Y * j:N_Y * j + N_Y, N_Y * jn:N_Y * jn + N_Y] -= np.eye(N_Y)
        Jac[N_Y * j:N_Y * j + N_Y, N_Y * N + k] = hs.dy(arc.y, thrust[k]) / K
        Q += arc.cost
        dQ[N_Y * j:N_Y * j + N_Y] += arc.cost_y
        dQ[N_Y * N + k] += float(hs.ell(arc.y, thrust[k])) / K
    r = N_Y * N
    if P > 1:
        for k in range(P):
            j = k * K
            R[r + k] = sw_scale * hs.switching(Y[j])
            Jac[r + k, N_Y * j:N_Y * j + N_Y] = sw_scale * hs.switching_gradient(Y[j])
        r += P
    period = D.sum()
    J = Q / period
    dJ = dQ / period
    dJ[N_Y * N:] -= Q / period**2
    H0 = hs.hamiltonian(Y[0], thrust[0])
    if period_target is not None:
        R[r] = period - period_target
        Jac[r, N_Y * N:] = 1.0
    else:
        R[r] = H0 - (J if H_target is None else H_target)
        Jac[r, :N_Y] = np.asarray(hs.H_y(Y[0], thrust[0])).ravel()
        if H_target is None:
            Jac[r] -= dJ
    return R, Jac, J, H0, dJ


def shoot_multiple(hs: HamiltonianSystem, nodes, durations, thrust, thrust_levels=None, K: int = 8,
                   H_target=None, period_target=None, tol: float = 1e-13,
                   max_iter: int = 30) -> ShootingResult:
    """Gauss-Newton multiple shooting, for orbits too unstable for one pass per arc.

    nodes : array_like, shape (P*K, 6)
        Guess of y at the K equally spaced nodes of every arc (the first is the switch).
    """
    thrust = np.asarray(thrust, float)
    levels = list(thrust_levels) if thrust_levels is not None else [str(t) for t in thrust]
    nodes = np.asarray(nodes, float)
    w = np.concatenate([nodes.ravel(), np.asarray(durations, float)])

    def evaluate(v, jacobian):
        R, Jac, J, H0, dJ = multiple_residual_and_jacobian(hs, v, thrust, K, H_target,
                                                           period_target)
        return R, Jac, {"J": J, "H": H0, "dJ": dJ}

    gn = gauss_newton(evaluate, w, thrust.size, max(1.0, np.max(np.abs(nodes))), tol, max_iter)
    w, extra = gn["w"], gn["extra"]
    N = thrust.size * K
    Y = w[:N_Y * N].reshape(N, N_Y)
    orbit = Orbit(Y[0].copy(), w[N_Y * N:].copy(), thrust.copy(), levels, J=float(extra["J"]),
                  H=float(extra["H"]), nodes=Y.copy(), nodes_per_arc=K)
    return ShootingResult(gn["success"], gn["message"] + f" (multiple shooting, {K} nodes per arc)",
                          orbit, len(gn["history"]) - 1, gn["history"][-1], gn["history"], 0,
                          gn["jacobian"], gn["residual"], extra["dJ"], H_target)
