"""`verify SOLUTION [--json FILE]`: prove or disprove local optimality of a stored orbit.

Shooting on the Hamiltonian system closes the orbit from the stored direct
solution; then conditions (i)-(v) of the paper's Sec. II are tested.
Exit codes: 0 the verification ran (whatever the verdict), 1 shooting did
not converge, 2 bad input (a file that cannot be read, a model that cannot be
rebuilt exactly, a report that cannot be written), 130 interrupted (143 SIGTERM).
"""
from __future__ import annotations


import os
import sys

import numpy as np

from core import interrupt
from core.cliutil import OneLineParser, run_interruptible
from core.output import OutputError, check_output_file, describe_write_failure, write_json
from core.solution import SolutionFileError, load_solution


def _fmt(v, spec=".3e"):
    return "-" if v is None else format(v, spec)


def _condition_rows(rep: dict) -> list:
    c = rep["conditions"]
    fo = c["first_order"]
    rows = [
        ("shooting", f"{rep['message']} in {rep['shooting_iterations']} iterations", rep["converged"]),
        ("(i) first order", f"closure {_fmt(fo['closure'])}, switch {_fmt(fo['switch_residual'])}, "
                            f"H-J {_fmt(rep['H_minus_J'])}, H var {_fmt(fo['H_variation'])}, "
                            f"switching law {'holds' if fo['switching_law_holds'] else 'violated'}",
         fo["pass"]),
        ("(i) Legendre-Clebsch", f"min H_uu {c['legendre_clebsch']['min_H_CL_CL']:.4g}"
         if np.isfinite(c['legendre_clebsch']['min_H_CL_CL']) else "no smooth control",
         c["legendre_clebsch"]["pass"]),
    ]
    if not rep.get("indirect_conditions_apply", True):
        return rows + [("(ii)-(v)", "do not apply: " + "; ".join(rep["not_applicable"]), None)]
    ric = c["riccati"]
    if rep.get("forced"):
        loop = c["closed_loop_not_periodic"]
        return rows + [
            ("(ii) Riccati", (f"P0 from {ric['chosen']} (forced: no flow vector), max |P| "
                              f"{_fmt(ric['max_norm_P'], '.4g')}") if ric["chosen"] else
             f"no bounded real symmetric P(0) among {ric['candidates_tried']} invariant subspaces",
             ric["pass"]),
            ("(iii) closed loop", f"min |mu - 1| over the chosen multipliers "
                                  f"{_fmt(loop['min_distance_of_chosen_to_1'])}", loop["pass"]),
            ("(iv)-(v)", "no switches, no flow vector: not needed for a forced smooth orbit", None)]
    rows += [
        ("(ii) Riccati", (f"P0 from {ric['chosen']}: min sigma(X1) {_fmt(ric['min_sigma_X1'])}, max |P| "
                          f"{_fmt(ric['max_norm_P'], '.4g')}, det sign changes {ric['det_sign_changes']}")
         if ric["chosen"] else f"no real symmetric P(0) among {ric['candidates_tried']} invariant subspaces",
         ric["pass"]),
        ("(iii) unit circle", f"min ||mu|-1| {_fmt(c['eigenvalues_off_unit_circle']['min_distance_to_unit_circle'])}, "
                              f"unity pair |mu-1| {_fmt(c['eigenvalues_off_unit_circle']['unity_pair_deviation'])}, "
                              f"dr_p/dH {rep['d_period_d_H']:.4g}", c["eigenvalues_off_unit_circle"]["pass"]),
        ("(iv) distinct", f"min separation {_fmt(c['eigenvalues_distinct']['min_separation'])}",
         c["eigenvalues_distinct"]["pass"]),
        ("(v) J_riri", ", ".join(f"{v:.5g}" for v in c["switch_curvature"]["values"]) or "no switches",
         c["switch_curvature"]["pass"]),
    ]
    return rows


def _active_line(a: dict) -> str:
    """Where a constraint binds along the orbit, or that a parameter (the period, an arc's
    duration, a design parameter) sits on its bound."""
    if "intervals" not in a:
        return f"active: {a['name']} (on its bound)"
    return (f"active: {a['name']} on {100 * a.get('fraction_of_period', 0):.1f} % of the period, "
            f"at {', '.join(f'[{i:.6g}, {j:.6g}]' for i, j in a.get('intervals', []))}")


def _direct_line(dsv: dict) -> str:
    if all(m["null_space_dimension"] == 0 for m in dsv["meshes"]):
        return ("direct second variation: no admissible direction (the active constraints fix "
                "every variable)")
    state = 'positive definite' if dsv['positive'] else 'descent direction' if dsv['negative'] else 'undecided'
    return (f"direct second variation: lowest scaled eigenvalue of the reduced Hessian "
            f"{', '.join(f'{v:.4g}' for v in dsv['lowest_scaled_eigenvalue'])} on "
            f"{' and '.join(str(m['n_points']) + ' points' for m in dsv['meshes'])} ({state})")


