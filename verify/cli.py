"""`verify SOLUTION [--json FILE]`: prove or disprove local optimality of a stored orbit.

Shooting on the Hamiltonian system closes the orbit from the stored direct
solution; then conditions (i)-(v) of the paper's Sec. II are tested.
Exit codes: 0 the verification ran (whatever the verdict), 1 shooting did
not converge, 2 bad input.
"""
from __future__ import annotations


from transcription.cliutil import OneLineParser
import json
import os
import sys
import time

import numpy as np

from transcription.solution import SolutionFileError, load_solution, write_atomic


def _fmt(v, spec=".3e"):
    return "-" if v is None else format(v, spec)


def format_table(rep: dict) -> str:
    c = rep["conditions"]
    mark = lambda ok: "pass" if ok else "FAIL"
    fo = c["first_order"]
    ev = ", ".join(f"{re:.6g}{im:+.2e}j" if abs(im) > 1e-14 else f"{re:.6g}" for re, im in rep["eigenvalues"])
    rows = [
        ("shooting", f"{rep['message']} in {rep['shooting_iterations']} iterations", rep["converged"]),
        ("(i) first order", f"closure {_fmt(fo['closure'])}, switch {_fmt(fo['switch_residual'])}, "
                            f"H-J {_fmt(rep['H_minus_J'])}, H var {_fmt(fo['H_variation'])}, "
                            f"switching law {'holds' if fo['switching_law_holds'] else 'violated'}",
         fo["pass"]),
        ("(i) Legendre-Clebsch", f"min H_CLCL {c['legendre_clebsch']['min_H_CL_CL']:.4g}",
         c["legendre_clebsch"]["pass"]),
        ("(ii) Riccati", (f"P0 from {c['riccati']['chosen']}: min sigma(X1) "
                          f"{_fmt(c['riccati']['min_sigma_X1'])}, max |P| "
                          f"{_fmt(c['riccati']['max_norm_P'], '.4g')}, det sign changes "
                          f"{c['riccati']['det_sign_changes']}") if c["riccati"]["chosen"] else
         f"no real symmetric P(0) among {c['riccati']['candidates_tried']} invariant subspaces",
         c["riccati"]["pass"]),
        ("(iii) unit circle", f"min ||mu|-1| {_fmt(c['eigenvalues_off_unit_circle']['min_distance_to_unit_circle'])}, "
                              f"unity pair |mu-1| {_fmt(rep['conditions']['eigenvalues_off_unit_circle']['unity_pair_deviation'])}, "
                              f"dr_p/dH {rep['d_period_d_H']:.4g}", c["eigenvalues_off_unit_circle"]["pass"]),
        ("(iv) distinct", f"min separation {_fmt(c['eigenvalues_distinct']['min_separation'])}",
         c["eigenvalues_distinct"]["pass"]),
        ("(v) J_riri", ", ".join(f"{v:.5g}" for v in c["switch_curvature"]["values"]) or "-",
         c["switch_curvature"]["pass"]),
    ]
    w = max(len(r[0]) for r in rows)
    lines = [f"J = {rep['J']:.15g} lb/ft   H = {rep['H']:.15g}   r_p = {rep['period']:.15g}",
             f"switch ranges {rep['switch_ranges']}",
             f"monodromy eigenvalues: {ev}",
             f"symplectic defect {rep['symplectic_defect']:.2e} (relative to |Phi|^2: "
             f"{rep['symplectic_defect_relative']:.1e}), flow-eigenvector defect "
             f"{rep['flow_eigenvector_defect']:.2e}", ""]
    lines += [f"{name:<{w}}  {mark(ok)}  {text}" for name, text, ok in rows]
    dsv = rep.get("direct_second_variation")
    if dsv:
        lines += [f"direct second variation: lowest scaled eigenvalue of the reduced Hessian "
                  f"{', '.join(f'{v:.4g}' for v in dsv['lowest_scaled_eigenvalue'])} on "
                  f"{' and '.join(str(m['n_points']) + ' points' for m in dsv['meshes'])}"
                  f" ({'positive definite' if dsv['positive'] else 'descent direction' if dsv['negative'] else 'undecided'})"]
    if "direct_vs_indirect" in rep:
        d = rep["direct_vs_indirect"]
        lines += ["", f"direct vs indirect (relative): J {d['J']:.2e}, period {d['period']:.2e}, "
                      f"switches {d['switch_ranges']:.2e}, states {d['states']:.2e}, "
                      f"costates {d['costates']:.2e}"]
    lines += ["", f"verdict: {rep['verdict']}  ({rep['reason']})"]
    return "\n".join(lines)


