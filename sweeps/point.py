"""One point of a sweep: a pure function from its inputs to a result, run in a Dask worker or
in the sweep's own process alike.

The inputs are plain data (the base run's YAML document, the problem file's source as the
sweep read it, the swept values, the parent's solution as bytes), and so is the result
(the summary, the verification report, the solution as bytes, and the identity of the
problem it was computed with): a worker needs no shared file system and never builds a
problem from its own, and the sweep process alone writes the output folder, after
checking that identity.
"""
from __future__ import annotations

import os
import tempfile
import time

from core.records import STORED
from .config import apply_overrides


SOLVED = ("optimal",)      # a warm start that ends otherwise is tried again cold


def _log_attempt(point_id: str) -> None:
    """Record the attempt in the scheduler's event log (a worker that died mid-point shows
    as a second attempt of the same point)."""
    try:
        from distributed import get_worker
        worker = get_worker()
    except (ImportError, ValueError):
        return
    worker.log_event("sweep-attempt", {"point": point_id, "worker": worker.address, "pid": os.getpid()})


def _parse(data: dict, source: str, base_dir: str, warm=None):
    """The point's run config; warm = (path, levels) of a warm start: its arcs replace
    `phases: auto` (the structure is the parent's, found already)."""
    from transcription.config import parse_config, with_guess_from
    if warm is not None:
        path, levels = warm
        data = with_guess_from(data, path, levels)
    return parse_config(data, source, base_dir)


def _readable_warm_start(warm: bytes, tmp: str) -> tuple:
    """((path, levels) of the warm start, "") or (None, why it cannot be read): an
    unreadable parent means a cold start, not a failed point."""
    from core.solution import SolutionFileError, load_solution
    path = os.path.join(tmp, "warm_start.npz")
    with open(path, "wb") as fh:
        fh.write(warm)
    try:
        stored = load_solution(path)
    except SolutionFileError as exc:
        return None, str(exc).split(": ", 1)[-1]
    return (path, stored.levels), ""


def failed_result(point_id: str, values: dict, message: str = "", failure: str = "infrastructure") -> dict:
    """A point's result before (or instead of) its solve: status error, nothing computed.
    failure: "infrastructure" (retried by a rerun) or "problem" (the problem's own, kept)."""
    return {"id": point_id, "values": values, "status": "error", "message": message,
            "summary": None, "verification": None, "solution": None, "warm_start": "cold",
            "failure": failure, "identity": None, "attempts": []}


def point_identity(problem=None, stored: dict | None = None) -> dict:
    """What a point's result says it was computed with: a built problem's identity, or a
    stored solution's (the source itself stays out)."""
    from problems import identity
    ident = identity(problem) if stored is None else stored
    return {k: v for k, v in ident.items() if k != "source"}


def run_point(task: dict, parent: dict | None = None) -> dict:
    """Solve (warm from the parent's solution, else cold), verify, and return plain data.

    task: id, values, data (the base YAML document), base_bounds, source, base_dir, verify,
    base_solution (bytes or None), problem_sources (file -> the source to build: a worker
    never reads the problem from its own file system).  parent: the parent point's result,
    when it ran in this sweep.  A failure of any kind is a status and a message, never an
    exception.
    """
    from problems import sources
    t0 = time.perf_counter()
    _log_attempt(task["id"])
    out = failed_result(task["id"], task["values"])
    try:
        with sources.provided(task.get("problem_sources") or {}), \
                tempfile.TemporaryDirectory() as tmp:
            _solve_point(task, parent, out, tmp)
    except Exception as exc:          # the point fails, the sweep goes on
        from core import interrupt
        interrupt.check()
        out["message"] = _one_line(exc)
        out["failure"] = _failure_kind(exc)
    out["seconds"] = time.perf_counter() - t0
    return out


def _failure_kind(exc: Exception) -> str:
    """A failure of the machine (memory, disk, network) may pass on a rerun; any other is
    the problem's own at these values (the numerics are deterministic) and is kept."""
    return "infrastructure" if isinstance(exc, (OSError, MemoryError)) else "problem"


def _one_line(exc: Exception) -> str:
    return f"{type(exc).__name__}: {' '.join(str(exc).split())}"


