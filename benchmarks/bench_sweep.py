"""Speed of a sweep: two Dask workers against one, and the scheduler's overhead per point.

Usage: python benchmarks/bench_sweep.py [--config PATH]   (default configs/sweep_tmax_k.yaml)

The same sweep (by default the 66 points of configs/sweep_tmax_k.yaml, every point
optimized and verified) runs three times in one process, each into a fresh folder and from
the same base solution:
in this process (the plain loop of `sweep --workers 1`), on a LocalCluster with one worker
and on one with two.  Cluster start-up, and the first task's imports in every worker, are
timed apart (a warm-up task loads the packages), so the figures are the sweep itself.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)


def _warm_up():
    import transcription.run  # noqa: F401  (loads casadi, numpy, the packages)
    import verify.api  # noqa: F401
    return os.getpid()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default=os.path.join(ROOT, "configs", "sweep_tmax_k.yaml"))
    args = ap.parse_args()
    from sweeps.engine import environment_for_workers
    environment_for_workers()
    from sweeps.cli import base_solution
    from sweeps.config import load_sweep_config
    from sweeps.engine import new_run, run_dask, run_serial, start_cluster
    with tempfile.TemporaryDirectory() as tmp:
        cfg = load_sweep_config(args.config)
        base = base_solution(cfg, os.path.join(tmp, "base"), lambda *a: None)
        n = len(cfg.points)
        t0 = time.perf_counter()
        serial = new_run(cfg, os.path.join(tmp, "serial"))
        run_serial(serial, base, lambda run: None)
        t_serial = time.perf_counter() - t0
        times, startup = {}, {}
        for workers in (1, 2):
            t0 = time.perf_counter()
            client, cluster, _ = start_cluster(workers, None)
            client.run(_warm_up)
            startup[workers] = time.perf_counter() - t0
            run = new_run(cfg, os.path.join(tmp, f"dask{workers}"))
            t0 = time.perf_counter()
            run_dask(run, base, client, lambda run: None)
            times[workers] = time.perf_counter() - t0
            client.close()
            cluster.close()
            same = all(run.results[k]["row"]["J"] == serial.results[k]["row"]["J"] if "row" in run.results[k]
                       else run.results[k]["summary"]["J"] == serial.results[k]["summary"]["J"]
                       for k in serial.results)
            assert same, "the sweep on Dask gave another J than in-process"
    print(f"sweep              {os.path.basename(args.config)}: {n} points, optimize + verify each; "
          "J identical in all three")
    print(f"in-process loop    {t_serial:6.2f} s   ({t_serial / n * 1e3:.0f} ms per point)")
    print(f"LocalCluster x 1   {times[1]:6.2f} s   (start-up and imports {startup[1]:.2f} s, apart)")
    print(f"LocalCluster x 2   {times[2]:6.2f} s   (start-up and imports {startup[2]:.2f} s, apart)")
    print(f"speed-up 2 vs 1    {times[1] / times[2]:6.2f} x")
    print(f"scheduler overhead {(times[1] - t_serial) / n * 1e3:6.1f} ms per point (1 worker against the loop)")


if __name__ == "__main__":
    main()
