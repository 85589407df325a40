"""Family figures, drawn from a stored family.npz and its summary.json: J and H against the
family label, H - J, and the problem's own family figures (the cruise: the paper's Figs. 1,
2, 7 and 8)."""
from __future__ import annotations

import json
import os

import numpy as np

from core.plotting import finish_axes as finish
from core.plotting import pyplot

CROSSING_MARKERS = "osD^v<>p"


def read_family(family_npz: str, summary_json: str) -> tuple:
    from core.npzfile import CheckedNpz
    with CheckedNpz(family_npz) as z:          # headers checked first: bounded, passive data
        d = {k: z.get(k) for k in z.names()}
    with open(summary_json) as fh:
        return d, json.load(fh)


def generic_family_figures(d: dict, summary: dict, out_dir: str) -> list:
    plt = pyplot()
    x, J, H = d["label"], d["J"], d["H"]
    name = str(d["label_name"])
    cross = sorted(summary["crossings"], key=lambda c: c["label"])
    fig, ax = plt.subplots(figsize=(6.6, 4.8))
    ax.plot(x, J, "-", color="tab:blue", label="J")
    ax.plot(x, H, "--", color="tab:red", label="H")
    for i, c in enumerate(cross):
        ax.plot([c["label"]], [c["J"]], CROSSING_MARKERS[i % len(CROSSING_MARKERS)], color="k", ms=6,
                label=f"H = J at {c['label']:.4g}: {c['verdict']}")
    paths = [finish(plt, fig, ax, name, "J, H", "The family: J and H",
                    os.path.join(out_dir, "family.png"))]
    fig, ax = plt.subplots(figsize=(6.6, 4.0))
    ax.plot(x, H - J, "-", color="tab:purple", label="H − J along the family")
    ax.axhline(0.0, color="k", lw=0.8)
    for c in cross:
        ax.plot([c["label"]], [0.0], "ko", ms=6)
    paths.append(finish(plt, fig, ax, name, "H − J", "H − J along the family (zeros: H = J orbits)",
                        os.path.join(out_dir, "h_minus_j.png")))
    return paths


VERDICT_COLORS = {"locally_minimizing": "tab:green", "not_minimizing": "tab:red",
                  "inconclusive": "tab:orange"}


def parameter_family_figure(d: dict, summary: dict, out_dir: str) -> list:
    """family.png: J, the period and each design value against the parameter, a marker per
    member coloured by its verdict, the folds as vertical lines."""
    from core.plotting import fixed_layout, save_figure
    plt = pyplot()
    x, name = d["label"], str(d["label_name"])
    design = sorted(k for k in d if k.startswith("design_"))
    rows = [("J", d["J"]), ("period", d["period"])] + [(k[len("design_"):], d[k]) for k in design]
    rows = [r for i, r in enumerate(rows) if i < 2 or not np.allclose(r[1], d["J"])]   # w0 = J
    fig, axes = plt.subplots(len(rows), 1, figsize=(6.6, 1.9 * len(rows) + 0.9), sharex=True,
                             squeeze=False)
    verdicts = [str(v) for v in d["verdict"]]
    for ax, (label, y) in zip(axes[:, 0], rows):
        ax.plot(x, y, "-", color="0.6", lw=1)
        for v in sorted(set(verdicts)):
            sel = np.array([w == v for w in verdicts])
            ax.plot(x[sel], y[sel], "o", ms=3, color=VERDICT_COLORS.get(v, "tab:blue"),
                    label=(v.replace("_", " ") or "not verified") if ax is axes[0, 0] else None)
        for f in np.atleast_1d(d["folds"]):
            ax.axvline(float(f), color="k", ls=":", lw=0.8)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        if str(d["scale"]) == "log":
            ax.set_xscale("log")
    axes[-1, 0].set_xlabel(name)
    axes[0, 0].legend(fontsize=8)
    axes[0, 0].set_title(f"The optimum against {name} ({summary['members']} members)", fontsize=10)
    fixed_layout(fig, len(rows))
    return [save_figure(plt, fig, os.path.join(out_dir, "family.png"))]


def family_figures(family_npz: str, summary_json: str, out_dir: str, problem=None) -> list:
    """Write the generic family figures and the problem's own; return the paths."""
    os.makedirs(out_dir, exist_ok=True)
    d, summary = read_family(family_npz, summary_json)
    if str(d.get("kind", "")) == "parameter":
        return parameter_family_figure(d, summary, out_dir)
    paths = generic_family_figures(d, summary, out_dir)
    if problem is None:
        from problems import rebuild
        problem = rebuild(json.loads(str(d["problem_json"])), family_npz)
    if getattr(problem, "family_figures_hook", None) is not None:
        paths += list(problem.family_figures_hook(d, summary, out_dir))
    return paths
