"""Sweep figures, drawn from sweep.csv: the saving (or J) and the verdict over the swept
parameters, a line plot for one parameter, a filled contour with the verdict boundary for two."""
from __future__ import annotations

import csv
import os

import numpy as np

from core.plotting import finish_axes, pyplot, save_figure

VERDICT_STYLE = {"locally_minimizing": ("o", "tab:green"), "not_minimizing": ("x", "tab:red"),
                 "inconclusive": ("s", "tab:orange"), "": ("^", "0.4")}


def read_table(path: str) -> list:
    with open(path) as fh:
        return list(csv.DictReader(fh))


def _value(row, key):
    try:
        return float(row[key])
    except (KeyError, ValueError, TypeError):
        return np.nan


def sweep_figures(csv_path: str, names: list, out_dir: str) -> list:
    rows = read_table(csv_path)
    os.makedirs(out_dir, exist_ok=True)
    quantity = "saving_percent" if any(r.get("saving_percent") for r in rows) else "J"
    if len(names) == 1:
        return [_line(rows, names[0], quantity, out_dir)]
    return [_contour(rows, names[:2], quantity, out_dir)]


def _markers(ax, x, y, rows):
    """A marker per verdict; points where a bound binds get a marker per active bound."""
    groups = {}
    for i, r in enumerate(rows):
        if r.get("status") != "optimal":
            continue
        active = r.get("active_bounds", "").replace("_", " ")
        groups.setdefault((r.get("verdict", ""), active), []).append(i)
    shapes = iter("v^<>dph")
    for (verdict, active), sel in sorted(groups.items()):
        marker, color = VERDICT_STYLE.get(verdict, VERDICT_STYLE[""])
        if active:
            marker = next(shapes, "P")
        label = (verdict.replace("_", " ") or "not verified") + (f" ({active} active)" if active else "")
        ax.plot(x[sel], y[sel], marker, color=color, ms=6, ls="none", label=label)
    failed = [i for i, r in enumerate(rows) if r.get("status") != "optimal"]
    if failed:
        ax.plot(x[failed], y[failed], "k*", ms=8, ls="none", label="failed / degenerate")


def _line(rows, name, quantity, out_dir) -> str:
    plt = pyplot()
    x = np.array([_value(r, name) for r in rows])
    y = np.array([_value(r, quantity) if r.get("status") == "optimal" else np.nan for r in rows])
    order = np.argsort(x)
    fig, ax = plt.subplots(figsize=(6.6, 4.6))
    ax.plot(x[order], y[order], "-", color="tab:blue", lw=1)
    _markers(ax, x, np.where(np.isfinite(y), y, np.nanmin(y) if np.any(np.isfinite(y)) else 0), rows)
    return finish_axes(plt, fig, ax, name, quantity, f"{quantity} and the verdict over {name}",
                       os.path.join(out_dir, f"sweep_{quantity}.png"))


def _contour(rows, names, quantity, out_dir) -> str:
    plt = pyplot()
    x = np.array([_value(r, names[0]) for r in rows])
    y = np.array([_value(r, names[1]) for r in rows])
    z = np.array([_value(r, quantity) if r.get("status") == "optimal" else np.nan for r in rows])
    ok = np.isfinite(z)
    fig, ax = plt.subplots(figsize=(7.0, 5.2))
    if ok.sum() >= 3:
        cs = ax.tricontourf(x[ok], y[ok], z[ok], levels=14, cmap="viridis")
        fig.colorbar(cs, ax=ax, label=quantity)
        minimizing = np.array([1.0 if r.get("verdict") == "locally_minimizing" else 0.0 for r in rows])
        if ok.sum() >= 3 and 0 < minimizing[ok].sum() < ok.sum():
            ax.tricontour(x[ok], y[ok], minimizing[ok], levels=[0.5], colors="w", linewidths=2)
    _markers(ax, x, y, rows)
    ax.set_xlabel(names[0])
    ax.set_ylabel(names[1])
    ax.set_title(f"{quantity} over {names[0]} and {names[1]} (white: the locally minimizing region's edge)",
                 fontsize=9)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return save_figure(plt, fig, os.path.join(out_dir, f"sweep_{quantity}.png"))
