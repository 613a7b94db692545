"""Fig. 5: the thrusts u_i(t) themselves, a panel row per run and a column per thruster,
each over its limits u_min_i <= u_i <= u_max_i (:mod:`auvdp_cli.viz.rows`)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.artist import Artist
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.viz.options import FigureStyle
from auvdp_cli.viz.output import drawing
from auvdp_cli.viz.rows import Rows, band_colours, draw_rows
from auvdp_cli.viz.styles import Style, check_runs, legend_below, run_handles, run_styles

LIMITS_GID = "u_limits"
DELIVERED_GID = "delivered"


def _thrusts(traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    u = np.asarray(traj.u, dtype=float)
    return traj.t[: len(u)], u


def _limits(traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    return traj.u_bounds


def _limits_text(traj: Trajectory) -> str:
    """The limits in words: ``+-500 N``, or ``-40..50 N`` (asymmetric), per thruster when
    they differ."""
    low, high = (np.asarray(b, dtype=float) for b in traj.u_bounds)
    pairs = list(dict.fromkeys(zip(low.tolist(), high.tolist(), strict=True)))
    words = [f"±{h:g}" if lo == -h else f"{lo:g}..{h:g}" for lo, h in pairs]
    return f"{', '.join(words)} N"


THRUSTS = Rows(_thrusts, _limits, LIMITS_GID, "u [N]", "limits off scale", steps=True)


def _limit_handles(runs: Sequence[Trajectory], styles: list[Style]) -> list[Artist]:
    """Legend entries of the limits: one per distinct set, in gray if all runs share it."""
    limits: dict[str, str] = {}
    for traj, style in zip(runs, styles, strict=True):
        limits.setdefault(_limits_text(traj), style["color"])
    if len(limits) == 1:
        limits = dict.fromkeys(limits, "gray")
    return [
        Line2D([], [], color=c, ls="--", lw=0.9, label=f"limits {text}")
        for text, c in limits.items()
    ]


def _draw_delivered(grid: np.ndarray, runs: Sequence[Trajectory]) -> list[Artist]:
    """A thin dotted line of the thrust delivered where it differs from the command (a
    thruster fault); the legend entry, if any run has one."""
    drawn = False
    for row, traj in zip(grid, runs, strict=True):
        u, delivered = np.asarray(traj.u), np.asarray(traj.u_delivered)
        t = traj.t[: len(u)]
        for i, ax in enumerate(row[: u.shape[1]]):
            if not np.allclose(u[:, i], delivered[:, i]):
                ax.plot(t, delivered[:, i], color="0.4", lw=0.8, ls=":", ds="steps-post",
                        gid=DELIVERED_GID)  # fmt: skip
                drawn = True
    return [Line2D([], [], color="0.4", lw=0.8, ls=":", label="delivered")] if drawn else []


def thrusts_figure(runs: Sequence[Trajectory], style: str | FigureStyle = "default") -> Figure:
    """Fig. 5: each thruster's command u_i(t) against its limits.

    Parameters
    ----------
    runs : sequence of Trajectory
        The runs to compare, in legend order (top row first).
    style : str or FigureStyle
        A look of :data:`auvdp_cli.viz.options.STYLES`.

    Returns
    -------
    Figure
        A row of axes per run and a column per thruster (``runs`` x ``m`` axes): run j's
        ``u[:, i]`` held over each sample (steps) in its colour, over its limits
        ``u_bounds`` (dashed, shaded between; asymmetric ones as they are), and, where a
        fault made it differ, the thrust delivered (dotted). The axes of a row share their
        vertical scale, set from its own data: with the limits when the thrusts reach a
        quarter of the nearer one, else on the thrusts alone, the row's label noting the
        limits are off scale. The legend (runs, limits) is under the axes.
    """
    check_runs(runs)
    m = max(int(np.asarray(r.u).shape[1]) for r in runs)
    n = len(runs)
    styles = run_styles(runs)
    sizes = (2.4 * m + 1.4, 1.7 * n + 1.1), 0.95 * n + 0.9, 1.25 * n + 0.9
    with drawing(style, *sizes) as (fig, look):
        colours = band_colours(runs, styles, "u_bounds")
        grid = draw_rows(fig, runs, styles, THRUSTS, colours)
        delivered = _draw_delivered(grid, runs)
        handles = [*run_handles(runs, styles), *_limit_handles(runs, styles), *delivered]
        legend_below(fig, handles, look)
        if look.titles:
            fig.suptitle(r"Thrusts $u_i$ (held over each sample)")
    return fig
