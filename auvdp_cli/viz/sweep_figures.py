"""Figures of a sweep folder, from its summary rows: heatmaps of a metric over two swept
axes (a panel per controller), or lines over one axis.

The figures cannot hide a broken run. Each cell (or point, in the line plots) is built by
:func:`auvdp_cli.viz.sweep_cells.point_cell` from the summary rows at that point, and carries:

* its value: the mean of the metric over the point's runs whose status is ``"ok"``;
* a red ``×`` (gid ``"violation"``) when some of its runs broke a constraint
  (``u_violations``, ``du_violations`` or ``contraction_violations`` > 0);
* a grey hatch (heatmaps) or a ``!`` (lines) (gid ``"not-ok"``) when some of its runs
  did not end ``"ok"``: failed (``"error: ..."``), diverged, or not run (a point without a
  row counts as not run);
* light grey (heatmaps) or an open circle (lines) (gid ``"not-settled"``) instead of a
  value when some run ended ``"ok"`` but has a NaN metric (for ``settling_time``: it
  never settled);
* white (heatmaps, gid ``"no-run"``) or nothing but the marks (lines) when no run at the
  point ended ``"ok"``.

Over more than two axes the further ones are averaged, and a cell is marked when any of
its points is. The colour scale spans the finite cell values only; with none there is no
colour bar and the panels say so. Figures are pyplot-free Agg
:class:`~matplotlib.figure.Figure` objects.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle
from matplotlib.transforms import blended_transform_factory, offset_copy

from auvdp_cli.atomic import atomic_path
from auvdp_cli.study.grid import Axis
from auvdp_cli.viz.sweep_cells import (
    NAN_MEANINGS,
    NO_VALUE,
    Cell,
    axis_values,
    entry_names,
    point_cell,
    sweep_cells,
)

#: metric -> axis label
SWEEP_METRICS = {"settling_time": "settling time [s]", "max_abs_du": "max |Δu| [N]"}
#: metric -> what a NaN of a run that ended "ok" means (default :data:`NO_VALUE`)
#: the counts of a run that say it broke a constraint

# gids of the marks, so that they can be found in a Figure
VIOLATION_GID = "violation"
NOT_OK_GID = "not-ok"
NOT_SETTLED_GID = "not-settled"
NO_RUN_GID = "no-run"
NOTE_GID = "no-value-note"
COLORBAR_GID = "colorbar"
LEGEND_GID = "marks-legend"

VIOLATION_LABEL = "× : constraint violated (u, Δu or contraction)"
NOT_OK_LABEL = "status not ok: failed / diverged / not run"
NO_RUN_LABEL = "no run ended ok"

NOT_SETTLED_COLOUR = "0.82"
NOT_OK_HATCH = "////"
NOT_OK_COLOUR = "0.35"
VIOLATION_STYLE: dict[str, Any] = {"marker": "x", "color": "red", "markersize": 9, "mew": 2.2}
DPI = 120
NOT_OK_MARKER = r"$\mathbf{!}$"
STRIP_BASE, STRIP_ROW = 0.035, 0.05  # the line plots' bottom strip, axes fractions


def plot_sweep(rows: Sequence[dict[str, Any]], axes: Sequence[Axis], out_dir: Path) -> list[Path]:
    """Draw ``sweep_<metric>.png`` for each metric of :data:`SWEEP_METRICS`.

    Parameters
    ----------
    rows : sequence of dict
        The sweep's summary rows.
    axes : sequence of Axis
        The swept axes; over more than two, the first two are drawn and the others
        averaged (see :func:`sweep_figure` for the marks).
    out_dir : Path
        Folder the figures are written to (atomically).

    Returns
    -------
    list of Path
        The files written; none if nothing was swept or there are no rows.
    """
    if not axes or not rows:
        return []
    written = []
    for metric, label in SWEEP_METRICS.items():
        fig = sweep_figure(rows, axes, metric, label)
        path = out_dir / f"sweep_{metric}.png"
        FigureCanvasAgg(fig)
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=DPI, format="png")
        fig.clear()
        written.append(path)
    return written


def sweep_figure(
    rows: Sequence[dict[str, Any]], axes: Sequence[Axis], metric: str, label: str
) -> Figure:
    """The figure of one metric: heatmaps over two or more axes, lines over one.

    Parameters
    ----------
    rows : sequence of dict
        The sweep's summary rows.
    axes : sequence of Axis
        The swept axes (at least one).
    metric : str
        The row key drawn.
    label : str
        Its axis label.

    Returns
    -------
    Figure
        Heatmaps (two or more axes): a panel per controller entry over the first two axes,
        the mean over the others, one colour scale spanning the finite cell values (no
        colour bar, and a note in each panel without any, when there are none), each cell's
        value printed. A red ``×`` marks a cell where a constraint was violated (``u``,
        ``Δu`` or contraction), a grey hatch one where some run did not end ``"ok"``
        (failed, diverged or not run), light grey a cell where a run ended ``"ok"`` without
        a value (``settling_time``: not settled; printed ``n.s.``), white one where no run
        ended ``"ok"``; a legend under the panels says so.

        Lines (one axis): a line per controller entry through its finite values, broken
        where there is none (NaN is skipped, never drawn as a value). A red ``×`` marks a
        violating point, at its value or, without one, in a grey strip at the bottom (a row
        per controller entry), where an open circle of the line's colour also marks a not
        settled point (``settling_time``; "no value" for other metrics) and a ``!`` of the
        line's colour a point where some run did not end ``"ok"``.
    """
    if not axes:
        raise ValueError("no swept axis to draw")
    if len(axes) >= 2:
        return _heatmaps(rows, axes, metric, label)
    return _lines(rows, axes[0], metric, label)


def _nan_meaning(metric: str) -> str:
    return NAN_MEANINGS.get(metric, NO_VALUE)


def _nan_text(metric: str) -> str:
    return "n.s." if metric == "settling_time" else "n/a"


def _note(metric: str) -> str:
    return "no run settled" if metric == "settling_time" else f"no {metric} value"


def _no_value_note(ax: Axes, metric: str) -> None:
    """The panel's note that no cell has a value (e.g. "no run settled")."""
    ax.text(
        0.5,
        0.5,
        _note(metric),
        transform=ax.transAxes,
        ha="center",
        va="center",
        fontsize=9,
        bbox={"facecolor": "white", "edgecolor": "0.5", "alpha": 0.9},
        gid=NOTE_GID,
        zorder=5,
    )


