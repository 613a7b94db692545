"""The layout of Figs. 3 and 5: a row of panels per run and a column per thruster, each row
on its own vertical scale (:func:`auvdp_cli.viz.scales.row_range`) over its limits, which are
drawn dashed and shaded between (gid :attr:`Rows.gid`), the time axis shared."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.viz.scales import row_range
from auvdp_cli.viz.styles import Style, plot_run


@dataclass(frozen=True)
class Rows:
    """What the rows draw of each run.

    Attributes
    ----------
    series : callable
        A run -> (t, values): times, shape (n,), and values, shape (n, m), one column per
        thruster.
    limits : callable
        A run -> (low, high), shape (m,) each: thruster i's limits, low < 0 < high.
    gid : str
        The gid of the limits' lines and shading.
    ylabel : str
        Under the run's name, on the first panel of each row.
    off_scale : str
        The note, under ``ylabel``, of a row whose data stay far inside the limits (which
        are then off its scale; the legend gives their values).
    steps : bool
        Draw the values as held over each sample (a zero-order hold), not joined.
    """

    series: Callable[[Trajectory], tuple[np.ndarray, np.ndarray]]
    limits: Callable[[Trajectory], tuple[np.ndarray, np.ndarray]]
    gid: str
    ylabel: str
    off_scale: str
    steps: bool = False


def band_colours(runs: Sequence[Trajectory], styles: list[Style], limit: str) -> list[str]:
    """The colour of each run's band: gray when all runs share the ``limit`` (a
    :class:`Trajectory` attribute), else the run's own."""
    shared = len({repr(getattr(r, limit)) for r in runs}) == 1
    return ["gray" if shared else s["color"] for s in styles]


def draw_band(ax: Axes, low: float, high: float, colour: str, gid: str) -> None:
    """The band [low, high]: shaded, between dashed lines."""
    ax.axhspan(low, high, color=colour, alpha=0.12, lw=0, gid=gid)
    for level in (high, low):
        ax.axhline(level, color=colour, ls="--", lw=0.9, gid=gid)


def draw_rows(
    fig: Figure,
    runs: Sequence[Trajectory],
    styles: list[Style],
    rows: Rows,
    band_colours: list[str],
) -> np.ndarray:
    """Draw the panels of ``rows`` into ``fig``; returns them, shape (runs, m).

    A row's scale holds its data and zero, and its limits when the data come within reach
    of them; else its label says the limits are off scale.
    """
    m = max(int(np.asarray(r.u).shape[1]) for r in runs)
    grid = fig.subplots(len(runs), m, sharex=True, sharey="row", squeeze=False)
    for row, traj, style_j, colour in zip(grid, runs, styles, band_colours, strict=True):
        t, values = rows.series(traj)
        low, high = rows.limits(traj)
        extra = {"drawstyle": "steps-post"} if rows.steps else {}
        for i, ax in enumerate(row):
            if i < values.shape[1]:
                draw_band(ax, float(low[i]), float(high[i]), colour, rows.gid)
                plot_run(ax, traj, style_j | extra, t, values[:, i])
            ax.grid(True, alpha=0.3)
        (y_low, y_high), in_view = row_range(
            list(values.T), float(np.min(low)), float(np.max(high))
        )
        row[0].set_ylim(y_low, y_high)
        note = "" if in_view else f"\n({rows.off_scale})"  # along the row: room in any style
        row[0].set_ylabel(f"{traj.name}\n{rows.ylabel}{note}")
    for i, ax in enumerate(grid[0]):
        ax.set_title(f"thruster {i + 1}")
    for ax in grid[-1]:
        ax.set_xlabel("t [s]")
    return grid
