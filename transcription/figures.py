"""Figures of one orbit, drawn from a stored solution file: every state, control and output
against the independent variable, a phase portrait, and the problem's own figures (the
cruise problem's Figs. 3-6).  Plotting reads only the stored arrays and the problem."""
from __future__ import annotations

import os

import numpy as np

from problems.cruise_figures import pyplot, save_figure
from .analysis import problem_of, solution_view
from .solution import OrbitSolution, load_solution


def _panels(plt, view, series: list, ylabels: list, title: str, path: str) -> str:
    n = len(series)
    fig, axes = plt.subplots(n, 1, figsize=(6.4, 1.9 * n + 0.8), sharex=True, squeeze=False)
    for ax, values, label in zip(axes[:, 0], series, ylabels):
        for k, lv in enumerate(view.levels):
            m = view.arc == k
            ax.plot(view.s[m], values[m], label=(lv or None) if lv not in view.levels[:k] else None)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel(view.problem.independent)
    if any(view.levels):
        axes[0, 0].legend(fontsize=8)
    axes[0, 0].set_title(title, fontsize=10)
    fig.tight_layout()
    return save_figure(plt, fig, path)


def generic_figures(view, out_dir: str, title: str = "") -> list:
    """states.png, controls.png, outputs.png and phase_portrait.png."""
    plt = pyplot()
    os.makedirs(out_dir, exist_ok=True)
    pr = view.problem
    suffix = f" - {title}" if title else ""
    paths = [_panels(plt, view, list(view.x), list(pr.state_names), "States" + suffix,
                     os.path.join(out_dir, "states.png"))]
    if pr.n_u:
        paths.append(_panels(plt, view, list(view.u), list(pr.control_names), "Controls" + suffix,
                             os.path.join(out_dir, "controls.png")))
    if pr.output_names:
        out = view.outputs()
        paths.append(_panels(plt, view, [out[n] for n in pr.output_names], list(pr.output_names),
                             "Outputs" + suffix, os.path.join(out_dir, "outputs.png")))
    if pr.n_x >= 2:
        # The two states that move most, relative to their size.
        rel = np.ptp(view.x, axis=1) / np.maximum(np.max(np.abs(view.x), axis=1), 1e-300)
        i, j = np.argsort(-rel)[:2]
        fig, ax = plt.subplots(figsize=(5.6, 4.8))
        for k, lv in enumerate(view.levels):
            m = view.arc == k
            ax.plot(view.x[i, m], view.x[j, m], label=lv or None)
        ax.set_xlabel(pr.state_names[i])
        ax.set_ylabel(pr.state_names[j])
        ax.set_title("Phase portrait" + suffix, fontsize=10)
        ax.grid(alpha=0.3)
        if any(view.levels):
            ax.legend(fontsize=8)
        fig.tight_layout()
        paths.append(save_figure(plt, fig, os.path.join(out_dir, "phase_portrait.png")))
    return paths


def orbit_figures(sol: OrbitSolution, out_dir: str, title: str = "") -> list:
    """Write the generic figures and the problem's own into out_dir; return the paths."""
    problem = problem_of(sol)
    view = solution_view(problem, sol, samples_per_segment=30)
    paths = generic_figures(view, out_dir, title)
    if problem.figures_hook is not None:
        paths += list(problem.figures_hook(view, out_dir, title))
    return paths


def figures_from_file(solution_path: str, out_dir: str, title: str = "") -> list:
    return orbit_figures(load_solution(solution_path), out_dir, title)
