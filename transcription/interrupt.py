"""Ctrl-C that always stops a run, even when it arrives inside CasADi.

With Python's default handler, SIGINT raises KeyboardInterrupt wherever the
interpreter is.  Inside CasADi that becomes CasADi's own error ("rhs failed:
KeyboardInterrupt", a RuntimeError that numerical code treats as a failed
step and carries on from) or Ipopt's User_Requested_Stop, and inside a SWIG
conversion a SystemError.  So the commands run inside `recording()`: the handler
only records the request, and the run raises KeyboardInterrupt itself at
safe points that come often (every right-hand-side evaluation of DOP853,
every arc integration, every Newton step and NLP solve) through `check()`.
A third Ctrl-C raises at once, in case a run is stuck away from a check.
Library users who do not install the handler keep Python's behaviour, and
`check()` is then a no-op.
"""
from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

_count = 0


def _handler(signum, frame):
    global _count
    _count += 1
    if _count >= 3:
        raise KeyboardInterrupt


@contextmanager
def recording():
    """SIGINT only recorded (and raised at the next check) while inside; the previous
    handler is restored on the way out.  Outside the main thread it does nothing."""
    global _count
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _count = 0
    previous = signal.signal(signal.SIGINT, _handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        _count = 0


def requested() -> bool:
    return _count > 0


def check() -> None:
    """Raise KeyboardInterrupt if SIGINT arrived, wherever it was swallowed."""
    if _count:
        raise KeyboardInterrupt
