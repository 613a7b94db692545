"""Wall time of the phases of a command (``auvdp run -v``), below every layer like
:mod:`auvdp_cli.atomic`: the CLI times its imports, the api the work it does."""

from __future__ import annotations

import time
from collections.abc import Iterator, MutableMapping
from contextlib import contextmanager


@contextmanager
def phase(seconds: MutableMapping[str, float] | None, name: str) -> Iterator[None]:
    """Add the wall seconds the block takes to ``seconds[name]`` (nothing when None)."""
    start = time.perf_counter()
    try:
        yield
    finally:
        if seconds is not None:
            add(seconds, name, time.perf_counter() - start)


def add(seconds: MutableMapping[str, float], name: str, s: float) -> None:
    """Add ``s`` wall seconds to ``seconds[name]``; a new name goes last."""
    seconds[name] = seconds.get(name, 0.0) + s
