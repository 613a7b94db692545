"""The cells of a sweep's figures: what each heatmap cell (or line plot point) shows, from
the summary rows at its point (see :mod:`auvdp_cli.viz.sweep_figures` for how it is drawn)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from auvdp_cli.study.grid import Axis

#: metric -> the meaning of its NaN for a run that ended ok
NAN_MEANINGS = {"settling_time": "not settled"}
NO_VALUE = "no value"
#: the summary columns that count constraint violations
VIOLATION_COUNTS = ("u_violations", "du_violations", "contraction_violations")

State = Literal["value", "not-settled", "no-run"]


@dataclass(frozen=True)
class Cell:
    """What a heatmap cell (or a line plot point) shows.

    Attributes
    ----------
    value : float
        Mean of the metric over the runs that ended ``"ok"``; NaN unless ``state`` is
        ``"value"``.
    state : {"value", "not-settled", "no-run"}
        ``"not-settled"`` when some run that ended ``"ok"`` has a NaN metric (the cell is
        then not a mean of the others, which would mislead); ``"no-run"`` when no run at
        the point ended ``"ok"`` (or there is no row).
    violation : bool
        Some run at the point has a constraint violation count > 0.
    not_ok : bool
        Some run at the point did not end ``"ok"``, or the point has no row.
    """

    value: float
    state: State
    violation: bool
    not_ok: bool


def sweep_cells(
    rows: Sequence[dict[str, Any]], metric: str, name: str, axes: Sequence[Axis]
) -> list[list[Cell]]:
    """The cells of one controller entry over the first two axes.

    Parameters
    ----------
    rows : sequence of dict
        The sweep's summary rows.
    metric : str
        The row key of the value.
    name : str
        The controller entry (the rows' ``name``).
    axes : sequence of Axis
        The swept axes, at least two; rows are matched on the first key of each of the
        first two, and whatever the others hold is pooled into the cell.

    Returns
    -------
    list of list of Cell
        ``cells[i][j]`` at the i-th value of the second axis and the j-th of the first
        (see :func:`point_cell`).
    """
    (kx, *_), (ky, *_) = axes[0].keys, axes[1].keys
    return [
        [point_cell(rows, metric, {"name": name, kx: x, ky: y}) for x in axis_values(axes[0])]
        for y in axis_values(axes[1])
    ]


def point_cell(rows: Sequence[dict[str, Any]], metric: str, where: dict[str, Any]) -> Cell:
    """The :class:`Cell` of the rows matching ``where`` (key -> value).

    The value is the mean over the matching rows whose status is ``"ok"``. A point is
    ``"not-settled"`` as soon as one of those rows has a NaN metric, even if others have a
    value: a mean over the settled ones only would mislead. It is ``"no-run"`` when no
    matching row ended ``"ok"``. ``violation`` and ``not_ok`` are set when any matching row
    has them; no matching row at all counts as not run (``not_ok``).
    """
    matching = [r for r in rows if all(_same(r.get(k), v) for k, v in where.items())]
    ok = [_number(r.get(metric)) for r in matching if _is_ok(r)]
    violation = any(_violated(r) for r in matching)
    not_ok = not matching or any(not _is_ok(r) for r in matching)
    if not ok:
        return Cell(math.nan, "no-run", violation, not_ok)
    if not all(math.isfinite(v) for v in ok):
        return Cell(math.nan, "not-settled", violation, not_ok)
    return Cell(float(np.mean(ok)), "value", violation, not_ok)


def _is_ok(row: dict[str, Any]) -> bool:
    return str(row.get("status", "not run")).strip() == "ok"


def _violated(row: dict[str, Any]) -> bool:
    return any(_number(row.get(k)) > 0 for k in VIOLATION_COUNTS)  # NaN > 0 is False


def _number(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def entry_names(rows: Sequence[dict[str, Any]]) -> list[str]:
    return list(dict.fromkeys(str(r["name"]) for r in rows))


def axis_values(axis: Axis) -> list[Any]:
    return [v[0] for v in axis.values]


def _same(a: Any, b: Any) -> bool:
    try:
        return bool(np.isclose(float(a), float(b)))
    except (TypeError, ValueError):
        return str(a) == str(b)
