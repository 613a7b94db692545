"""Signals during a closed loop: Ctrl-C and SIGTERM finish the current step, then stop; the
run's wall-clock limit (``run_timeout``) ends a step that does not return.

CasADi catches a SIGINT that arrives inside a solver and reports a failed solve, which the
run would take for a fallback and go on. While a closed loop runs, the handler here only
notes the signal; :func:`check` raises KeyboardInterrupt between two steps. Outside a loop
it raises at once, and notes the signal too: a KeyboardInterrupt raised inside CasADi's
Python wrappers (while a controller is being built, say) can be swallowed there, so the
next closed loop raises it again before its first step, and :func:`pending` tells the
command, once its work is done, that it was interrupted.

A step that never returns never reaches a check. In the main thread a loop therefore also
owns SIGALRM (``ITIMER_REAL``): at its time limit the alarm raises :class:`TimedOut` in
whatever Python code the loop is running, the step included, and :data:`GRACE` seconds
after a noted signal that no check has raised it raises KeyboardInterrupt the same way, so
that Ctrl-C and SIGTERM still stop a step that hangs. A signal handler runs between two
Python bytecodes: a call into C that never returns (a solver's loop, a blocking C library
call that retries on EINTR) is not interrupted, and neither is a step that catches
BaseException. Outside the main thread (a thread of a Dask worker, say) no handler can be
installed: signals reach the main thread's handlers and a loop has no time limit, nor has
it where there is no SIGALRM (Windows).
"""

from __future__ import annotations

import math
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

#: seconds a signal noted during a loop waits for the loop's next check before the alarm
#: raises it where the loop is (a step that does not return)
GRACE = 1.0

_state = {"loops": 0, "pending": 0}
#: the alarm of the innermost loop of the main thread: when it ends (``until``, on the
#: monotonic clock; None: no loop), and its limit, s (None: none)
_alarm: dict[str, float | None] = {"until": None, "limit": None}


class TimedOut(BaseException):
    """A closed loop ran past its time limit (``args[0]``, s). A BaseException, as
    KeyboardInterrupt is, so that a step's ``except Exception`` does not swallow it."""


def _handler(signum: int, frame: FrameType | None) -> None:
    _state["pending"] = signum
    if not _state["loops"]:
        raise KeyboardInterrupt
    until = _alarm["until"]
    if until is not None and until - time.monotonic() > GRACE:  # a step may never return
        signal.setitimer(signal.ITIMER_REAL, GRACE)


def _on_alarm(signum: int, frame: FrameType | None) -> None:
    until = _alarm["until"]
    if until is None:  # the loop has ended
        return
    if _state["pending"]:  # the loop did not reach a check in GRACE s
        _state["pending"] = 0
        raise KeyboardInterrupt
    left = until - time.monotonic()
    if left > 0:  # early (the clocks differ by a hair): wait on
        if math.isfinite(left):
            signal.setitimer(signal.ITIMER_REAL, left)
        return
    raise TimedOut(_alarm["limit"])


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextmanager
def on_sigterm() -> Iterator[None]:
    """Treat SIGTERM like Ctrl-C (for the CLI): finished results stay, no traceback."""
    if not _main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextmanager
def closed_loop(limit: float | None = None) -> Iterator[None]:
    """Defer SIGINT (unless ignored, as in pool workers) to the next :func:`check`; in the
    main thread, raise :class:`TimedOut` where the loop is once it has run ``limit``
    seconds (None: no limit)."""
    check()  # a signal noted before the loop (and swallowed where it was raised)
    install = _main_thread() and signal.getsignal(signal.SIGINT) is not signal.SIG_IGN
    previous = signal.signal(signal.SIGINT, _handler) if install else None
    _state["loops"] += 1
    try:
        with _alarm_after(limit):
            yield
    finally:
        _state["loops"] -= 1
        if install:
            signal.signal(signal.SIGINT, previous)


@contextmanager
def _alarm_after(limit: float | None) -> Iterator[None]:
    """SIGALRM at ``limit`` s from now (main thread only, where there is one: not on
    Windows); an alarm that another loop or another user of ITIMER_REAL had set is set again
    afterwards, less the time spent."""
    if not (_main_thread() and hasattr(signal, "setitimer")):
        yield
        return
    outer = dict(_alarm)
    previous = signal.signal(signal.SIGALRM, _on_alarm)
    start = time.monotonic()
    _alarm.update(until=math.inf if limit is None else start + limit, limit=limit)
    pending, _ = signal.setitimer(signal.ITIMER_REAL, limit or 0.0)
    try:
        yield
    finally:
        _alarm["until"] = None  # first: an alarm from here on does nothing
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)
        _alarm.update(outer)
        if pending:
            signal.setitimer(signal.ITIMER_REAL, max(pending - (time.monotonic() - start), 1e-6))


def check() -> None:
    """Raise KeyboardInterrupt if a signal arrived since the last check."""
    if _state["pending"]:
        _state["pending"] = 0
        raise KeyboardInterrupt


def pending() -> bool:
    """Whether a signal arrived that no :func:`check` has raised yet."""
    return bool(_state["pending"])


def clear() -> None:
    """Forget a noted signal (the command has handled the interrupt)."""
    _state["pending"] = 0
