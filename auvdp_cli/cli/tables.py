"""The tables the commands print (rich): a run folder's summary, a sweep's rows, the
paper's conditions and the a-posteriori check."""

from __future__ import annotations

import json
import math
import shlex
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rich import box
from rich.console import Group
from rich.table import Table
from rich.text import Text

if TYPE_CHECKING:  # the tables are drawn after the work: no need to import it sooner
    from auvdp_cli.analysis.check import RunCheck
    from auvdp_cli.experiment.trajectory import Trajectory


#: how the other keys move when dt or u_max does, in check's lines
MOVED = "with the tuned keys moved too, within their bounds"


def quantities_table(report: dict[str, Any]) -> Table:
    table = Table(title="derived quantities", box=box.SIMPLE_HEAD, pad_edge=False)
    table.add_column("quantity")
    table.add_column("value", justify="right")
    for key, value in report["quantities"].items():
        table.add_row(key, f"{value:.6g}")
    for key, value in report.get("bound", {}).items():
        table.add_row(f"{key} [s]", f"{value:.4g}")
    return table


def conditions_table(report: dict[str, Any]) -> Group:
    """The conditions as lhs <= rhs, what each guarantees, and the notes on what they
    assumed, once below the table (the joint fix: :func:`fix_lines`)."""
    table = Table(title="conditions (lhs <= rhs)", box=box.SIMPLE_HEAD, pad_edge=False)
    for header, justify in [
        ("eq", "left"),
        ("lhs", "right"),
        ("rhs", "right"),
        ("holds", "left"),
        ("meaning", "left"),
    ]:
        table.add_column(header, justify=justify)  # type: ignore[arg-type]
    for c in report["conditions"]:
        holds = "yes" if c["holds"] else "NO"
        table.add_row(c["eq"], f"{c['lhs']:.5g}", f"{c['rhs']:.5g}", holds, c["meaning"])
    return Group(table, *(Text(f"note: {n}") for n in report.get("notes", [])))


def fix_lines(fix: dict[str, Any], quantities: dict[str, float]) -> list[str]:
    """The joint fix (:class:`auvdp_cli.analysis.fix.Fix` as data), for people: the keys it
    changes and the ``--set`` line to paste; or why there is none and what dt or u_max
    would make one exist (``quantities``: the report's, for the current values)."""
    if fix["holds"]:
        return ["every condition holds: nothing to fix"]
    if fix["change"] is not None:
        title = "joint fix (the smallest relative change of the tuned keys)"
        return [*_change_lines(title, fix["change"]), f"({fix['note']})"]
    lines = [f"no joint fix: {fix['why']}"]
    for key, unit, current in (("dt", "s", "delta"), ("u_max", "N", "u_max")):
        limit = fix[f"{key}_limit"]
        if limit is None:
            lines.append(f"  {key}: no value alone makes a joint fix exist ({MOVED})")
            continue
        word = "<=" if limit < quantities[current] else ">="
        lines.append(f"  {key}: a joint fix exists for {key} {word} {limit:.4g} {unit} ({MOVED})")
        if fix[key] is not None:
            lines += _change_lines(f"  at {key} = {fix[key]['after'][key]:g}", fix[key])
    return [*lines, f"({fix['note']})"]


def _change_lines(title: str, change: dict[str, Any]) -> list[str]:
    """A change: each key old -> new, whether it was verified, the entry to add, the line."""
    moves = []
    for key, new in change["after"].items():
        old = change["before"][key]
        same = f"{old:.4g}" == f"{new:.4g}"
        moves.append(
            f"{key} = {new:.4g} (given: it followed)" if same else f"{key} {old:.4g} -> {new:.4g}"
        )
    checked = (
        "verified: every condition holds with it"
        if change["verified"]
        else "NOT verified: the report recomputed with it still fails"
    )
    lines = [f"{title}: {', '.join(moves)}; {checked}"]
    if change.get("entry"):
        keys = ", ".join(f"{k}: {v:g}" for k, v in change["entry"].items())
        lines.append(f"    add an inmpc entry to controllers: {{kind: inmpc, {keys}}}")
    if change["sets"]:
        line = " ".join(f"--set {shlex.quote(item)}" for item in change["sets"])
        lines.append(f"    {line}")
    return lines


#: the columns of the a-posteriori check: header, field, legend (the units are in the
#: legend, so that the table fits in 80 columns)
CHECK_COLUMNS = (
    ("run", "name", ""),
    ("max|Δu|", "max_abs_du", "largest thrust increment, N"),
    ("du_max", "du_max", "its limit, N"),
    ("(18)", "du_holds", "max|Δu| <= du_max"),
    ("resid", "max_contraction_residual", "largest contraction residual over the solved steps, W"),
    ("(4d)", "contraction_holds", "the contraction (4d)/(19f) held at every solved step"),
    ("V↓", "V_monotone", "V of (6) never rose"),
    ("V rise", "V_max_rise", "its largest rise between samples, J"),
    ("max|f|", "max_f_inf", "largest ||f(x, tau)||_inf, the measured side of (19d)"),
    ("|τ-h|", "max_tau_deviation", "largest ||tau - h(x)||_inf, N, the measured side of (19e)"),
    ("rows", "rows_hold", "the kind's own constraint rows held (-: none logged)"),
    ("fb", "fallback_fraction", "share of the steps that fell back to the PD law"),
)


