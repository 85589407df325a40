"""Ctrl-C (and SIGTERM) that always stops a run, even when it arrives inside CasADi.

With Python's default handler, SIGINT raises KeyboardInterrupt wherever the
interpreter is.  Inside CasADi that becomes CasADi's own error ("rhs failed:
KeyboardInterrupt", a RuntimeError that numerical code treats as a failed
step and carries on from) or Ipopt's User_Requested_Stop, and inside a SWIG
conversion a SystemError.  So the commands run inside `recording()`: the handler
only records the request, and the run raises KeyboardInterrupt itself at
safe points that come often (every right-hand-side evaluation of DOP853,
every arc integration, every Newton step and NLP solve) through `check()`.
SIGTERM (what a batch system or `kill` sends) is handled the same way; the
module remembers which signal came, for the exit code (`exit_code()`: 130
for SIGINT, 143 for SIGTERM, the shell's 128 + signal) and the message
(`name()`).  Inside an Ipopt solve (PeriodicCollocationNLP.solve, which turns
whatever CasADi makes of it back into KeyboardInterrupt) the handler raises
at once, so that Ipopt stops at its next iteration instead of running to its
end; CasADi's warning about it is kept off the terminal.
A third signal raises at once, in case a run is stuck away from a check.
Library users who do not install the handler keep Python's behaviour, and
`check()` is then a no-op.
"""
from __future__ import annotations

import signal
import sys
import threading
from contextlib import contextmanager

SIGNALS = (signal.SIGINT, signal.SIGTERM)
_NAMES = {signal.SIGINT: "interrupted", signal.SIGTERM: "terminated (SIGTERM)"}

_count = 0
_signum = None           # the first signal of the run (kept after recording() ends)
_abandoned = []          # threads of call() left running by a signal

# Python functions inside which a KeyboardInterrupt raised from the handler is safe: the
# signal reaches the handler from a C call (CasADi) one or two frames below them, and
# they turn what CasADi makes of the exception back into KeyboardInterrupt.
_RAISE_UNDER = {("PeriodicCollocationNLP.solve", "nlp.py")}


def _safe_to_raise(frame) -> bool:
    if frame is None or not frame.f_code.co_filename.endswith("casadi.py"):
        return False          # Python code of our own: the next check() raises
    f = frame.f_back
    for _ in range(3):
        if f is None:
            return False
        code = f.f_code
        if (getattr(code, "co_qualname", code.co_name), code.co_filename.rsplit("/", 1)[-1]) \
                in _RAISE_UNDER:
            return True
        f = f.f_back
    return False


def _handler(signum, frame):
    global _count, _signum
    _count += 1
    if _signum is None:
        _signum = signum
    if _count >= 3 or _safe_to_raise(frame):
        raise KeyboardInterrupt


class _QuietCasadiInterrupt:
    """sys.stderr without CasADi's 'WARNING("KeyboardInterruptException")' line (written
    in pieces by its logger), which an interrupted Ipopt solve prints: the command's own
    one-line message says what happened."""

    def __init__(self, stream):
        self._stream, self._held = stream, None

    def write(self, s):
        if self._held is None and s.startswith("CasADi - "):
            self._held = ""
        if self._held is None:
            return self._stream.write(s)
        self._held += s
        if "\n" in self._held:
            line, self._held = self._held, None
            if "KeyboardInterruptException" not in line:
                self._stream.write(line)
        return len(s)

    def flush(self):
        if self._held:
            self._stream.write(self._held)
            self._held = None
        return self._stream.flush()

    def __getattr__(self, name):
        return getattr(self._stream, name)


@contextmanager
def recording():
    """SIGINT and SIGTERM only recorded (and raised at the next check) while inside; the
    previous handlers are restored on the way out.  Outside the main thread it does nothing."""
    global _count, _signum
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _count, _signum = 0, None
    previous = {s: signal.signal(s, _handler) for s in SIGNALS}
    stderr = sys.stderr
    sys.stderr = _QuietCasadiInterrupt(stderr)
    try:
        yield
    finally:
        if sys.stderr.__class__ is _QuietCasadiInterrupt:
            sys.stderr.flush()
            sys.stderr = stderr
        for s, handler in previous.items():
            signal.signal(s, handler)
        _count = 0


def requested() -> bool:
    return _count > 0


def check() -> None:
    """Raise KeyboardInterrupt if SIGINT or SIGTERM arrived, wherever it was swallowed."""
    if _count and not _finishing:
        raise KeyboardInterrupt


_finishing = 0


@contextmanager
def finishing():
    """check() does nothing inside: for writing what a stopped run keeps, which may go
    through code with checks (a member's re-integration).  The handler still counts: a
    third signal raises at once."""
    global _finishing
    _finishing += 1
    try:
        yield
    finally:
        _finishing -= 1


def signal_number() -> int:
    """The signal that stopped the run: SIGTERM if that came first, else SIGINT (also for a
    KeyboardInterrupt that no recorded signal explains)."""
    return _signum if _signum is not None else signal.SIGINT


def exit_code() -> int:
    """The exit code of a run stopped by a signal: 128 + its number (130 SIGINT, 143 SIGTERM)."""
    return 128 + int(signal_number())


def name() -> str:
    """How a message says the run was stopped: 'interrupted' or 'terminated (SIGTERM)'."""
    return _NAMES.get(signal_number(), "interrupted")


def call(fn, *args, poll: float = 0.1, **kwargs):
    """fn(*args, **kwargs) in a daemon thread, the main thread raising KeyboardInterrupt
    within `poll` seconds of a recorded signal: for one long call that releases the GIL
    (a LAPACK factorization) and has no check inside.  An abandoned call runs on in the
    background until the process exits (see `abandoned()`).  Outside recording() (or off the main thread) it
    is a plain call."""
    if threading.current_thread() is not threading.main_thread() \
            or signal.getsignal(signal.SIGINT) is not _handler:
        return fn(*args, **kwargs)
    check()
    box = {}

    def run():
        try:
            box["value"] = fn(*args, **kwargs)
        except BaseException as exc:       # handed to the main thread
            box["error"] = exc
    worker = threading.Thread(target=run, daemon=True, name="interruptible-call")
    worker.start()
    try:
        while worker.is_alive():
            worker.join(poll)
            check()
    except KeyboardInterrupt:
        _abandoned.append(worker)
        raise
    if "error" in box:
        raise box["error"]
    return box["value"]


def abandoned() -> bool:
    """Whether a call() that a signal abandoned is still running.  Such a process must end
    with os._exit (see cliutil.run_interruptible): the normal exit would shut OpenBLAS's
    threads down while the abandoned factorization still uses them, and hang."""
    return any(t.is_alive() for t in _abandoned)
