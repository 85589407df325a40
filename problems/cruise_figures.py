"""The paper's Figs. 3-6 for one cruise orbit, drawn from a dense view of it.

The view comes from a stored solution (or an indirect orbit); nothing here
solves anything.
"""
from __future__ import annotations

import os

import numpy as np

from core.plotting import finish_axes, fixed_layout, pyplot, save_figure
from .periodic import OrbitView
from .cruise_vehicle import CruiseModel


def phase_curves(vehicle: CruiseModel, view: OrbitView) -> dict:
    """Per-arc arrays: r_bar, r_ft, h_ft, M, gamma_deg, C_L, load_factor, time_s."""
    p = vehicle.params
    load = view.outputs()["load_factor"]
    out = {k: [] for k in ("r_bar", "r_ft", "h_ft", "M", "gamma_deg", "C_L", "load_factor", "time_s")}
    t0 = 0.0
    for k in range(len(view.durations)):
        m = view.arc == k
        r, h, M, gamma = view.s[m], view.state("h_bar")[m], view.state("M")[m], view.state("gamma")[m]
        dt = vehicle.time_rate(M, gamma)
        t = t0 + np.concatenate([[0.0], np.cumsum(0.5 * (dt[1:] + dt[:-1]) * np.diff(r))])
        t0 = t[-1]
        for key, val in (("r_bar", r), ("r_ft", r * p.F), ("h_ft", h * p.F), ("M", M),
                         ("gamma_deg", np.degrees(gamma)), ("C_L", view.control("C_L")[m]),
                         ("load_factor", load[m]), ("time_s", t)):
            out[key].append(val)
    return out


SPECS = [
    ("fig3_altitude_vs_mach.png", "M", "h_ft", "Mach number", "altitude h (ft)",
     "Fig. 3  Altitude vs Mach number"),
    ("fig4_gamma_vs_mach.png", "M", "gamma_deg", "Mach number", "flight-path angle γ (deg)",
     "Fig. 4  Flight-path angle vs Mach number"),
    ("fig5_CL_vs_range.png", "r_ft", "C_L", "range r (ft)", "lift coefficient $C_L$",
     "Fig. 5  $C_L$ vs range"),
    ("fig6_load_vs_time.png", "time_s", "load_factor", "time t (s)", "load factor L/W (g)",
     "Fig. 6  g's vs time"),
]
COLORS = {"max": "tab:red", "min": "tab:blue"}


def orbit_figures(vehicle: CruiseModel, view: OrbitView, out_dir: str, title: str = "",
                  names=None) -> list:
    """Write Figs. 3-6 (PNG), or those of them in `names`, into out_dir; return the paths."""
    plt = pyplot()
    os.makedirs(out_dir, exist_ok=True)
    d = phase_curves(vehicle, view)
    C_L_ss = float(np.sqrt(vehicle.params.C_D0 / vehicle.params.K))
    paths = []
    for fname, xk, yk, xl, yl, ttl in SPECS:
        if names is not None and fname not in names:
            continue
        fig, ax = plt.subplots(figsize=(6.4, 4.6))
        for ph, lv in enumerate(view.levels):
            first = lv not in view.levels[:ph]
            ax.plot(d[xk][ph], d[yk][ph], color=COLORS.get(lv, "k"),
                    label=f"T = T{lv}" if first else None)
        if yk == "C_L":
            ax.axhline(C_L_ss, color="0.5", ls="--", lw=0.8, label="steady cruise $C_L$")
        paths.append(finish_axes(plt, fig, ax, xl, yl, f"{ttl}{' - ' + title if title else ''}",
                                 os.path.join(out_dir, fname)))
    return paths


MACH_LABEL = "Mach number at peak altitude (γ = 0)"
MARKERS = "osD^v<>p"


