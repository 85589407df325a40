"""The point-mass cruise model of Sec. III, written once in CasADi.

Range is the independent variable.  In the paper's scaled variables
(r_bar = r/F, h_bar = h/F) the equations of motion (17)-(19) are

    h_bar' = tan(gamma)
    M'     = g F (T - D - W sin(gamma)) / (M a^2 W cos(gamma))
    gamma' = g F (L - W cos(gamma)) / (M^2 a^2 W cos(gamma)) + 1/(R0_bar + h_bar)

with ' = d/dr_bar, and the running cost of Eq. (27) is nu T / (a cos(gamma)) in
lb/ft.  The last term of gamma' is dropped for the flat Earth (R0 -> infinity).

Everything downstream (the collocation NLP, the Hamiltonian system of the
verifier and all their derivatives) is built from the symbols defined here.
"""
from __future__ import annotations

import casadi as ca

from .cruise_parameters import VehicleParameters

EARTH_MODELS = ("flat", "spherical")


class CruiseModel:
    """Symbolic dynamics, cost and Hamiltonian of the cruise vehicle.

    Parameters
    ----------
    params : VehicleParameters
        Physical constants (paper's units).
    earth : {"flat", "spherical"}
        Earth model.

    Attributes
    ----------
    x : casadi.SX, shape (3,)
        State [h_bar, M, gamma]: scaled altitude h/F (-), Mach number (-),
        flight-path angle (rad).
    u : casadi.SX, shape (1,)
        Control [C_L], the lift coefficient (-).
    T : casadi.SX, scalar
        Thrust (lb); constant on a bang-bang arc.
    lam : casadi.SX, shape (3,)
        Costate [lam_h, lam_M, lam_gamma] in the paper's convention.
    f : casadi.SX, shape (3,)
        dx/dr_bar.
    ell : casadi.SX, scalar
        Running cost nu T / (a cos gamma) (lb/ft).
    H : casadi.SX, scalar
        Variational Hamiltonian ell + lam' f (Eq. 4 / Eq. 29), with ell not
        divided by the period, so that H = J at a free-period extremal.
    """

    state_names = ("h_bar", "M", "gamma")
    control_names = ("C_L",)
    costate_names = ("lam_h", "lam_M", "lam_gamma")
    n_x = 3
    n_u = 1

    def __init__(self, params: VehicleParameters | None = None, earth: str = "flat"):
        if earth not in EARTH_MODELS:
            raise ValueError(f"earth must be one of {EARTH_MODELS}, got {earth!r}")
        self.params = params if params is not None else VehicleParameters()
        self.earth = earth
        self._fingerprint = None
        p = self.params

        h_bar, M, gamma = ca.SX.sym("h_bar"), ca.SX.sym("M"), ca.SX.sym("gamma")
        C_L = ca.SX.sym("C_L")
        T = ca.SX.sym("T")
        lam = ca.SX.sym("lam", 3)
        x = ca.vertcat(h_bar, M, gamma)
        u = ca.vertcat(C_L)

        rho = p.rho0 * ca.exp(-p.beta * p.F * h_bar)
        q = 0.5 * rho * (M * p.a) ** 2
        lift = C_L * q * p.S
        drag = self.drag_coefficient(C_L) * q * p.S
        cos_g, sin_g = ca.cos(gamma), ca.sin(gamma)

        h_dot = ca.tan(gamma)
        M_dot = p.g * p.F * (T - drag - p.W * sin_g) / (M * p.a**2 * p.W * cos_g)
        gamma_dot = p.g * p.F * (lift - p.W * cos_g) / (M**2 * p.a**2 * p.W * cos_g)
        if earth == "spherical":
            gamma_dot = gamma_dot + 1.0 / (p.R0_bar + h_bar)
        f = ca.vertcat(h_dot, M_dot, gamma_dot)
        ell = p.nu * T / (p.a * cos_g)
        H = ell + ca.dot(lam, f)

        self.x, self.u, self.T, self.lam = x, u, T, lam
        self.f, self.ell, self.H = f, ell, H
        self.q, self.lift, self.drag = q, lift, drag

        self.dynamics = ca.Function("dynamics", [x, u, T], [f], ["x", "u", "T"], ["f"])
        self.running_cost = ca.Function("running_cost", [x, u, T], [ell], ["x", "u", "T"], ["ell"])
        self.hamiltonian = ca.Function("hamiltonian", [x, u, lam, T], [H],
                                       ["x", "u", "lam", "T"], ["H"])
        self.aerodynamics = ca.Function("aerodynamics", [x, u], [q, lift, drag],
                                        ["x", "u"], ["q", "lift", "drag"])
        self.load_factor = ca.Function("load_factor", [x, u], [lift / p.W], ["x", "u"], ["n"])
        # Derived by AD from H, so the physics stays in one place.
        H_T = ca.jacobian(H, T)
        self.switching_function = ca.Function("switching_function", [x, u, lam], [H_T],
                                              ["x", "u", "lam"], ["H_T"])
        self.legendre_clebsch = ca.Function("legendre_clebsch", [x, u, lam, T],
                                            [ca.hessian(H, u)[0]], ["x", "u", "lam", "T"],
                                            ["H_uu"])

    def drag_coefficient(self, C_L):
        """The drag polar C_D = C_D0 + K C_L**2 (-)."""
        return self.params.C_D0 + self.params.K * C_L**2

    @property
    def fingerprint(self) -> str:
        """sha256 of the serialized symbolic model (dynamics, cost and Hamiltonian).

        Any change to the physics, a parameter value included, changes it;
        a stored solution carries it so that it is never verified against a
        model other than the one that produced it.
        """
        if self._fingerprint is None:
            import hashlib
            f = ca.Function("model", [self.x, self.u, self.T, self.lam], [self.f, self.ell, self.H])
            self._fingerprint = hashlib.sha256(f.serialize().encode()).hexdigest()
        return self._fingerprint

    def identity(self) -> dict:
        """What identifies this model in a stored result."""
        return {"problem": "cruise", "earth": self.earth, "parameters": self.params.as_dict(),
                "fingerprint": self.fingerprint, "casadi": ca.__version__}

    @property
    def thrust_levels(self) -> dict[str, float]:
        """Thrust of each named bang-bang level (lb)."""
        return {"max": self.params.T_max, "min": self.params.T_min}

    def specific_energy_bar(self, h_bar, M):
        """Scaled specific energy (h + V^2/2g)/F (-) of numeric arrays."""
        p = self.params
        return h_bar + (M * p.a) ** 2 / (2.0 * p.g * p.F)

    def time_rate(self, M, gamma):
        """dt/dr_bar = F / (M a cos gamma) (s), for plotting against time."""
        import numpy as np
        p = self.params
        return p.F / (M * p.a * np.cos(gamma))
