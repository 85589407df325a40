"""Time `verify`: on the problems of configs/, and on the flat-Earth solution with each
integrator path.

Usage: python benchmarks/bench_verify.py [--repeat N] [--only-problems]

First, for each config in PROBLEMS (the cruise, the two glider patterns with their implicit
control, dynamic soaring with its active constraints, the pumped oscillator), optimize once
and verify once (which compiles the problem's integrators into the disk cache), then time
the verify command, whole process, median of N fresh processes.  Then:
Runs optimize once to get the solution, then times the verify command (median of N runs,
each a fresh process, imports included) with DOP853 compiled to C (the default; its library
is compiled once, before the timing), with one CasADi call per step
(PERIODIC_OC_INTEGRATOR=dop853-python) and with SciPy's solve_ivp (PERIODIC_OC_INTEGRATOR=scipy, the
path before issue 11); then the parts, in process, and the imports alone.
"""
from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PROBLEMS = ["flat_earth", "glider_travel", "glider_loiter", "dynamic_soaring", "pumped_oscillator"]
VARIANTS = [("DOP853 compiled to C (default)", {}),
            ("DOP853, a CasADi call per step", {"PERIODIC_OC_INTEGRATOR": "dop853-python"}),
            ("SciPy solve_ivp DOP853 (before)", {"PERIODIC_OC_INTEGRATOR": "scipy"})]


def _times(cmd, env, repeat):
    walls = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, env=env)
        walls.append(time.perf_counter() - t0)
    return statistics.median(walls), min(walls)


def _problems(opt, ver, repeat):
    """verify, whole process, on each config of PROBLEMS."""
    import json
    for name in PROBLEMS:
        with tempfile.TemporaryDirectory() as tmp:
            subprocess.run(opt + [os.path.join(ROOT, "configs", f"{name}.yaml"), "--no-plots", "--quiet",
                                  "--out", tmp], stdout=subprocess.DEVNULL)
            path = os.path.join(tmp, "solution.npz")
            subprocess.run(ver + [path], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)   # compiles
            med, low = _times(ver + [path], dict(os.environ), repeat)
            rep = json.load(open(os.path.join(tmp, "verification.json")))
        print(f"verify {name:<18} {med:.2f} s whole process (median of {repeat}, min {low:.2f}); "
              f"{rep.get('elimination', 'direct')}; {rep['verdict']}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=9)
    ap.add_argument("--only-problems", action="store_true")
    args = ap.parse_args()
    opt = [shutil.which("optimize")] if shutil.which("optimize") else [sys.executable, "-m", "transcription.cli"]
    ver = [shutil.which("verify")] if shutil.which("verify") else [sys.executable, "-m", "verify.cli"]
    _problems(opt, ver, args.repeat)
    if args.only_problems:
        return
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(opt + [os.path.join(ROOT, "configs", "flat_earth.yaml"), "--no-plots", "--quiet",
                              "--out", tmp], check=True, stdout=subprocess.DEVNULL)
        path = os.path.join(tmp, "solution.npz")
        subprocess.run(ver + [path], check=True, stdout=subprocess.DEVNULL)      # compiles, once
        for name, extra in VARIANTS:
            med, low = _times(ver + [path], dict(os.environ, **extra), args.repeat)
            print(f"verify whole process, {name:<32} {med:.3f} s (median of {args.repeat}, min {low:.3f})")
        imports = _times([sys.executable, "-c", "import verify.api"], dict(os.environ), args.repeat)[0]
        bare = _times([sys.executable, "-c", "import numpy, casadi"], dict(os.environ), args.repeat)[0]
        with_scipy = _times([sys.executable, "-c", "import numpy, casadi, scipy.linalg"], dict(os.environ),
                            args.repeat)[0]
        sys.path.insert(0, ROOT)
        from transcription.analysis import problem_of
        from core.solution import load_solution
        from verify.hamiltonian import HamiltonianSystem
        from verify.shooting import shoot
        from verify.sufficiency import verify_orbit
        sol = load_solution(path)
        t0 = time.perf_counter()
        hs = HamiltonianSystem(problem_of(sol))
        t1 = time.perf_counter()
        shot = shoot(hs, np.concatenate([sol.X[:, 0], sol.lam[:, 0]]), sol.durations, sol.level_values)
        t2 = time.perf_counter()
        verify_orbit(hs, shot)
        t3 = time.perf_counter()
    print(f"  imports             {imports:.3f} s (numpy and casadi alone {bare:.3f} s; with scipy.linalg, "
          f"which verify no longer loads, {with_scipy:.3f} s)")
    print(f"  Hamiltonian system  {t1 - t0:.3f} s")
    print(f"  shooting            {t2 - t1:.3f} s ({shot.iterations} Gauss-Newton iterations, {shot.nfev} RHS calls)")
    print(f"  sufficiency tests   {t3 - t2:.3f} s (including the direct second variation)")


if __name__ == "__main__":
    main()
