"""The state-costate (Hamiltonian) system of a cruise model, by AD from its H.

y = (x, lam) with x = [h_bar, M, gamma] and lam = [lam_h, lam_M, lam_gamma].
C_L is eliminated through H_CL = 0.  H is quadratic in C_L (the drag polar
is), which is checked symbolically, so one Newton step from C_L = 0 gives the
minimizer exactly.  On each bang-bang arc T is a constant, and

    y' = K H_y(y)^T,    K = [[0, I], [-I, 0]]

with the variational matrix K H_yy from the Jacobian of that vector field.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from problems import CruiseModel

N_X = 3
N_Y = 6


def symplectic_K(n: int = N_X) -> np.ndarray:
    """The fundamental symplectic matrix [[0, I], [-I, 0]], shape (2n, 2n)."""
    K = np.zeros((2 * n, 2 * n))
    K[:n, n:] = np.eye(n)
    K[n:, :n] = -np.eye(n)
    return K


class HamiltonianSystem:
    """Reduced Hamiltonian H(y, T) and its derivatives as CasADi Functions.

    Attributes (all casadi.Function unless stated)
    ----------
    rhs : (y[6], T) -> y'[6]
    jac : (y[6], T) -> K H_yy [6x6]
    variational : (z[42], T) -> z'[42] where z = [y; vec(Phi)] (column-major)
    H : (y, T) -> H
    H_T : (y) -> switching function dH/dT
    H_T_grad : (y) -> dH_T/dy [1x6]
    H_yy : (y, T) -> Hessian of the reduced Hamiltonian [6x6]
    control : (y) -> C_L(y)
    H_uu : (y, T) -> Legendre-Clebsch value H_{C_L C_L}
    ell : (y, T) -> running cost (lb/ft)
    f : (y, T) -> x'[3];  f_x : (y, T) -> [3x3];  ell_x : (y, T) -> [1x3]
    """

    def __init__(self, model: CruiseModel):
        self.model = model
        x, u, lam, T = model.x, model.u, model.lam, model.T
        H_full = model.H
        H_u = ca.gradient(H_full, u)
        H_uu = ca.jacobian(H_u, u)
        if not ca.jacobian(H_uu, u).is_zero() and not _numerically_zero(ca.jacobian(H_uu, u),
                                                                       [x, u, lam, T]):
            raise ValueError("H is not quadratic in the control: closed-form elimination fails")
        at_zero = lambda e: ca.substitute(e, u, ca.DM.zeros(u.shape))
        u_star = -at_zero(H_u) / at_zero(H_uu)
        y = ca.vertcat(x, lam)
        H = ca.substitute(H_full, u, u_star)
        H_y = ca.gradient(H, y)
        K = ca.DM(symplectic_K())
        F = ca.mtimes(K, H_y)
        A = ca.jacobian(F, y)
        Phi = ca.SX.sym("Phi", N_Y, N_Y)
        z = ca.vertcat(y, ca.vec(Phi))
        H_T = ca.jacobian(H, T)
        f = ca.substitute(model.f, u, u_star)
        ell = ca.substitute(model.ell, u, u_star)
        self._y, self._T = y, T
        self.ell_y = ca.Function("ell_y", [y, T], [ca.jacobian(ell, y)], ["y", "T"], ["ell_y"])
        self.rhs = ca.Function("hamiltonian_rhs", [y, T], [F], ["y", "T"], ["dy"])
        self.jac = ca.Function("K_H_yy", [y, T], [A], ["y", "T"], ["A"])
        self.variational = ca.Function(
            "variational_rhs", [z, T], [ca.vertcat(F, ca.vec(ca.mtimes(A, Phi)))], ["z", "T"], ["dz"])
        # Augmented flows for shooting: the cost quadrature q' = ell rides along,
        # and with the variational equation also its sensitivity q_y' = ell_y Phi.
        ell_y = ca.jacobian(ell, y)
        q_y = ca.SX.sym("q_y", N_Y)
        q = ca.SX.sym("q")
        self.rhs_with_cost = ca.Function("rhs_with_cost", [ca.vertcat(y, q), T],
                                         [ca.vertcat(F, ell)])
        zc = ca.vertcat(y, ca.vec(Phi), q, q_y)
        self.variational_with_cost = ca.Function(
            "variational_with_cost", [zc, T],
            [ca.vertcat(F, ca.vec(ca.mtimes(A, Phi)), ell, ca.mtimes(ell_y, Phi).T)])
        self.H = ca.Function("H", [y, T], [H], ["y", "T"], ["H"])
        self.H_T = ca.Function("H_T", [y], [H_T], ["y"], ["H_T"])
        self.H_T_grad = ca.Function("H_T_grad", [y], [ca.jacobian(H_T, y)], ["y"], ["dH_T"])
        self.H_y = ca.Function("H_y", [y, T], [H_y.T], ["y", "T"], ["H_y"])
        self.H_yy = ca.Function("H_yy", [y, T], [ca.hessian(H, y)[0]], ["y", "T"], ["H_yy"])
        self.control = ca.Function("C_L", [y], [u_star], ["y"], ["C_L"])
        self.H_uu = ca.Function("H_uu", [y, T], [ca.substitute(H_uu, u, u_star)], ["y", "T"], ["H_uu"])
        self.ell = ca.Function("ell", [y, T], [ell], ["y", "T"], ["ell"])
        self.f = ca.Function("f", [y, T], [f], ["y", "T"], ["f"])
        self.f_x = ca.Function("f_x", [y, T], [ca.substitute(ca.jacobian(model.f, x), u, u_star)],
                               ["y", "T"], ["f_x"])
        self.ell_x = ca.Function("ell_x", [y, T], [ca.substitute(ca.jacobian(model.ell, x), u, u_star)],
                                 ["y", "T"], ["ell_x"])
        self.K = symplectic_K()
        self.integrator = "dop853"   # or "cvodes" (verify/flow.py)

    # Numeric conveniences (numpy in, numpy out).
    def dy(self, y, T) -> np.ndarray:
        return np.asarray(self.rhs(y, T)).ravel()

    def hamiltonian(self, y, T) -> float:
        return float(self.H(y, T))

    def switching(self, y) -> float:
        return float(self.H_T(y))

    def switching_gradient(self, y) -> np.ndarray:
        return np.asarray(self.H_T_grad(y)).ravel()


def _numerically_zero(expr, syms, trials: int = 5) -> bool:
    fun = ca.Function("probe", syms, [expr])
    rng = np.random.default_rng(0)
    for _ in range(trials):
        args = [rng.uniform(0.1, 1.0, s.shape) for s in syms]
        if np.max(np.abs(np.asarray(fun(*args)))) > 1e-12:
            return False
    return True
