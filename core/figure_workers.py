"""Figures drawn beside the numerics.

matplotlib costs half a second to import on a small machine and about 0.1 s a figure, more
than a whole small solve.  So a command that draws figures forks its drawing processes when
it starts (`FigureWorkers.start`): they import matplotlib while the parent solves, and each
draws a share of the figures sent to it: a drawing function, named by reference (it is
imported in the drawing process), with its arguments (`share`, `submit`).  The command still
ends only when every figure is written (`wait`).

Signals: a child inherits the command's recording handler, so Ctrl-C at the terminal (which
reaches the whole process group) stops it between two figures, and a signal sent to the
command alone is passed on to its children by `wait`.  Either way `wait` collects every
child's report before it raises KeyboardInterrupt with `figures_written` and
`figures_missing` on it, so that what it names as written is written and what it names as
missing is not.  Where fork is not available the figures are drawn in the command's process.
"""
from __future__ import annotations

import multiprocessing as mp
import os
import signal
from dataclasses import dataclass, field
from multiprocessing.connection import wait as wait_for

from . import interrupt


@dataclass
class FigureReport:
    """What the drawing processes wrote: the paths, the file names written, the figures
    not written (file names, or OWN) and one line per figure set that failed."""
    paths: list = field(default_factory=list)
    written: list = field(default_factory=list)
    missing: list = field(default_factory=list)
    errors: list = field(default_factory=list)


@dataclass
class Job:
    """A call `draw(*args, units=units)` (units None: all of them) and what is missing if it
    is never made: the units, or a name for the whole set."""
    draw: object
    args: tuple
    units: list | None
    missing: list


def _draw(job: Job) -> dict:
    try:
        kwargs = {} if job.units is None else {"units": job.units}
        return {"paths": list(job.draw(*job.args, **kwargs))}
    except KeyboardInterrupt as exc:
        return {"paths": [], "interrupted": True,
                "written": getattr(exc, "figures_written", []),
                "missing": getattr(exc, "figures_missing", job.missing)}
    except (ArithmeticError, ValueError, RuntimeError, TypeError, IndexError, KeyError,
            OSError) as exc:
        return {"paths": [], "error": f"{type(exc).__name__}: {exc}"}


def _warm_up() -> None:
    """Import matplotlib and load its font while the parent computes."""
    from core.plotting import pyplot
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(2, 2))
    ax.set_title("0.5")
    fig.canvas.draw()
    plt.close(fig)


def _jobs(conn):
    """The jobs the parent sends, until it sends None or is gone."""
    while True:
        try:
            job = conn.recv()
        except EOFError:
            return
        if job is None:
            return
        yield job


def _serve(conn) -> None:
    try:
        _warm_up()
        for job in _jobs(conn):
            conn.send(_draw(job))
    except KeyboardInterrupt:         # a signal while idle or warming up: nothing more is drawn
        for job in _jobs(conn):
            conn.send({"paths": [], "interrupted": True, "written": [], "missing": list(job.missing)})


class FigureWorkers:
    """Drawing processes, started before the numerics; see the module docstring."""

    def __init__(self, count: int):
        ctx = mp.get_context("fork")
        self._procs, self._conns, self._load = [], [], [0.0] * count
        self._pending = {}            # conn -> list of jobs sent and not yet reported
        for _ in range(count):
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=_serve, args=(child,), daemon=True)
            proc.start()
            child.close()
            self._procs.append(proc)
            self._conns.append(parent)
            self._pending[parent] = []
        self._local = []              # jobs drawn here when the processes are gone
        self._forwarded = self._used = False

    @classmethod
    def start(cls, count: int | None = None) -> "FigureWorkers | None":
        """Two processes (or one on a one-core machine); None where fork is not available."""
        if "fork" not in mp.get_all_start_methods():
            return None
        count = count or max(1, min(2, os.cpu_count() or 1))
        try:
            return cls(count)
        except OSError:
            return None

    def share(self, draw, args: tuple, costs: dict) -> None:
        """Share the units of one figure set (file names with their relative drawing costs)
        among the processes, largest first; each process draws its units in `costs`'s order."""
        shares = [[] for _ in self._conns]
        load = list(self._load)
        for unit in sorted(costs, key=costs.get, reverse=True):
            i = min(range(len(shares)), key=load.__getitem__)
            shares[i].append(unit)
            load[i] += costs[unit]
        order = list(costs)
        for i, share in enumerate(shares):
            if share:
                units = sorted(share, key=order.index)
                self._send_to(i, Job(draw, tuple(args), units, units), sum(costs[u] for u in share))

    def submit(self, draw, args: tuple, cost: float, missing: list) -> None:
        """One call drawn whole by the least loaded process."""
        i = min(range(len(self._conns)), key=self._load.__getitem__)
        self._send_to(i, Job(draw, tuple(args), None, list(missing)), cost)

    def _send_to(self, i: int, job: Job, cost: float) -> None:
        self._load[i] += cost
        self._used = True
        try:
            self._conns[i].send(job)
            self._pending[self._conns[i]].append(job)
        except (OSError, EOFError):
            self._local.append(job)

    def _forward_signal(self) -> None:
        if self._forwarded:
            return
        self._forwarded = True
        sig = interrupt.signal_number() or signal.SIGINT
        for proc in self._procs:
            if proc.is_alive():
                try:
                    os.kill(proc.pid, sig)
                except ProcessLookupError:
                    pass

    def wait(self) -> FigureReport:
        """Every report; KeyboardInterrupt (with figures_written and figures_missing) if a
        signal stopped any of it."""
        report, stopped = FigureReport(), False
        while any(self._pending.values()):
            if interrupt.requested():
                self._forward_signal()
            busy = [c for c, jobs in self._pending.items() if jobs]
            for conn in wait_for(busy, timeout=0.05):
                try:
                    result = conn.recv()
                except (EOFError, OSError):   # the process died: its figures are drawn here
                    self._local += self._pending[conn]
                    self._pending[conn] = []
                    continue
                stopped |= self._merge(report, self._pending[conn].pop(0), result)
        for job in self._local:
            stopped |= self._merge(report, job, _draw(job))
        self._local = []
        if stopped or interrupt.requested():
            exc = KeyboardInterrupt()
            exc.figures_written, exc.figures_missing = report.written, report.missing
            raise exc
        return report

    @staticmethod
    def _merge(report: FigureReport, job: Job, result: dict) -> bool:
        report.paths += result["paths"]
        report.written += [os.path.basename(p) for p in result["paths"]] + result.get("written", [])
        report.missing += result.get("missing", [])
        if "error" in result:
            report.errors.append(result["error"])
        return bool(result.get("interrupted"))

    def close(self) -> None:
        """Stop the processes: at once if they never had work or still have some (the
        command failed)."""
        for conn, proc in zip(self._conns, self._procs):
            try:
                if self._pending[conn] or not self._used:
                    proc.kill()
                else:
                    conn.send(None)
            except (OSError, EOFError):
                pass
        for conn, proc in zip(self._conns, self._procs):
            proc.join(timeout=5)
            if proc.is_alive():
                proc.kill()
                proc.join()
            conn.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
