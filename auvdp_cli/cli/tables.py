"""The tables the commands print (rich): a run folder's summary, a sweep's rows, the
paper's conditions and the a-posteriori check."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any

from rich import box
from rich.table import Table

from auvdp_cli.analysis.check import RunCheck
from auvdp_cli.experiment.trajectory import Trajectory


def quantities_table(report: dict[str, Any]) -> Table:
    table = Table(title="derived quantities", box=box.SIMPLE_HEAD, pad_edge=False)
    table.add_column("quantity")
    table.add_column("value", justify="right")
    for key, value in report["quantities"].items():
        table.add_row(key, f"{value:.6g}")
    for key, value in report.get("bound", {}).items():
        table.add_row(f"{key} [s]", f"{value:.4g}")
    return table


def conditions_table(report: dict[str, Any]) -> Table:
    table = Table(title="conditions (lhs <= rhs)", box=box.SIMPLE_HEAD, pad_edge=False)
    for header, justify in [
        ("eq", "left"),
        ("lhs", "right"),
        ("rhs", "right"),
        ("holds", "left"),
        ("meaning / suggestion", "left"),
    ]:
        table.add_column(header, justify=justify)  # type: ignore[arg-type]
    for c in report["conditions"]:
        note = c["meaning"] + (f"\n→ {c['suggestion']}" if c.get("suggestion") else "")
        table.add_row(
            c["eq"], f"{c['lhs']:.5g}", f"{c['rhs']:.5g}", "yes" if c["holds"] else "NO", note
        )
    return table


def runs_check_table(rows: Sequence[RunCheck]) -> Table:
    table = Table(title="measured against the conditions", box=box.SIMPLE_HEAD, pad_edge=False)
    columns = [
        ("run", "name"),
        ("max|Δu| N", "max_abs_du"),
        ("du_max", "du_max"),
        ("(18)", "du_holds"),
        ("max residual W", "max_contraction_residual"),
        ("(4d)/(19f)", "contraction_holds"),
        ("V monotone", "V_monotone"),
        ("fallbacks", "fallback_fraction"),
    ]
    for header, _ in columns:
        table.add_column(header)
    for r in rows:
        table.add_row(
            *(
                ("yes" if v else "NO")
                if isinstance(v, bool)
                else _fmt(v)
                if isinstance(v, float)
                else str(v)
                for v in (getattr(r, k) for _, k in columns)
            )
        )
    return table


def sweep_table(rows: Sequence[dict[str, Any]], limit: int = 40) -> Table:
    """The sweep's rows (at most ``limit``): the swept values, the status, the main metrics
    and the violation counts (increments over du_max, thrusts over u_max, contraction)."""
    keys = list(rows[0]) if rows else ["kind", "status"]
    swept = keys[keys.index("kind") + 1 : keys.index("status")]  # the summary's schema
    shown = {
        "settling_time": "settle s",
        "max_abs_u": "max|u|",
        "max_abs_du": "max|Δu|",
        "u_violations": "u>max",
        "du_violations": "Δu>max",
        "contraction_violations": "(4d)✗",
        "fallbacks": "fb",
        "solve_time_median": "solve ms",
    }
    title = f"{len(rows)} runs" + (f" (first {limit})" if len(rows) > limit else "")
    table = Table(title=title, box=box.SIMPLE_HEAD, pad_edge=False)
    for header in ["run", "name", *(k.split(".")[-1] for k in swept), "status"]:
        table.add_column(header)
    for header in shown.values():
        table.add_column(header, justify="right")
    for r in rows[:limit]:
        cells = [_short(r[k]) for k in ("run_id", "name", *swept, "status")]
        cells += [_fmt(r[k] * (1e3 if k == "solve_time_median" else 1)) for k in shown]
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


def summary_table(runs: Sequence[Trajectory], title: str = "") -> Table:
    """The runs' main metrics as a rich table."""
    table = Table(title=title, box=box.SIMPLE_HEAD, pad_edge=False)
    columns = [
        ("run", None),
        ("kind", None),
        ("status", None),
        ("settle s", "settling_time"),
        ("steady m", "steady_state_error"),
        ("IAE m·s", "iae"),
        ("max|u| N", "max_abs_u"),
        ("max|Δu| N", "max_abs_du"),
        ("fallback", "fallbacks"),
        ("Δu>max", "du_violations"),
        ("solve ms", "solve_time_median"),
    ]
    for header, key in columns:
        table.add_column(header, justify="left" if key is None else "right")
    for r in runs:
        cells = [r.name, r.controller, r.status]
        for _, key in columns[3:]:
            value = r.metrics.get(key, float("nan"))  # type: ignore[arg-type]
            cells.append(_fmt(1e3 * value if key == "solve_time_median" else value))
        table.add_row(*cells)
    return table


def _fmt(value: float) -> str:
    if isinstance(value, int):
        return str(value)
    return "-" if math.isnan(value) else f"{value:.3g}" if abs(value) < 1e4 else f"{value:.0f}"
