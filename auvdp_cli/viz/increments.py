"""Fig. 3: the thrust increments against the band +-Delta u_max, a panel row per run.

Each run has its own row of panels (one per thruster) with its own vertical scale
(:mod:`auvdp_cli.viz.rows`), so that a run that keeps within the band (inmpc) is not
squeezed by one that leaves it by far (nmpc's first steps), nor hidden under it, just where
the increment constraint matters; and a run whose increments stay far inside the band (the
PD law's newton or two against +-100 N) keeps a scale of its own, a note saying the band is
off it, rather than a flat line along the middle of the band.
"""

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

BAND_GID = "du_max"


def _band_handles(runs: Sequence[Trajectory], styles: list[Style]) -> list[Artist]:
    """Legend entries of the bands: one in gray if all runs share du_max, else one per
    limit in the colour of its first run."""
    limits: dict[float, str] = {}
    for traj, style in zip(runs, styles, strict=True):
        limits.setdefault(traj.du_max, style["color"])
    if len(limits) == 1:
        limits = dict.fromkeys(limits, "gray")
    return [
        Line2D([], [], color=c, ls="--", lw=0.9, label=rf"$\pm\Delta u_{{max}}$ = {lim:g} N")
        for lim, c in limits.items()
    ]


def _increments(traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    return traj.t[1 : len(traj.u)], traj.du


def _band(traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    m = np.asarray(traj.u).shape[1]
    return np.full(m, -traj.du_max), np.full(m, traj.du_max)


INCREMENTS = Rows(_increments, _band, BAND_GID, r"$\Delta u$ [N]", "band off scale")


def increments_figure(runs: Sequence[Trajectory], style: str | FigureStyle = "default") -> Figure:
    """Fig. 3: the thrust increments Delta u_i = u_k - u_{k-1} against time.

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
        ``du[:, i]`` against ``t[1:K]`` in its colour, over its band +-du_max (dashed, and
        shaded). The axes of a row share their vertical scale, which each row sets from its
        own data: with the band when the increments reach a quarter of du_max, else on the
        increments alone, the row's label noting the band is off scale. All share the time
        axis. The legend (runs and band) is under the axes, outside the data.
    """
    check_runs(runs)
    m = max(int(np.asarray(r.u).shape[1]) for r in runs)
    n = len(runs)
    styles = run_styles(runs)
    sizes = (2.4 * m + 1.4, 1.7 * n + 1.1), 0.95 * n + 0.9, 1.25 * n + 0.9
    with drawing(style, *sizes) as (fig, look):
        colours = band_colours(runs, styles, "du_max")
        draw_rows(fig, runs, styles, INCREMENTS, colours)
        legend_below(fig, [*run_handles(runs, styles), *_band_handles(runs, styles)], look)
        if look.titles:
            fig.suptitle(r"Thrust increments $\Delta u_i = u_k - u_{k-1}$")
    return fig
