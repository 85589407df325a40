"""`optimize CONFIG [--out DIR] [--no-plots]`: solve the periodic optimal control problem of a config.

Exit codes: 0 optimal; 3 a solution is stored but is not plainly optimal (status
acceptable, mesh_too_coarse or at_bound: the reasons are printed and in summary.json);
1 the solver failed, or the period collapsed (degenerate); 2 bad input (including an
output location that cannot be written); 130 interrupted (Ctrl-C), 143 terminated (SIGTERM).
Files in DIR are replaced atomically; on failure only summary.json is written, and an earlier
solution.npz is kept.  A signal during the figures keeps solution.npz and summary.json and
says which figures were not written.
"""
from __future__ import annotations

import os
import sys

from core import interrupt
from core.cliutil import config_parser, run_config_command, run_interruptible
from core.output import write_json
from core.solution import save_solution
from core.records import QUALIFIED, is_stored
from .config import ConfigError, load_config

EXIT_QUALIFIED = 3


def _fmt_range(v) -> str:
    return f"[{v[0]:.5g}, {v[1]:.5g}]"


def format_summary(s: dict, problem=None) -> str:
    """The terminal summary; a problem's summary_lines print its hook's values."""
    lines = [
        f"status              {s['status']}" + (f"  ({s.get('message')})" if s["status"] not in
                                                ("optimal",) + QUALIFIED else ""),
        f"problem             {s['problem']}",
        f"J                   {s['J']:.12g}",
    ]
    lines.append(f"period              {s['period']:.10g}" + (f"   arcs {s['arcs']}" if s["arcs"] else ""))
    if len(s["phase_durations"]) > 1:
        lines.append(f"phase durations     {', '.join(f'{v:.10g}' for v in s['phase_durations'])}")
    for name, value in s["design"].items():
        lines.append(f"{name:<19} {value:.10g}   (design)")
    if problem is not None and problem.summary_lines is not None:
        lines += list(problem.summary_lines(s))
    for name, rng in s["outputs"].items():
        lines.append(f"{name:<19} {_fmt_range(rng)}   (min, max along the orbit)")
    lines += [
        f"H - J               {s['H_minus_J']:.3e}   H variation {s['H_variation']:.3e}"
        + ("   (H = J is a free period's condition)" if s.get("period_fixed") else ""),
        f"active bounds       {', '.join(s['active_bounds']) or 'none'}",
        f"iterations          {s['iterations']}   solve {s['solve_seconds']:.3f} s, build {s['build_seconds']:.3f} s",
    ]
    if s.get("structure_detection"):
        arcs = " -> ".join(f"{a['level']} "
                           f"{a.get('duration', a.get('detected_duration', float('nan'))):.6g}"
                           for a in s["structure"])
        chosen = [c for c in s.get("structure_candidates", []) if c["chosen"]]
        how = chosen[0]["source"] if chosen else "structure detection"
        tried = len(s.get("structure_candidates", []))
        lines.append(f"structure (auto)    {arcs}  (from the {how}; best of {tried} candidates)")
    for w in s.get("warnings", []):
        lines.append(f"WARNING: {w}")
    if s.get("mesh_history"):
        h = s["mesh_history"]
        errors = " -> ".join(f"{p['max_error']:.1e}" for p in h)
        state = "within" if h[-1].get("converged") else "ABOVE"
        lines.append(f"mesh error          {errors} in {len(h)} pass{'es' if len(h) > 1 else ''}, "
                     f"{h[-1]['n_points']} points ({state} mesh.tolerance {s['mesh_tolerance']:.0e})")
    for q in s.get("qualifications", []):
        lines.append(f"NOT OPTIMAL: {q['status']}: {q['reason']}")
    if s.get("degenerate_period"):
        lines.append("WARNING: the period collapsed: no orbit, the limit of ever faster switching "
                     f"or a rest point ({'; '.join(s.get('degenerate_reasons', []))})")
    return "\n".join(lines)


def main(argv=None) -> int:
    return run_interruptible("optimize", _main, argv)


def _main(argv) -> int:
    parser = config_parser("optimize", __doc__, "run")
    parser.add_argument("--quiet", action="store_true", help="no Ipopt log")
    parser.add_argument("--steady", action="store_true",
                        help="add the optimal steady state and the pi-test at it to summary.json "
                             "(see `steady CONFIG`)")
    args = parser.parse_args(argv)
    from core.figure_workers import FigureWorkers
    # Forked before the config is read: matplotlib loads while the problem is built and
    # solved (a config that turns the figures off, or bad input, just stops them).
    args.workers = None if args.no_plots else FigureWorkers.start()
    try:
        return run_config_command("optimize", load_config, args, _run_args)
    finally:
        if args.workers is not None:
            args.workers.close()