def _attempt(cfg, start: str, attempts: list):
    """One solve of the point, recorded in `attempts` (start, status, message and the
    qualifications of a qualified result): its RunResult, or None when it raised an
    error of the problem's own (recorded as status error).  An interrupt and a failure of
    the machine (OSError, MemoryError) are raised: the point is not the problem's to judge."""
    from core import interrupt
    from transcription import optimize
    try:
        res = optimize(cfg)
    except Exception as exc:
        interrupt.check()
        if _failure_kind(exc) != "problem":
            raise
        attempts.append({"start": start, "status": "error", "message": _one_line(exc)})
        return None
    s = res.summary
    quals = [q.get("reason", "") for q in s.get("qualifications", []) if isinstance(q, dict)]
    attempts.append({"start": start, "status": s["status"],
                     "message": " ".join(str(s.get("message", "")).split()),
                     "qualifications": [q for q in quals if q]})
    return res


def _stored(res) -> bool:
    return res is not None and res.summary["status"] in STORED


def _solve_point(task: dict, parent: dict | None, out: dict, tmp: str) -> None:
    from core.checks import ConfigError
    from transcription.config import with_guess_from
    data = apply_overrides(task["data"], task["values"], task["base_bounds"])
    if task.get("guess_bytes") is not None:
        # The base run's stored guess as the sweep read it, not a file of this machine.
        path = os.path.join(tmp, "base_guess.npz")
        with open(path, "wb") as fh:
            fh.write(task["guess_bytes"])
        data = with_guess_from(data, path)
    source = f"{task['source']} (point {task['id']})"
    cold = _parse(data, source, task["base_dir"])
    out["identity"] = point_identity(cold.problem)
    warm = parent.get("solution") if parent else None
    warm_from = parent["id"] if warm is not None else "base"
    warm = warm if warm is not None else task.get("base_solution")
    attempts = out["attempts"]       # every attempt, in order (the record keeps them all)
    res, note = None, ""
    if warm is not None:
        start, why = _readable_warm_start(warm, tmp)
        if start is not None:
            try:
                warm_cfg = _parse(data, source, task["base_dir"], start)
            except ConfigError as exc:     # e.g. the parent's arcs do not fit this config
                note = f"cold (the solution of {warm_from} is no start here: {exc})"
                attempts.append({"start": f"warm from {warm_from}", "status": "not_started",
                                 "message": f"no start here: {' '.join(str(exc).split())}"})
            else:
                out["warm_start"] = warm_from
                res = _attempt(warm_cfg, f"warm from {warm_from}", attempts)
                if res is None:
                    note = f"cold (warm from {warm_from} failed)"
        else:
            note = f"cold (the solution of {warm_from} is unreadable: {why})"
            attempts.append({"start": f"warm from {warm_from}", "status": "not_started",
                             "message": f"unreadable: {why}"})
    if res is None or res.summary["status"] not in SOLVED:
        warm_res, warm_start = res, out["warm_start"]
        out["warm_start"] = note or ("cold" if warm is None else f"cold (warm from {warm_from} failed)")
        res = _attempt(cold, "cold", attempts)
        if _stored(warm_res) and not (res is not None and res.summary["status"] in SOLVED):
            # A qualified warm result (acceptable, ...) beats a cold retry that did no better.
            res, out["warm_start"] = warm_res, warm_start
        if res is None:              # the cold solve raised: the point fails with its message
            out.update(message=attempts[-1]["message"], failure="problem")
            return
    out.update(status=res.summary["status"], message=res.summary.get("message", ""),
               summary=res.summary, failure=None if res.summary["status"] in STORED else "problem")
    if res.summary["status"] in STORED:    # optimal, or qualified (acceptable, ...)
        from core.solution import solution_bytes
        out["solution"] = solution_bytes(res.solution)
        # The identity of what is stored (the warm run built its own problem).
        out["identity"] = point_identity(stored=res.solution.problem)
        if task["verify"]:
            _verify(out, res.solution)


def _verify(out: dict, solution) -> None:
    from verify import verify_solution
    try:
        ver = verify_solution(solution)
        if ver.report.get("interrupted"):
            # The tests were cut by a signal: the point is not finished (a rerun verifies it).
            raise KeyboardInterrupt
        out["verification"] = ver.to_dict()
    except Exception as exc:
        from core import interrupt
        interrupt.check()
        out["verification"] = {"verdict": "error", "reason": f"{type(exc).__name__}: {exc}"}
