"""Where a command's text goes: its results (tables, the closing line, or with ``--json``
one JSON document) on stdout; progress, notes, warnings, errors and the phase times of
``--verbose`` on stderr, so that ``auvdp run paper --json | jq`` and ``> log`` keep the
results alone. ``--quiet`` leaves warnings and errors.

Text is printed as given: no rich markup, no emoji codes (``KEY=a:b:step`` stays itself).
"""

from __future__ import annotations

import json
import math
import os
import sys
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import Any, TextIO

import typer
from rich.console import Console, RenderableType
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.text import Text

from auvdp_cli.errors import AuvdpError, AuvdpWarning
from auvdp_cli.experiment import interrupt


def console(stderr: bool = False) -> Console:
    """A console for stdout or stderr, as wide as the terminal, else ``$COLUMNS``, else 120
    columns (logs and pipes)."""
    stream = sys.stderr if stderr else sys.stdout
    wide = stream.isatty() or os.environ.get("COLUMNS", "").isdigit()
    width = None if wide else 120
    return Console(stderr=stderr, markup=False, highlight=False, emoji=False, width=width)


@contextmanager
def reported() -> Iterator[None]:
    """Turn the tool's own errors, and what the operating system refuses (an OSError: a
    name too long, a full disk), into one line per problem and exit code 2, and Ctrl-C or
    SIGTERM into exit code 130 (also one that arrived where it could not be raised)."""
    interrupt.clear()
    try:
        with interrupt.on_sigterm():
            yield
            if interrupt.pending():
                raise KeyboardInterrupt
    except AuvdpError as exc:
        errors = console(stderr=True)
        for line in str(exc).splitlines():
            errors.print(Text.assemble(("error: ", "bold red"), line), soft_wrap=True)
        raise typer.Exit(exc.exit_code) from None
    except OSError as exc:  # what the system refuses (a name too long, a full disk): one line
        where = f"{str(exc.filename)[:80]}{'...' if len(str(exc.filename)) > 80 else ''}: "
        line = f"{where if exc.filename else ''}{exc.strerror or exc}"
        console(stderr=True).print(Text.assemble(("error: ", "bold red"), line), soft_wrap=True)
        raise typer.Exit(AuvdpError.exit_code) from None
    except KeyboardInterrupt:
        interrupt.clear()
        console(stderr=True).print("interrupted: finished run files are kept")
        raise typer.Exit(130) from None


@contextmanager
def session(
    quiet: bool = False, verbose: bool = False, as_json: bool = False
) -> Iterator[tuple[Output, dict[str, float]]]:
    """A command's :class:`Output` and the wall seconds of its phases, which ``--verbose``
    prints at the end; the tool's errors reported as by :func:`reported`, its warnings as
    by :func:`warnings_to`."""
    output, seconds = Output(quiet, verbose, as_json), dict[str, float]()
    with reported(), warnings_to(output):
        yield output, seconds
        output.phases(seconds)


@contextmanager
def warnings_to(output: Output) -> Iterator[None]:
    """The tool's own warnings (:class:`AuvdpWarning`) printed by ``output`` as one
    ``warning:`` line each, not as Python prints a warning (file, line, source line);
    other warnings as Python prints them."""
    with warnings.catch_warnings():
        python = warnings.showwarning

        def show(
            message: Warning | str,
            category: type[Warning],
            filename: str,
            lineno: int,
            file: TextIO | None = None,
            line: str | None = None,
        ) -> None:
            if issubclass(category, AuvdpWarning):
                output.warn(str(message))
            else:
                python(message, category, filename, lineno, file, line)

        warnings.showwarning = show
        yield


def json_text(data: Any) -> str:
    """Standard JSON (RFC 8259): NaN and infinities become null."""
    return json.dumps(_finite(data), indent=2, allow_nan=False)


