"""Cost against the mesh: the flat cruise, degree 4, `--no-plots`, whole process (issue 17).

Usage: python benchmarks/bench_scaling.py [--segments 8,32,128,512] [--baseline REV]

For each number of segments per phase, `optimize` runs in a fresh process with the mesh
refinement off (the mesh is the one asked for), today's code and, with --baseline (default
3324256, the code before the grid, interpolation and Hessian changes), that revision from a
temporary git worktree, alternately.  It prints the wall time, the peak memory (the child's
ru_maxrss), the NLP build time, Ipopt's time split into its function evaluations and the
rest (the linear solver and Ipopt itself), and J; the last line compares the largest mesh
with 128 segments and J between the two codes.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

CHILD = r"""
import json, resource, sys, time
import transcription.nlp as nlp
evals, ipopt = [0.0], [0.0]
solve = nlp.PeriodicCollocationNLP.solve
def timed(self, guess):
    out = solve(self, guess)
    st = self.solver.stats()
    evals[0] += sum(v for k, v in st.items() if k.startswith("t_wall_nlp_") and v)
    ipopt[0] += out.solve_seconds           # the Ipopt call, its evaluations included
    return out
nlp.PeriodicCollocationNLP.solve = timed
from transcription.cli import main
rc = main([sys.argv[1], "--no-plots", "--quiet", "--out", sys.argv[2]])
s = json.load(open(sys.argv[2] + "/summary.json"))
print(json.dumps({"rc": rc, "rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                  "build": s["build_seconds"], "evals": evals[0], "ipopt": ipopt[0], "J": s["J"],
                  "points": s["n_points"], "status": s["status"]}))
"""


def _config(tmp: str, segments: int) -> str:
    data = yaml.safe_load(open(os.path.join(ROOT, "configs", "flat_earth.yaml")))
    data["mesh"] = {"segments": segments, "degree": 4, "refine": False}
    data["problem"] = {"builtin": "cruise", "earth": "flat"}
    path = os.path.join(tmp, f"flat_{segments}.yaml")
    with open(path, "w") as fh:
        yaml.safe_dump(data, fh)
    return path


def _run(config: str, out: str, tree: str | None) -> dict:
    env = dict(os.environ, PYTHONPATH=tree) if tree else None
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", CHILD, config, out], capture_output=True, text=True,
                          cwd=tree or ROOT, env=env)
    wall = time.perf_counter() - t0            # the whole process, imports included
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if not lines:
        raise SystemExit(f"the run failed: {proc.stderr[-2000:]}")
    return dict(json.loads(lines[-1]), wall=wall)


def _row(label: str, segments: int, r: dict) -> str:
    rest = r["ipopt"] - r["evals"]
    return (f"{label:<9} {segments:>8} {r['points']:>7} {r['wall']:8.2f} s {r['rss'] / 1024:8.0f} MB "
            f"{r['build']:7.2f} s {r['evals']:7.2f} s {rest:7.2f} s  {r['J']:.15f}  {r['status']}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--segments", default="8,32,128,512")
    ap.add_argument("--baseline", default="3324256", help="a git revision to run alongside ('' for none)")
    args = ap.parse_args()
    segments = [int(s) for s in args.segments.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        tree = None
        if args.baseline:
            tree = os.path.join(tmp, "baseline")
            if subprocess.run(["git", "-C", ROOT, "worktree", "add", "--detach", tree, args.baseline],
                              capture_output=True).returncode != 0:
                tree = None
        try:
            print(f"{'code':<9} {'segments':>8} {'points':>7} {'wall':>10} {'peak':>11} {'build':>9} "
                  f"{'f evals':>9} {'Ipopt':>9}  J            (Ipopt: the rest of its solves)")
            results = {}
            for n in segments:
                cfg = _config(tmp, n)
                for label, where in (("today", None), ("baseline", tree)):
                    if label == "baseline" and where is None:
                        continue
                    r = results[label, n] = _run(cfg, os.path.join(tmp, f"out_{label}_{n}"), where)
                    print(_row(label if label == "today" else args.baseline, n, r), flush=True)
            big = max(segments)
            for label in ("today", "baseline"):
                if (label, big) in results and (label, 128) in results:
                    ratio = results[label, big]["wall"] / results[label, 128]["wall"]
                    print(f"{label}: {big} segments cost {ratio:.2f} x the 128 case")
            for n in segments:
                if ("baseline", n) in results:
                    dJ = abs(results["today", n]["J"] - results["baseline", n]["J"])
                    print(f"{n} segments: |J today - J baseline| = {dJ:.1e}")
        finally:
            if tree:
                subprocess.run(["git", "-C", ROOT, "worktree", "remove", "--force", tree], capture_output=True)


if __name__ == "__main__":
    main()