def _heatmaps(
    rows: Sequence[dict[str, Any]], axes: Sequence[Axis], metric: str, label: str
) -> Figure:
    names = entry_names(rows)
    xs, ys = axis_values(axes[0]), axis_values(axes[1])
    grids = {name: sweep_cells(rows, metric, name, axes) for name in names}
    values = {n: np.array([[c.value for c in row] for row in g]) for n, g in grids.items()}
    finite = [float(v) for g in values.values() for v in g.ravel() if np.isfinite(v)]
    low, high = (min(finite), max(finite)) if finite else (0.0, 1.0)
    cmap = mpl.colormaps["viridis"].with_extremes(bad=(0.0, 0.0, 0.0, 0.0))
    fig = Figure(figsize=(4.2 * len(names), 3.8), layout="constrained")
    panels = fig.subplots(1, len(names), squeeze=False)[0]
    image = None
    for ax, name in zip(panels, names, strict=True):
        ax.set_facecolor("white")
        image = ax.imshow(
            np.ma.masked_invalid(values[name]),
            origin="lower",
            aspect="auto",
            cmap=cmap,
            vmin=low,
            vmax=high,
        )  # one scale: panels compare
        _mark_cells(ax, grids[name], low, high, _nan_text(metric))
        if not np.isfinite(values[name]).any():
            _no_value_note(ax, metric)
        ax.set_xticks(range(len(xs)), [str(x) for x in xs])
        ax.set_yticks(range(len(ys)), [str(y) for y in ys])
        ax.set_xlabel(axes[0].label)
        ax.set_ylabel(axes[1].label)
        ax.set_title(name)
    if finite and image is not None:
        bar = fig.colorbar(image, ax=list(panels), label=label)
        bar.ax.set_gid(COLORBAR_GID)
    handles = [
        Line2D([], [], linestyle="none", label=VIOLATION_LABEL, **VIOLATION_STYLE),
        Patch(facecolor="white", edgecolor=NOT_OK_COLOUR, hatch=NOT_OK_HATCH, label=NOT_OK_LABEL),
        Patch(facecolor=NOT_SETTLED_COLOUR, edgecolor="0.6", label=_nan_meaning(metric)),
        Patch(facecolor="white", edgecolor="0.6", label=NO_RUN_LABEL),
    ]
    legend = fig.legend(
        handles=handles,
        loc="outside lower center",
        ncols=2 if len(names) == 1 else 4,
        fontsize=7,
        frameon=False,
        handlelength=1.6,
        columnspacing=1.2,
    )
    legend.set_gid(LEGEND_GID)
    further = [a.label for a in axes[2:]]
    fig.suptitle(label + (f" (mean over {', '.join(further)})" if further else ""))
    return fig


