"""Progress of a sweep: a bar on a terminal (done, failed, rate, ETA), plain lines otherwise."""
from __future__ import annotations

import time

from core.records import STORED


class Progress:
    def __init__(self, total: int, already: int, stream):
        self.total, self.already, self.stream = total, already, stream
        self.t0 = time.perf_counter()
        self.tty = hasattr(stream, "isatty") and stream.isatty()

    def __call__(self, run) -> None:
        done = len(run.results)
        new = done - self.already
        failed = sum(1 for r in run.results.values()
                     if (r.get("row") or {}).get("status", r.get("status")) not in STORED)
        elapsed = time.perf_counter() - self.t0
        rate = new / elapsed if elapsed > 0 else 0.0
        eta = (self.total - done) / rate if rate > 0 else float("nan")
        if self.tty:
            width = 30
            fill = int(width * done / max(self.total, 1))
            self.stream.write(f"\r[{'#' * fill}{'.' * (width - fill)}] {done}/{self.total} done, "
                              f"{failed} failed, {rate:.2f} points/s, ETA {eta:5.0f} s ")
            self.stream.flush()
            return
        self.stream.write(f"{done}/{self.total} done, {failed} failed, {rate:.2f} points/s, "
                          f"ETA {eta:.0f} s{self._describe(run)}\n")
        self.stream.flush()

    @staticmethod
    def _describe(run) -> str:
        if not getattr(run, "last", None):
            return ""
        r = run.last
        s = r.get("summary") or {}
        v = r.get("verification") or {}
        values = ", ".join(f"{k} = {val:.6g}" for k, val in r["values"].items())
        J = f" J {s['J']:.10g}" if s.get("J") is not None else ""
        return f"  | {values}: {r['status']}{J} {v.get('verdict', '')}"

    def finish(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()