def runs_check_table(rows: Sequence[RunCheck]) -> Group:
    """What the runs measured against the conditions (:data:`CHECK_COLUMNS`), one row a
    run, and a legend with the units below; one du_max common to every run is said in the
    legend instead of a column. Within 80 columns for entry names of up to 9 characters."""
    limits = {r.du_max for r in rows}
    columns = [c for c in CHECK_COLUMNS if not (c[1] == "du_max" and len(limits) == 1)]
    table = _narrow("measured against the conditions")
    for header, key, _ in columns:
        table.add_column(header, justify="left" if key == "name" else "right")
    for r in rows:
        table.add_row(*(_check_cell(getattr(r, key)) for _, key, _ in columns))
    legend = [f"{header}: {meaning}" for header, _, meaning in columns[1:]]
    if len(limits) == 1:
        legend = [
            f"{item} = {cell(limits.pop())} N" if item.startswith("(18)") else item
            for item in legend
        ]
    return Group(table, Text("; ".join(legend)))


def _check_cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "NO"
    if isinstance(value, float):
        return cell(value)
    return str(value)


#: the metrics of a sweep's table, by their headers
SWEEP_COLUMNS = {
    "settling_time": "settle s",
    "max_abs_u": "max|u|",
    "max_abs_du": "max|Δu|",
    "u_violations": "u>max",
    "du_violations": "Δu>max",
    "contraction_violations": "(4d)✗",
    "fallbacks": "fb",
    "solve_time_median": "solve ms",
}


def sweep_table(rows: Sequence[dict[str, Any]], limit: int = 40) -> Table:
    """The sweep's rows (at most ``limit``): the swept values, the status, the main metrics
    and the violation counts (increments over du_max, thrusts over u_max, contraction)."""
    keys = list(rows[0]) if rows else ["kind", "status"]
    swept = keys[keys.index("kind") + 1 : keys.index("status")]  # the summary's schema
    shown = SWEEP_COLUMNS
    title = f"{len(rows)} runs" + (f" (first {limit})" if len(rows) > limit else "")
    table = _narrow(title)
    for header in ["run", "name", *(k.split(".")[-1] for k in swept), "status"]:
        table.add_column(header)
    for header in shown.values():
        table.add_column(header, justify="right")
    for r in rows[:limit]:
        cells = [_short(r[k]) for k in ("run_id", "name", *swept, "status")]
        cells += [cell(r[k] * (1e3 if k == "solve_time_median" else 1)) for k in shown]
        table.add_row(*cells)
    return table


def _short(value: Any) -> str:
    """A table cell: lists (such as a swept x0) with 3 significant digits."""
    if isinstance(value, str) and value.startswith("["):
        try:
            return "[" + ", ".join(f"{v:.3g}" for v in json.loads(value)) + "]"
        except (ValueError, TypeError):
            return value
    return str(value)


#: the metrics of a run folder's table: header, metric, legend (the units are in the
#: legend, so that the table fits in 80 columns); summary.csv holds every metric
SUMMARY_COLUMNS = (
    ("settle", "settling_time", "settling time, s"),
    ("steady", "steady_state_error", "steady-state position error, m"),
    ("IAE", "iae", "integral of the position error, m·s"),
    ("max|u|", "max_abs_u", "largest thrust, N"),
    ("max|Δu|", "max_abs_du", "largest thrust increment, N"),
    ("Δu>max", "du_violations", "increments above du_max"),
    ("fb", "fallbacks", "steps that fell back to the PD law"),
    ("solve", "solve_time_median", "median solve time of a step, ms"),
)


def summary_table(runs: Sequence[Trajectory], title: str = "", folder: Path | None = None) -> Group:
    """The runs' main metrics (:data:`SUMMARY_COLUMNS`), a legend with the units below,
    and the full status of any run that did not end ok, one line each, naming the log file
    in ``folder`` of a run its controller failed. Within 80 columns for entry names of up
    to 9 characters (the kind of each entry is in summary.csv)."""
    table = _narrow("")
    for header in ["run", "status"]:
        table.add_column(header)
    for header, _, _ in SUMMARY_COLUMNS:
        table.add_column(header, justify="right")
    for r in runs:
        cells = [r.name, r.status.split(":")[0]]
        for _, key, _ in SUMMARY_COLUMNS:
            value = r.metrics.get(key, float("nan"))
            cells.append(cell(1e3 * value if key == "solve_time_median" else value))
        table.add_row(*cells)
    legend = "; ".join(f"{header}: {meaning}" for header, _, meaning in SUMMARY_COLUMNS)
    ended = [Text(f"{r.name}: {r.status}{_log_of(r, folder)}") for r in runs if r.status != "ok"]
    return Group(Text(title, overflow="fold"), table, Text(legend), *ended)


def _log_of(run: Trajectory, folder: Path | None) -> str:
    """Where the traceback of a run its controller failed is: "" for the others."""
    if folder is None or not run.log:
        return ""
    return f"; log: {folder / f'{run.name}.log'}"


def _narrow(title: str) -> Table:
    """A table of metrics: two spaces between columns, a rule under the headers."""
    return Table(
        title=title, box=box.SIMPLE_HEAD, collapse_padding=True, show_edge=False, pad_edge=False
    )


def cell(value: float) -> str:
    """A cell: 3 significant digits in at most 6 characters where they fit, else 2, else 1
    and an exponent (0.00406 is 0.0041, 0.000406 is 4e-04); whole numbers from 1000."""
    if isinstance(value, int):
        return str(value)
    if math.isnan(value):
        return "-"
    if abs(value) >= 999.5:  # 3 digits would round to 1e+03
        return f"{value:.0f}"
    for spec in (".3g", ".2g", ".0e"):
        text = f"{value:{spec}}"
        if len(text) <= 6:
            break
    return text
