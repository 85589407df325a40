"""Running a sweep: in this process (one worker) or on Dask (a LocalCluster, or a scheduler at
an address), resumable, loss-free, with the results written by this process as they finish.

Finished points (a point folder with status.json, written last) are never recomputed: a
rerun loads them and feeds their solutions to their children.  Each point's task depends
on its warm-start parent's task, so Dask runs the tree's branches in parallel; a worker
that dies mid-point is Dask's to retry elsewhere, and the sweep reports every point that
needed more than one attempt.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

from transcription import interrupt
from .plan import BASE, plan
from .point import failed_result, run_point
from .store import load_finished, write_point


@dataclass
class SweepRun:
    """The state of a sweep as it runs (and what summary.json reports)."""

    cfg: object
    out: str
    planned: list
    results: dict = field(default_factory=dict)       # id -> result (without the solution bytes)
    skipped: int = 0                                    # finished before this run
    retried: dict = field(default_factory=dict)        # id -> attempts, when more than one
    lost_workers: list = field(default_factory=list)
    engine: str = ""
    complete: bool = False
    t0: float = field(default_factory=time.perf_counter)

    last: dict | None = None

    def record(self, result: dict) -> None:
        write_point(self.out, result)
        self.results[result["id"]] = {k: v for k, v in result.items() if k != "solution"}
        self.last = result


def tasks_of(run: SweepRun, base_solution: bytes | None) -> dict:
    """The static part of every planned point's task."""
    cfg = run.cfg
    common = {"data": cfg.base_data, "base_bounds": cfg.base_bounds, "source": cfg.path,
              "base_dir": cfg.base_dir, "verify": cfg.verify, "base_solution": base_solution}
    return {p.id: dict(common, id=p.id, values=p.values) for p in run.planned}


def new_run(cfg, out: str) -> SweepRun:
    planned = plan(cfg.points, cfg.names, cfg.base_values)
    run = SweepRun(cfg, out, planned)
    run.results.update(load_finished(out, [p.id for p in planned]))
    run.skipped = len(run.results)
    return run


def run_serial(run: SweepRun, base_solution: bytes | None, progress) -> None:
    """Every unfinished point in plan order (parents first), in this process."""
    run.engine = "in-process (1 worker)"
    tasks = tasks_of(run, base_solution)
    solutions = {}
    for p in run.planned:
        if p.id in run.results:
            continue
        interrupt.check()
        parent = _parent_input(run, p, solutions)
        result = run_point(tasks[p.id], parent)
        solutions[p.id] = result.get("solution")
        run.record(result)
        progress(run)
    run.complete = True


def _parent_input(run: SweepRun, p, solutions: dict):
    """The parent's result for a point whose parent finished (in this run or an earlier one)."""
    if p.parent == BASE:
        return None
    if p.parent in solutions:
        return {"id": p.parent, "solution": solutions[p.parent]}
    from .store import stored_solution
    return {"id": p.parent, "solution": stored_solution(run.out, p.parent)}


def start_cluster(workers: int, scheduler: str | None):
    """(client, cluster or None, description)."""
    import logging

    import dask
    from distributed import Client, LocalCluster
    # The workers' statistical profiler samples the running point every 10 ms (GIL
    # contention, 2-5 % of a point here); a sweep does not need it.
    dask.config.set({"distributed.worker.profile.enabled": False})
    if scheduler:
        client = Client(scheduler, timeout="20s")
        return client, None, f"Dask scheduler {scheduler}"
    # One thread per process: a point is single-threaded numerics, and processes keep the
    # GIL out of the way.  The workers inherit this process's environment (OMP and BLAS
    # threads set to 1 by the command).
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR)
    return Client(cluster), cluster, f"Dask LocalCluster, {workers} workers"


def run_dask(run: SweepRun, base_solution: bytes | None, client, progress, poll: float = 0.5) -> None:
    """Submit every unfinished point with its parent's future as a dependency; write each
    result as it arrives; stop (cancelling the rest) on Ctrl-C."""
    from distributed import wait
    tasks = tasks_of(run, base_solution)
    futures = {}
    for p in run.planned:
        if p.id in run.results:
            continue
        parent = futures.get(p.parent)
        if parent is None and p.parent != BASE:
            parent = _parent_input(run, p, {})
        futures[p.id] = client.submit(run_point, tasks[p.id], parent, key=f"sweep-{p.id}",
                                      pure=False, retries=1)
    pending = set(futures.values())
    by_key = {f.key: pid for pid, f in futures.items()}
    workers = set(client.scheduler_info()["workers"])
    try:
        while pending:
            interrupt.check()
            try:
                done, pending = wait(pending, timeout=poll, return_when="FIRST_COMPLETED")
            except TimeoutError:           # nothing finished within `poll`: look for Ctrl-C again
                workers = _watch_workers(run, client, workers)
                continue
            for f in done:
                run.record(f.result() if f.status == "finished" else _lost(by_key[f.key], tasks, f))
                progress(run)
            workers = _watch_workers(run, client, workers)
    except BaseException:
        client.cancel(list(pending))
        raise
    finally:
        _attempts(run, client)
    run.complete = True


def _lost(pid: str, tasks: dict, future) -> dict:
    """The result of a point whose task itself failed (e.g. killed on every worker)."""
    if future.status == "error":
        exc = future.exception()
        why = f"{type(exc).__name__}: {exc}"
    else:
        why = future.status                     # cancelled
    return dict(failed_result(pid, tasks[pid]["values"], f"the task failed on the cluster: {why}"),
                warm_start="", seconds=float("nan"))


def _watch_workers(run: SweepRun, client, before: set) -> set:
    try:
        now = set(client.scheduler_info()["workers"])
    except Exception:      # the scheduler is busy or gone: look again next time
        return before
    for addr in sorted(before - now):
        run.lost_workers.append(addr)
    return now


def _attempts(run: SweepRun, client) -> None:
    """Points that were attempted more than once (their first worker died)."""
    try:
        events = client.get_events("sweep-attempt")
    except Exception:
        return
    counts = {}
    for _, ev in events:
        counts[ev["point"]] = counts.get(ev["point"], 0) + 1
    run.retried = {pid: n for pid, n in counts.items() if n > 1}


def environment_for_workers() -> None:
    """One thread per BLAS/OpenMP pool, in this process and the workers it starts: the numbers
    then do not depend on how many threads a machine has."""
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
