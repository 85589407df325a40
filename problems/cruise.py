"""The builtin `cruise` problem: the paper's vehicle as a PeriodicProblem.

The physics is CruiseModel (cruise_vehicle.py, Eqs. 17-27); this module wraps it in
the generic problem class and adds what only this problem knows, through the
class's hooks: the steady-cruise reference and the saving, the peak-altitude
Mach number (the paper's family label), the paper's Figs. 3-6 and the
steady-cruise initial guess.
"""
from __future__ import annotations

import numpy as np

from .cruise_parameters import VehicleParameters
from .periodic import OrbitView, PeriodicProblem
from .cruise_vehicle import EARTH_MODELS, CruiseModel
from .cruise_steady import SteadyCruise, flat_steady_cost, steady_cruise, steady_cruise_at_energy  # noqa: F401  (the cruise's public names)

PARAMETERS = VehicleParameters().as_dict()
OPTIONS = {"earth": EARTH_MODELS}
# Safety bounds: wide enough never to bind at a cruise orbit, tight enough to keep
# Ipopt away from cos(gamma) = 0 and M = 0.
SAFETY_BOUNDS = {"h_bar": (-1.0, 3.0), "M": (0.5, 40.0), "gamma": (-1.2, 1.2), "C_L": (-2.0, 2.0)}
GUESS_KEYS = ("mach", "amplitude", "thrust_fraction", "phase")
GUESS_DEFAULTS = {"mach": 6.5, "period": 2.2, "amplitude": 0.01, "thrust_fraction": 0.33, "phase": 0.0}


def build(p: dict, earth: str = "flat") -> PeriodicProblem:
    """The cruise problem for parameter values p (VehicleParameters fields)."""
    return problem_of(CruiseModel(VehicleParameters(**p), earth))


def problem_of(vehicle: CruiseModel) -> PeriodicProblem:
    x, f = vehicle.x, vehicle.f
    pr = vehicle.params
    problem = PeriodicProblem(
        "cruise", independent="r_bar",
        states={"h_bar": x[0], "M": x[1], "gamma": x[2]},
        dynamics={"h_bar": f[0], "M": f[1], "gamma": f[2]},
        controls={"C_L": vehicle.u[0]},
        switched={"symbol": vehicle.T, "levels": {"max": pr.T_max, "min": pr.T_min}},
        running_cost=vehicle.ell,
        outputs={"load_factor": vehicle.lift / pr.W},
        bounds=SAFETY_BOUNDS,
        summary=lambda view: cruise_summary(vehicle, view),
        figures=_figures_hook(vehicle),
        family_label=("peak_altitude_mach", peak_altitude_mach),
        guess=lambda settings, levels: steady_guess(vehicle, settings, levels),
        guess_keys=GUESS_KEYS, guess_check=check_guess, summary_lines=summary_lines,
        level_key="thrust", label_key="mach",
        family_figures=lambda d, summary, out_dir: cruise_family_figures(vehicle, d, summary, out_dir),
        description=f"Speyer, Dannemiller and Walker's periodic cruise, {vehicle.earth} Earth")
    problem.vehicle = vehicle
    return problem


# -- hooks ----------------------------------------------------------------------------------

def peak_altitude_mach(view: OrbitView) -> float:
    """Mach number at the point of greatest altitude, where gamma = 0.

    The crest is bracketed by the samples around the highest one and located as
    the root of gamma on the view's dense interpolant.
    """
    from core.roots import brent_root
    h, gamma = view.state("h_bar"), view.state("gamma")
    k = int(np.argmax(h))
    same = np.nonzero(view.arc == view.arc[k])[0]
    lo, hi = max(k - 1, same[0]), min(k + 1, same[-1])
    s_lo, s_hi = view.s[lo], view.s[hi]
    M_index = view.problem.state_names.index("M")
    g_index = view.problem.state_names.index("gamma")
    if view.dense is None or not gamma[lo] * gamma[hi] < 0:
        return float(view.state("M")[k])
    s_peak = brent_root(lambda s: float(view.dense(np.array([s]))[g_index, 0]), s_lo, s_hi)
    return float(view.dense(np.array([s_peak]))[M_index, 0])


def min_specific_energy_bar(vehicle: CruiseModel, view: OrbitView) -> float:
    return float(np.min(vehicle.specific_energy_bar(view.state("h_bar"), view.state("M"))))


def steady_reference(vehicle: CruiseModel, min_energy_bar: float) -> float:
    """J of the steady cruise the orbit is compared with (lb/ft).

    Flat Earth: J_ss = nu D_min / a, the same anywhere on the q* line (the
    paper's 1.83 lb/ft).  Spherical Earth: the best steady cruise at the
    orbit's minimum specific energy (the reference of the paper's Fig. 8).
    """
    from .cruise_steady import flat_steady_cost, steady_cruise_at_energy
    if vehicle.earth == "flat":
        return flat_steady_cost(vehicle)
    return steady_cruise_at_energy(vehicle, min_energy_bar).J


