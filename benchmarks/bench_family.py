"""Time a 200-member flat-Earth family (per member and in all).

Usage: python benchmarks/bench_family.py [--members N] [--integrator cvodes|dop853]

Starts from configs/flat_earth.yaml, solved in-process, and traces the
family downwards in Mach through the fold near M = 2.5 and back up, with the
H = J crossings located and fully verified, as `family` does.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--members", type=int, default=200)
    ap.add_argument("--integrator", default="dop853")
    args = ap.parse_args()
    from families.config import load_family_config
    from families.run import run_family
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "bench.yaml")
        yaml.safe_dump({"name": "bench", "start": {"config": os.path.join(ROOT, "configs", "flat_earth.yaml")},
                        "continuation": {"direction": "decreasing_mach", "step": 0.05, "max_step": 0.2,
                                         "members": args.members},
                        "limits": {"mach": [2.0, 30.0]}, "integrator": args.integrator},
                       open(path, "w"))
        cfg = load_family_config(path)
        t0 = time.perf_counter()
        run = run_family(cfg, log=lambda *a: None)
        total = time.perf_counter() - t0
    ms = run.members
    newton = sum(m.newton_iterations for m in ms)
    print(f"members            {len(ms)} (peak-altitude Mach {min(m.label for m in ms):.3f} .. "
          f"{max(m.label for m in ms):.3f})")
    print(f"whole family       {total:.2f} s  (start solve, continuation, {len(run.crossings)} "
          f"verified crossings)")
    print(f"per member         {total / len(ms) * 1e3:.1f} ms  ({newton / len(ms):.2f} Gauss-Newton iterations)")
    print(f"max closure        {max(m.closure for m in ms):.1e}   integrator {args.integrator}")


if __name__ == "__main__":
    main()