def _fig1(plt, vehicle, d, cross, out_dir) -> str:
    M, J, H = d["label"], d["J"], d["H"]
    flat = vehicle.earth == "flat"
    title = "Fig. 1  Periodic family, flat Earth" if flat else "Fig. 7  Periodic family, spherical Earth"
    if d["arc_lengths"].shape[1] > 2:
        title += f" ({d['arc_lengths'].shape[1]} arcs per period: a multi-period family)"
    fig, ax = plt.subplots(figsize=(6.6, 4.8))
    ax.plot(M, J, "-", color="tab:blue", label="performance index J")
    ax.plot(M, H, "--", color="tab:red", label="Hamiltonian H")
    if flat and "extra_J_steady" in d:
        ax.axhline(float(d["extra_J_steady"][0]), color="0.5", lw=0.8, ls=":", label="steady cruise J_ss")
    for i, c in enumerate(sorted(cross, key=lambda c: c["label"])):
        ax.plot([c["label"]], [c["J"]], MARKERS[i % len(MARKERS)], color="k", ms=6,
                label=f"H = J at M = {c['label']:.2f}: {c['verdict']}")
    name = "fig1_family.png" if flat else "fig7_family.png"
    return finish_axes(plt, fig, ax, MACH_LABEL, "J, H (lb/ft)", title, os.path.join(out_dir, name))


def _fig2(plt, d, cross, out_dir) -> str:
    """The crossing of least J in detail: a contiguous stretch of the family around it (a
    Mach window would also catch the other branch at the same Mach)."""
    M, J, H = d["label"], d["J"], d["H"]
    c = min(cross, key=lambda c: c["J"])
    i = min(c["between_members"])
    sel = slice(max(i - 8, 0), min(i + 9, M.size))
    fig, ax = plt.subplots(figsize=(6.6, 4.8))
    ax.plot(M[sel], J[sel], "o-", ms=3, color="tab:blue", label="J")
    ax.plot(M[sel], H[sel], "s--", ms=3, color="tab:red", label="H")
    ax.plot([c["label"]], [c["J"]], "ko", ms=7, label=f"H = J at M = {c['label']:.3f}")
    return finish_axes(plt, fig, ax, MACH_LABEL, "J, H (lb/ft)",
                   "Fig. 2  Periodic family, flat Earth: the H = J crossing",
                   os.path.join(out_dir, "fig2_crossing.png"))


def _fig8(plt, vehicle, d, cross, out_dir) -> str:
    F = vehicle.params.F
    E = d["extra_min_specific_energy_bar"] * F
    order = np.argsort(E)
    fig, ax = plt.subplots(figsize=(6.6, 4.8))
    ax.plot(E, d["J"], "-", color="tab:blue", label="periodic family")
    ax.plot(E[order], d["extra_J_steady"][order], "-", color="0.4", label="steady cruise (same energy)")
    for i, c in enumerate(sorted(cross, key=lambda c: c["label"])):
        # Crossings sit close together: a marker each, the numbers in the legend.
        ax.plot([c["min_specific_energy_bar"] * F], [c["J"]], MARKERS[i % len(MARKERS)], color="k",
                ms=6, label=f"H = J at M = {c['label']:.2f}: {c['saving_percent']:.2f} % below steady")
    return finish_axes(plt, fig, ax, "minimum specific energy on the orbit (ft)", "J (lb/ft)",
                   "Fig. 8  Periodic vs steady-state, spherical Earth",
                   os.path.join(out_dir, "fig8_periodic_vs_steady.png"))


def family_figures(vehicle: CruiseModel, d: dict, summary: dict, out_dir: str) -> list:
    """Fig. 1 (flat) or 7 (spherical), Fig. 2 (flat, with a crossing), Fig. 8 (spherical)."""
    plt = pyplot()
    cross = summary["crossings"]
    paths = [_fig1(plt, vehicle, d, cross, out_dir)]
    if vehicle.earth == "flat" and cross:
        paths.append(_fig2(plt, d, cross, out_dir))
    if vehicle.earth == "spherical" and "extra_J_steady" in d:
        paths.append(_fig8(plt, vehicle, d, cross, out_dir))
    return paths
