"""The figures of a run folder, drawn from a list of :class:`Trajectory` records.

Fig. 1 the x-y footprints with headings, Fig. 2 the error state, Fig. 3 the thrust
increments against +-Delta u_max (:mod:`auvdp_cli.viz.increments`), Fig. 5 the thrusts
against their limits (:mod:`auvdp_cli.viz.thrusts`); the controllers share each figure (pd
black, nmpc blue, inmpc red), in the order of the list: the legend order. Runs under an
external force get Fig. 4 too: the force and the NMPCs' estimates of it.

Each figure function takes a ``style`` (:data:`auvdp_cli.viz.options.STYLES`: ``default``,
``paper``, ``paper-wide``) and returns a pyplot-free Agg :class:`~matplotlib.figure.Figure`,
so nothing is shown and nothing is kept alive by a global registry; :func:`plot_runs`
writes them all, in any of the formats png, pdf and svg. ``docs/how-to/figures.md`` is the guide.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.model.vehicle import rotation
from auvdp_cli.viz.increments import BAND_GID, increments_figure
from auvdp_cli.viz.options import FigureOptions, FigureStyle
from auvdp_cli.viz.output import drawing, save_figure
from auvdp_cli.viz.scales import include_zero
from auvdp_cli.viz.styles import (
    LEGEND_GID,
    check_runs,
    legend_below,
    plot_run,
    run_handles,
    run_styles,
)
from auvdp_cli.viz.thrusts import LIMITS_GID, thrusts_figure

__all__ = [
    "BAND_GID",
    "DISTURBANCE_FILE",
    "FILE_NAMES",
    "LEGEND_GID",
    "LIMITS_GID",
    "STATE_LABELS",
    "disturbance_figure",
    "figure_stems",
    "footprints_figure",
    "has_disturbance",
    "increments_figure",
    "plot_runs",
    "run_styles",
    "states_figure",
    "target_frame_force",
    "thrusts_figure",
]

#: the axes of Fig. 2: the body velocities by name first (``u`` alone is the thrusts)
STATE_LABELS = (
    "x [m]",
    "y [m]",
    r"$\psi$ [rad]",
    "surge u [m/s]",
    "sway v [m/s]",
    "yaw rate r [rad/s]",
)
#: the file stems of Figs. 1-3 and 5, and of Fig. 4 (under an external force)
STEMS = ("fig1_footprints", "fig2_states", "fig3_increments", "fig5_thrusts")
DISTURBANCE_STEM = "fig4_disturbance"
FILE_NAMES = tuple(f"{s}.png" for s in STEMS)  # the files of the default format
DISTURBANCE_FILE = f"{DISTURBANCE_STEM}.png"
FORCE_LABELS = ("X [N]", "Y [N]", "N [N m]")
N_HEADINGS = 12  # heading arrows per run along the footprint
QUIVER: dict[str, Any] = {"angles": "xy", "scale_units": "xy", "scale": 1.0, "width": 0.0035}


def _arrow_length(runs: Sequence[Trajectory]) -> float:
    """Heading arrow length, m: a few percent of the extent of all footprints."""
    pts = np.vstack([np.asarray(r.x)[:, :2] for r in runs] + [np.c_[r.target[:2]].T for r in runs])
    extent = float(np.max(np.ptp(pts, axis=0)))
    return 0.06 * extent if extent > 0 else 0.1


def _spread(p: np.ndarray, step: int, gap: float) -> np.ndarray:
    """Pick every ``step``-th index, skipping points within ``gap`` of the last kept one."""
    kept = [0]
    for k in range(step, len(p), step):
        if np.hypot(*(p[k] - p[kept[-1]])) >= gap:
            kept.append(k)
    return np.array(kept)


def _draw_headings(ax: Axes, x: np.ndarray, length: float, colour: str) -> None:
    """Arrows pointing along psi (from the x axis, counter-clockwise) every few samples."""
    idx = _spread(x[:, :2], max(1, len(x) // N_HEADINGS), 0.8 * length)
    dx, dy = length * np.cos(x[idx, 2]), length * np.sin(x[idx, 2])
    ax.quiver(x[idx, 0], x[idx, 1], dx, dy, color=colour, zorder=3, **QUIVER)


def footprints_figure(runs: Sequence[Trajectory], style: str | FigureStyle = "default") -> Figure:
    """Fig. 1: the footprints in the inertial x-y plane, headings along the path.

    Parameters
    ----------
    runs : sequence of Trajectory
        The runs to compare, in legend order.
    style : str or FigureStyle
        A look of :data:`auvdp_cli.viz.options.STYLES`.

    Returns
    -------
    Figure
        One line per run with heading arrows, starts as circles, targets as stars; equal
        scales on x and y.
    """
    check_runs(runs)
    with drawing(style, (7.0, 6.0), 3.3, 5.0) as (fig, look):
        ms = 8.0 if look.column == "screen" else 5.0  # marker size, pt
        ax = fig.add_subplot()
        length = _arrow_length(runs)
        for traj, style_j in zip(runs, run_styles(runs), strict=True):
            x = np.asarray(traj.x)
            plot_run(ax, traj, style_j, x[:, 0], x[:, 1])
            _draw_headings(ax, x, length, style_j["color"])
            ax.plot(x[0, 0], x[0, 1], "o", color=style_j["color"], mfc="white", ms=ms, zorder=4)
        targets = np.unique(np.array([np.asarray(r.target, dtype=float) for r in runs]), axis=0)
        for i, tgt in enumerate(targets):
            label = "target" if i == 0 else None
            ax.plot(tgt[0], tgt[1], "*", color="green", ms=1.75 * ms, zorder=5, label=label)
            _draw_headings(ax, tgt[None, :], length, "green")
        ax.plot([], [], "o", color="gray", mfc="white", ms=ms, label="start")
        ax.set(xlabel="x [m]", ylabel="y [m]")
        if look.titles:
            ax.set_title("Footprints (arrows: heading)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=look.font_size).set_gid(LEGEND_GID)
    return fig


def states_figure(runs: Sequence[Trajectory], style: str | FigureStyle = "default") -> Figure:
    """Fig. 2: the six components of the error from the target against time.

    Parameters
    ----------
    runs : sequence of Trajectory
        The runs to compare, in legend order.
    style : str or FigureStyle
        A look of :data:`auvdp_cli.viz.options.STYLES`.

    Returns
    -------
    Figure
        3x2 axes of ``traj.error`` (target frame, heading wrapped): x, y, psi | surge,
        sway, yaw rate;
        the legend under them.
    """
    check_runs(runs)
    with drawing(style, (10.0, 7.5), 4.6, 4.6) as (fig, look):
        axes = fig.subplots(3, 2, sharex=True)
        styles = run_styles(runs)
        for j, label in enumerate(STATE_LABELS):
            ax = axes[j % 3, j // 3]
            for traj, style_j in zip(runs, styles, strict=True):
                plot_run(ax, traj, style_j, traj.t, traj.error[:, j])
            ax.axhline(0.0, color="gray", lw=0.8, ls=":", gid="zero")
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
        for ax in axes[-1]:
            ax.set_xlabel("t [s]")
        legend_below(fig, run_handles(runs, styles), look)
        if look.titles:
            fig.suptitle("State error from target (target frame; target = 0)")
    return fig


def target_frame_force(traj: Trajectory) -> np.ndarray:
    """The external force w of a run in the target frame, R(psi) w_b, shape (K, 3)."""
    psi = traj.error[: len(traj.w), 2]
    return np.array([rotation(p) @ w for p, w in zip(psi, traj.w, strict=True)]).reshape(-1, 3)


def has_disturbance(runs: Sequence[Trajectory]) -> bool:
    """Whether any run had an external force or an estimate of one."""
    return any(np.any(r.w) or np.any(r.w_hat) for r in runs)


def disturbance_figure(runs: Sequence[Trajectory], style: str | FigureStyle = "default") -> Figure:
    """Fig. 4: the external force w and each estimating run's w_hat, target frame.

    Parameters
    ----------
    runs : sequence of Trajectory
        The runs to compare, in legend order.
    style : str or FigureStyle
        A look of :data:`auvdp_cli.viz.options.STYLES`.

    Returns
    -------
    Figure
        Three axes (X, Y, N): w of each run in gray, w_hat of each run that estimates it;
        the legend under them. Each axis spans its data and zero, so that a constant force
        is a line at its height (a current's 50 N, not a flat line across a 48-52 N
        axis), and a constant w is labelled with its value (gid ``w-value``).
    """
    check_runs(runs)
    with drawing(style, (9.0, 6.5), 4.2, 4.4) as (fig, look):
        axes = fig.subplots(3, 1, sharex=True)
        true = Line2D([], [], color="gray", lw=2.5, alpha=0.5, label="w (true)")
        handles = [true]
        drawn: list[list[np.ndarray]] = [[], [], []]
        for traj, style_j in zip(runs, run_styles(runs), strict=True):
            t = traj.t[: len(traj.w)]
            w = target_frame_force(traj)
            for j, ax in enumerate(axes):
                ax.plot(t, w[:, j], color="gray", lw=2.5, alpha=0.5, gid="w")
                drawn[j].append(w[:, j])
                if np.any(traj.w_hat):
                    ax.plot(t, traj.w_hat[:, j], lw=1.2, label=rf"{traj.name} $\hat w$", **style_j)
                    drawn[j].append(np.asarray(traj.w_hat[:, j]))
            if np.any(traj.w_hat):
                handles.append(axes[0].get_lines()[-1])
        for j, (ax, label) in enumerate(zip(axes, FORCE_LABELS, strict=True)):
            include_zero(ax, drawn[j])
            _label_constants(ax, runs, j, label.split("[")[1].rstrip("]"), look)
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
        axes[-1].set_xlabel("t [s]")
        legend_below(fig, handles, look)
        if look.titles:
            fig.suptitle("External force and its estimates (target frame)")
    return fig


def _label_constants(
    ax: Axes, runs: Sequence[Trajectory], j: int, unit: str, look: FigureStyle
) -> None:
    """Write the value of each distinct constant, non-zero component j of the runs' w by
    its line, at the right end, on the side of zero (gid ``w-value``)."""
    seen: list[float] = []
    for traj in runs:
        w = target_frame_force(traj)[:, j]
        if not len(w) or not np.allclose(w, w[0], rtol=1e-6, atol=1e-9) or w[0] == 0:
            continue
        if any(np.isclose(w[0], v) for v in seen):
            continue
        seen.append(float(w[0]))
        ax.annotate(
            f"{w[0]:.4g} {unit}",
            (float(traj.t[len(w) - 1]), float(w[0])),
            xytext=(-2, -3 if w[0] > 0 else 3),  # on the side of zero: inside the axes
            textcoords="offset points",
            ha="right",
            va="top" if w[0] > 0 else "bottom",
            fontsize=look.small,
            gid="w-value",
        )


def figure_stems(runs: Sequence[Trajectory]) -> list[str]:
    """The file stems :func:`plot_runs` writes for ``runs``, in its order: Figs. 1-3, Fig. 4
    when a run has an external force or an estimate of one, Fig. 5."""
    stems = list(STEMS)
    if has_disturbance(runs):
        stems.insert(3, DISTURBANCE_STEM)
    return stems


def plot_runs(
    runs: Sequence[Trajectory],
    out_dir: Path,
    *,
    formats: Sequence[str] = ("png",),
    dpi: int | None = None,
    style: str = "default",
) -> list[Path]:
    """Write the four figures (five under a disturbance), once per format.

    Parameters
    ----------
    runs : sequence of Trajectory
        The runs to compare, in legend order.
    out_dir : Path
        Output directory, created if missing.
    formats : sequence of str
        File formats: ``png``, ``pdf``, ``svg``.
    dpi : int, optional
        Resolution of PNG files (and of images in vector files); default the style's
        (150; 300 for the paper looks).
    style : str
        ``default``, ``paper`` (single column, 3.5 in) or ``paper-wide`` (double
        column, 7 in).

    Returns
    -------
    list of Path
        ``fig1_footprints``, ``fig2_states``, ``fig3_increments``, ``fig4_disturbance``
        when a run has an external force or an estimate, and ``fig5_thrusts``, in out_dir
        (:func:`figure_stems`); for each, one file per format, in the order of ``formats``.

    Raises
    ------
    ValueError
        For no runs (nothing is written).
    ConfigError
        For an unknown format or style, or a dpi out of range (nothing is written).
    """
    options = FigureOptions(tuple(formats), dpi, style)
    check_runs(runs)
    makers = {
        "fig1_footprints": footprints_figure,
        "fig2_states": states_figure,
        "fig3_increments": increments_figure,
        DISTURBANCE_STEM: disturbance_figure,
        "fig5_thrusts": thrusts_figure,
    }
    paths: list[Path] = []
    for stem in figure_stems(runs):
        paths += save_figure(makers[stem](runs, options.look), Path(out_dir), stem, options)
    return paths
