"""Accuracy and speed of the candidate integrators on the flat-Earth orbit.

Usage: python benchmarks/bench_integrators.py
Integrates arc 0 of the verified orbit, state and variational equation, with
SciPy DOP853 (CasADi right-hand sides) and CasADi CVODES (BDF and Adams), and
reports the error of y(end) and Phi(end) against DOP853 at rtol = atol = 3e-14.
"""
from __future__ import annotations

import os
import sys
import time

import casadi as ca
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)


def timed(fun, repeat=5):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fun()
        best = min(best, time.perf_counter() - t0)
    return out, best


def main():
    from transcription.config import load_config
    from transcription.run import solve
    from verify.flow import integrate_arc
    from verify.hamiltonian import HamiltonianSystem
    from verify.shooting import shoot

    cfg = load_config(os.path.join(ROOT, "configs", "flat_earth.yaml"))
    cfg.solver["print_level"] = 0
    sol = solve(cfg).solution
    hs = HamiltonianSystem(cfg.problem)
    orbit = shoot(hs, np.concatenate([sol.X[:, 0], sol.lam[:, 0]]), sol.durations, sol.level_values).orbit
    y0, T, L = orbit.y0, orbit.level_values[0], orbit.durations[0]
    ref = integrate_arc(hs, y0, T, L, variational=True, rtol=3e-14, atol=3e-14)
    rows = []
    for rtol in (1e-12, 1e-13):
        arc, t = timed(lambda: integrate_arc(hs, y0, T, L, variational=True, rtol=rtol, atol=rtol))
        rows.append((f"DOP853 rtol {rtol:g}", np.abs(arc.y - ref.y).max(),
                     np.abs(arc.Phi - ref.Phi).max(), t))
    _, t = timed(lambda: integrate_arc(hs, y0, T, L, variational=True))
    rows.append(("DOP853 rtol 3e-14 (default)", 0.0, 0.0, t))
    y = ca.SX.sym("y", 6)
    p = ca.SX.sym("p", 2)
    for method in ("bdf", "adams"):
        for tol in (1e-12, 1e-14):
            I = ca.integrator("I", "cvodes", {"x": y, "p": p, "ode": p[1] * hs.rhs(y, p[0])}, 0, 1,
                              {"abstol": tol, "reltol": tol, "linear_multistep_method": method,
                               "max_num_steps": 100000})
            Jf = I.factory("J", ["x0", "p"], ["xf", "jac:xf:x0"])
            out, t = timed(lambda: Jf(x0=y0, p=[T, L]))
            rows.append((f"CVODES {method} tol {tol:g}",
                         np.abs(np.asarray(out["xf"]).ravel() - ref.y).max(),
                         np.abs(np.asarray(out["jac_xf_x0"]) - ref.Phi).max(), t))
    print(f"{'method':<30} {'err y(end)':>11} {'err Phi':>11} {'time (state+Phi)':>17}")
    for name, ey, ep, t in rows:
        print(f"{name:<30} {ey:11.1e} {ep:11.1e} {t * 1e3:14.1f} ms")


if __name__ == "__main__":
    main()
