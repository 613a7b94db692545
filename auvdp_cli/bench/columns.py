"""What each column of ``auvdp bench``'s tables means, one text per quantity: the legend
lines of the default tables (:func:`auvdp_cli.cli.tables.bench_tables`) and of ``-v``'s
(:func:`auvdp_cli.bench.solvers.format_bench`) are made from it, and
docs/how-to/benchmarks.md explains the same headers.

Plain strings and one formatter: the tables import it without CasADi.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

#: the backend column of a control law's row (what its steps report as their backend)
LAW = "closed-form"
#: the reference backend: speed-ups and cost changes are against its run
REFERENCE = "ipopt"

#: a quantity's meaning, by the name the legends use for it
MEANING = {
    "controller": "the first entry of each kind in the scenario",
    "backend": "the NLP solver it ran on (closed-form: a control law, no NLP)",
    "N": "the entry's horizon",
    "median": "median step time, ms (the first step apart)",
    "p95": "95th percentile of the step times, ms",
    "p99": "99th percentile of the step times, ms",
    "max": "largest step time, ms (the first step apart)",
    "first": "the first step's time, ms (no warm start yet)",
    "speed-up": f"{REFERENCE}'s median step time over this row's",
    "cost": f"closed-loop cost J (4a) against {REFERENCE}'s at the same N, J/J_{REFERENCE} - 1",
    "cost J": "closed-loop cost (4a) over the run, without a terminal term",
    "fb": "steps that fell back to the PD law",
    "held": "share of steps whose applied input met the exact first-stage constraints at "
    "the measured state",
    "iter": "mean solver iterations per step",
    "realtime": "simulated time over the wall time of the whole closed loop",
    "max|Δu|": "largest thrust increment, N",
    "settle": "settling time, s (- : does not settle)",
    "build": "time to build the controller (compile its code unless cached), s",
    "N=n": "median step time at the horizon n, ms (a closed loop of its own at each)",
    "p": "exponent of median ~ N^p, a least-squares fit in log-log (- : one horizon)",
    "ref": f"the reference row, {REFERENCE}, that the others are compared with",
    "-": "does not apply: a control law runs no NLP, has no horizon and no cost J",
}


def legend(headers: Iterable[str]) -> str:
    """``header: meaning`` of each header, joined by ``; ``, as ``auvdp run``'s legend."""
    return "; ".join(f"{h}: {MEANING[h]}" for h in headers)


def scenario_line(scenario: dict[str, Any]) -> str:
    """The bench's scenario in one line: its file, duration and ``--set`` overrides."""
    sets = "".join(f" --set {item}" for item in scenario.get("overrides", []))
    return f"{scenario['config']} ({scenario['duration_s']:g} s){sets}"