def _run_args(cfg, out: str, args) -> int:
    if args.quiet:
        cfg.solver["print_level"] = 0
    try:
        plots = cfg.plots and not args.no_plots
        return _run(cfg, out, plots, args.workers if plots else None, args.steady)
    except KeyboardInterrupt:
        print(f"optimize: {interrupt.name()}; nothing new written to {out}", file=sys.stderr)
        return interrupt.exit_code()


def _run(cfg, out: str, plots: bool, workers, steady: bool) -> int:
    """Solve, store, draw (by the drawing processes, if there are any) and summarize."""
    from .run import solve
    try:
        result = solve(cfg)
    except ConfigError as exc:
        print(f"optimize: error: {exc}", file=sys.stderr)
        return 2
    except (RuntimeError, ValueError, ArithmeticError) as exc:
        interrupt.check()
        # A numerical failure outside Ipopt's own status (e.g. in the guess): say so,
        # leave a failure summary and keep any earlier solution.
        write_json(os.path.join(out, "summary.json"), {"status": "error", "message": str(exc)})
        print(f"optimize: failed: {exc}", file=sys.stderr)
        return 1
    summary = result.summary
    if steady:
        from .steady import steady_section
        summary["steady"] = steady_section(cfg, summary["J"])
    stored = is_stored(summary["status"])
    written = []
    if stored:
        save_solution(result.solution, os.path.join(out, "solution.npz"))
        written.append("solution.npz")
    if stored and plots:
        try:
            written += _figures(result, out, cfg.name, summary, workers)
        except KeyboardInterrupt as exc:
            return _interrupted_figures(exc, out, summary)
    write_json(os.path.join(out, "summary.json"), summary)
    written.insert(1 if stored else 0, "summary.json")
    print()
    print(format_summary(summary, cfg.problem))
    print(f"written to          {out}: {', '.join(written)}")
    if interrupt.requested():     # the signal came after the last check: all is written
        print(f"optimize: {interrupt.name()} after the run finished; {', '.join(written)} "
              f"written to {out}", file=sys.stderr)
        return interrupt.exit_code()
    if not stored:
        return 1
    return 0 if summary["status"] == "optimal" else EXIT_QUALIFIED


def _interrupted_figures(exc, out: str, summary: dict) -> int:
    """A signal while the figures were drawn: the solution is stored; write the summary too
    (with a warning naming the figures not written) and say what is kept."""
    done = getattr(exc, "figures_written", [])
    missing = getattr(exc, "figures_missing", ["the figures"])
    not_written = f"figures not written: {', '.join(missing)}" if missing else "every figure written"
    summary.setdefault("warnings", []).append(
        f"{interrupt.name()} while the figures were drawn: {not_written}")
    write_json(os.path.join(out, "summary.json"), summary)
    kept = f", figures/ {', '.join(done)}" if done else ""
    print(f"optimize: {interrupt.name()} while drawing the figures; kept solution.npz, "
          f"summary.json{kept} in {out}; {not_written}", file=sys.stderr)
    return interrupt.exit_code()


def _figures(result, out: str, title: str, summary: dict, workers) -> list:
    """The figures of the stored solution (by the drawing processes, if there are any); one
    that cannot be drawn is a warning, never a failed run (the solution is already written)."""
    from .analysis import problem_of
    from .figures import orbit_figures, share_orbit_figures
    fig_dir = os.path.join(out, "figures")
    print(f"drawing the figures in {fig_dir}", flush=True)
    try:
        if workers is None:
            paths, errors = orbit_figures(result.solution, fig_dir, title), []
        else:
            share_orbit_figures(workers, os.path.join(out, "solution.npz"), fig_dir, title,
                                problem_of(result.solution))
            report = workers.wait()
            paths, errors = report.paths, report.errors
    except (ArithmeticError, ValueError, RuntimeError, TypeError, IndexError) as exc:
        interrupt.check()
        paths, errors = [], [f"{type(exc).__name__}: {exc}"]
    for e in errors:
        summary.setdefault("warnings", []).append(f"the figures could not be drawn ({e})")
    return [f"figures/ ({len(paths)} files)"] if paths else []


if __name__ == "__main__":
    sys.exit(main())
