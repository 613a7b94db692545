"""The marks of the sweep figures, shared by the heatmaps and the line plots: their gids
(to find them in a Figure), labels, colours, and the panel note of a metric without any
value (see :mod:`auvdp_cli.viz.sweep_figures` for what each mark means)."""

from __future__ import annotations

from typing import Any

from matplotlib.axes import Axes

from auvdp_cli.viz.options import FigureStyle
from auvdp_cli.viz.sweep_cells import NAN_MEANINGS, NO_VALUE

# gids of the marks, so that they can be found in a Figure
VIOLATION_GID = "violation"
NOT_OK_GID = "not-ok"
NOT_SETTLED_GID = "not-settled"
NO_RUN_GID = "no-run"
NOTE_GID = "no-value-note"
COLORBAR_GID = "colorbar"
LEGEND_GID = "marks-legend"

VIOLATION_LABEL = "constraint violated (u, Δu or contraction)"
NOT_OK_LABEL = "status not ok: failed / diverged / not run"
NO_RUN_LABEL = "no run ended ok"

NOT_SETTLED_COLOUR = "0.82"
NOT_OK_HATCH = "////"
NOT_OK_COLOUR = "0.35"
VIOLATION_STYLE: dict[str, Any] = {"marker": "x", "color": "red", "markersize": 9, "mew": 2.2}
NOT_OK_MARKER = r"$\mathbf{!}$"


def violation_style(look: FigureStyle) -> dict[str, Any]:
    """The red cross, smaller in the paper looks."""
    if look.column == "screen":
        return VIOLATION_STYLE
    return VIOLATION_STYLE | {"markersize": 6, "mew": 1.5}


def nan_meaning(metric: str) -> str:
    """What a NaN of a run that ended ok means for ``metric`` (e.g. "not settled")."""
    return NAN_MEANINGS.get(metric, NO_VALUE)


def nan_text(metric: str) -> str:
    """The text of a cell whose run ended ok without a value."""
    return "n.s." if metric == "settling_time" else "n/a"


def _note(metric: str) -> str:
    return "no run settled" if metric == "settling_time" else f"no {metric} value"


def no_value_note(ax: Axes, metric: str, look: FigureStyle) -> None:
    """The panel's note that no cell has a value (e.g. "no run settled")."""
    ax.text(
        0.5,
        0.5,
        _note(metric),
        transform=ax.transAxes,
        ha="center",
        va="center",
        fontsize=look.font_size,
        bbox={"facecolor": "white", "edgecolor": "0.5", "alpha": 0.9},
        gid=NOTE_GID,
        zorder=5,
    )
