"""Figures of one orbit, drawn from a stored solution file: every state, control and output
against the independent variable, a phase portrait, and the problem's own figures (the
cruise problem's Figs. 3-6).  Plotting reads only the stored arrays and the problem."""
from __future__ import annotations

import os
import time

import numpy as np

from core.plotting import fixed_layout, pyplot, save_figure
from core import interrupt
from core.solution import OrbitSolution, load_solution
from .analysis import problem_of, solution_view

OWN = "the problem's own figures"     # the unit of orbit_figures that is the problem's hook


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
    fixed_layout(fig, n)
    return save_figure(plt, fig, path)


def generic_names(problem) -> list:
    """The files generic_figures writes for a problem, in order."""
    return (["states.png"] + (["controls.png"] if problem.n_u else [])
            + (["outputs.png"] if problem.output_names else [])
            + (["phase_portrait.png"] if problem.n_x >= 2 else []))


def generic_figures(view, out_dir: str, title: str = "", paths: list | None = None,
                    names=None) -> list:
    """states.png, controls.png, outputs.png and phase_portrait.png, or those of them in
    `names` (appended to `paths` as each is written; a recorded Ctrl-C or SIGTERM stops
    between two figures)."""
    plt = pyplot()
    os.makedirs(out_dir, exist_ok=True)
    pr = view.problem
    names = set(generic_names(pr) if names is None else names)
    suffix = f" - {title}" if title else ""
    paths = [] if paths is None else paths
    if "states.png" in names:
        interrupt.check()
        paths.append(_panels(plt, view, list(view.x), list(pr.state_names), "States" + suffix,
                             os.path.join(out_dir, "states.png")))
    if pr.n_u and "controls.png" in names:
        interrupt.check()
        paths.append(_panels(plt, view, list(view.u), list(pr.control_names), "Controls" + suffix,
                             os.path.join(out_dir, "controls.png")))
    if pr.output_names and "outputs.png" in names:
        interrupt.check()
        out = view.outputs()
        paths.append(_panels(plt, view, [out[n] for n in pr.output_names], list(pr.output_names),
                             "Outputs" + suffix, os.path.join(out_dir, "outputs.png")))
    if pr.n_x >= 2 and "phase_portrait.png" in names:
        interrupt.check()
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
        fixed_layout(fig)
        paths.append(save_figure(plt, fig, os.path.join(out_dir, "phase_portrait.png")))
    return paths


def own_names(problem) -> list:
    """The file names of the problem's own figures, if its hook says them (figure_names:
    then each is a unit of its own, which the drawing processes can share)."""
    return list(getattr(problem.figures_hook, "figure_names", None) or [])


def orbit_figures(sol: OrbitSolution, out_dir: str, title: str = "", units=None) -> list:
    """Write the generic figures and the problem's own into out_dir, or only the `units`
    among them (file names, and OWN for the figures of a hook that does not name them);
    return the paths.

    A KeyboardInterrupt (Ctrl-C or SIGTERM, recorded) leaves with `figures_written` and
    `figures_missing` (file names) on the exception: the files already written are whole
    (each is written atomically), the others were not written."""
    t0 = time.time()
    problem = problem_of(sol)
    hook = problem.figures_hook
    chosen = lambda n: units is None or n in units
    generic = [n for n in generic_names(problem) if chosen(n)]
    named = [n for n in own_names(problem) if chosen(n)] if hook is not None else []
    unnamed = hook is not None and not own_names(problem) and chosen(OWN)
    paths, hook_done = [], False
    try:
        view = solution_view(problem, sol, samples_per_segment=30)
        generic_figures(view, out_dir, title, paths, generic)
        for name in named:
            interrupt.check()
            paths += list(hook(view, out_dir, title, names=[name]))
        if unnamed:
            interrupt.check()
            paths += list(hook(view, out_dir, title))
            hook_done = True
        interrupt.check()       # the problem's figures have no check inside
        return paths
    except KeyboardInterrupt as exc:
        written = [os.path.basename(p) for p in paths]
        if unnamed and not hook_done and os.path.isdir(out_dir):
            # the problem's own figures written before the signal (their names are its own)
            written += sorted(f for f in os.listdir(out_dir) if not f.startswith(".")
                              and f not in written and os.path.getmtime(os.path.join(out_dir, f)) >= t0)
        listed = generic + named
        exc.figures_written = written
        exc.figures_missing = [n for n in listed if n not in written] + (
            [("the rest of " if len(written) > len(listed) else "") + OWN]
            if unnamed and not hook_done else [])
        raise


def figures_from_file(solution_path: str, out_dir: str, title: str = "", units=None) -> list:
    return orbit_figures(load_solution(solution_path), out_dir, title, units)


def unit_costs(problem) -> dict:
    """Relative drawing cost of each figure of an orbit (measured: about 0.05 s a figure
    and 0.05 s a panel; a problem's own set that is not named counts as four figures)."""
    n = {"states.png": problem.n_x, "controls.png": problem.n_u,
         "outputs.png": len(problem.output_names), "phase_portrait.png": 1}
    costs = {name: 0.5 + n[name] for name in generic_names(problem)}
    if problem.figures_hook is not None:
        named = own_names(problem)
        costs.update({name: 1.5 for name in named} if named else {OWN: 6.0})
    return costs


def share_orbit_figures(workers, solution_path: str, out_dir: str, title: str, problem) -> None:
    """Send the figures of one stored orbit to the drawing processes (core.figure_workers)."""
    workers.share(figures_from_file, (solution_path, out_dir, title), unit_costs(problem))
