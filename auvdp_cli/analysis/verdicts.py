"""What a report of the conditions comes to: one warning line per violated condition, and
the per-run flags (1 or 0) of the summary tables."""

from __future__ import annotations

import json
import math

from auvdp_cli.analysis.conditions import Report, check_scenario
from auvdp_cli.control.incremental import INMPCSpec
from auvdp_cli.scenario.schema import Scenario

#: the summary columns of :func:`condition_flags`, one per condition of the paper
FLAG_COLUMNS = {
    "(11)": "holds_11",
    "(12)": "holds_12",
    "(17)": "holds_17",
    "(21)": "holds_21",
    "(31)": "holds_31",
    "(32)": "holds_32",
}


def condition_flags(scenario: Scenario, controller: str | None = None) -> dict[str, int]:
    """Which of the conditions (11), (12), (17), (21), (31), (32) hold for a run's
    scenario, 1 or 0 per summary column of :data:`FLAG_COLUMNS` (``controller``: the inmpc
    entry whose tau_max, dtau_max and H count, as in :func:`check_scenario`). Computed
    once per distinct scenario in this process; a ``controller`` that is no inmpc entry
    counts as none."""
    if not any(c.name == controller and isinstance(c, INMPCSpec) for c in scenario.controllers):
        controller = None
    key = json.dumps([scenario.to_dict(), controller], sort_keys=True)
    if key not in _FLAGS:
        report = check_scenario(scenario, controller=controller)
        _FLAGS[key] = {col: int(report.condition(eq).holds) for eq, col in FLAG_COLUMNS.items()}
    return dict(_FLAGS[key])


_FLAGS: dict[str, dict[str, int]] = {}


def warnings(report: Report) -> list[str]:
    """One line per violated condition, e.g. ``"(21) does not hold: 3778.1 > 100 (...)"``."""
    return [
        f"{c.eq} does not hold: {_number(c.lhs)} > {_number(c.rhs)} ({CONSEQUENCE[c.eq]})"
        for c in report.violated
    ]


CONSEQUENCE = {
    "(11)": "the pseudo-inverse allocation may exceed u_max",
    "(12)": "the recursive feasibility of (4) is not guaranteed",
    "(17)": "x(0) is outside the region of attraction of Theorem 1",
    "(21)": "the increment bound of Theorem 2 is not guaranteed",
    "(21) bound": "the increment bound of Theorem 2 is not guaranteed by the bound (29)",
    "(31)": "the feasibility of (19) and Theorem 4 are not guaranteed",
    "(32)": "the feasibility of (19) and Theorem 4 are not guaranteed",
}


def _number(x: float) -> str:
    if math.isfinite(x) and abs(x) >= 100:
        return f"{x:.1f}".removesuffix(".0")
    return f"{x:.4g}"
