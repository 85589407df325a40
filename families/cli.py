"""`family CONFIG [--out DIR]`: trace a family of periodic extremals and verify its H = J orbits.

Exit codes: 0 the family was traced (a family in a parameter: `to` was reached), 3 a
family in a parameter stopped before `to` (a fold, a failure at min_step, members), 1 the
start orbit could not be closed (or the run failed numerically), 2 bad input (including an
output location that cannot be written), 130 interrupted (143 SIGTERM).  The members are stored every few members
while they are traced, so a failure, Ctrl-C or SIGTERM keeps what was traced, and the H = J
crossings verified so far.
"""
from __future__ import annotations

import os
import sys

from core import interrupt
from core.cliutil import config_parser, run_config_command, run_interruptible

CHECKPOINT_EVERY = 10      # members between two stores of the family so far


def _keep_partial(exc, cfg, out, store) -> str:
    """Store the run carried by an exception; say what was kept."""
    partial = getattr(exc, "partial", None)
    if not partial:
        return "nothing traced yet, nothing written"
    with interrupt.finishing():      # storing it re-integrates orbits, through checks
        store(partial, cfg, out)
    n = len(getattr(partial, "crossings", []))
    crossings = f" and {n} verified H = J crossing{'s' if n != 1 else ''} (crossings/)" if n else ""
    folder = "" if hasattr(partial, "crossings") else " and members/"
    return (f"kept {len(partial.members)} members{crossings} in {out}: family.npz, family.csv"
            f"{',' if folder else ' and'} summary.json{folder} (complete: false)")


def _traced(trace, cfg, out, store):
    """(the run, None), or (None, the exit code) after one line on a failure."""
    from core.checks import ConfigError
    try:
        return trace(), None
    except ConfigError as exc:
        print(f"family: error: {exc}", file=sys.stderr)
        return None, 2
    except KeyboardInterrupt as exc:
        print(f"family: {interrupt.name()}; {_keep_partial(exc, cfg, out, store)}", file=sys.stderr)
        return None, interrupt.exit_code()
    except (RuntimeError, ValueError, ArithmeticError) as exc:
        interrupt.check()
        # Numerical failure of the start orbit or the branch switch: a message, not a traceback.
        print(f"family: {exc}; {_keep_partial(exc, cfg, out, store)}", file=sys.stderr)
        return None, 1


def _drawn(summary, out, problem, workers, files: str):
    """None once the figures are drawn, or the exit code of a signal while they were."""
    try:
        _figures(summary, out, problem, workers)
    except KeyboardInterrupt as exc:
        missing = ", ".join(getattr(exc, "figures_missing", [])) or "none"
        print(f"family: {interrupt.name()} while drawing the figures; {files} are written in "
              f"{out}; figures not written: {missing}", file=sys.stderr)
        return interrupt.exit_code()
    return None


def main(argv=None) -> int:
    return run_interruptible("family", _main, argv)


def _main(argv) -> int:
    parser = config_parser("family", __doc__, "family")
    parser.add_argument("--quiet", action="store_true", help="no line per member")
    from verify.cli import add_problem_arguments
    add_problem_arguments(parser)
    args = parser.parse_args(argv)
    from .config import load_family_config
    return run_config_command("family", load_family_config, args, _run)


def _run(cfg, out: str, args) -> int:
    from core.figure_workers import FigureWorkers
    plots = cfg.plots and not args.no_plots
    workers = FigureWorkers.start() if plots else None   # matplotlib loads while we trace
    try:
        return _trace_and_store(cfg, out, args, workers)
    finally:
        if workers is not None:
            workers.close()


def _trace_and_store(cfg, out: str, args, workers) -> int:
    from core.checks import ConfigError
    from .run import run_family
    from .store import write_family
    log = (lambda *a, **k: None) if args.quiet else (lambda msg: print(msg, flush=True))
    cfg.problem_file, cfg.trust_source = args.problem, args.trust_source
    if cfg.parameter is not None:
        return _trace_parameter(cfg, out, args, workers, log)
    run, code = _traced(lambda: run_family(cfg, log, checkpoint=lambda part: write_family(part, cfg, out),
                                           every=CHECKPOINT_EVERY), cfg, out, write_family)
    if run is None:
        return code
    try:
        summary = write_family(run, cfg, out)
    except KeyboardInterrupt:
        print(f"family: {interrupt.name()} while writing {out}; the files there are the last "
              "complete ones", file=sys.stderr)
        return interrupt.exit_code()
    _print_summary(summary)
    if cfg.plots and not args.no_plots:
        code = _drawn(summary, out, run.hs.problem, workers,
                      "family.npz, family.csv, summary.json and crossings/")
        if code is not None:
            return code
    print(f"written to {out}: family.npz, family.csv, summary.json, crossings/")
    return 0


