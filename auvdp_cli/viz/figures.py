"""The three figures of the paper, drawn from a list of :class:`Trajectory` records.

Fig. 1 the x-y footprints with headings, Fig. 2 the error state, Fig. 3 the thrust
increments against +-Delta u_max; the controllers share each figure (pd black, nmpc blue,
inmpc red). Runs under an external force get a fourth: the force and the NMPCs' estimates
of it. Figures are pyplot-free Agg :class:`~matplotlib.figure.Figure` objects, so
nothing is shown and nothing is kept alive by a global registry.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from auvdp_cli.atomic import atomic_path
from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.model.vehicle import rotation

KIND_COLOURS = {"pd": "black", "nmpc": "blue", "inmpc": "red"}
LOOKALIKES = {"#1f77b4", "#d62728"}  # tab:blue, tab:red: skipped for other runs
LINESTYLES = ("-", "--", "-.", ":")
STATE_LABELS = ("x [m]", "y [m]", r"$\psi$ [rad]", "u [m/s]", "v [m/s]", "r [rad/s]")
FILE_NAMES = ("fig1_footprints.png", "fig2_states.png", "fig3_increments.png")
DISTURBANCE_FILE = "fig4_disturbance.png"
FORCE_LABELS = ("X [N]", "Y [N]", "N [N m]")
DPI = 120
N_HEADINGS = 12  # heading arrows per run along the footprint
BAND_GID = "du_max"
QUIVER: dict[str, Any] = {"angles": "xy", "scale_units": "xy", "scale": 1.0, "width": 0.0035}
Style = dict[str, Any]  # matplotlib line keywords: color, linestyle


def _check(runs: Sequence[Trajectory]) -> None:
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
        colour = KIND_COLOURS.get(traj.controller, KIND_COLOURS.get(traj.name.lower()))
        if colour is None:
            colour = cycle[n_other % len(cycle)]
            n_other += 1
        repeat = sum(s["color"] == colour for s in styles)
        styles.append({"color": colour, "linestyle": LINESTYLES[repeat % len(LINESTYLES)]})
    return styles


def _new_figure(figsize: tuple[float, float]) -> Figure:
    """Create a pyplot-free figure with an Agg canvas and tight layout."""
    fig = Figure(figsize=figsize, dpi=DPI, layout="tight")
    FigureCanvasAgg(fig)
    return fig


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


def _plot_run(ax: Axes, traj: Trajectory, style: Style, xs: np.ndarray, ys: np.ndarray) -> None:
    """Draw one run's line, labelled by its name and tagged ``run:<name>``."""
    ax.plot(xs, ys, label=traj.name, gid=f"run:{traj.name}", **style)


