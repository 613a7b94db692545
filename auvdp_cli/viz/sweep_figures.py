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
:class:`~matplotlib.figure.Figure` objects, in a look of :data:`auvdp_cli.viz.options.STYLES`
(``default``, ``paper``, ``paper-wide``), written in any of the formats png, pdf and svg.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle

from auvdp_cli.errors import ConfigError
from auvdp_cli.study.grid import Axis
from auvdp_cli.viz.labels import axis_label, tick_texts
from auvdp_cli.viz.options import FigureOptions, FigureStyle, get_style, tick_format_problem
from auvdp_cli.viz.output import new_figure, save_figure, styled
from auvdp_cli.viz.sweep_cells import Cell, axis_values, entry_names, point_cell, sweep_cells
from auvdp_cli.viz.sweep_lines import Words, lines_figure, slant_crowded_ticks
from auvdp_cli.viz.sweep_marks import (
    COLORBAR_GID,
    LEGEND_GID,
    NO_RUN_GID,
    NO_RUN_LABEL,
    NOT_OK_COLOUR,
    NOT_OK_GID,
    NOT_OK_HATCH,
    NOT_OK_LABEL,
    NOT_SETTLED_COLOUR,
    NOT_SETTLED_GID,
    NOTE_GID,
    VIOLATION_GID,
    VIOLATION_LABEL,
    nan_meaning,
    nan_text,
    no_value_note,
    violation_style,
)

__all__ = [
    "COLORBAR_GID",
    "LEGEND_GID",
    "NOTE_GID",
    "NOT_OK_GID",
    "NOT_SETTLED_GID",
    "NO_RUN_GID",
    "SWEEP_METRICS",
    "VIOLATION_GID",
    "Cell",
    "plot_sweep",
    "point_cell",
    "sweep_cells",
    "sweep_figure",
]

#: metric -> axis label
SWEEP_METRICS = {"settling_time": "settling time [s]", "max_abs_du": "max |Δu| [N]"}


def plot_sweep(
    rows: Sequence[dict[str, Any]],
    axes: Sequence[Axis],
    out_dir: Path,
    *,
    formats: Sequence[str] = ("png",),
    dpi: int | None = None,
    style: str = "default",
    labels: Mapping[str, str] | None = None,
    tick_format: str | None = None,
) -> list[Path]:
    """Draw ``sweep_<metric>`` for each metric of :data:`SWEEP_METRICS`, once per format.

    Parameters
    ----------
    rows : sequence of dict
        The sweep's summary rows.
    axes : sequence of Axis
        The swept axes; over more than two, the first two are drawn and the others
        averaged (see :func:`sweep_figure` for the marks).
    out_dir : Path
        Folder the figures are written to (atomically).
    formats : sequence of str
        File formats: ``png``, ``pdf``, ``svg``.
    dpi : int, optional
        Resolution of PNG files (and of the heatmaps' images in vector files); default the
        style's (150; 300 for the paper looks).
    style : str
        ``default``, ``paper`` (single column, 3.5 in) or ``paper-wide`` (double column,
        7 in).
    labels : mapping, optional
        Swept key -> its axis label, as drawn (see :func:`sweep_figure`).
    tick_format : str, optional
        A format spec for the swept values' tick texts (see :func:`sweep_figure`).

    Returns
    -------
    list of Path
        The files written, a metric's formats together; none if nothing was swept or there
        are no rows.

    Raises
    ------
    ConfigError
        For an unknown format or style, a dpi out of range or a tick format that formats
        no number (nothing is written).
    """
    options = FigureOptions(tuple(formats), dpi, style, tuple((labels or {}).items()), tick_format)
    if not axes or not rows:
        return []
    written = []
    for metric, label in SWEEP_METRICS.items():
        fig = sweep_figure(
            rows, axes, metric, label, options.look, labels=labels, tick_format=tick_format
        )
        written += save_figure(fig, Path(out_dir), f"sweep_{metric}", options)
    return written