def _trace_parameter(cfg, out: str, args, workers, log) -> int:
    """family with continuation.parameter: the optimum followed by direct solves."""
    from .parameter import run_parameter_family
    from .parameter_store import write_parameter_family as store
    run, code = _traced(lambda: run_parameter_family(cfg, log, checkpoint=lambda part: store(
        part, cfg, out)), cfg, out, store)
    if run is None:
        return code
    summary = store(run, cfg, out)
    _print_parameter_summary(summary)
    if cfg.plots and not args.no_plots:
        code = _drawn(summary, out, run.problem, workers,
                      "family.npz, family.csv, summary.json and members/")
        if code is not None:
            return code
    print(f"written to {out}: family.npz, family.csv, summary.json, members/")
    return 0 if run.reached else 3


def _print_parameter_summary(summary: dict) -> None:
    name, last = summary["parameter"], summary["last"]
    print(f"\n{summary['members']} members, {name} {summary['range'][0]:.6g} .. "
          f"{summary['range'][1]:.6g}, {summary['seconds']:.2f} s "
          f"({summary['seconds_per_member']:.2f} s per member): {summary['stop_reason']}")
    design = "".join(f", {k} = {last[k]:.10g}" for k in summary["design_names"])
    print(f"last member: {name} = {last[name]:.10g}: J = {last['J']:.12g}, period "
          f"{last['period']:.10g}{design}, {last['status']}, {last['verdict'] or 'not verified'}")
    for f in summary["folds"]:
        print(f"fold at {name} = {f:.8g}")
    for e in summary["events"]:
        print(f"event between members {e['between'][0]} and {e['between'][1]} ({name} "
              f"{e['values'][0]:.6g} .. {e['values'][1]:.6g}): {e['kind']}: {e['detail']}")


def _print_summary(summary: dict) -> None:
    label = summary["label"]
    print(f"\n{summary['members']} members, {label} {summary['label_range'][0]:.4f} .. "
          f"{summary['label_range'][1]:.4f}, {summary['seconds']:.2f} s "
          f"({summary['seconds_per_member'] * 1e3:.0f} ms per member); max closure "
          f"{summary['max_closure']:.1e}")
    for b in summary["branches"]:
        print(f"branch {'+' if b['branch'] > 0 else '-'}: {b['reason']}")
    print(f"folds at {label} = {', '.join(f'{m:.4f}' for m in summary['folds']) or 'none'}")
    for e in summary["unit_circle_events"]:
        print(f"unit circle: member {e['index']} ({label} {e['label']:.4f}): {e['detail']}")
    for c in summary["crossings"]:
        saving = f", saving {c['saving_percent']:.3f} %" if "saving_percent" in c else ""
        print(f"H = J at {label} = {c['label']:.5f}: J = {c['J']:.12f}{saving}, verdict "
              f"{c['verdict']} ({c['reason']})")


def _figures(summary: dict, out: str, problem, workers) -> None:
    """The family's figures and each crossing's, shared among the drawing processes (or
    drawn here without them)."""
    from transcription.figures import figures_from_file, share_orbit_figures
    from .figures import family_figures
    family_args = (os.path.join(out, "family.npz"), os.path.join(out, "summary.json"),
                   os.path.join(out, "figures"))
    crossings = [(c["solution"], os.path.join(os.path.dirname(c["solution"]), "figures"),
                  f"H = J at {summary['label']} = {c['label']:.3g}")
                 for c in summary.get("crossings", [])]
    print(f"drawing the figures in {family_args[2]}" + (" and crossings/" if crossings else ""),
          flush=True)
    if workers is None:
        paths = family_figures(*family_args, problem)
        for args in crossings:
            paths += figures_from_file(*args)
        errors = []
    else:
        workers.submit(family_figures, family_args, 4.0, ["the family figures"])
        for args in crossings:
            share_orbit_figures(workers, *args, problem)
        report = workers.wait()
        paths, errors = report.paths, report.errors
    for e in errors:
        print(f"family: warning: a figure could not be drawn ({e})", file=sys.stderr)
    print(f"figures: {len(paths)} files under {out}")


if __name__ == "__main__":
    sys.exit(main())
