"""Colours and line styles of the runs in a figure (each kind's own colour: pd black, nmpc
blue, inmpc red, as in the paper), and the legend laid out under a figure's axes."""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.legend import Legend
from matplotlib.lines import Line2D

from auvdp_cli.control import kind_named
from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.scenario.kinds import KindError
from auvdp_cli.viz.options import FigureStyle

LOOKALIKES = {"#1f77b4", "#d62728"}  # tab:blue, tab:red: skipped for other runs
LINESTYLES = ("-", "--", "-.", ":")
LEGEND_GID = "legend"
Style = dict[str, Any]  # matplotlib line keywords: color, linestyle


def check_runs(runs: Sequence[Trajectory]) -> None:
    """Raise ``ValueError`` when there is nothing to draw."""
    if len(runs) == 0:
        raise ValueError("no trajectories to plot")


def run_styles(runs: Sequence[Trajectory]) -> list[Style]:
    """Colour and line style of each run.

    Parameters
    ----------
    runs : sequence of Trajectory
        The runs, in legend order.

    Returns
    -------
    list of dict
        ``color`` (by controller kind or name, else the matplotlib cycle less its blue and
        red) and ``linestyle`` (successive styles for runs sharing a colour) per run.
    """
    cycle = [c for c in mpl.rcParams["axes.prop_cycle"].by_key()["color"] if c not in LOOKALIKES]
    styles: list[Style] = []
    n_other = 0
    for traj in runs:
        colour = kind_colour(traj.controller) or kind_colour(traj.name.lower())
        if colour is None:
            colour = cycle[n_other % len(cycle)]
            n_other += 1
        repeat = sum(s["color"] == colour for s in styles)
        styles.append({"color": colour, "linestyle": LINESTYLES[repeat % len(LINESTYLES)]})
    return styles


@cache
def kind_colour(kind: str) -> str | None:
    """The colour a kind gives its runs (``Controller.colour``), None for a kind that sets
    none or that is not installed here."""
    try:
        return kind_named(kind).colour
    except KindError:
        return None


def plot_run(ax: Axes, traj: Trajectory, style: Style, xs: np.ndarray, ys: np.ndarray) -> None:
    """Draw one run's line, labelled by its name and tagged ``run:<name>``."""
    ax.plot(xs, ys, label=traj.name, gid=f"run:{traj.name}", **style)


def run_handles(runs: Sequence[Trajectory], styles: list[Style]) -> list[Line2D]:
    """One legend entry per run, in the runs' order."""
    return [Line2D([], [], label=r.name, **s) for r, s in zip(runs, styles, strict=True)]


def legend_below(fig: Figure, handles: Sequence[Artist], look: FigureStyle) -> Legend:
    """A figure legend under the axes, outside the data (gid :data:`LEGEND_GID`), its
    entries in the order given (the runs' legend order)."""
    legend = fig.legend(
        handles=list(handles),
        loc="outside lower center",
        ncols=look.legend_columns(len(handles)),
        fontsize=look.font_size,
        frameon=False,
        handlelength=1.8,
        columnspacing=1.2,
    )
    legend.set_gid(LEGEND_GID)
    return legend
