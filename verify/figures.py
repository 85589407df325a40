"""The paper's family figures (Figs. 1, 2, 7 and 8), drawn from a stored family.npz."""
from __future__ import annotations

import json
import os

import numpy as np


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _finish(plt, fig, ax, xlabel, ylabel, title, path) -> str:
    """Label, grid, legend and an atomic save; returns the path."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    tmp = path + ".tmp.png"
    fig.savefig(tmp, dpi=120)
    os.replace(tmp, path)
    plt.close(fig)
    return path


MACH_LABEL = "Mach number at peak altitude (γ = 0)"
CROSSING_MARKERS = "osD^v<>p"


def family_figures(family_npz: str, summary_json: str, out_dir: str) -> list:
    """J and H against peak-altitude Mach (Fig. 1/2 flat, Fig. 7 spherical) and, for the
    spherical Earth, periodic against steady J over the minimum specific energy (Fig. 8)."""
    plt = _pyplot()
    os.makedirs(out_dir, exist_ok=True)
    with np.load(family_npz, allow_pickle=False) as z:
        d = {k: z[k] for k in z.files}
    summary = json.load(open(summary_json))
    earth = str(d["earth"])
    M, J, H = d["peak_altitude_mach"], d["J"], d["H"]
    cross = summary["crossings"]
    paths = []
    label = "Fig. 1  Periodic family, flat Earth" if earth == "flat" else \
        "Fig. 7  Periodic family, spherical Earth"
    arcs = d["arc_lengths"].shape[1]
    if arcs > 2:
        label += f" ({arcs} arcs per period: a multi-period family)"
    fig, ax = plt.subplots(figsize=(6.6, 4.8))
    ax.plot(M, J, "-", color="tab:blue", label="performance index J")
    ax.plot(M, H, "--", color="tab:red", label="Hamiltonian H")
    if earth == "flat":
        ax.axhline(float(d["J_steady"][0]), color="0.5", lw=0.8, ls=":", label="steady cruise J_ss")
    for i, c in enumerate(sorted(cross, key=lambda c: c["peak_altitude_mach"])):
        ax.plot([c["peak_altitude_mach"]], [c["J"]], CROSSING_MARKERS[i % len(CROSSING_MARKERS)],
                color="k", ms=6, label=f"H = J at M = {c['peak_altitude_mach']:.2f}: {c['verdict']}")
    name = "fig1_family.png" if earth == "flat" else "fig7_family.png"
    paths.append(_finish(plt, fig, ax, MACH_LABEL, "J, H (lb/ft)", label, os.path.join(out_dir, name)))
    # H - J along the family: its zeros are the free-period orbits.
    fig, ax = plt.subplots(figsize=(6.6, 4.0))
    ax.plot(M, H - J, "-", color="tab:purple", label="H − J along the family")
    ax.axhline(0.0, color="k", lw=0.8)
    for c in cross:
        ax.plot([c["peak_altitude_mach"]], [0.0], "ko", ms=6)
    paths.append(_finish(plt, fig, ax, MACH_LABEL, "H − J (lb/ft)",
                         "H − J along the family (zeros: H = J orbits)",
                         os.path.join(out_dir, "h_minus_j.png")))
    if earth == "flat" and cross:
        # Fig. 2: the crossing of least J in detail.
        c = min(cross, key=lambda c: c["J"])
        Mc = c["peak_altitude_mach"]
        # A contiguous stretch of the family around the crossing (a Mach window
        # would also catch the other branch at the same Mach).
        i = min(c["between_members"])
        sel = slice(max(i - 8, 0), min(i + 9, M.size))
        fig, ax = plt.subplots(figsize=(6.6, 4.8))
        ax.plot(M[sel], J[sel], "o-", ms=3, color="tab:blue", label="J")
        ax.plot(M[sel], H[sel], "s--", ms=3, color="tab:red", label="H")
        ax.plot([Mc], [c["J"]], "ko", ms=7, label=f"H = J at M = {Mc:.3f}")
        paths.append(_finish(plt, fig, ax, MACH_LABEL, "J, H (lb/ft)",
                             "Fig. 2  Periodic family, flat Earth: the H = J crossing",
                             os.path.join(out_dir, "fig2_crossing.png")))
    if earth == "spherical":
        F = json.loads(str(d["parameters_json"]))["F"]
        E = d["min_energy_bar"] * F
        order = np.argsort(E)
        fig, ax = plt.subplots(figsize=(6.6, 4.8))
        ax.plot(E, J, "-", color="tab:blue", label="periodic family")
        ax.plot(E[order], d["J_steady"][order], "-", color="0.4", label="steady cruise (same energy)")
        for i, c in enumerate(sorted(cross, key=lambda c: c["peak_altitude_mach"])):
            # Crossings sit close together: a marker each, the numbers in the legend.
            ax.plot([c["min_specific_energy_bar"] * F], [c["J"]],
                    CROSSING_MARKERS[i % len(CROSSING_MARKERS)],
                    color="k", ms=6, label=f"H = J at M = {c['peak_altitude_mach']:.2f}: "
                                           f"{c['saving_percent']:.2f} % below steady")
        paths.append(_finish(plt, fig, ax, "minimum specific energy on the orbit (ft)", "J (lb/ft)",
                             "Fig. 8  Periodic vs steady-state, spherical Earth",
                             os.path.join(out_dir, "fig8_periodic_vs_steady.png")))
    return paths