def cruise_summary(vehicle: CruiseModel, view: OrbitView) -> dict:
    e_min = min_specific_energy_bar(vehicle, view)
    ref = steady_reference(vehicle, e_min)
    out = {
        "J_steady": ref,
        "saving_percent": 100.0 * (1.0 - view.J / ref),
        "peak_altitude_mach": peak_altitude_mach(view),
        "min_specific_energy_bar": e_min,
        "max_load_factor": float(np.max(view.outputs()["load_factor"])),
        "thrust_sequence": list(view.levels),
    }
    if view.lam is not None:
        lam = view.lam_nodes if view.lam_nodes is not None else view.lam
        lam_M = lam[view.problem.state_names.index("M")]
        out["lambda_M_range"] = [float(lam_M.min()), float(lam_M.max())]
    if vehicle.earth == "spherical" and not view.period_fixed:
        out["warnings"] = ["free period over a spherical Earth: the infimum is at orbital speed "
                           "(J -> 0); fix the period or bound the Mach number (see "
                           "configs/spherical_direct.yaml)"]
    return out


def check_guess(settings: dict) -> list:
    """The guess keys whose values steady_guess cannot use: (key, expected, value)."""
    bad = []
    if "mach" in settings and not settings["mach"] > 0:
        bad.append(("mach", "a positive number", settings["mach"]))
    if "amplitude" in settings and settings["amplitude"] < 0:
        bad.append(("amplitude", "a non-negative number", settings["amplitude"]))
    if "thrust_fraction" in settings and not 0 < settings["thrust_fraction"] < 1:
        bad.append(("thrust_fraction", "a number in (0, 1)", settings["thrust_fraction"]))
    return bad


def summary_lines(s: dict) -> list:
    """What `optimize` prints of cruise_summary's values."""
    lines = []
    if "J_steady" in s:
        lines.append(f"J_steady            {s['J_steady']:.12g}   (steady cruise)")
    if "saving_percent" in s:
        lines.append(f"saving              {s['saving_percent']:.4f} %")
    if "peak_altitude_mach" in s:
        lines.append(f"peak-altitude Mach  {s['peak_altitude_mach']:.6g}")
    if "lambda_M_range" in s:
        lo, hi = s["lambda_M_range"]
        lines.append(f"lambda_M range      [{lo:.5g}, {hi:.5g}]")
    return lines


def steady_guess(vehicle: CruiseModel, settings: dict, levels: list):
    """A guess built around the optimal steady cruise at Mach `mach`.

    The altitude oscillates as h_ss + amplitude*sin(2 pi r/period + phase) at
    constant specific energy (so M follows from energy conservation), gamma
    is the slope of that path and C_L the steady value.  The max-thrust arcs
    share `thrust_fraction` of the period, the min-thrust arcs the rest.

    Returns (durations, states(s), controls(s), fraction of the period on the
    highest level).  settings["detection"] puts the crest of the guess at s = 0.
    """
    from .cruise_steady import steady_cruise
    g = dict(GUESS_DEFAULTS, **settings)
    if g.pop("detection", False):
        # The structure detection fixes the phase by holding the fastest-changing state at
        # its guessed value at s = 0: with the crest there, that is gamma(0) = 0.
        g["phase"] = g["phase"] + np.pi / 2
    p = vehicle.params
    ss = steady_cruise(vehicle, g["mach"])
    period, amplitude, tf = g["period"], g["amplitude"], g["thrust_fraction"]
    n_max = sum(1 for lv in levels if lv == "max")
    n_min = len(levels) - n_max
    durations = np.array([period * (tf / n_max if lv == "max" else (1 - tf) / max(n_min, 1))
                          for lv in levels])
    if n_max == 0 or n_min == 0:
        durations = np.full(len(levels), period / len(levels))
    c = p.a**2 / (2 * p.g * p.F)

    def states(s):
        theta = 2 * np.pi * np.asarray(s) / period + g["phase"]
        h = ss.h_bar + amplitude * np.sin(theta)
        M = np.sqrt(np.maximum(ss.energy_bar - h, 1e-12) / c)
        gamma = np.arctan(amplitude * 2 * np.pi / period * np.cos(theta))
        return np.vstack([h, M, gamma])

    def controls(s):
        return np.full((1, np.size(s)), ss.C_L)
    return durations, states, controls, tf


def cruise_figures(vehicle: CruiseModel, view: OrbitView, out_dir: str, title: str = "",
                   names=None) -> list:
    """The paper's Figs. 3-6 (PNG) from a dense view of the orbit, or those of them in
    `names`; returns the paths."""
    from .cruise_figures import orbit_figures
    return orbit_figures(vehicle, view, out_dir, title, names)


def _figures_hook(vehicle: CruiseModel):
    """The problem's figures hook; its figure_names let the drawing processes share them."""
    from .cruise_figures import SPECS

    def hook(view, out_dir, title, names=None):
        return cruise_figures(vehicle, view, out_dir, title, names)
    hook.figure_names = [spec[0] for spec in SPECS]
    return hook


def cruise_family_figures(vehicle: CruiseModel, d: dict, summary: dict, out_dir: str) -> list:
    """The paper's Figs. 1, 2, 7 and 8 from a stored family."""
    from .cruise_figures import family_figures
    return family_figures(vehicle, d, summary, out_dir)
