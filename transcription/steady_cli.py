"""`steady CONFIG [--out DIR] [--no-plots]`: the optimal steady state of a run config's problem
and the π-test at it: is periodic operation better than steady operation, to second order?

Writes DIR/steady.json (the OSS, its costates, whether it is a continuum, and the π-test:
verdict, negative bands, the most negative frequency, its period and direction) and
DIR/figures/pi_test.png (the smallest eigenvalue of Pi against the frequency).
Exit codes: 0 the test ran (whatever its verdict), 1 the steady state could not be
found, 2 bad input (including a problem with no steady state: a forced one).
"""
from __future__ import annotations

import os
import sys

from core.cliutil import config_parser, run_config_command, run_interruptible
from core.output import write_json
from .config import load_config
from .steady import optimal_steady_state, steady_applicability, steady_guess, steady_report


def main(argv=None) -> int:
    return run_interruptible("steady", _main, argv)


def _main(argv) -> int:
    parser = config_parser("steady", __doc__, "run")
    parser.add_argument("--line", nargs=4, metavar=("STATE", "FROM", "TO", "N"),
                        help="along a continuum of steady states: the π-test at N values of STATE, "
                             "each steady state continued from the one before (steady_line.csv, "
                             "figures/pi_test_line.png)")
    args = parser.parse_args(argv)
    return run_config_command("steady", load_config, args, _run)


def steady_line(cfg, state: str, values) -> list:
    """The OSS with `state` held at each of `values` in turn (each started from the one
    before; a continuum's points) and the π-test at each: rows of plain numbers."""
    import numpy as np
    from .pi_test import pi_test
    pr = cfg.problem
    start = optimal_steady_state(pr, cfg.bounds, steady_guess(cfg))
    if start.status != "optimal":
        return [{state: float(v), "status": start.status} for v in values]
    values = np.asarray(values, float)
    x0 = start.x[pr.state_names.index(state)]
    rows = {}
    for sign in (1, -1):                 # outwards from the start, each side in turn
        prev = start
        side = [i for i in range(values.size) if (values[i] >= x0) == (sign > 0)]
        for i in sorted(side, key=lambda i: abs(values[i] - x0)):
            guess = dict(zip(pr.state_names, prev.x), **dict(zip(pr.control_names, prev.u)))
            guess[state] = values[i]
            if prev.T is not None:
                guess["__switched__"] = prev.T
            ss = optimal_steady_state(pr, dict(cfg.bounds, **{state: (values[i], values[i])}), guess)
            if ss.status != "optimal":
                rows[i] = {state: float(values[i]), "status": ss.status}
                break
            prev = ss
            t = pi_test(pr, ss, points=200, bounds=cfg.bounds)
            rows[i] = {state: float(values[i]), "status": "optimal", "J": ss.J,
                       "verdict": t.verdict, "min_eigenvalue": t.min_eigenvalue,
                       "omega_most_negative": t.omega_most_negative,
                       "negative_bands": t.negative_bands}
    return [rows[i] for i in sorted(rows, key=lambda i: values[i])]


def _run(cfg, out: str, args) -> int:
    why = steady_applicability(cfg.problem)
    if why:
        print(f"steady: error: {cfg.path}: the problem has no steady state: {'; '.join(why)}",
              file=sys.stderr)
        return 2
    if args.line:
        return _run_line(cfg, out, args)
    rep = steady_report(cfg)
    write_json(os.path.join(out, "steady.json"), rep)
    print(f"optimal steady state  J = {rep['J']:.12g}  ({rep['status']})"
          + ("  a continuum of steady states" if rep["continuum"] else ""))
    for kind in ("states", "controls", "design", "switched"):
        if rep.get(kind):
            print(f"  {kind:<9} " + ", ".join(f"{k} = {v:.8g}" for k, v in rep[kind].items()))
    if rep["status"] != "optimal":
        what = ("no constant state satisfies f = 0 within the bounds" if "nfeasible" in rep["status"]
                else "the steady-state NLP did not converge")
        print(f"steady: {what} (Ipopt: {rep['status']}); written {out}", file=sys.stderr)
        return 1
    t = rep["pi_test"]
    bands = ", ".join(f"[{a:.6g}, {b:.6g}]" for a, b in t["negative_bands"]) or "none"
    if t["omega_most_negative"] is not None:
        print(f"pi-test   {t['verdict']}: min eigenvalue {t['min_eigenvalue']:.6g} at w = "
              f"{t['omega_most_negative']:.6g} (period {t['period_most_negative']:.6g}); negative "
              f"bands {bands}; searched w in [{t['omega_range'][0]:.3g}, {t['omega_range'][1]:.3g}]")
    else:
        print(f"pi-test   {t['verdict']}")
    for note in t["notes"]:
        print(f"  note: {note}")
    if cfg.plots and not args.no_plots and t["omega"]:
        print(f"figure: {_figure(rep, os.path.join(out, 'figures'), cfg.name)}")
    print(f"written to {out}: steady.json")
    return 0