def footprints_figure(runs: Sequence[Trajectory]) -> Figure:
    """Fig. 1: the footprints in the inertial x-y plane, headings along the path.

    Parameters
    ----------
    runs : sequence of Trajectory
        The runs to compare.

    Returns
    -------
    Figure
        One line per run with heading arrows, starts as circles, targets as stars.
    """
    _check(runs)
    fig = _new_figure((7.0, 6.0))
    ax = fig.add_subplot()
    length = _arrow_length(runs)
    for traj, style in zip(runs, run_styles(runs), strict=True):
        x = np.asarray(traj.x)
        _plot_run(ax, traj, style, x[:, 0], x[:, 1])
        _draw_headings(ax, x, length, style["color"])
        ax.plot(x[0, 0], x[0, 1], "o", color=style["color"], mfc="white", ms=8, zorder=4)
    targets = np.unique(np.array([np.asarray(r.target, dtype=float) for r in runs]), axis=0)
    for i, tgt in enumerate(targets):
        ax.plot(
            tgt[0], tgt[1], "*", color="green", ms=14, zorder=5, label="target" if i == 0 else None
        )
        _draw_headings(ax, tgt[None, :], length, "green")
    ax.plot([], [], "o", color="gray", mfc="white", ms=8, label="start")
    ax.set(xlabel="x [m]", ylabel="y [m]", title="Footprints (arrows: heading)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return fig


def states_figure(runs: Sequence[Trajectory]) -> Figure:
    """Fig. 2: the six components of the error from the target against time.

    Parameters
    ----------
    runs : sequence of Trajectory
        The runs to compare.

    Returns
    -------
    Figure
        3x2 axes of ``traj.error`` (target frame, heading wrapped): x, y, psi | u, v, r.
    """
    _check(runs)
    fig = _new_figure((10.0, 7.5))
    axes = fig.subplots(3, 2, sharex=True)
    styles = run_styles(runs)
    for j, label in enumerate(STATE_LABELS):
        ax = axes[j % 3, j // 3]
        for traj, style in zip(runs, styles, strict=True):
            _plot_run(ax, traj, style, traj.t, traj.error[:, j])
        ax.axhline(0.0, color="gray", lw=0.8, ls=":", gid="zero")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    axes[0, 0].legend(loc="best")
    fig.suptitle("State error from target (target frame; target = 0)")
    return fig


def _draw_band(ax: Axes, runs: Sequence[Trajectory], styles: list[Style]) -> None:
    """Dashed lines at +-du_max: gray and shaded if all runs agree, else each run's colour."""
    limits: dict[float, str] = {}
    for traj, style in zip(runs, styles, strict=True):
        limits.setdefault(traj.du_max, style["color"])
    if len(limits) == 1:
        ax.axhspan(-runs[0].du_max, runs[0].du_max, color="gray", alpha=0.12, gid=BAND_GID)
        limits = {runs[0].du_max: "gray"}
    for lim, colour in limits.items():
        ax.axhline(
            lim,
            color=colour,
            ls="--",
            lw=1.0,
            gid=BAND_GID,
            label=rf"$\pm\Delta u_{{max}}$ = {lim:g} N",
        )
        ax.axhline(-lim, color=colour, ls="--", lw=1.0, gid=BAND_GID)


def increments_figure(runs: Sequence[Trajectory]) -> Figure:
    """Fig. 3: the thrust increments Delta u_i = u_k - u_{k-1} against time.

    Parameters
    ----------
    runs : sequence of Trajectory
        The runs to compare.

    Returns
    -------
    Figure
        One axis per thruster, ``traj.du[:, i]`` against ``t[1:K]``, band +-du_max.
    """
    _check(runs)
    n_thrusters = int(np.asarray(runs[0].u).shape[1])
    fig = _new_figure((9.0, 2.0 * n_thrusters + 0.5))
    axes = fig.subplots(n_thrusters, 1, sharex=True, squeeze=False)[:, 0]
    styles = run_styles(runs)
    for i, ax in enumerate(axes):
        for traj, style in zip(runs, styles, strict=True):
            _plot_run(ax, traj, style, traj.t[1 : len(traj.u)], traj.du[:, i])
        _draw_band(ax, runs, styles)
        ax.set_ylabel(rf"$\Delta u_{i + 1}$ [N]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right", fontsize="small")
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(r"Thrust increments $\Delta u_i = u_k - u_{k-1}$")
    return fig


def target_frame_force(traj: Trajectory) -> np.ndarray:
    """The external force w of a run in the target frame, R(psi) w_b, shape (K, 3)."""
    psi = traj.error[: len(traj.w), 2]
    return np.array([rotation(p) @ w for p, w in zip(psi, traj.w, strict=True)]).reshape(-1, 3)


def has_disturbance(runs: Sequence[Trajectory]) -> bool:
    """Whether any run had an external force or an estimate of one."""
    return any(np.any(r.w) or np.any(r.w_hat) for r in runs)


def disturbance_figure(runs: Sequence[Trajectory]) -> Figure:
    """Fig. 4: the external force w and each estimating run's w_hat, target frame.

    Parameters
    ----------
    runs : sequence of Trajectory
        The runs to compare.

    Returns
    -------
    Figure
        Three axes (X, Y, N): w of each run in gray, w_hat of each run that estimates it.
    """
    _check(runs)
    fig = _new_figure((9.0, 6.5))
    axes = fig.subplots(3, 1, sharex=True)
    styles = run_styles(runs)
    for traj, style in zip(runs, styles, strict=True):
        t = traj.t[: len(traj.w)]
        w = target_frame_force(traj)
        for j, ax in enumerate(axes):
            ax.plot(t, w[:, j], color="gray", lw=2.5, alpha=0.5, gid="w")
            if np.any(traj.w_hat):
                ax.plot(t, traj.w_hat[:, j], lw=1.2, label=rf"{traj.name} $\hat w$", **style)
    for ax, label in zip(axes, FORCE_LABELS, strict=True):
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].plot([], [], color="gray", lw=2.5, alpha=0.5, label="w (true)")
    axes[0].legend(loc="best", fontsize="small")
    axes[-1].set_xlabel("t [s]")
    fig.suptitle("External force and its estimates (target frame)")
    return fig


def plot_runs(runs: Sequence[Trajectory], out_dir: Path) -> list[Path]:
    """Write the three figures (four under a disturbance) as PNG files.

    Parameters
    ----------
    runs : sequence of Trajectory
        The runs to compare, in legend order.
    out_dir : Path
        Output directory, created if missing.

    Returns
    -------
    list of Path
        ``fig1_footprints.png``, ``fig2_states.png``, ``fig3_increments.png`` in out_dir,
        and ``fig4_disturbance.png`` when a run has an external force or an estimate.
    """
    _check(runs)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    makers = [*zip((footprints_figure, states_figure, increments_figure), FILE_NAMES, strict=True)]
    if has_disturbance(runs):
        makers.append((disturbance_figure, DISTURBANCE_FILE))
    for make, name in makers:
        fig = make(runs)
        with atomic_path(out_dir / name) as tmp:
            fig.savefig(tmp, dpi=DPI, format="png")
        fig.clear()  # drop the artists now rather than at the next garbage collection
        paths.append(out_dir / name)
    return paths
