"""The state-costate (Hamiltonian) system of a PeriodicProblem, by AD from its H.

y = (x, p, lam, lam_p): the states, the design parameters as states with zero
dynamics, and their costates.  The smooth controls are eliminated through
H_u = 0: in closed form when H is quadratic in u (checked; one exact Newton
step from u = 0, as for the cruise's drag polar), otherwise by Newton's
method inside the right-hand side, with derivatives by the implicit
function theorem (CasADi's rootfinder).  On each arc the switched symbol T
is a constant, and

    y' = K H_y(y)^T,    K = [[0, I], [-I, 0]]

with the variational matrix K H_yy from the Jacobian of that vector field.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from problems import PeriodicProblem
from .implicit_control import ControlSolver, Pointwise, control_rate, polished
from .integrators import Integrators


def symplectic_K(n: int) -> np.ndarray:
    """The fundamental symplectic matrix [[0, I], [-I, 0]], shape (2n, 2n)."""
    K = np.zeros((2 * n, 2 * n))
    K[:n, n:] = np.eye(n)
    K[n:, :n] = -np.eye(n)
    return K


def _numerically_zero(expr, syms, trials: int = 5) -> bool:
    fun = ca.Function("probe", syms, [expr])
    rng = np.random.default_rng(0)
    for _ in range(trials):
        args = [rng.uniform(0.1, 1.0, s.shape) for s in syms]
        if np.max(np.abs(np.asarray(fun(*args)))) > 1e-12:
            return False
    return True


def is_quadratic_in(H, u, syms) -> bool:
    if u.numel() == 0:
        return True
    third = ca.jacobian(ca.vec(ca.hessian(H, u)[0]), u)
    return third.is_zero() or _numerically_zero(third, syms)


class HamiltonianSystem:
    """Reduced Hamiltonian H(y, T) and its derivatives as CasADi Functions.

    Attributes
    ----------
    n_x, n_y : int
        Size of the (augmented) state (x, p) and of y = (x, p, lam, lam_p).
    elimination : {"closed form", "newton", "none"}
    rhs : (y, T) -> y'
    jac : (y, T) -> K H_yy
    rhs_with_cost : (z, T) -> z' with z = [y; cost; aux]
    variational_with_cost : (z, T) -> z' with z = [y; vec(Phi) (column-major); cost;
        d cost/dy(0); aux]; aux is the carried implicit control (n_aux entries, none in
        closed form)
    H : (y, T) -> H;  H_T : (y) -> dH/dT;  H_T_grad : (y) -> dH_T/dy
    H_y : (y, T) -> H_y;  control : (y, T) -> u*(y);  H_uu : (y, T) -> H_uu at u*
    ell, f, f_x, ell_x : the running cost, the (augmented) dynamics and their x-Jacobians
    """

    @property
    def integrator(self) -> str:
        """The name of the system's integrator (verify/integrators.py METHODS)."""
        return self.integrators.method

    @integrator.setter
    def integrator(self, name: str) -> None:
        self.integrators.method = name

    def __init__(self, problem: PeriodicProblem, control_guess=None, elimination: str = "auto",
                 control_samples=None):
        """control_guess: where Newton's method starts when nothing better is known;
        control_samples: (Y, U), y and u where the control is known (the direct solution's
        nodes), the starts of Newton's method by nearest neighbour; elimination="newton"
        forces the Newton path even for a quadratic H (a test of it)."""
        self.problem = problem
        pr = problem
        self.n_x = pr.n_x + pr.n_p
        self.n_y = 2 * self.n_x
        self.n_design = pr.n_p
        self.lam_p = ca.SX.sym("lam_p", pr.n_p)
        self._x = ca.vertcat(pr.x, pr.p)
        self._lam = ca.vertcat(pr.lam, self.lam_p)
        self._y = ca.vertcat(self._x, self._lam)
        self._f = ca.vertcat(pr.f, ca.SX.zeros(pr.n_p))
        self._H = pr.ell + ca.dot(self._lam, self._f)
        self.K = symplectic_K(self.n_x)
        syms = [self._y, pr.u, pr.T]
        if elimination not in ("auto", "newton"):
            raise ValueError(f"elimination must be auto or newton, got {elimination!r}")
        self.n_aux = 0
        if elimination == "auto" and is_quadratic_in(self._H, pr.u, syms):
            self._closed_form()
        else:
            self._newton(control_guess, control_samples)
        self.integrators = Integrators(self)
        # The problem's own size of J (the NLP's objective scale), a floor of the scale that
        # H = J and H's constancy are judged at when J is ~0 (set by verify.api.system_for).
        self.J_scale = 0.0
        shift = np.concatenate([pr.shift_vector(), np.zeros(pr.n_p)])
        self.y_shift = np.concatenate([shift, np.zeros(self.n_x)])

    # -- control elimination --------------------------------------------------------------
    def _closed_form(self):
        pr, H, u = self.problem, self._H, self.problem.u
        self.elimination = "closed form" if pr.n_u else "none"
        if pr.n_u:
            at_zero = lambda e: ca.substitute(e, u, ca.DM.zeros(u.shape))
            H_u, H_uu = ca.gradient(H, u), ca.hessian(H, u)[0]
            # One Newton step from u = 0 is exact for a quadratic H.
            u_star = -at_zero(H_u) / at_zero(H_uu) if pr.n_u == 1 else \
                -ca.solve(at_zero(H_uu), at_zero(H_u))
        else:
            u_star = ca.SX(0, 1)
        sub = lambda e: ca.substitute(e, u, u_star) if pr.n_u else e
        self._build(sub, u_star)

    def _newton(self, control_guess, control_samples):
        """u*(y, T) implicit (implicit_control.py): carried along the flow and polished by
        Newton in every evaluation; pointwise, by damped Newton from the nearest known u."""
        pr, H, u = self.problem, self._H, self.problem.u
        self.elimination = "newton"
        self.n_aux = pr.n_u
        self.controls = ControlSolver(self._y, u, pr.T, H, control_samples, control_guess)
        u2 = polished(H, u)
        self._build(lambda e: ca.substitute(e, u, u2), u2, carried=u)

    def initial_aux(self, y0, T, guess=None) -> np.ndarray:
        """The carried states at an arc's start: u*(y0) (nothing for a closed-form control)."""
        if not self.n_aux:
            return np.zeros(0)
        return self.controls.solve(np.asarray(y0, float), T, guess)[:, 0]

    def _build(self, sub, u_star, carried=None):
        """Every function of the reduced system, from the full expressions and u*.  With a
        carried control (the Newton path) the expressions are of (y, u, T): each function of
        (y, T) solves for u first (implicit_control.Pointwise), and the integrated state
        carries u last, with its rate, so y, Phi and the cost keep their places in z."""
        pr = self.problem
        y, T = self._y, pr.T

        def fun(name, expr, out="out"):
            if carried is None:
                return ca.Function(name, [y, T], [expr], ["y", "T"], [out])
            return Pointwise(ca.Function(name, [y, carried, T], [expr]), self.controls)
        # Envelope theorem: at u* the total y-gradient is the partial one (H_u = 0).
        F_raw = ca.mtimes(ca.DM(self.K), ca.gradient(self._H, self._y))
        H_y, F = sub(ca.gradient(self._H, self._y)), sub(F_raw)
        A = ca.jacobian(F, y)
        ell = sub(pr.ell)
        H_T = sub(ca.jacobian(self._H, pr.T))
        self.rhs = fun("hamiltonian_rhs", F, "dy")
        self.jac = fun("K_H_yy", A, "A")
        Phi, q, q_y = ca.SX.sym("Phi", self.n_y, self.n_y), ca.SX.sym("q"), ca.SX.sym("q_y", self.n_y)
        aux_in, aux_rate = (carried, sub(control_rate(self._H, pr.u, y, F_raw))) \
            if carried is not None else (ca.SX(0, 1), ca.SX(0, 1))
        self.rhs_with_cost = ca.Function("rhs_with_cost", [ca.vertcat(y, q, aux_in), T],
                                         [ca.vertcat(F, ell, aux_rate)])
        self.variational_with_cost = ca.Function(
            "variational_with_cost", [ca.vertcat(y, ca.vec(Phi), q, q_y, aux_in), T],
            [ca.vertcat(F, ca.vec(ca.mtimes(A, Phi)), ell, ca.mtimes(ca.jacobian(ell, y), Phi).T,
                        aux_rate)])
        self.control_depends_on_level = bool(pr.n_u and pr.switched and not ca.jacobian(
            u_star, T).is_zero())
        self.H = fun("H", sub(self._H), "H")
        self.H_T = fun("H_T", H_T, "H_T")
        self.H_T_grad = fun("H_T_grad", ca.jacobian(H_T, y), "dH_T")
        self.H_y = fun("H_y", H_y.T, "H_y")
        self.control = fun("control", u_star, "u")
        H_uu = sub(ca.hessian(self._H, pr.u)[0]) if pr.n_u else ca.SX(0, 0)
        self.H_uu = fun("H_uu", H_uu, "H_uu")
        self.ell = fun("ell", ell, "ell")
        self.f = fun("f", sub(self._f), "f")
        self.f_x = fun("f_x", sub(ca.jacobian(self._f, self._x)), "f_x")
        self.ell_x = fun("ell_x", sub(ca.jacobian(pr.ell, self._x)), "ell_x")

    # -- numeric conveniences (numpy in, numpy out) --------------------------------------
    def dy(self, y, T) -> np.ndarray:
        return np.asarray(self.rhs(y, T)).ravel()

    def hamiltonian(self, y, T) -> float:
        return float(self.H(y, T))

    def switching(self, y, T=0.0) -> float:
        return float(self.H_T(y, T))

    def switching_gradient(self, y, T=0.0) -> np.ndarray:
        return np.asarray(self.H_T_grad(y, T)).ravel()

    def min_H_uu(self, Y: np.ndarray, T: float) -> np.ndarray:
        """Smallest eigenvalue of H_uu at each column of Y (inf without controls)."""
        m = Y.shape[1]
        n_u = self.problem.n_u
        if n_u == 0:
            return np.full(m, np.inf)
        H = np.asarray(self.H_uu.map(m)(Y, T)).reshape(n_u, m, n_u)   # blocks side by side
        if n_u == 1:
            return H[0, :, 0].copy()
        return np.linalg.eigvalsh(np.transpose(H, (1, 0, 2))).min(axis=1)
