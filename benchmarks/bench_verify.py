"""Time `verify` on the flat-Earth solution (whole process and in-process parts).

Usage: python benchmarks/bench_verify.py [--repeat N]
Runs optimize once to get the solution, then times verify.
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


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    opt = [shutil.which("optimize")] if shutil.which("optimize") else [sys.executable, "-m", "transcription.cli"]
    ver = [shutil.which("verify")] if shutil.which("verify") else [sys.executable, "-m", "verify.cli"]
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(opt + [os.path.join(ROOT, "configs", "flat_earth.yaml"), "--no-plots", "--quiet",
                              "--out", tmp], check=True, stdout=subprocess.DEVNULL)
        path = os.path.join(tmp, "solution.npz")
        walls = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            subprocess.run(ver + [path], check=True, stdout=subprocess.DEVNULL)
            walls.append(time.perf_counter() - t0)
        sys.path.insert(0, ROOT)
        from transcription.analysis import problem_of
        from transcription.solution import load_solution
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
    print(f"verify whole process  {statistics.median(walls):.3f} s (median of {args.repeat}, min {min(walls):.3f})")
    print(f"  Hamiltonian system  {t1 - t0:.3f} s")
    print(f"  shooting            {t2 - t1:.3f} s ({shot.iterations} Gauss-Newton iterations, {shot.nfev} RHS calls)")
    print(f"  sufficiency tests   {t3 - t2:.3f} s")


if __name__ == "__main__":
    main()