def _design_line(rep: dict) -> list:
    return [f"design: {', '.join(f'{k} = {v:.10g}' for k, v in rep['design'].items())}"] \
        if rep.get("design") else []


def format_direct_table(rep: dict) -> str:
    """The report of a solution with active constraints (direct verification only)."""
    lines = [f"J = {rep['J']:.15g}   period = {rep['period']:.15g}"] + _design_line(rep)
    lines += [_active_line(a) for a in rep["active_constraints"]]
    lines += [f"first order: re-solved on {' and '.join(str(r['n_points']) for r in rep['first_order']['resolves'])} "
              f"points ({', '.join(r['status'] for r in rep['first_order']['resolves'])}), KKT residual "
              f"{rep['kkt_residual']:.1e}; switching law {'holds' if rep['switching_law_holds'] else 'violated'}",
              f"H from the multiplier costates: H - H_expected (its free-period value) "
              f"{rep['H_minus_J']:.3e}, variation "
              f"{rep['H_variation']:.3e} (accurate to the mesh only, near the constraint junctions)",
              "indirect conditions (i)-(v): do not apply (" + "; ".join(rep["not_applicable"]) + ")",
              _direct_line(rep["direct_second_variation"])]
    lines += ["", f"verdict: {rep['verdict']}  ({rep['reason']})"]
    return "\n".join(lines)


def format_table(rep: dict) -> str:
    if rep.get("basis") == "direct":
        return format_direct_table(rep)
    mark = lambda ok: "n/a " if ok is None else ("pass" if ok else "FAIL")
    rows = _condition_rows(rep)
    w = max(len(r[0]) for r in rows)
    lines = [f"J = {rep['J']:.15g}   H = {rep['H']:.15g}   r_p = {rep['period']:.15g}"] + _design_line(rep)
    lines.append(f"switch ranges {rep['switch_ranges']}" if rep["switch_ranges"] else "no switches")
    if rep.get("eigenvalues"):
        ev = ", ".join(f"{re:.6g}{im:+.2e}j" if abs(im) > 1e-14 else f"{re:.6g}"
                       for re, im in rep["eigenvalues"])
        tested = rep.get("eigenvalues_tested", True)
        lines += [f"monodromy eigenvalues{'' if tested else ' (reported, not tested)'}: {ev}"]
    if rep.get("forced"):
        lines.append(f"symplectic defect {rep['symplectic_defect']:.2e} (the monodromy without the "
                     "clock)")
    elif rep.get("indirect_conditions_apply", True):
        lines.append(f"symplectic defect {rep['symplectic_defect']:.2e} (relative to |Phi|^2: "
                     f"{rep['symplectic_defect_relative']:.1e}), flow-eigenvector defect "
                     f"{rep['flow_eigenvector_defect']:.2e}")
    lines.append("")
    lines += [f"{name:<{w}}  {mark(ok)}  {text}" for name, text, ok in rows]
    if rep.get("direct_second_variation"):
        lines.append(_direct_line(rep["direct_second_variation"]))
    if "direct_vs_indirect" in rep:
        d = rep["direct_vs_indirect"]
        lines += ["", f"direct vs indirect (relative): J {d['J']:.2e}, period {d['period']:.2e}, "
                      f"switches {d['switch_ranges']:.2e}, states {d['states']:.2e}, "
                      f"costates {d['costates']:.2e}"]
    lines += ["", f"verdict: {rep['verdict']}  ({rep['reason']})"]
    return "\n".join(lines)


def main(argv=None) -> int:
    return run_interruptible("verify", _main, argv)


def _main(argv) -> int:
    parser = OneLineParser(prog="verify", description=__doc__.splitlines()[0])
    parser.add_argument("solution", help="a solution.npz written by optimize")
    parser.add_argument("--json", help="output file (default verification.json beside the solution)")
    parser.add_argument("--nodes", type=int, default=0,
                        help="multiple shooting with this many nodes per arc (default: single "
                             "shooting, and 8 nodes if that fails)")
    parser.add_argument("--period", choices=("auto", "free", "fixed"), default="auto",
                        help="verify as a free-period orbit (H = J) or at its stored period; "
                             "auto: fixed when the run that wrote it held the period")
    add_problem_arguments(parser)
    args = parser.parse_args(argv)
    out = args.json or os.path.join(os.path.dirname(args.solution), "verification.json")   # as the user named it
    try:
        sol = load_solution(args.solution)
        check_output_file(out)
    except SolutionFileError as exc:
        print(f"verify: error: {exc}", file=sys.stderr)
        return 2
    except OutputError as exc:
        hint = "" if args.json else "; use --json FILE to write the report elsewhere"
        print(f"verify: error: the report cannot be written: {exc}{hint}", file=sys.stderr)
        return 2
    try:
        return _run(sol, args, out)
    except KeyboardInterrupt:
        print(f"verify: {interrupt.name()}; nothing written", file=sys.stderr)
        return interrupt.exit_code()
    except OSError as exc:
        print(f"verify: error: the report cannot be written: {describe_write_failure(exc)}"
              + ("" if args.json else "; use --json FILE to write it elsewhere"), file=sys.stderr)
        return 2


