"""Steady-state cruise (Eq. 52): gamma = 0, M' = gamma' = 0, T = D.

For a flat Earth the optimum is any point of the constant dynamic-pressure
line q* = sqrt(K/C_D0) W/S, with J_ss = nu D_min / a.  For a spherical Earth
the centrifugal relief makes J_ss depend on M: for each Mach number the
altitude is chosen to minimize the drag.  Both cases are computed here from
the one symbolic model, by solving gamma' = 0 for C_L and M' = 0 for T
(each is affine in its unknown) and minimizing the resulting cost rate.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from .cruise_vehicle import CruiseModel


@dataclass(frozen=True)
class SteadyCruise:
    """A steady-state cruise point.

    Attributes
    ----------
    h_bar : float
        Scaled altitude h/F (-).
    M : float
        Mach number (-).
    C_L : float
        Lift coefficient (-).
    T : float
        Thrust equal to drag (lb).
    J : float
        Fuel per range nu T / a (lb/ft).
    energy_bar : float
        Scaled specific energy (h + V^2/2g)/F (-).
    """

    h_bar: float
    M: float
    C_L: float
    T: float
    J: float
    energy_bar: float


def _affine_root(expr, var):
    """Root of an expression that is affine in `var`, as a symbolic expression."""
    # The slope comes from AD, not from a difference, which would cancel digits.
    slope = ca.substitute(ca.jacobian(expr, var), var, ca.DM(0.0))
    return -ca.substitute(expr, var, ca.DM(0.0)) / slope


@lru_cache(maxsize=16)
def _steady_functions(model: CruiseModel):
    h_bar, M = ca.SX.sym("h_bar"), ca.SX.sym("M")
    x0 = ca.vertcat(h_bar, M, 0.0)
    subs = lambda e: ca.substitute(e, model.x, x0)
    C_L = _affine_root(subs(model.f[2]), model.u[0])
    M_dot = ca.substitute(subs(model.f[1]), model.u[0], C_L)
    T = _affine_root(M_dot, model.T)
    J = ca.substitute(ca.substitute(subs(model.ell), model.T, T), model.u[0], C_L)
    dJ = ca.gradient(J, h_bar)
    d2J = ca.gradient(dJ, h_bar)
    point = ca.Function("steady_point", [h_bar, M], [C_L, T, J, dJ, d2J])
    return point


def flat_steady_cost(model: CruiseModel) -> float:
    """Closed-form flat-Earth J_ss = nu * 2 W sqrt(K C_D0) / a (lb/ft)."""
    p = model.params
    return p.nu * 2.0 * p.W * np.sqrt(p.K * p.C_D0) / p.a


def q_star_altitude(model: CruiseModel, M: float) -> float:
    """Scaled altitude where q = q* = sqrt(K/C_D0) W/S at Mach M (-)."""
    p = model.params
    q_star = np.sqrt(p.K / p.C_D0) * p.W / p.S
    rho = 2.0 * q_star / (M * p.a) ** 2
    return float(-np.log(rho / p.rho0) / (p.beta * p.F))


def steady_point(model: CruiseModel, h_bar: float, M: float) -> SteadyCruise:
    """Steady cruise at a given altitude and Mach (not optimized)."""
    C_L, T, J, _, _ = (float(v) for v in _steady_functions(model)(h_bar, M))
    return SteadyCruise(float(h_bar), float(M), C_L, T, J,
                        float(model.specific_energy_bar(h_bar, M)))


def steady_cruise(model: CruiseModel, M: float, *, tol: float = 1e-14) -> SteadyCruise:
    """Fuel-optimal steady cruise at Mach M: J_ss minimized over altitude.

    Newton's method on dJ/dh_bar = 0 from the q* altitude, with exact
    derivatives.  On the flat Earth the answer is the q* altitude itself.
    """
    if not np.isfinite(M) or M <= 0:
        raise ValueError(f"Mach number must be positive, got {M!r}")
    fun = _steady_functions(model)
    h = q_star_altitude(model, M)
    for _ in range(50):
        _, _, _, dJ, d2J = (float(v) for v in fun(h, M))
        if d2J <= 0:
            raise ValueError(f"steady cruise at M={M}: cost is not convex in altitude")
        step = dJ / d2J
        h -= step
        if abs(step) < tol * max(1.0, abs(h)):
            break
    return steady_point(model, h, M)


def steady_cruise_at_energy(model: CruiseModel, energy_bar: float) -> SteadyCruise:
    """Fuel-optimal steady cruise at a given scaled specific energy (h+V^2/2g)/F.

    Minimizes J_ss over Mach on the energy level h_bar = E - M^2 a^2/(2 g F);
    this is the reference of the paper's Fig. 8.
    """
    from scipy.optimize import minimize_scalar

    p = model.params
    c = p.a**2 / (2.0 * p.g * p.F)
    M_top = np.sqrt(max(energy_bar, 1e-12) / c)

    def cost(M):
        return steady_point(model, energy_bar - c * M**2, M).J

    res = minimize_scalar(cost, bounds=(0.05 * M_top, 0.999 * M_top), method="bounded",
                          options={"xatol": 1e-10})
    M = float(res.x)
    return steady_point(model, energy_bar - c * M**2, M)
