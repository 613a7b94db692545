"""What a report of the conditions comes to: one warning line per violated condition, the
per-run flags (1 or 0) of the summary tables, and what each run of (19) did with the
increment bound that (21) may or may not guarantee."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence

from auvdp_cli.analysis.conditions import Report, check_scenario
from auvdp_cli.control.incremental import INMPCSpec
from auvdp_cli.experiment.trajectory import Trajectory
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


def consequences(failing: Sequence[str]) -> str:
    """What the failing conditions cost, once each: ``"the increment bound of Theorem 2 is
    not guaranteed; the feasibility of (19) and Theorem 4 are not guaranteed"``."""
    if "(21)" in failing:  # "(21) bound" then adds nothing
        failing = [eq for eq in failing if eq != "(21) bound"]
    return "; ".join(dict.fromkeys(CONSEQUENCE[eq] for eq in failing))


def increment_verdicts(scenario: Scenario, runs: Sequence[Trajectory]) -> list[tuple[bool, str]]:
    """What each finished run of an inmpc entry (problem (19)) did with du_max, against
    what (21) guarantees for its scenario: ``(is_warning, line)`` per run that needs a
    word, i.e. one that exceeded du_max (a warning), or kept it though (21) does not hold
    (a note). A run that kept du_max with (21) holding needs none.

    ``runs``: the runs of ``scenario``, by entry name."""
    entries = {c.name for c in scenario.controllers if isinstance(c, INMPCSpec)}
    verdicts = []
    for run in runs:
        if run.name not in entries or run.status != "ok":
            continue
        holds = condition_flags(scenario, run.name)["holds_21"] == 1
        over, largest = int(run.metrics["du_violations"]), run.metrics["max_abs_du"]
        bound = f"du_max = {run.du_max:g} N"
        if over:
            why = (
                "(21) holds, but Theorem 2 assumes the nominal model and a solved (19) at "
                "every step"
                if holds
                else "(21) does not hold for this scenario, so (19) does not guarantee it"
            )
            line = (
                f"{run.name} exceeded {bound} at {over} of {len(run.du)} increments (largest "
                f"{largest:.3g} N): {why}"
            )
            verdicts.append((True, line))
        elif not holds:
            line = (
                f"{run.name} kept every increment within {bound} (largest {largest:.3g} N), "
                "though (21) does not hold for this scenario: nothing guaranteed it"
            )
            verdicts.append((False, line))
    return verdicts


def _number(x: float) -> str:
    if math.isfinite(x) and abs(x) >= 100:
        return f"{x:.1f}".removesuffix(".0")
    return f"{x:.4g}"
