"""A sweep on disk.

    DIR/base/solution.npz, summary.json           the base run (the root of the warm starts)
    DIR/points/<id>/point.json                      the swept values
    DIR/points/<id>/solution.npz, summary.json, verification.json
    DIR/points/<id>/status.json                     written last: the point is finished (its
                                                    status, message, every attempt, its row)
    DIR/sweep.json                                  the sweep's key: which sweep owns DIR
    DIR/sweep.csv, DIR/summary.json                 the table and the sweep's summary

Every file is written atomically; status.json last, so a point interrupted while being
written is simply not finished.  status.json carries the sweep's key (SweepConfig.key),
so a point computed under another base config, problem or guess is never reused.
"""
from __future__ import annotations

import csv
import io
import json
import os

from core.output import json_bytes, write_atomic
from core.records import STORED

RESULT_COLUMNS = ["status", "J", "saving_percent", "period"]


def point_dir(out: str, pid: str) -> str:
    return os.path.join(out, "points", pid)


def write_point(out: str, result: dict, key: str) -> None:
    d = point_dir(out, result["id"])
    write_atomic(os.path.join(d, "point.json"), json_bytes({"id": result["id"], "values": result["values"]}))
    if result.get("solution") is not None:
        write_atomic(os.path.join(d, "solution.npz"), result["solution"])
    if result.get("summary") is not None:
        write_atomic(os.path.join(d, "summary.json"), json_bytes(result["summary"]))
    if result.get("verification") is not None:
        write_atomic(os.path.join(d, "verification.json"), json_bytes(result["verification"]))
    status = {k: result.get(k) for k in ("id", "values", "status", "message", "warm_start", "seconds",
                                         "failure", "identity")}
    status["attempts"] = list(result.get("attempts") or [])
    status["key"] = key
    status["row"] = row_values(result)
    write_atomic(os.path.join(d, "status.json"), json_bytes(status))


def _why(result: dict) -> str:
    """Why a point is not a plain result: its failure, or its status's qualifications; for a
    point tried more than once (warm, then cold), every attempt's, in order:
    "warm from p1: acceptable: ...; cold: max_iterations: Maximum_Iterations_Exceeded"."""
    if result.get("status") == "optimal":
        return ""
    attempts = [a for a in result.get("attempts") or [] if isinstance(a, dict)]
    if len(attempts) > 1 and attempts[-1].get("status") == result.get("status"):
        return " ".join("; ".join(f"{a.get('start', '?')}: {attempt_text(a)}" for a in attempts).split())
    s = result.get("summary") or {}
    quals = [q.get("reason", "") for q in s.get("qualifications", []) if isinstance(q, dict)]
    text = "; ".join(q for q in quals if q) or result.get("message") or result.get("status") or ""
    return " ".join(str(text).split())


def attempt_text(attempt: dict) -> str:
    """One attempt in words: its status, then why (its qualifications, else the solver's or
    the error's message when it says more than the status)."""
    status = str(attempt.get("status") or "")
    quals = [str(q) for q in attempt.get("qualifications") or [] if q]
    message = str(attempt.get("message") or "")
    detail = ", ".join(quals) if quals else (message if message and message != status else "")
    return f"{status}: {detail}" if detail else status


def row_values(result: dict) -> dict:
    """The table row of a point (the summary's numbers, the verdict)."""
    s = result.get("summary") or {}
    v = result.get("verification") or {}
    label = s.get("family_label")
    return {"status": result.get("status"), "J": s.get("J"), "saving_percent": s.get("saving_percent"),
            "period": s.get("period"), "label": s.get(label) if label else None,
            "label_name": label or "", "reason": _why(result), "verdict": v.get("verdict", ""),
            "verdict_reason": v.get("reason", ""),
            "active_bounds": " ".join(x.replace(" ", "_") for x in s.get("active_bounds", [])),
            "warm_start": result.get("warm_start", ""), "seconds": result.get("seconds")}


def _row(result: dict) -> dict:
    """The stored row of a resumed point, else the row of a point computed in this run."""
    return result.get("row") or row_values(result)


