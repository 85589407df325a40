"""Time a 200-member flat family, with each integrator path, in one run.

Usage: python benchmarks/bench_family.py [--members N]
       python benchmarks/bench_family.py --one [--integrator dop853|cvodes]   (one variant, in-process)

Each variant runs in its own process (the compiled library is chosen when a process first
integrates): DOP853 compiled to C (the default), DOP853 with one CasADi call per step
(integrator dop853-python), SciPy's solve_ivp DOP853 (integrator scipy, the path
before the compiled one), and CVODES for the corrector with the DOP853 polish.  Every member's
closure is measured by an independent DOP853 pass (the member's own check).
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

VARIANTS = [
    ("DOP853 compiled to C (default)", {}, "dop853"),
    ("DOP853, a CasADi call per step", {}, "dop853-python"),
    ("SciPy solve_ivp DOP853 (before)", {}, "scipy"),
    ("CVODES corrector + DOP853 polish", {}, "cvodes"),
]


def one(members: int, integrator: str) -> None:
    from families.config import load_family_config
    from families.run import run_family
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "bench.yaml")
        yaml.safe_dump({"name": "bench", "start": {"config": os.path.join(ROOT, "configs", "flat_earth.yaml")},
                        "continuation": {"direction": "decreasing_mach", "step": 0.05, "max_step": 0.2,
                                         "members": members},
                        "limits": {"mach": [2.0, 30.0]}, "integrator": integrator}, open(path, "w"))
        cfg = load_family_config(path)
        warm = load_family_config(path)
        warm.settings.max_members = 3
        run_family(warm, log=lambda *a: None)           # warm: the compiled library, imports
        t0 = time.perf_counter()
        run = run_family(cfg, log=lambda *a: None)
        total = time.perf_counter() - t0
    ms = run.members
    newton = sum(m.newton_iterations for m in ms) / len(ms)
    print(f"{len(ms)} {total:.3f} {total / len(ms) * 1e3:.2f} {max(m.closure for m in ms):.2e} {newton:.2f} "
          f"{min(m.label for m in ms):.3f} {max(m.label for m in ms):.3f}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--members", type=int, default=200)
    ap.add_argument("--one", action="store_true")
    ap.add_argument("--integrator", default="dop853")
    args = ap.parse_args()
    if args.one:
        return one(args.members, args.integrator)
    print(f"a flat family of {args.members} members (peak-altitude Mach decreasing from the optimum), "
          "each variant in its own process after a 3-member warm-up")
    print(f"{'integrator':<34} {'whole':>8} {'per member':>11} {'max closure':>12} {'Newton':>7}")
    for name, env, integrator in VARIANTS:
        out = subprocess.run([sys.executable, __file__, "--one", "--members", str(args.members),
                              "--integrator", integrator], env=dict(os.environ, **env),
                             capture_output=True, text=True, check=True).stdout.split()
        n, total, per, closure, newton = out[0], float(out[1]), float(out[2]), out[3], out[4]
        print(f"{name:<34} {total:7.2f}s {per:8.1f} ms {closure:>12} {newton:>7}   ({n} members, "
              f"Mach {out[5]} .. {out[6]})")


if __name__ == "__main__":
    main()