def direct_nodes(sol, K: int) -> np.ndarray:
    """y at K equally spaced nodes of every arc of a stored solution, shape (P*K, 6)."""
    from transcription.mesh import interpolate_collocated
    starts = np.concatenate([[0.0], np.cumsum(sol.durations)])
    r = np.concatenate([starts[k] + sol.durations[k] * np.arange(K) / K
                        for k in range(len(sol.durations))])
    X = sol.grid.interpolate(sol.X, sol.durations, r)
    lam = interpolate_collocated(sol.grid, sol.lam, sol.durations, r)
    return np.vstack([X, lam]).T


def main(argv=None) -> int:
    parser = OneLineParser(prog="verify", description=__doc__.splitlines()[0])
    parser.add_argument("solution", help="a solution.npz written by optimize")
    parser.add_argument("--json", help="output file (default verification.json beside the solution)")
    parser.add_argument("--nodes", type=int, default=0,
                        help="multiple shooting with this many nodes per arc (default: single "
                             "shooting, and 8 nodes if that fails)")
    parser.add_argument("--period", choices=("auto", "free", "fixed"), default="auto",
                        help="verify as a free-period orbit (H = J) or at its stored period; "
                             "auto: fixed when the run that wrote it held the period")
    args = parser.parse_args(argv)
    try:
        sol = load_solution(args.solution)
    except SolutionFileError as exc:
        print(f"verify: error: {exc}", file=sys.stderr)
        return 2
    if sol.earth not in ("flat", "spherical"):
        print(f"verify: error: {args.solution}: key 'earth' is {sol.earth!r}, expected flat or spherical",
              file=sys.stderr)
        return 2
    from transcription.analysis import model_of
    from .compare import direct_vs_indirect
    from .hamiltonian import HamiltonianSystem
    from .shooting import shoot, shoot_multiple
    from .sufficiency import verify_orbit

    t0 = time.perf_counter()
    try:
        hs = HamiltonianSystem(model_of(sol))
    except (TypeError, ValueError) as exc:
        print(f"verify: error: {args.solution}: key 'parameters_json': {exc}", file=sys.stderr)
        return 2
    y0 = np.concatenate([sol.X[:, 0], sol.lam[:, 0]])
    fixed = args.period == "fixed" or (args.period == "auto" and bool(sol.stats.get("period_fixed")))
    period_target = sol.period if fixed else None
    shot = None
    if args.nodes < 2:
        shot = shoot(hs, y0, sol.durations, sol.thrust, sol.thrust_levels,
                     period_target=period_target)
    if shot is None or not shot.success:
        # Strongly unstable orbits defeat one pass per arc: shoot from nodes inside the
        # arcs, taken from the direct solution.
        K = args.nodes if args.nodes >= 2 else 8
        first = shot
        shot = shoot_multiple(hs, direct_nodes(sol, K), sol.durations, sol.thrust,
                              sol.thrust_levels, K=K, period_target=period_target)
        if not shot.success and first is not None:
            shot.message = f"single shooting: {first.message}; {shot.message}"
    out = args.json or os.path.join(os.path.dirname(os.path.abspath(args.solution)), "verification.json")
    if not shot.success:
        rep = {"converged": False, "message": shot.message, "shooting_history": shot.history,
               "verdict": "inconclusive", "reason": f"shooting did not converge: {shot.message}"}
        write_atomic(out, (json.dumps(rep, indent=2) + "\n").encode())
        print(f"verify: shooting did not converge ({shot.message}; residual {shot.residual_norm:.3e} "
              f"after {shot.iterations} iterations)", file=sys.stderr)
        return 1
    try:
        ver = verify_orbit(hs, shot, free_period=not fixed)
    except (RuntimeError, ValueError, ArithmeticError) as exc:
        print(f"verify: the tests failed numerically on the converged orbit: {exc}", file=sys.stderr)
        return 1
    rep = ver.report
    rep["period_mode"] = "fixed" if fixed else "free"
    if fixed:
        rep["reason"] += " (as a fixed-period orbit: H = J is not required)"
    rep["direct_vs_indirect"] = direct_vs_indirect(hs, sol, shot.orbit, rep["J"], dense=ver.dense)
    d = rep["direct_vs_indirect"]
    if d["states"] > 1e-3 or d["costates"] > 1e-1:
        # Shooting may converge to another extremal than the one stored; say so.
        rep.setdefault("warnings", []).append(
            f"the verified orbit is not the stored one (relative differences: states "
            f"{d['states']:.2e}, costates {d['costates']:.2e}); the verdict is about the verified orbit")
    rep["seconds"] = time.perf_counter() - t0
    rep["solution"] = os.path.abspath(args.solution)
    write_atomic(out, (json.dumps(rep, indent=2, default=float) + "\n").encode())
    print(format_table(rep))
    for w in rep.get("warnings", []):
        print(f"WARNING: {w}")
    print(f"written {out}  ({rep['seconds']:.2f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