def _run_line(cfg, out: str, args) -> int:
    import csv
    import io
    import numpy as np
    from core.output import write_atomic
    state, lo, hi, n = args.line
    try:
        if state not in cfg.problem.state_names:
            raise ValueError(f"{state} is not a state ({', '.join(cfg.problem.state_names)})")
        values = np.linspace(float(lo), float(hi), int(n))
    except ValueError as exc:
        print(f"steady: error: --line: {exc}", file=sys.stderr)
        return 2
    rows = steady_line(cfg, state, values)
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow([state, "status", "J", "verdict", "min_eigenvalue", "omega_most_negative"])
    for r in rows:
        w_min = r.get("omega_most_negative")
        w_min = float("nan") if w_min is None else w_min
        w.writerow([f"{r[state]:.10g}", r["status"], f"{r.get('J', float('nan')):.12g}",
                    r.get("verdict", ""), f"{r.get('min_eigenvalue', float('nan')):.6g}",
                    f"{w_min:.6g}"])
        print(f"{state} {r[state]:9.5g}  {r['status']:<9} {r.get('verdict', ''):<17} min eig "
              f"{r.get('min_eigenvalue', float('nan')): .4e} at w {w_min:.4g}")
    os.makedirs(out, exist_ok=True)
    write_atomic(os.path.join(out, "steady_line.csv"), buf.getvalue().encode())
    if cfg.plots and not args.no_plots:
        print(f"figure: {_line_figure(rows, state, os.path.join(out, 'figures'), cfg.name)}")
    print(f"written to {out}: steady_line.csv")
    return 0


def _line_figure(rows: list, state: str, out_dir: str, title: str) -> str:
    from core.plotting import finish_axes, pyplot
    plt = pyplot()
    os.makedirs(out_dir, exist_ok=True)
    ok = [r for r in rows if r["status"] == "optimal"]
    fig, ax = plt.subplots(figsize=(6.6, 4.6))
    ax.plot([r[state] for r in ok], [r["min_eigenvalue"] for r in ok], "o-", ms=3,
            label="min over w of the smallest eigenvalue of Pi(w)")
    ax.axhline(0.0, color="k", lw=0.8)
    return finish_axes(plt, fig, ax, state, "min eig Pi", f"The pi-test along the steady states - {title}",
                       os.path.join(out_dir, "pi_test_line.png"))


def _figure(rep: dict, out_dir: str, title: str) -> str:
    from core.plotting import finish_axes, pyplot
    plt = pyplot()
    os.makedirs(out_dir, exist_ok=True)
    t = rep["pi_test"]
    fig, ax = plt.subplots(figsize=(6.6, 4.6))
    ax.semilogx(t["omega"], t["min_eigenvalue_at_omega"], "-", color="tab:blue",
                label="smallest eigenvalue of Pi(w)")
    ax.axhline(0.0, color="k", lw=0.8)
    for a, b in t["negative_bands"]:
        ax.axvspan(a, b, color="tab:red", alpha=0.15)
    ax.plot([t["omega_most_negative"]], [t["min_eigenvalue"]], "ko", ms=5,
            label=f"most negative: w = {t['omega_most_negative']:.4g}")
    return finish_axes(plt, fig, ax, "frequency w (rad per unit of the independent variable)",
                       "min eig Pi(w)", f"The pi-test at the optimal steady state - {title}",
                       os.path.join(out_dir, "pi_test.png"))


if __name__ == "__main__":
    sys.exit(main())
