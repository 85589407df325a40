"""Where Ipopt's own time goes as the mesh grows, and what MUMPS's options do to it (issue 17).

Usage: python benchmarks/bench_linear_solver.py [--segments 128,512] [--variants all|default]
                                                [--threads 1]

For each mesh (the flat cruise, degree 4, refinement off) and each variant of MUMPS's options,
`optimize`'s solve runs in a fresh process with --threads BLAS threads.  Per NLP stage it
prints the iterations, Ipopt's time outside the function evaluations (the linear solver and
Ipopt itself) per iteration, the evaluations' time per iteration, and J.  A last column gives
the process's user and system CPU time against its wall time: spinning BLAS threads show as
CPU far above the wall.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile

import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
VARIANTS = {
    "default": {},
    "AMD ordering": {"mumps_pivot_order": 0},
    "AMF ordering": {"mumps_pivot_order": 2},
    "PORD ordering": {"mumps_pivot_order": 4},
    "pivtol 1e-8": {"mumps_pivtol": 1e-8},
    "pivtol 1e-4": {"mumps_pivtol": 1e-4},
    "no scaling": {"mumps_permuting_scaling": 0, "mumps_scaling": 0},
}

CHILD = r"""
import json, sys, time
import transcription.nlp as nlp
extra = json.loads(sys.argv[2])
merged = nlp.merged_ipopt_options
nlp.merged_ipopt_options = lambda e, warm: dict(merged(e, warm), **{"ipopt." + k: v for k, v in extra.items()})
stages = []
solve = nlp.PeriodicCollocationNLP.solve
def timed(self, guess):
    out = solve(self, guess)
    evals = sum(v for k, v in self.solver.stats().items() if k.startswith("t_wall_nlp_") and v)
    stages.append({"iterations": out.iterations, "rest": out.solve_seconds - evals, "evals": evals})
    return out
nlp.PeriodicCollocationNLP.solve = timed
from transcription.config import load_config
from transcription.run import solve as run
cfg = load_config(sys.argv[1])
cfg.solver["print_level"] = 0
t0 = time.perf_counter()
res = run(cfg)
print(json.dumps({"stages": stages, "J": res.summary["J"], "status": res.summary["status"],
                  "wall": time.perf_counter() - t0}))
"""


def _config(tmp: str, segments: int) -> str:
    data = yaml.safe_load(open(os.path.join(ROOT, "configs", "flat_earth.yaml")))
    data["mesh"] = {"segments": segments, "degree": 4, "refine": False}
    path = os.path.join(tmp, f"flat_{segments}.yaml")
    with open(path, "w") as fh:
        yaml.safe_dump(data, fh)
    return path


def _run(config: str, extra: dict, threads: int) -> dict:
    env = dict(os.environ, OPENBLAS_NUM_THREADS=str(threads), OMP_NUM_THREADS=str(threads),
               MKL_NUM_THREADS=str(threads))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    proc = subprocess.run([sys.executable, "-c", CHILD, config, json.dumps(extra)], cwd=ROOT, env=env,
                          capture_output=True, text=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if not lines:
        raise SystemExit(f"the run failed: {proc.stderr[-2000:]}")
    out = json.loads(lines[-1])
    out["cpu"] = (after.ru_utime - before.ru_utime, after.ru_stime - before.ru_stime)
    return out


def _row(segments: int, name: str, r: dict) -> str:
    per = "  ".join(f"{s['iterations']:3d} it {1e3 * s['rest'] / max(s['iterations'], 1):6.1f} "
                    f"{1e3 * s['evals'] / max(s['iterations'], 1):6.1f} ms" for s in r["stages"])
    user, system = r["cpu"]
    return (f"{segments:>8} {name:<14} {per}   J {r['J']:.15f}  {r['status']}   "
            f"cpu {user:.2f}+{system:.2f} s for {r['wall']:.2f} s")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--segments", default="128,512")
    ap.add_argument("--variants", default="all", choices=("all", "default"))
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    names = list(VARIANTS) if args.variants == "all" else ["default"]
    print(f"per stage: iterations, Ipopt outside the evaluations and the evaluations, per iteration; "
          f"{args.threads} BLAS thread(s)")
    with tempfile.TemporaryDirectory() as tmp:
        for segments in (int(s) for s in args.segments.split(",")):
            config = _config(tmp, segments)
            for name in names:
                print(_row(segments, name, _run(config, VARIANTS[name], args.threads)), flush=True)


if __name__ == "__main__":
    main()
