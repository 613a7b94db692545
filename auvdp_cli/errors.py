"""The project's few error types, and its warning type. The CLI prints an error as one line
per problem and exits non-zero (anything else escaping is a bug), and a warning as one line."""

from __future__ import annotations

from collections.abc import Sequence
from difflib import get_close_matches


class AuvdpError(Exception):
    """Base of every error the tool reports to the user (exit code 2)."""

    exit_code = 2


class ConfigError(AuvdpError):
    """A scenario file or an override is wrong.

    Parameters
    ----------
    problems : sequence of (path, message)
        One entry per problem: the dotted key path ("" for the whole document) and what is
        wrong with it, naming the value and what was expected.
    source : str
        The file (or "--set") the problems are in.
    """

    def __init__(self, problems: Sequence[tuple[str, str]], source: str = "") -> None:
        self.problems = list(problems)
        self.source = source
        super().__init__(str(self))

    def __str__(self) -> str:
        prefix = f"{self.source}: " if self.source else ""
        return "\n".join(
            f"{prefix}{path}: {msg}" if path else f"{prefix}{msg}" for path, msg in self.problems
        )


class SolverError(AuvdpError):
    """A controller's optimization problem could not be built."""


class StoreError(AuvdpError):
    """A run file is missing, unreadable or not of the auvdp run format."""


class AuvdpWarning(UserWarning):
    """Something the user should know that does not stop the work (a backend that falls
    back, a cache that cannot be used): the CLI prints it as one ``warning:`` line."""


def did_you_mean(word: str, choices: Sequence[str]) -> str:
    """A ' (did you mean ...?)' hint naming the closest choices, or ''."""
    close = get_close_matches(word, list(choices), n=2, cutoff=0.6)
    if not close:
        return ""
    return " (did you mean " + " or ".join(repr(c) for c in close) + "?)"