def _finite(data: Any) -> Any:
    if isinstance(data, float):
        return data if math.isfinite(data) else None
    if isinstance(data, Mapping):
        return {str(k): _finite(v) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [_finite(v) for v in data]
    if hasattr(data, "tolist"):  # a numpy scalar or array
        return _finite(data.tolist())
    return data


class Output:
    """The streams of one command, by verbosity.

    Parameters
    ----------
    quiet, verbose : bool
        ``--quiet``: warnings and errors only; ``--verbose``: also the phase times.
    as_json : bool
        ``--json``: stdout gets :meth:`json` alone; tables are left out, the closing line
        goes to stderr.

    Raises
    ------
    typer.BadParameter
        For ``--quiet`` with ``--verbose`` (a usage error: exit code 2).
    """

    def __init__(self, quiet: bool = False, verbose: bool = False, as_json: bool = False):
        if quiet and verbose:
            raise typer.BadParameter("--quiet and --verbose exclude each other")
        self.quiet, self.verbose, self.as_json = quiet, verbose, as_json
        self.stdout, self.stderr = console(), console(stderr=True)

    def result(self, renderable: RenderableType) -> None:
        """A table for people: stdout, unless --quiet or --json."""
        if not (self.quiet or self.as_json):
            self.stdout.print(renderable)

    def lines(self, lines: Sequence[str]) -> None:
        """Lines of a result that must not be broken (a ``--set`` line to paste): stdout,
        each whole however long, unless --quiet or --json."""
        if not (self.quiet or self.as_json):
            for line in lines:
                self.stdout.print(Text(line), soft_wrap=True)

    def closing(self, line: str) -> None:
        """What the command wrote, in one line: stdout (stderr with --json), not --quiet."""
        if not self.quiet:
            (self.stderr if self.as_json else self.stdout).print(line, soft_wrap=True)

    def json(self, data: Any) -> None:
        """The JSON document: stdout."""
        self.stdout.out(json_text(data), highlight=False)

    def note(self, line: str) -> None:
        """A note on how the command runs: stderr, not --quiet."""
        if not self.quiet:
            self.stderr.print(Text.assemble(("note: ", "yellow"), line), soft_wrap=True)

    def warn(self, line: str) -> None:
        """A warning: stderr, one line however long."""
        self.stderr.print(Text.assemble(("warning: ", "yellow"), line), soft_wrap=True)

    def phases(self, seconds: Mapping[str, float]) -> None:
        """With --verbose, the wall time of each phase, one line each, and their sum."""
        if not self.verbose:
            return
        width = max(map(len, seconds), default=0)
        for phase, s in seconds.items():
            self.stderr.print(f"time: {phase:<{width}}  {s:7.2f} s", soft_wrap=True)
        self.stderr.print(f"time: {'total':<{width}}  {sum(seconds.values()):7.2f} s")

    def _bars(self) -> bool:
        """Progress bars: on a terminal (not in logs and pipes), unless --quiet."""
        return self.stderr.is_terminal and not self.quiet

    def _bar(self, *columns: str | ProgressColumn) -> Progress:
        return Progress(*columns, console=self.stderr)

    @contextmanager
    def run_progress(self) -> Iterator[Callable[[str, int, int], None] | None]:
        """A progress bar per controller (see :meth:`_bars`): steps done / total, the
        elapsed time and the remaining one, estimated from the speed of the simulated time
        (steps) so far; yields the api's progress callback, or None."""
        if not self._bars():
            yield None
            return
        bar = self._bar(
            TextColumn("{task.description:>8}"), BarColumn(), MofNCompleteColumn(),
            TimeElapsedColumn(), TimeRemainingColumn(),
        )  # fmt: skip
        tasks: dict[str, TaskID] = {}

        def advance(name: str, k: int, total: int) -> None:
            if name not in tasks:
                tasks[name] = bar.add_task(name, total=total)
            bar.update(tasks[name], completed=k)

        with bar:
            yield advance

    @contextmanager
    def sweep_progress(self) -> Iterator[Callable[[int, int, int], None] | None]:
        """One bar for a sweep (see :meth:`_bars`): runs done / total, failures, ETA."""
        if not self._bars():
            yield None
            return
        bar = self._bar(
            TextColumn("sweep"), BarColumn(), MofNCompleteColumn(),
            TextColumn("{task.fields[failed]}"), TimeElapsedColumn(), TimeRemainingColumn(),
        )  # fmt: skip
        task = bar.add_task("sweep", total=None, failed="")

        def advance(done: int, total: int, failed: int) -> None:
            note = f"{failed} failed" if failed else ""
            bar.update(task, completed=done, total=total, failed=note)

        with bar:
            yield advance
