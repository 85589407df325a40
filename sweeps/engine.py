"""Running a sweep: in this process (one worker) or on Dask (a LocalCluster, or a scheduler at
an address), resumable, loss-free, with the results written by this process as they finish.

Finished points (a point folder with status.json, written last, carrying the sweep's key)
are never recomputed: a rerun loads them and feeds their solutions to their children.  A
point that failed for a reason of the problem's own (a solver status, a value the problem
refuses) is finished too; one that failed otherwise (a lost worker, a full disk, a worker
that computed another problem) is run again.  Every result is checked against the
problem identity this process expects for its values before it is stored.  Each point's task depends
on its warm-start parent's task, so Dask runs the tree's branches in parallel; a worker
that dies mid-point is Dask's to retry elsewhere, and the sweep reports every point that
needed more than one attempt.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

from core import interrupt
from .plan import BASE, plan
from .point import failed_result, point_identity, run_point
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
    refused: list = field(default_factory=list)          # ids whose result had another identity
    _expected: dict = field(default_factory=dict)

    def record(self, result: dict) -> None:
        result = self.checked(result)
        write_point(self.out, result, self.cfg.key)
        self.results[result["id"]] = {k: v for k, v in result.items() if k != "solution"}
        self.last = result

    def checked(self, result: dict) -> dict:
        """The result, or a failed one if it was computed with another problem than the one
        this process builds for its values (a worker with other code or another file)."""
        from core.records import STORED
        got = result.get("identity")
        if got is None:
            if result.get("status") not in STORED:
                return result               # failed before its problem was built
            got = {}                        # a result that cannot say what it computed
        want = self.expected_identity(result["values"])
        differ = [k for k in ("builtin", "options", "sha256", "parameters", "fingerprint")
                  if got.get(k) != want.get(k)]
        if not differ:
            return result
        self.refused.append(result["id"])
        why = (f"refused: the worker computed another problem ({', '.join(differ)} differ: "
               f"fingerprint {str(got.get('fingerprint'))[:12]}, expected {want['fingerprint'][:12]})"
               if got else "refused: the result does not say which problem it was computed with")
        return dict(failed_result(result["id"], result["values"], why), identity=got,
                    warm_start=result.get("warm_start", ""), seconds=result.get("seconds"))

    def expected_identity(self, values: dict) -> dict:
        from problems import sources
        from transcription.config import build_from_config
        from .config import apply_overrides
        # The problem depends on its parameters only (not on the bounds or the mesh).
        params = tuple(sorted((k, v) for k, v in values.items() if not k.startswith(("bounds.", "mesh."))))
        if params not in self._expected:
            data = apply_overrides(self.cfg.run_data, dict(params), self.cfg.base_bounds)
            with sources.provided(self.cfg.problem_sources):
                problem = build_from_config(self.cfg.base_path, data, self.cfg.base_dir)
            self._expected[params] = point_identity(problem)
        return self._expected[params]


def tasks_of(run: SweepRun, base_solution: bytes | None) -> dict:
    """The static part of every planned point's task."""
    cfg = run.cfg
    common = {"data": cfg.run_data, "base_bounds": cfg.base_bounds, "source": cfg.path,
              "base_dir": cfg.base_dir, "verify": cfg.verify, "base_solution": base_solution,
              "problem_sources": cfg.problem_sources, "guess_bytes": cfg.guess_bytes}
    return {p.id: dict(common, id=p.id, values=p.values) for p in run.planned}


def new_run(cfg, out: str) -> SweepRun:
    planned = plan(cfg.points, cfg.names, cfg.base_values)
    run = SweepRun(cfg, out, planned)
    run.results.update(load_finished(out, [p.id for p in planned], cfg.key))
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


class SchedulerLost(RuntimeError):
    """The Dask scheduler went away during the sweep; the message is one line."""


