"""Ceilings on the sizes a scenario or a sweep may ask for, checked before any allocation,
NLP construction or run: a request past one is answered with one line that names the key,
the value, the ceiling and what it would cost.

Each ceiling can be raised (or lowered) for a session by an environment variable, for the
user who really needs more (a positive number, or ``inf`` for none; anything else is refused
with one line that names the variable):

=================  ====================  ==========  =====================================
ceiling            variable              default     what it bounds
=================  ====================  ==========  =====================================
samples            AUVDP_MAX_SAMPLES     1000000     samples of one run, duration / dt
log memory         AUVDP_MAX_RUN_MB      2000        estimated memory of one run's log, MB
horizon            AUVDP_MAX_HORIZON     100         an NMPC's horizon N, samples
sweep runs         AUVDP_MAX_POINTS      10000       runs of one sweep (points x entries)
=================  ====================  ==========  =====================================
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

from auvdp_cli.errors import ConfigError


@dataclass(frozen=True)
class Ceiling:
    """One ceiling: its environment variable, its default and what it bounds."""

    variable: str
    default: float
    what: str

    @property
    def value(self) -> float:
        """The ceiling in force: the variable's value when it is set (a positive number;
        ``inf``: no ceiling), else the default.

        Raises
        ------
        ConfigError
            When the variable is set to anything else (a word, zero, a negative number, NaN).
        """
        text = os.environ.get(self.variable, "").strip()
        if not text:
            return self.default
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not value > 0:  # NaN too
            problem = f"{text!r} is not a positive number (the ceiling of {self.what}; inf: none)"
            raise ConfigError([(self.variable, problem)], "environment")
        return value

    def exceeded(self, key: str, value: float, cost: str = "") -> str:
        """The message for a value past the ceiling."""
        extra = f" ({cost})" if cost else ""
        return (
            f"{key}: {_number(value)} {self.what} is over the ceiling of {self.value:.10g}"
            f"{extra}; set {self.variable} to allow more"
        )


def _number(value: float) -> str:
    """A value for a message, also one too large for a float (an integer of 400 digits)."""
    try:
        return f"{value:.6g}"
    except OverflowError:
        return f"a number of {len(str(value))} digits"


SAMPLES = Ceiling("AUVDP_MAX_SAMPLES", 1_000_000, "samples")
RUN_MB = Ceiling("AUVDP_MAX_RUN_MB", 2000, "MB of estimated run log")
HORIZON = Ceiling("AUVDP_MAX_HORIZON", 100, "samples of horizon")
POINTS = Ceiling("AUVDP_MAX_POINTS", 10_000, "runs")


def log_megabytes(samples: float, thrusters: int) -> float:
    """Estimated memory of one run's log, MB: 8-byte floats per sample (states, measured
    states, thrusts commanded and delivered, forces, estimates, h, V and rates, times,
    iterations), one byte per flag and a Python string per backend name."""
    floats = 6 + 6 + 2 * thrusters + 3 * 4 + 1 + 2 + 1 + 1
    return samples * (8 * floats + 3 + 64) / 1e6
