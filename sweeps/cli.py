"""`sweep CONFIG [--out DIR] [--scheduler ADDRESS] [--workers N]`: a sweep of optimize + verify.

A parameter sweep of optimize + verify, on this machine's cores or on a Dask cluster.

Default: a Dask LocalCluster with one worker per core.  --workers 1 runs every point in
this process, serially.  --scheduler tcp://host:8786 (or tls://...) submits to a running
Dask cluster.  Rerunning the same command resumes: finished points are kept, never
recomputed; points that failed for a reason outside the problem (a lost worker, a full
disk) are run again.  A folder holding a sweep of another configuration is refused
(--restart discards it).
Exit codes: 0 every point has a result, 3 every point has one but some are qualified
(acceptable, mesh_too_coarse, at_bound), 1 points failed (the reason column of sweep.csv
and the terminal say why) or the sweep could not run or lost its scheduler, 2 bad input,
130 / 143 interrupted by SIGINT / SIGTERM (finished points kept).
"""
from __future__ import annotations

import os
import sys
import time

from core.cliutil import config_parser, run_config_command, run_interruptible
from core.output import json_bytes, write_atomic


def main(argv=None) -> int:
    from .engine import environment_for_workers
    environment_for_workers()          # before numpy is imported here or in a worker
    return run_interruptible("sweep", _main, argv, what="sweep")


def _parser():
    parser = config_parser("sweep", __doc__, "sweep")
    parser.add_argument("--scheduler", help="address of a running Dask scheduler (tcp://host:8786)")
    parser.add_argument("--workers", type=int, help="LocalCluster workers (default: the cores); "
                                                    "1 runs in this process")
    parser.add_argument("--restart", action="store_true",
                        help="discard the sweep already in --out (its points, base run and tables)")
    return parser


def _main(argv) -> int:
    args = _parser().parse_args(argv)
    if args.workers is not None and args.workers < 1:
        print(f"sweep: error: --workers: expected a positive integer, got {args.workers} "
              "(see sweep --help)", file=sys.stderr)
        return 2
    from .config import load_sweep_config
    return run_config_command("sweep", load_sweep_config, args, _run)


SWEEP_FILES = ("points", "base", "sweep.csv", "summary.json", "workers.json", "figures", "sweep.json")


def claim_folder(cfg, out: str, restart: bool) -> None:
    """Make `out` this sweep's: refuse a folder holding another sweep (another name, base
    config, mesh, problem or guess) unless --restart, which removes that sweep's files only."""
    import json
    import shutil
    from core.checks import ConfigError
    marker = os.path.join(out, "sweep.json")
    try:
        with open(marker) as fh:
            owner = json.load(fh)
    except (OSError, ValueError):
        owner = None
    held = owner is not None or any(os.path.exists(os.path.join(out, f)) for f in ("points", "base"))
    ours = isinstance(owner, dict) and owner.get("key") == cfg.key
    if held and not ours and not restart:
        who = (f"the sweep {owner.get('name')!r} of {owner.get('config')}" if isinstance(owner, dict)
               else "a sweep without a key (written by an older version)")
        raise ConfigError(cfg.path, "base", f"an --out folder of this sweep's own: {out} holds "
                          f"{who}, computed with another base config, mesh, problem or guess; use "
                          "another --out, or --restart to discard it", show_got=False)
    if restart:
        for f in SWEEP_FILES:
            path = os.path.join(out, f)
            if os.path.isdir(path) and not os.path.islink(path):
                shutil.rmtree(path)
            elif os.path.lexists(path):
                os.unlink(path)
    owner = {"key": cfg.key, "name": cfg.name, "config": os.path.abspath(cfg.path), "base": cfg.base_path,
             "problem": cfg.problem_ref}
    if cfg.mesh:
        owner["mesh"] = cfg.mesh
    write_atomic(marker, json_bytes(owner))


def lock_folder(out: str):
    """An exclusive lock on DIR/sweep.lock for the whole run (released when the process
    ends, however it ends): two sweeps never write one folder at once.  None if taken."""
    import fcntl
    fh = open(os.path.join(out, "sweep.lock"), "a+")
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        return None
    fh.seek(0)
    fh.truncate()
    fh.write(f"{os.getpid()}\n")
    fh.flush()
    return fh


def base_solution(cfg, out: str, log) -> bytes | None:
    """The base run's solution (solved once, kept in DIR/base/ and reused while the sweep's
    key is unchanged): the warm start of the points next to it."""
    from problems import sources
    from transcription import optimize
    from transcription.config import parse_config
    from core.solution import SolutionFileError, load_solution, solution_bytes
    from core.records import is_stored
    base_dir = os.path.join(out, "base")
    stamp, sol_path = os.path.join(base_dir, "key.txt"), os.path.join(base_dir, "solution.npz")
    if _read_text(stamp) == cfg.key and os.path.isfile(sol_path):
        try:
            with open(sol_path, "rb") as fh:
                data = fh.read()
            load_solution(sol_path)
            return data
        except (SolutionFileError, OSError):
            log("the stored base run is unreadable: solving it again")
    with sources.provided(cfg.problem_sources):    # the base as read, not as the file is now
        res = optimize(parse_config(cfg.run_data, cfg.base_path, cfg.base_dir))
    write_atomic(os.path.join(base_dir, "summary.json"), json_bytes(res.summary))
    if not is_stored(res.summary["status"]):
        log(f"the base run failed ({res.summary['status']}): every point starts cold")
        return None
    data = solution_bytes(res.solution)
    write_atomic(sol_path, data)
    write_atomic(stamp, cfg.key.encode())
    log(f"base run: J {res.summary['J']:.12g} ({cfg.base_path})")
    return data


