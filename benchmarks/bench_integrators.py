"""Accuracy and speed of the integrators on the flat-Earth orbit, the old against the new.

Usage: python benchmarks/bench_integrators.py
Integrates arc 0 of the verified orbit, the variational equation (state, Phi, cost and
its sensitivity) and the state alone, with: SciPy's solve_ivp DOP853 calling the CasADi
right-hand side from Python (the integrator before issue 11); the same DOP853 with each
step one CasADi call (verify/dop853.py); DOP853 compiled to C with its driver
(verify/compiled.py, the default); and CasADi CVODES (BDF and Adams).  Errors are against
SciPy's DOP853 at rtol = atol = 3e-14; times are the best of 5.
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


def _arc(stepper, z0, T, L, tol=3e-14):
    return stepper.integrate(z0, T, L, tol, tol)[0]


def main():
    from transcription.config import load_config
    from transcription.run import solve
    from verify.compiled import compiled_stepper
    from verify.dop853 import Dop853
    from verify.hamiltonian import HamiltonianSystem
    from verify.shooting import shoot

    cfg = load_config(os.path.join(ROOT, "configs", "flat_earth.yaml"))
    cfg.solver["print_level"] = 0
    sol = solve(cfg).solution
    hs = HamiltonianSystem(cfg.problem)
    orbit = shoot(hs, np.concatenate([sol.X[:, 0], sol.lam[:, 0]]), sol.durations, sol.level_values).orbit
    y0, T, L = orbit.y0, orbit.level_values[0], orbit.durations[0]
    n = hs.n_y
    zv = np.concatenate([y0, np.eye(n).ravel(order="F"), [0.0], np.zeros(n)])
    zs = np.concatenate([y0, [0.0]])
    rows = []
    for name, z0, fun, var in (("variational", zv, hs.variational_with_cost, True),
                               ("state", zs, hs.rhs_with_cost, False)):
        (ref, _, _), t_scipy = timed(lambda: hs.integrators.get("scipy").integrate(z0, T, L, var, False, 3e-14, 3e-14))
        err = lambda z: (np.abs(z[:n] - ref[:n]).max(), np.abs(z[n:n + n * n] - ref[n:n + n * n]).max() if var else np.nan)
        rows.append((name, "SciPy solve_ivp DOP853 (before)", 0.0, 0.0 if var else np.nan, t_scipy))
        stepper = Dop853(fun, z0.size, kind=ca.MX, dense_always=not var)
        z, t = timed(lambda: _arc(stepper, z0, T, L))
        rows.append((name, "DOP853, a CasADi call per step", *err(z), t))
        compiled = compiled_stepper(fun, z0.size, dense_always=not var)
        if compiled is not None:
            z, t = timed(lambda: _arc(compiled, z0, T, L))
            rows.append((name, "DOP853 compiled to C (default)", *err(z), t))
        if var:
            y = ca.SX.sym("y", n)
            p = ca.SX.sym("p", 2)
            for method in ("bdf", "adams"):
                I = ca.integrator("I", "cvodes", {"x": y, "p": p, "ode": p[1] * hs.rhs(y, p[0])}, 0, 1,
                                  {"abstol": 1e-14, "reltol": 1e-14, "linear_multistep_method": method,
                                   "max_num_steps": 100000})
                Jf = I.factory("J", ["x0", "p"], ["xf", "jac:xf:x0"])
                out, t = timed(lambda: Jf(x0=y0, p=[T, L]))
                Phi = np.asarray(out["jac_xf_x0"]).ravel(order="F")
                rows.append((name, f"CVODES {method} tol 1e-14", np.abs(np.asarray(out["xf"]).ravel() - ref[:n]).max(),
                             np.abs(Phi - ref[n:n + n * n]).max(), t))
    print(f"{'system':<12} {'method':<34} {'err y(end)':>11} {'err Phi':>10} {'time':>10}")
    for system, name, ey, ep, t in rows:
        print(f"{system:<12} {name:<34} {ey:11.1e} {ep:10.1e} {t * 1e3:8.3f} ms")


if __name__ == "__main__":
    main()
