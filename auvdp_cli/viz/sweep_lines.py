"""The line plot of a sweep over one axis: a line per controller entry through its finite
values, its marks in a grey strip at the bottom where a point has no value (see
:func:`auvdp_cli.viz.sweep_figures.sweep_figure`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import Any

from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle
from matplotlib.transforms import Transform, blended_transform_factory, offset_copy
from matplotlib.typing import ColorType

from auvdp_cli.study.grid import Axis
from auvdp_cli.viz.options import FigureStyle
from auvdp_cli.viz.output import new_figure
from auvdp_cli.viz.sweep_cells import Cell, axis_values, entry_names, point_cell
from auvdp_cli.viz.sweep_marks import (
    LEGEND_GID,
    NOT_OK_GID,
    NOT_OK_LABEL,
    NOT_OK_MARKER,
    NOT_SETTLED_GID,
    VIOLATION_GID,
    VIOLATION_LABEL,
    nan_meaning,
    no_value_note,
    violation_style,
)

STRIP_BASE, STRIP_ROW = 0.035, 0.05  # the bottom strip, axes fractions
MAX_VALUE_TICKS = 10  # a numeric axis of up to this many values has a tick at each


@dataclass(frozen=True)
class Words:
    """The texts of a sweep figure's axes (:mod:`auvdp_cli.viz.labels`): a label per swept
    axis and its values' tick texts, in the order of the axes and of their values."""

    labels: list[str]
    ticks: list[list[str]]


def lines_figure(
    rows: Sequence[dict[str, Any]],
    axis: Axis,
    metric: str,
    label: str,
    look: FigureStyle,
    words: Words,
) -> Figure:
    """A line per controller entry of ``metric`` over ``axis``, with the marks; the
    legend under the axes: the lines, and the marks that appear. A numeric axis of up to
    :data:`MAX_VALUE_TICKS` values has a tick at each, labelled as ``words`` says."""
    xs = axis_values(axis)
    fig = new_figure(look.figsize((6.4, 4.6), 3.4, 3.6), look)
    ax = fig.subplots()
    numeric = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in xs)
    positions = [float(x) for x in xs] if numeric else [float(i) for i in range(len(xs))]
    names = entry_names(rows)
    any_value = in_strip = False
    cells_of: list[list[Cell]] = []
    for k, name in enumerate(names):
        cells = [point_cell(rows, metric, {"name": name, axis.keys[0]: x}) for x in xs]
        cells_of.append(cells)
        any_value = any_value or any(math.isfinite(c.value) for c in cells)
        (line,) = ax.plot(positions, [c.value for c in cells], marker="o", label=name)  # NaN: gap
        height = STRIP_BASE + STRIP_ROW * k  # this controller's row of the bottom strip
        marked = _mark_points(ax, fig, positions, cells, line.get_color(), height, look)
        in_strip = in_strip or marked
    share = 2 * STRIP_BASE + STRIP_ROW * (len(names) - 1)
    if in_strip:  # a grey band under the values, where the points without one are marked
        ax.add_patch(
            Rectangle((0, 0), 1, share, transform=ax.transAxes, facecolor="0.94", lw=0, zorder=0)
        )
    if any_value and in_strip:
        low, high = ax.get_ylim()
        ax.set_ylim(low - share * (high - low) / (1 - share), high)
    if not any_value:
        no_value_note(ax, metric, look)
        ax.set_yticks([])
    if not numeric or len(xs) <= MAX_VALUE_TICKS:
        ax.set_xticks(positions, words.ticks[0])
    ax.set(xlabel=words.labels[0], ylabel=label)
    ax.grid(alpha=0.3)
    handles, _ = ax.get_legend_handles_labels()
    cells = [c for entry in cells_of for c in entry]
    marks = [
        (
            any(c.violation for c in cells),
            Line2D([], [], linestyle="none", label=VIOLATION_LABEL, **violation_style(look)),
        ),
        (
            any(c.not_ok for c in cells),
            Line2D([], [], linestyle="none", marker=NOT_OK_MARKER, color="0.3", label=NOT_OK_LABEL),
        ),
        (
            any(c.state == "not-settled" for c in cells),
            Line2D(
                [],
                [],
                linestyle="none",
                marker="o",
                mfc="none",
                mec="0.3",
                label=nan_meaning(metric),
            ),
        ),
    ]
    handles += [h for present, h in marks if present]
    fig.legend(
        handles=handles,
        loc="outside lower center",
        ncols=min(len(handles), 1 if look.column == "single" else 2),
        fontsize=look.small,
        frameon=False,
    ).set_gid(LEGEND_GID)
    slant_crowded_ticks(fig, [ax])
    return fig


def slant_crowded_ticks(fig: Figure, axes: Sequence[Axes]) -> None:
    """Slant the x tick labels of each of ``axes`` whose labels would touch once the figure
    is laid out (four values of 133.3 on a 1 in panel of the 3.5 in style)."""
    fig.draw_without_rendering()
    for ax in axes:
        labels = [t for t in ax.get_xticklabels() if t.get_text()]
        boxes = [t.get_window_extent() for t in labels]
        gap = 0.3 * float(labels[0].get_fontsize()) * fig.dpi / 72 if labels else 0.0  # px
        if any(a.x1 + gap > b.x0 for a, b in pairwise(boxes)):
            for text in labels:
                text.set(rotation=40, ha="right", rotation_mode="anchor")


def _mark_points(
    ax: Axes,
    fig: Figure,
    positions: list[float],
    cells: list[Cell],
    colour: ColorType,
    height: float,
    look: FigureStyle,
) -> bool:
    """Draw one entry's marks; returns whether any went into the bottom strip."""
    strip = blended_transform_factory(ax.transData, ax.transAxes)
    beside = offset_copy(strip, fig=fig, x=7, units="points")  # a cross beside ! or o
    pairs = list(zip(positions, cells, strict=True))
    marks = {
        NOT_SETTLED_GID: [p for p, c in pairs if c.state == "not-settled"],
        NOT_OK_GID: [p for p, c in pairs if c.not_ok],
    }
    styles: dict[str, dict[str, Any]] = {
        NOT_SETTLED_GID: {"marker": "o", "color": colour, "mfc": "none", "mew": 1.5},
        NOT_OK_GID: {"marker": NOT_OK_MARKER, "color": colour, "markersize": 12},
    }
    in_strip = False
    for gid, where in marks.items():
        if where:
            in_strip = True
            _points(ax, where, height, strip, gid, styles[gid], zorder=3)
    violating = [(p, c) for p, c in pairs if c.violation]
    with_value = [(p, c.value) for p, c in violating if c.state == "value"]
    without = [p for p, c in violating if c.state != "value"]
    cross = violation_style(look)
    if with_value:
        px, py = zip(*with_value, strict=True)
        ax.plot(px, py, linestyle="none", gid=VIOLATION_GID, zorder=4, **cross)
    if without:
        in_strip = True
        _points(ax, without, height, beside, VIOLATION_GID, cross, zorder=4)
    return in_strip


def _points(
    ax: Axes,
    xs: list[float],
    height: float,
    transform: Transform,
    gid: str,
    style: dict[str, Any],
    zorder: int,
) -> None:
    """Marks at ``xs`` (data) and ``height`` (axes fraction), outside the clip box too."""
    ax.plot(
        xs,
        [height] * len(xs),
        transform=transform,
        linestyle="none",
        gid=gid,
        clip_on=False,
        zorder=zorder,
        **style,
    )
