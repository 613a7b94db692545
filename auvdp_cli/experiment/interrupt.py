"""Ctrl-C and SIGTERM during a closed loop: finish the current step, then stop.

CasADi catches a SIGINT that arrives inside a solver and reports a failed solve, which the
run would take for a fallback and go on. While a closed loop runs, the handler here only
notes the signal; :func:`check` raises KeyboardInterrupt between two steps. Outside a loop
it raises at once, and notes the signal too: a KeyboardInterrupt raised inside CasADi's
Python wrappers (while a controller is being built, say) can be swallowed there, so the
next closed loop raises it again before its first step, and :func:`pending` tells the
command, once its work is done, that it was interrupted.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

_state = {"loops": 0, "pending": 0}


def _handler(signum: int, frame: FrameType | None) -> None:
    _state["pending"] = signum
    if not _state["loops"]:
        raise KeyboardInterrupt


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
def closed_loop() -> Iterator[None]:
    """Defer SIGINT (unless ignored, as in pool workers) to the next :func:`check`."""
    check()  # a signal noted before the loop (and swallowed where it was raised)
    install = _main_thread() and signal.getsignal(signal.SIGINT) is not signal.SIG_IGN
    previous = signal.signal(signal.SIGINT, _handler) if install else None
    _state["loops"] += 1
    try:
        yield
    finally:
        _state["loops"] -= 1
        if install:
            signal.signal(signal.SIGINT, previous)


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