class Progress:
    """Lines on stderr about what verify is doing, once it has run for more than a second
    (a quick verification stays silent)."""

    def __init__(self, after: float = 1.0):
        import time
        self._clock, self._t0, self._after = time.perf_counter, time.perf_counter(), after

    def __call__(self, text: str) -> None:
        elapsed = self._clock() - self._t0
        if elapsed > self._after:
            print(f"verify: {text}  ({elapsed:.1f} s)", file=sys.stderr, flush=True)


def add_problem_arguments(parser) -> None:
    """--problem and --trust-source: how a result's problem file may be run (problems/sources.py)."""
    parser.add_argument("--problem", metavar="FILE",
                        help="the problem file the result was computed with (a copy anywhere, "
                             "checked by its sha256)")
    parser.add_argument("--trust-source", action="store_true",
                        help="run the problem source stored in the result (needed only for a "
                             "problem file never run on this machine)")


def source_note(sol) -> str:
    """A word when the problem file a solution names is no longer the code stored in it."""
    from problems.sources import read_source, source_sha256
    path, sha = sol.problem.get("file"), sol.problem.get("sha256")
    if not path or not sha:
        return ""
    if not os.path.isfile(path):
        return (f"the problem file {path} is not there any more; the solution is verified with "
                "the source stored in it")
    try:
        now = source_sha256(read_source(path))
    except (OSError, ValueError):
        return ""
    return "" if now == sha else (f"the problem file {path} has changed since this solution was "
                                  "computed; it is verified with the source stored in it")


def _run(sol, args, out: str) -> int:
    from problems import ProblemIdentityError
    from transcription.analysis import problem_of
    from .api import verify_solution
    try:
        problem = problem_of(sol, args.solution, args.problem, args.trust_source)
    except (ProblemIdentityError, SolutionFileError) as exc:
        print(f"verify: error: {exc}", file=sys.stderr)
        return 2
    if getattr(problem, "forced", False) and args.period == "free":
        print(f"verify: error: --period free: {args.solution} is of a forced problem, whose period "
              "is its forcing's (verify it at its period: --period auto or fixed)", file=sys.stderr)
        return 2
    note = "" if args.problem else source_note(sol)
    if note:
        print(f"note: {note}")
    try:
        ver = verify_solution(sol, nodes=args.nodes, period=args.period, progress=Progress(),
                              problem=problem, solution_path=args.solution)
    except (RuntimeError, ValueError, ArithmeticError) as exc:
        interrupt.check()
        print(f"verify: the tests failed numerically on the converged orbit: {exc}", file=sys.stderr)
        return 1
    rep = ver.to_dict()
    write_json(out, rep)
    if rep.get("interrupted"):
        print(f"verify: {interrupt.name()} after the orbit was closed (J = {rep['J']:.12g}, "
              f"period {rep['period']:.10g}); the shooting result, without the tests, is written "
              f"to {out}", file=sys.stderr)
        return interrupt.exit_code()
    if interrupt.requested():     # the signal came after the last check: all is written
        print(f"verify: {interrupt.name()} after the verification finished; the report is "
              f"written to {out}", file=sys.stderr)
        return interrupt.exit_code()
    if rep.get("declined"):
        print(f"verdict: {rep['verdict']}  ({rep['reason']})")
        print(f"written {out}")
        return 0
    if not ver.converged:
        if rep.get("basis") == "direct":
            print(format_table(rep))
            print(f"verify: the direct re-solve of the solution failed "
                  f"({', '.join(r['status'] for r in rep['first_order']['resolves'])}); written {out}",
                  file=sys.stderr)
        else:
            print(f"verify: shooting did not converge ({rep['message']}; residual "
                  f"{rep['residual_norm']:.3e} after {rep['shooting_iterations']} iterations); "
                  f"written {out}", file=sys.stderr)
        return 1
    print(format_table(rep))
    for w in rep.get("warnings", []):
        print(f"WARNING: {w}")
    print(f"written {out}  ({rep['seconds']:.2f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