def start_cluster(workers: int, scheduler: str | None):
    """(client, cluster or None, description).

    A LocalCluster listens on 127.0.0.1 only, talks TLS with a key pair made for this run
    (so no other local process can submit work to it), and serves no HTTP endpoint: no
    dashboard, no /health or /metrics routes (Dask opens an HTTP server on the scheduler
    and each worker even with the dashboard off; they are stopped once the cluster is up).
    A scheduler at an address is reached with Dask's own security configuration
    (distributed.comm.tls.*, see the README)."""
    import logging

    import dask
    from distributed import Client, LocalCluster
    # The workers' statistical profiler samples the running point every 10 ms (GIL
    # contention, 2-5 % of a point here); a sweep does not need it.
    dask.config.set({"distributed.worker.profile.enabled": False,
                     "distributed.scheduler.http.routes": [], "distributed.worker.http.routes": []})
    # The client's own account of a lost scheduler is a traceback-like log; the sweep says
    # it in one line (SchedulerLost).
    logging.getLogger("distributed.client").setLevel(logging.CRITICAL)
    if scheduler:
        client = Client(scheduler, timeout="20s")
        return client, None, f"Dask scheduler {scheduler}"
    # One thread per process: a point is single-threaded numerics, and processes keep the
    # GIL out of the way.  The workers inherit this process's environment (OMP and BLAS
    # threads set to 1 by the command).
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                           security=True, dashboard_address=None, silence_logs=logging.ERROR)
    client = Client(cluster)
    stop_http_servers(client, cluster)
    return client, cluster, f"Dask LocalCluster, {workers} workers (TLS, 127.0.0.1)"


def stop_http_servers(client, cluster) -> None:
    server = getattr(cluster.scheduler, "http_server", None)
    if server is not None:
        cluster.sync(_call_in_loop, server.stop)
    from .no_http import NoHTTP       # imports distributed: only when a cluster starts
    client.register_plugin(NoHTTP())


async def _call_in_loop(fn) -> None:
    fn()


def run_dask(run: SweepRun, base_solution: bytes | None, client, progress, poll: float = 0.5,
             patience: float = 10.0) -> None:
    """Submit every unfinished point with its parent's future as a dependency; write each
    result as it arrives; stop (cancelling the rest) on Ctrl-C; raise SchedulerLost when
    the client has been cut off from the scheduler for `patience` seconds."""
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
    cut_off = None
    try:
        while pending:
            interrupt.check()
            cut_off = _connection(client, cut_off, patience)
            try:
                done, pending = wait(pending, timeout=poll, return_when="FIRST_COMPLETED")
            except TimeoutError:           # nothing finished within `poll`: look for Ctrl-C again
                workers = _watch_workers(run, client, workers)
                continue
            except (KeyboardInterrupt, SystemExit):
                raise
            except BaseException as exc:   # the futures cancelled with the client (CancelledError)
                if client.status != "running":
                    raise SchedulerLost(f"the client is {client.status}: {type(exc).__name__}") from None
                raise
            for f in done:
                if f.status == "cancelled" and client.status != "running":
                    raise SchedulerLost(f"the connection closed ({client.status})")
                run.record(_result_of(f, by_key[f.key], tasks))
                progress(run)
            workers = _watch_workers(run, client, workers)
    except BaseException:
        try:
            client.cancel(list(pending))
        except Exception:
            pass
        raise
    finally:
        _attempts(run, client)
    run.complete = True


def _connection(client, cut_off, patience: float):
    """When the client lost its scheduler (None while connected); SchedulerLost after
    `patience` seconds without it."""
    if client.status == "running":
        return None
    now = time.perf_counter()
    if client.status in ("closed", "closing", "failed"):
        raise SchedulerLost(f"the client is {client.status}")
    if cut_off is not None and now - cut_off > patience:
        raise SchedulerLost(f"no connection for {patience:.0f} s")
    return cut_off if cut_off is not None else now


def _result_of(future, pid: str, tasks: dict) -> dict:
    if future.status == "finished":
        try:
            return future.result()
        except Exception as exc:     # the result could not be fetched (a worker gone with it)
            return dict(failed_result(pid, tasks[pid]["values"], f"its result was lost: "
                                      f"{type(exc).__name__}: {exc}"), seconds=float("nan"))
    return _lost(pid, tasks, future)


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