def _read_text(path: str) -> str | None:
    try:
        with open(path) as fh:
            return fh.read()
    except (OSError, UnicodeDecodeError):
        return None


def _run(cfg, out: str, args) -> int:
    from core import interrupt
    from core.checks import ConfigError
    from .engine import SchedulerLost, new_run, run_dask, run_serial, start_cluster
    from .progress import Progress
    from .store import write_tables
    lock = lock_folder(out)
    if lock is None:
        print(f"sweep: error: --out {out}: another sweep is running in this folder "
              f"(see {os.path.join(out, 'sweep.lock')}); wait for it or use another --out",
              file=sys.stderr)
        return 2
    try:
        claim_folder(cfg, out, args.restart)
    except ConfigError as exc:
        print(f"sweep: error: {exc}", file=sys.stderr)
        return 2
    run = new_run(cfg, out)
    progress = Progress(len(run.planned), run.skipped, sys.stdout)
    print(f"sweep {cfg.name}: {len(run.planned)} points over {', '.join(cfg.names)}"
          + (f", {run.skipped} already finished" if run.skipped else ""), flush=True)
    client = cluster = None
    try:
        base = base_solution(cfg, out, lambda m: print(m, flush=True))
        if (args.workers == 1 and not args.scheduler) or run.skipped == len(run.planned):
            run_serial(run, base, progress)
        else:
            try:
                client, cluster, run.engine = start_cluster(args.workers or os.cpu_count() or 1,
                                                            args.scheduler)
            except (OSError, TimeoutError, ValueError) as exc:
                print(f"sweep: cannot start or reach the Dask cluster "
                      f"{args.scheduler or ''}: {type(exc).__name__}: {exc}".replace("  ", " "),
                      file=sys.stderr)
                return 1
            _write_workers(client, out)
            print(f"engine: {run.engine}", flush=True)
            run_dask(run, base, client, progress)
    except KeyboardInterrupt:
        write_tables(run, out)
        progress.finish()
        print(f"sweep: {interrupt.name()}; {len(run.results)} of {len(run.planned)} points are "
              f"finished and kept in {out}; run the same command again to resume", file=sys.stderr)
        return interrupt.exit_code()
    except SchedulerLost as exc:
        write_tables(run, out)
        progress.finish()
        print(f"sweep: lost the Dask scheduler {args.scheduler or ''} ({exc}); {len(run.results)} of "
              f"{len(run.planned)} points are finished and kept in {out}; run the same command "
              "again to resume".replace("  ", " "), file=sys.stderr)
        return 1
    finally:
        _close(client, cluster)
    return _finish(run, cfg, out, args, progress)


def _write_workers(client, out: str) -> None:
    """The workers' addresses and process ids (DIR/workers.json), for the user and the tests."""
    try:
        pids = client.run(os.getpid)
    except Exception:
        pids = {}
    write_atomic(os.path.join(out, "workers.json"), json_bytes(pids))


def _close(client, cluster) -> None:
    for thing in (client, cluster):
        if thing is not None:
            try:
                thing.close()
            except Exception:
                pass


def _finish(run, cfg, out: str, args, progress) -> int:
    from .store import write_tables
    summary = write_tables(run, out)
    progress.finish()
    wall = time.perf_counter() - run.t0
    status = ", ".join(f"{n} {k}" for k, n in summary["status"].items())
    verdict = ", ".join(f"{n} {k}" for k, n in summary["verdict"].items())
    print(f"\n{summary['finished']} points ({status}); verdicts: {verdict or 'none'}; {wall:.1f} s")
    for pid, n in sorted(run.retried.items()):
        print(f"point {pid} was attempted {n} times (a worker died under it; Dask retried it elsewhere)")
    for addr in run.lost_workers:
        print(f"worker {addr} left the cluster during the sweep")
    if summary["best"]:
        b = summary["best"]
        print(f"least J: {b['J']:.12g} at " + ", ".join(f"{k} = {v:.6g}" for k, v in b["values"].items()))
    if cfg.plots and not args.no_plots:
        from .figures import sweep_figures
        paths = sweep_figures(os.path.join(out, "sweep.csv"), cfg.names, os.path.join(out, "figures"))
        print(f"figures: {', '.join(os.path.relpath(p, out) for p in paths)}")
    print(f"written to {out}: sweep.csv, summary.json, points/")
    return _exit_code(summary)


def _exit_code(summary: dict) -> int:
    """1 when points failed (each said on stderr), 3 when some results are qualified."""
    failed = summary["failed"]
    if failed:
        shown = list(failed.items())[:5]
        print(f"sweep: {len(failed)} of {summary['points']} points failed:", file=sys.stderr)
        for pid, why in shown:
            print(f"  {pid}: {why}", file=sys.stderr)
        if len(failed) > len(shown):
            print(f"  ... and {len(failed) - len(shown)} more (the reason column of sweep.csv)",
                  file=sys.stderr)
        return 1
    qualified = sum(n for k, n in summary["status"].items() if k != "optimal")
    return 3 if qualified else 0


if __name__ == "__main__":
    sys.exit(main())
