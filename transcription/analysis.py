"""Figures of merit of a collocation solution: the quantities of the summary.

These read an OrbitSolution and evaluate the model's CasADi functions at the
grid points; they never re-derive the physics.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from problems import CruiseModel, VehicleParameters, flat_steady_cost, steady_cruise_at_energy
from .solution import ModelIdentityError, OrbitSolution


def rebuild_model(identity: dict, what: str) -> CruiseModel:
    """The model a stored result was computed with; ModelIdentityError if this program
    cannot rebuild exactly that model (its fingerprint differs)."""
    if identity.get("problem") != "cruise":
        raise ModelIdentityError(f"{what}: key 'model_json': problem {identity.get('problem')!r} "
                                 "is not one this program can rebuild")
    try:
        model = CruiseModel(VehicleParameters(**identity["parameters"]), identity["earth"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelIdentityError(f"{what}: key 'model_json': cannot rebuild the model ({exc})") from None
    if model.fingerprint != identity.get("fingerprint"):
        note = ""
        if identity.get("casadi") not in (None, __import__("casadi").__version__):
            note = f"; it was written with CasADi {identity['casadi']}"
        raise ModelIdentityError(
            f"{what}: key 'model_json': the stored model (fingerprint "
            f"{str(identity.get('fingerprint'))[:12]}) is not the model this program builds from "
            f"its parameters (fingerprint {model.fingerprint[:12]}): the physics was changed{note}")
    return model


def model_of(sol: OrbitSolution, what: str = "solution") -> CruiseModel:
    return rebuild_model(sol.model, what)


def node_thrust(sol: OrbitSolution) -> np.ndarray:
    """Thrust at every grid point, shape (n,)."""
    return np.asarray(sol.thrust)[sol.grid.phase_index]


def _mapped(fun, n, *args):
    return np.array(fun.map(n)(*args)).reshape(-1, n)


@dataclass
class OrbitDiagnostics:
    """Along-orbit values at the grid points (shape (n,) each) and derived scalars."""

    r: np.ndarray
    H: np.ndarray
    H_T: np.ndarray
    H_uu: np.ndarray
    load_factor: np.ndarray
    H_minus_J: float
    H_variation: float
    switching_sign_ok: bool
    switching_at_switches: list
    peak_altitude_mach: float
    min_energy_bar: float
    lambda_M_range: tuple
    max_load_factor: float


def hamiltonian_values(model: CruiseModel, sol: OrbitSolution):
    n = sol.grid.n
    T = node_thrust(sol)[None, :]
    H = _mapped(model.hamiltonian, n, sol.X, sol.U, sol.lam, T)[0]
    H_T = _mapped(model.switching_function, n, sol.X, sol.U, sol.lam)[0]
    H_uu = _mapped(model.legendre_clebsch, n, sol.X, sol.U, sol.lam, T)[0]
    return H, H_T, H_uu


def peak_altitude_mach(sol: OrbitSolution, samples_per_segment: int = 40) -> float:
    """Mach number at the point of greatest altitude, where gamma = 0."""
    from scipy.optimize import brentq   # imported here: it costs 0.3 s at start-up
    grid = sol.grid
    r = np.linspace(0.0, sol.period, samples_per_segment * len(list(grid.segments())) + 1)
    X = grid.interpolate(sol.X, sol.durations, r)
    k = int(np.argmax(X[0]))
    gamma_at = lambda rr: float(grid.interpolate(sol.X[2:3], sol.durations, [rr])[0, 0])
    lo, hi = r[max(k - 1, 0)], r[min(k + 1, r.size - 1)]
    r_peak = r[k]
    if gamma_at(lo) * gamma_at(hi) < 0:
        r_peak = brentq(gamma_at, lo, hi, xtol=1e-14, rtol=1e-14)
    return float(grid.interpolate(sol.X[1:2], sol.durations, [r_peak])[0, 0])


def min_energy_bar(model: CruiseModel, sol: OrbitSolution, samples_per_segment: int = 40) -> float:
    grid = sol.grid
    r = np.linspace(0.0, sol.period, samples_per_segment * len(list(grid.segments())) + 1)
    X = grid.interpolate(sol.X, sol.durations, r)
    return float(np.min(model.specific_energy_bar(X[0], X[1])))


def steady_reference(model: CruiseModel, sol: OrbitSolution) -> float:
    """J of the steady cruise the orbit is compared with (lb/ft).

    Flat Earth: J_ss = nu D_min / a, the same anywhere on the q* line (the
    paper's 1.83 lb/ft).  Spherical Earth: the best steady cruise at the
    orbit's minimum specific energy (the reference of the paper's Fig. 8).
    """
    if model.earth == "flat":
        return flat_steady_cost(model)
    return steady_cruise_at_energy(model, min_energy_bar(model, sol)).J


def diagnostics(model: CruiseModel, sol: OrbitSolution) -> OrbitDiagnostics:
    grid = sol.grid
    H, H_T, H_uu = hamiltonian_values(model, sol)
    n_load = _mapped(model.load_factor, grid.n, sol.X, sol.U)[0]
    dev = H - sol.J
    worst = int(np.argmax(np.abs(dev)))
    # Pontryagin (Eq. 35): T = T_max needs H_T < 0, T = T_min needs H_T > 0.
    is_max = np.asarray(sol.thrust)[grid.phase_index] == max(sol.thrust)
    starts = np.concatenate([[0], np.cumsum([ph.n_points for ph in grid.phases])[:-1]])
    interior = np.ones(grid.n, dtype=bool)
    interior[starts] = False   # the switch points themselves, where H_T = 0
    sign_ok = bool(np.all(np.where(is_max, H_T <= 0, H_T >= 0)[interior]))
    at_switch = [float(H_T[k]) for k in starts] if grid.n_phases > 1 else []
    return OrbitDiagnostics(
        r=grid.ranges(sol.durations), H=H, H_T=H_T, H_uu=H_uu, load_factor=n_load,
        H_minus_J=float(dev[worst]),
        H_variation=float((H.max() - H.min()) / abs(sol.J)),
        switching_sign_ok=sign_ok, switching_at_switches=at_switch,
        peak_altitude_mach=peak_altitude_mach(sol),
        min_energy_bar=min_energy_bar(model, sol),
        lambda_M_range=(float(sol.lam[1].min()), float(sol.lam[1].max())),
        max_load_factor=float(n_load.max()),
    )