def sweep_figure(
    rows: Sequence[dict[str, Any]],
    axes: Sequence[Axis],
    metric: str,
    label: str,
    style: str | FigureStyle = "default",
    *,
    labels: Mapping[str, str] | None = None,
    tick_format: str | None = None,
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
    style : str or FigureStyle
        A look of :data:`auvdp_cli.viz.options.STYLES`.
    labels : mapping, optional
        Swept key (or a zip group's keys joined by ``" = "``) -> its axis label, drawn as
        given; the others are named by the schema (``limits.du_max``: Δu_max [N]), or by
        their key if it does not know them (:mod:`auvdp_cli.viz.labels`).
    tick_format : str, optional
        A format spec for the swept values' tick texts (``".1f"``); default: 4
        significant digits, more where two values would read the same.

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
        ended ``"ok"``; a legend under the panels says so, of the marks that appear (none:
        no legend). The ticks are the swept values in the grid's order. The panels are laid out in
        rows as the style's width allows; the paper looks have no figure title (the colour
        bar's label says what is averaged).

        Lines (one axis): a line per controller entry through its finite values, broken
        where there is none (NaN is skipped, never drawn as a value). A red ``×`` marks a
        violating point, at its value or, without one, in a grey strip at the bottom (a row
        per controller entry), where an open circle of the line's colour also marks a not
        settled point (``settling_time``; "no value" for other metrics) and a ``!`` of the
        line's colour a point where some run did not end ``"ok"``; the legend under the
        axes (the lines, and the marks that appear).
    """
    if not axes:
        raise ValueError("no swept axis to draw")
    look = get_style(style)
    if tick_format is not None and (problem := tick_format_problem(tick_format)):
        raise ConfigError([("tick_format", problem)])
    kinds_of = {str(r["name"]): str(r.get("kind", r["name"])) for r in rows}
    words = Words(
        [axis_label(a, labels, kinds_of) for a in axes],
        [tick_texts(axis_values(a), tick_format) for a in axes],
    )
    with styled(look):
        if len(axes) >= 2:
            fig = _heatmaps(rows, axes, metric, label, look, words)
        else:
            fig = lines_figure(rows, axes[0], metric, label, look, words)
    return fig


def _panel_grid(n: int, look: FigureStyle) -> tuple[int, int]:
    """(rows, columns) of the panels: one row on screen; in the paper looks, up to two
    panels a row in a single column, three in a double one."""
    if look.column == "screen":
        return 1, n
    cols = min(n, 2 if look.column == "single" else 3)
    return -(-n // cols), cols


def _heatmaps(
    rows: Sequence[dict[str, Any]],
    axes: Sequence[Axis],
    metric: str,
    label: str,
    look: FigureStyle,
    words: Words,
) -> Figure:
    names = entry_names(rows)
    xs, ys = axis_values(axes[0]), axis_values(axes[1])
    grids = {name: sweep_cells(rows, metric, name, axes) for name in names}
    values = {n: np.array([[c.value for c in row] for row in g]) for n, g in grids.items()}
    finite = [float(v) for g in values.values() for v in g.ravel() if np.isfinite(v)]
    low, high = (min(finite), max(finite)) if finite else (0.0, 1.0)
    cmap = mpl.colormaps["viridis"].with_extremes(bad=(0.0, 0.0, 0.0, 0.0))
    n_rows, n_cols = _panel_grid(len(names), look)
    size = look.figsize((4.6 * len(names) + 1.0, 4.2), 2.2 * n_rows + 1.3, 2.8 * n_rows + 1.0)
    fig = new_figure(size, look)
    grid = fig.subplots(n_rows, n_cols, squeeze=False)
    panels = list(grid.ravel()[: len(names)])
    for spare in grid.ravel()[len(names) :]:
        spare.remove()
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
        _mark_cells(ax, grids[name], (low, high), nan_text(metric), look)
        if not np.isfinite(values[name]).any():
            no_value_note(ax, metric, look)
        ax.set_xticks(range(len(xs)), words.ticks[0])
        ax.set_yticks(range(len(ys)), words.ticks[1])
        ax.set_xlabel(words.labels[0])
        if ax.get_subplotspec().is_first_col():  # type: ignore[union-attr]
            ax.set_ylabel(words.labels[1])
        ax.set_title(name)
    further = f"mean over {', '.join(words.labels[2:])}" if axes[2:] else ""
    if finite and image is not None:
        bar_label = label if look.titles or not further else f"{label}, {further}"
        bar = fig.colorbar(image, ax=panels, label=bar_label)
        bar.ax.set_gid(COLORBAR_GID)
    cells = [c for g in grids.values() for row in g for c in row]
    marks: list[tuple[bool, Artist]] = [
        (
            any(c.violation for c in cells),
            Line2D([], [], linestyle="none", label=VIOLATION_LABEL, **violation_style(look)),
        ),
        (
            any(c.not_ok for c in cells),
            Patch(
                facecolor="white", edgecolor=NOT_OK_COLOUR, hatch=NOT_OK_HATCH, label=NOT_OK_LABEL
            ),
        ),
        (
            any(c.state == "not-settled" for c in cells),
            Patch(facecolor=NOT_SETTLED_COLOUR, edgecolor="0.6", label=nan_meaning(metric)),
        ),
        (
            any(c.state == "no-run" for c in cells),
            Patch(facecolor="white", edgecolor="0.6", label=NO_RUN_LABEL),
        ),
    ]
    handles = [h for present, h in marks if present]
    if handles:
        _marks_legend(fig, handles, len(names), look)
    if look.titles:
        fig.suptitle(label + (f" ({further})" if further else ""))
    slant_crowded_ticks(fig, panels)
    return fig


def _marks_legend(fig: Figure, handles: list[Artist], panels: int, look: FigureStyle) -> None:
    """The legend of the marks, under the panels."""
    screen_cols = 2 if panels == 1 else 4
    legend = fig.legend(
        handles=handles,
        loc="outside lower center",
        ncols=min(
            len(handles),
            screen_cols if look.width is None else (1 if look.column == "single" else 2),
        ),
        fontsize=look.small,
        frameon=False,
        handlelength=1.6,
        columnspacing=1.2,
    )
    legend.set_gid(LEGEND_GID)


def _mark_cells(
    ax: Axes,
    grid: list[list[Cell]],
    scale: tuple[float, float],
    no_value: str,
    look: FigureStyle,
) -> None:
    """Draw on ``ax`` the not settled / no run backgrounds, the not ok hatches, the
    violation crosses and the printed values of ``grid`` (``scale``: the colour scale's
    ends; ``no_value``: the text of a not settled cell)."""
    low, high = scale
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
                text = no_value if cell.state == "not-settled" else "no run"
                colour = "k"
            ax.text(
                j,
                i,
                text,
                ha="center",
                va="center",
                color=colour,
                fontsize=look.font_size,
                zorder=4,
                bbox={"facecolor": "white", "lw": 0, "pad": 1.5} if cell.not_ok else None,
            )
    if crosses:
        cx, cy = zip(*crosses, strict=True)
        ax.plot(cx, cy, linestyle="none", gid=VIOLATION_GID, zorder=4, **violation_style(look))
    ax.set_xlim(-0.5, len(grid[0]) - 0.5)
    ax.set_ylim(-0.5, len(grid) - 0.5)
