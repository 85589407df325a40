"""Time `optimize configs/flat_earth.yaml --no-plots`: build, solve and whole process.

Usage: python benchmarks/bench_optimize.py [--repeat N] [--config PATH]

The whole-process time is the wall time of the console command in a fresh
process (imports included), as a user sees it; build and solve come from
the summary it writes.  The J error is measured against a 32 x 12 mesh.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--config", default=os.path.join(ROOT, "configs", "flat_earth.yaml"))
    args = ap.parse_args()
    exe = shutil.which("optimize") or None
    cmd = [exe] if exe else [sys.executable, "-m", "transcription.cli"]
    walls, builds, solves, iters = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            subprocess.run(cmd + [args.config, "--no-plots", "--quiet", "--out", tmp], check=True,
                           stdout=subprocess.DEVNULL)
            walls.append(time.perf_counter() - t0)
            s = json.load(open(os.path.join(tmp, "summary.json")))
            builds.append(s["build_seconds"])
            solves.append(s["solve_seconds"])
            iters.append(s["iterations"])
        J = s["J"]
    sys.path.insert(0, ROOT)
    from transcription.config import load_config
    from transcription.run import solve
    cfg = load_config(args.config)
    cfg.solver["print_level"] = 0
    for ph in cfg.phases:
        ph.segments, ph.degree = 32, 12
    J_ref = solve(cfg).solution.J
    print(f"config            {os.path.relpath(args.config, ROOT)}  ({args.repeat} runs, median)")
    print(f"whole process     {statistics.median(walls):.3f} s   (min {min(walls):.3f})")
    print(f"build NLP         {statistics.median(builds):.3f} s")
    print(f"solve (Ipopt)     {statistics.median(solves):.3f} s   ({iters[0]} iterations)")
    print(f"J                 {J:.15f}  rel. error vs 32x12 mesh {abs(J - J_ref) / J_ref:.1e}")


if __name__ == "__main__":
    main()
