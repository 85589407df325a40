"""Uniform against refined meshes, exact against limited-memory Hessians, build against solve.

Usage: python benchmarks/bench_mesh.py [--repeat N]

Every variant solves the flat-Earth orbit in-process under the same
conditions (same guess, bounds and Ipopt tolerance); J errors are relative
to a 32 x 12 uniform mesh.  The last block times the whole
`optimize configs/flat_earth_auto.yaml --no-plots` process.
"""
from __future__ import annotations

import argparse
import copy
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)


def run(cfg, repeat):
    from transcription.run import solve
    times, res = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = solve(copy.deepcopy(cfg))
        times.append(time.perf_counter() - t0)
    return res, statistics.median(times)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    from transcription.config import load_config
    from transcription.refine import RefinementSettings

    base = load_config(os.path.join(ROOT, "configs", "flat_earth.yaml"))
    base.solver["print_level"] = 0
    ref_cfg = copy.deepcopy(base)
    for ph in ref_cfg.phases:
        ph.segments, ph.degree = 32, 12
    J_ref = run(ref_cfg, 1)[0].solution.J

    variants = []
    for seg, deg in ((4, 6), (8, 8), (16, 10)):
        c = copy.deepcopy(base)
        for ph in c.phases:
            ph.segments, ph.degree = seg, deg
        variants.append((f"uniform {seg}x{deg} per phase", c))
    c = copy.deepcopy(base)
    for ph in c.phases:
        ph.segments, ph.degree = 4, 5
    c.refinement = RefinementSettings(tolerance=1e-9, min_degree=4, max_degree=12)
    variants.append(("refined from 4x5 to 1e-9", c))
    auto = load_config(os.path.join(ROOT, "configs", "flat_earth_auto.yaml"))
    auto.solver["print_level"] = 0
    variants.append(("auto structure + refined to 1e-9", auto))
    lm = copy.deepcopy(base)
    lm.solver["hessian_approximation"] = "limited-memory"
    lm.solver["max_iter"] = 3000
    variants.append(("uniform 8x8, limited-memory Hessian", lm))

    print(f"{'variant':<38} {'points':>6} {'iter':>5} {'build s':>8} {'solve s':>8} {'total s':>8} "
          f"{'J rel. error':>12}  status")
    for name, cfg in variants:
        res, total = run(cfg, args.repeat)
        s = res.summary
        print(f"{name:<38} {s['n_points']:>6} {s['iterations']:>5} {s['build_seconds']:>8.3f} "
              f"{s['solve_seconds']:>8.3f} {total:>8.3f} {abs(s['J'] - J_ref) / J_ref:>12.1e}  {s['status']}")

    exe = [shutil.which("optimize")] if shutil.which("optimize") else [sys.executable, "-m", "transcription.cli"]
    walls = []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(max(args.repeat, 5)):
            t0 = time.perf_counter()
            subprocess.run(exe + [os.path.join(ROOT, "configs", "flat_earth_auto.yaml"), "--no-plots",
                                  "--quiet", "--out", tmp], check=True, stdout=subprocess.DEVNULL)
            walls.append(time.perf_counter() - t0)
    print(f"\noptimize configs/flat_earth_auto.yaml --no-plots: whole process "
          f"{statistics.median(walls):.3f} s (median of {len(walls)}, min {min(walls):.3f})")


if __name__ == "__main__":
    main()