def _finished_status(path: str, pid: str, key: str):
    """The status of a point finished under this sweep's key, else None (missing,
    unreadable, malformed, another key, or a failure that a rerun may fix)."""
    try:
        with open(path) as fh:
            status = json.load(fh)
    except (OSError, ValueError):
        return None
    if not isinstance(status, dict) or status.get("key") != key or status.get("id") != pid \
            or not isinstance(status.get("values"), dict) or not isinstance(status.get("row"), dict) \
            or not isinstance(status.get("status"), str):
        return None
    if status.get("failure") == "infrastructure":
        return None
    return status


def load_finished(out: str, ids: list, key: str) -> dict:
    """The points of an earlier run of this sweep that finished (status.json present, readable
    and written under `key`); a point that failed for want of a worker or a disk is not."""
    done = {}
    for pid in ids:
        status = _finished_status(os.path.join(point_dir(out, pid), "status.json"), pid, key)
        if status is None:
            continue
        done[pid] = {"id": pid, "values": status["values"], "status": status["status"],
                     "message": status.get("message", ""), "warm_start": status.get("warm_start", ""),
                     "seconds": status.get("seconds"), "row": status["row"], "resumed": True,
                     "failure": status.get("failure"), "attempts": status.get("attempts") or []}
    return done


def stored_solution(out: str, pid: str) -> bytes | None:
    path = os.path.join(point_dir(out, pid), "solution.npz")
    try:
        with open(path, "rb") as fh:
            return fh.read()
    except OSError:
        return None


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):          # numpy floats too: the digits, not "np.float64(...)"
        return repr(float(v))
    return str(v)


def sweep_csv(run) -> str:
    """One row per point in the config's order: the swept values, the results, the verdict."""
    label = _label_name(run)
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["id"] + run.cfg.names + RESULT_COLUMNS + [label, "reason", "verdict", "verdict_reason",
                                                          "active_bounds", "warm_start", "seconds"])
    for p in sorted(run.planned, key=lambda p: p.index):
        res = run.results.get(p.id)
        row = _row(res) if res else {"status": "not_run"}
        w.writerow([p.id] + [repr(p.values[n]) for n in run.cfg.names]
                   + [_fmt(row.get(k)) for k in RESULT_COLUMNS]
                   + [_fmt(row.get("label")), row.get("reason", ""), row.get("verdict", ""),
                      row.get("verdict_reason", ""), row.get("active_bounds", ""),
                      row.get("warm_start", ""), _fmt(row.get("seconds"))])
    return buf.getvalue()


def _label_name(run) -> str:
    for res in run.results.values():
        row = _row(res)
        if row.get("label_name"):
            return row["label_name"]
    return "label"


def sweep_summary(run) -> dict:
    rows = {pid: _row(r) for pid, r in run.results.items()}
    count = lambda key: {v: sum(1 for r in rows.values() if r.get(key) == v)
                         for v in sorted({r.get(key) for r in rows.values()} - {None, ""})}
    solved = [(r["J"], pid) for pid, r in rows.items() if r.get("status") == "optimal" and r.get("J") is not None]
    best = min(solved) if solved else None
    seconds = sum(r.get("seconds") or 0.0 for r in rows.values())
    failed = {pid: r.get("reason", "") for pid, r in rows.items() if r.get("status") not in STORED}
    return {"name": run.cfg.name, "key": run.cfg.key, "base": run.cfg.base_path, "swept": run.cfg.names,
            "points": len(run.planned), "finished": len(run.results), "complete": bool(run.complete),
            "resumed_from_earlier_run": run.skipped, "status": count("status"), "verdict": count("verdict"),
            "best": {"id": best[1], "J": best[0], "values": next(p.values for p in run.planned if p.id == best[1])}
            if best else None,
            "failed": failed, "refused_points": list(run.refused),
            "engine": run.engine, "retried_points": run.retried, "lost_workers": run.lost_workers,
            "point_seconds_total": seconds}


def write_tables(run, out: str) -> dict:
    write_atomic(os.path.join(out, "sweep.csv"), sweep_csv(run).encode())
    summary = sweep_summary(run)
    write_atomic(os.path.join(out, "summary.json"), json_bytes(summary))
    return summary