def _mark_cells(ax: Axes, grid: list[list[Cell]], low: float, high: float, nan_text: str) -> None:
    """Draw on ``ax`` the not settled / no run backgrounds, the not ok hatches, the
    violation crosses and the printed values of ``grid``."""
    crosses: list[tuple[float, float]] = []
    for i, row in enumerate(grid):
        for j, cell in enumerate(row):
            corner = (j - 0.5, i - 0.5)
            if cell.state == "not-settled":
                ax.add_patch(
                    Rectangle(corner, 1, 1, facecolor=NOT_SETTLED_COLOUR, lw=0, gid=NOT_SETTLED_GID)
                )
            elif cell.state == "no-run":
                ax.add_patch(Rectangle(corner, 1, 1, facecolor="white", lw=0, gid=NO_RUN_GID))
            if cell.not_ok:
                ax.add_patch(
                    Rectangle(
                        corner,
                        1,
                        1,
                        fill=False,
                        hatch=NOT_OK_HATCH,
                        edgecolor=NOT_OK_COLOUR,
                        lw=0,
                        gid=NOT_OK_GID,
                    )
                )
            if cell.violation:
                crosses.append((j + 0.3, i + 0.27))
            if cell.state == "value":
                text = f"{cell.value:.3g}"
                light = cell.not_ok or cell.value > low + 0.6 * (high - low)  # on a white box
                colour = "k" if light else "w"
            else:
                text = nan_text if cell.state == "not-settled" else "no run"
                colour = "k"
            ax.text(
                j,
                i,
                text,
                ha="center",
                va="center",
                color=colour,
                fontsize=8,
                zorder=4,
                bbox={"facecolor": "white", "lw": 0, "pad": 1.5} if cell.not_ok else None,
            )
    if crosses:
        cx, cy = zip(*crosses, strict=True)
        ax.plot(cx, cy, linestyle="none", gid=VIOLATION_GID, zorder=4, **VIOLATION_STYLE)
    ax.set_xlim(-0.5, len(grid[0]) - 0.5)
    ax.set_ylim(-0.5, len(grid) - 0.5)


def _lines(rows: Sequence[dict[str, Any]], axis: Axis, metric: str, label: str) -> Figure:
    xs = axis_values(axis)
    fig = Figure(figsize=(6, 4), layout="constrained")
    ax = fig.subplots()
    numeric = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in xs)
    positions = [float(x) for x in xs] if numeric else [float(i) for i in range(len(xs))]
    strip = blended_transform_factory(ax.transData, ax.transAxes)
    beside = offset_copy(strip, fig=fig, x=7, units="points")  # a cross beside a ! or o
    names = entry_names(rows)
    any_value = in_strip = False
    for k, name in enumerate(names):
        cells = [point_cell(rows, metric, {"name": name, axis.keys[0]: x}) for x in xs]
        values = [c.value for c in cells]
        any_value = any_value or any(math.isfinite(v) for v in values)
        (line,) = ax.plot(positions, values, marker="o", label=name)  # NaN: a gap
        colour = line.get_color()
        height = STRIP_BASE + STRIP_ROW * k  # this controller's row of the bottom strip
        marks = {
            NOT_SETTLED_GID: [
                p for p, c in zip(positions, cells, strict=True) if c.state == "not-settled"
            ],
            NOT_OK_GID: [p for p, c in zip(positions, cells, strict=True) if c.not_ok],
        }
        styles: dict[str, dict[str, Any]] = {
            NOT_SETTLED_GID: {"marker": "o", "color": colour, "mfc": "none", "mew": 1.5},
            NOT_OK_GID: {"marker": NOT_OK_MARKER, "color": colour, "markersize": 12},
        }
        for gid, where in marks.items():
            if where:
                in_strip = True
                ax.plot(
                    where,
                    [height] * len(where),
                    transform=strip,
                    linestyle="none",
                    gid=gid,
                    clip_on=False,
                    zorder=3,
                    **styles[gid],
                )
        violating = [(p, c) for p, c in zip(positions, cells, strict=True) if c.violation]
        with_value = [(p, c.value) for p, c in violating if c.state == "value"]
        without = [p for p, c in violating if c.state != "value"]
        if with_value:
            px, py = zip(*with_value, strict=True)
            ax.plot(px, py, linestyle="none", gid=VIOLATION_GID, zorder=4, **VIOLATION_STYLE)
        if without:
            in_strip = True
            ax.plot(
                without,
                [height] * len(without),
                transform=beside,
                linestyle="none",
                gid=VIOLATION_GID,
                zorder=4,
                clip_on=False,
                **VIOLATION_STYLE,
            )
    share = 2 * STRIP_BASE + STRIP_ROW * (len(names) - 1)
    if in_strip:  # a grey band under the values, where the points without one are marked
        ax.add_patch(
            Rectangle((0, 0), 1, share, transform=ax.transAxes, facecolor="0.94", lw=0, zorder=0)
        )
    if any_value and in_strip:
        low, high = ax.get_ylim()
        ax.set_ylim(low - share * (high - low) / (1 - share), high)
    if not any_value:
        _no_value_note(ax, metric)
        ax.set_yticks([])
    if not numeric:
        ax.set_xticks(positions, [str(x) for x in xs])
    ax.set_xlabel(axis.label)
    ax.set_ylabel(label)
    ax.grid(alpha=0.3)
    handles, _ = ax.get_legend_handles_labels()
    handles += [
        Line2D([], [], linestyle="none", label=VIOLATION_LABEL, **VIOLATION_STYLE),
        Line2D([], [], linestyle="none", marker=NOT_OK_MARKER, color="0.3", label=NOT_OK_LABEL),
        Line2D(
            [], [], linestyle="none", marker="o", mfc="none", mec="0.3", label=_nan_meaning(metric)
        ),
    ]
    ax.legend(handles=handles, fontsize=7).set_gid(LEGEND_GID)
    return fig
