"""The paper's Figs. 3-6 for one orbit, drawn from a stored solution file.

Plotting reads only the stored arrays (and the model for derived values
such as the load factor); it never solves anything.
"""
from __future__ import annotations

import os

import numpy as np

from .analysis import model_of
from .mesh import interpolate_collocated
from .solution import OrbitSolution, load_solution


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def dense_orbit(sol: OrbitSolution, samples_per_segment: int = 30) -> dict:
    """The orbit sampled densely on its collocation polynomials, phase by phase.

    Returns
    -------
    dict of lists (one entry per phase) of arrays: r_bar, h_ft, M, gamma_deg,
    C_L, load_factor, time_s.
    """
    model = model_of(sol)
    p = model.params
    grid = sol.grid
    starts = np.concatenate([[0.0], np.cumsum(sol.durations)])
    out = {k: [] for k in ("r_bar", "h_ft", "M", "gamma_deg", "C_L", "load_factor", "time_s")}
    t0 = 0.0
    for ph in range(grid.n_phases):
        n_seg = grid.phases[ph].fractions.size
        r = np.linspace(starts[ph], starts[ph + 1], samples_per_segment * n_seg + 1)
        # Keep samples strictly inside the phase so each lands on its own arc.
        r_in = np.clip(r, starts[ph] + 1e-12 * sol.period, starts[ph + 1] - 1e-12 * sol.period)
        X = grid.interpolate(sol.X, sol.durations, r_in)
        U = interpolate_collocated(grid, sol.U, sol.durations, r_in)
        n = np.array(model.load_factor.map(r.size)(X, U)).ravel()
        dt = model.time_rate(X[1], X[2])
        t = t0 + np.concatenate([[0.0], np.cumsum(0.5 * (dt[1:] + dt[:-1]) * np.diff(r))])
        t0 = t[-1]
        out["r_bar"].append(r)
        out["h_ft"].append(X[0] * p.F)
        out["M"].append(X[1])
        out["gamma_deg"].append(np.degrees(X[2]))
        out["C_L"].append(U[0])
        out["load_factor"].append(n)
        out["time_s"].append(t)
    return out


def _label(sol, ph):
    return f"T = T{sol.thrust_levels[ph]}"


def orbit_figures(sol: OrbitSolution, out_dir: str, title: str = "") -> list:
    """Write Figs. 3-6 (PNG) into out_dir; return the paths."""
    plt = _pyplot()
    os.makedirs(out_dir, exist_ok=True)
    d = dense_orbit(sol)
    model = model_of(sol)
    C_L_ss = float(np.sqrt(model.params.C_D0 / model.params.K))
    colors = {"max": "tab:red", "min": "tab:blue"}
    specs = [
        ("fig3_altitude_vs_mach.png", "M", "h_ft", "Mach number", "altitude h (ft)",
         "Fig. 3  Altitude vs Mach number"),
        ("fig4_gamma_vs_mach.png", "M", "gamma_deg", "Mach number", "flight-path angle γ (deg)",
         "Fig. 4  Flight-path angle vs Mach number"),
        ("fig5_CL_vs_range.png", "r_ft", "C_L", "range r (ft)", "lift coefficient $C_L$",
         "Fig. 5  $C_L$ vs range"),
        ("fig6_load_vs_time.png", "time_s", "load_factor", "time t (s)", "load factor L/W (g)",
         "Fig. 6  g's vs time"),
    ]
    d["r_ft"] = [r * model.params.F for r in d["r_bar"]]
    paths = []
    for fname, xk, yk, xl, yl, ttl in specs:
        fig, ax = plt.subplots(figsize=(6.4, 4.6))
        for ph in range(len(d["M"])):
            lv = sol.thrust_levels[ph]
            ax.plot(d[xk][ph], d[yk][ph], color=colors.get(lv, "k"),
                    label=_label(sol, ph) if lv not in [sol.thrust_levels[q] for q in range(ph)] else None)
        if yk == "C_L":
            ax.axhline(C_L_ss, color="0.5", ls="--", lw=0.8, label="steady cruise $C_L$")
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.set_title(f"{ttl}{' - ' + title if title else ''}", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        path = os.path.join(out_dir, fname)
        tmp = path + ".tmp.png"
        fig.savefig(tmp, dpi=120)
        plt.close(fig)
        os.replace(tmp, path)
        paths.append(path)
    return paths


def figures_from_file(solution_path: str, out_dir: str, title: str = "") -> list:
    return orbit_figures(load_solution(solution_path), out_dir, title)
