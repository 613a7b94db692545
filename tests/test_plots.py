"""Tests of :mod:`auvdp_cli.viz.figures` on small synthetic trajectories."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.image as mpimg
import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.quiver import Quiver

from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.viz import figures as plots

K = 50
DT = 0.1


def make_traj(
    controller: str, name: str | None = None, seed: int = 0, du_max: float = 100.0
) -> Trajectory:
    """Build a run of K steps: x decays from 5 m, heading turns, thrusts are random."""
    rng = np.random.default_rng(seed)
    t = DT * np.arange(K + 1)
    x = np.zeros((K + 1, 6))
    x[:, 0] = 5.0 * np.exp(-0.5 * t)
    x[:, 1] = 2.0 * np.exp(-0.8 * t)
    x[:, 2] = 0.5 * np.exp(-t)
    x[:, 3] = -2.5 * np.exp(-0.5 * t)
    u = np.cumsum(rng.uniform(-80.0, 80.0, size=(K, 4)), axis=0)
    config: dict[str, Any] = {"dt": DT, "limits": {"u_max": 500.0, "du_max": du_max}}
    return Trajectory(
        name=name or controller,
        controller=controller,
        t=t,
        x=x,
        u=u,
        tau=np.zeros((K, 3)),
        w=np.zeros((K, 3)),
        fallback=np.zeros(K, dtype=bool),
        solve_time=np.zeros(K),
        iterations=np.zeros(K, dtype=int),
        success=np.ones(K, dtype=bool),
        V=np.ones(K + 1),
        lyapunov_rate=np.zeros(K),
        lyapunov_rate_aux=np.zeros(K),
        target=np.array([0.0, 0.0, 0.0]),
        config=config,
    )


@pytest.fixture
def runs() -> list[Trajectory]:
    """Three runs, one per controller kind."""
    return [make_traj("pd", seed=1), make_traj("nmpc", seed=2), make_traj("inmpc", seed=3)]


def run_lines(ax: Axes) -> dict[str, Line2D]:
    """Return the run lines of an axis, keyed by run name."""
    gids = [(str(ln.get_gid()), ln) for ln in ax.get_lines()]
    return {gid[4:]: ln for gid, ln in gids if gid.startswith("run:")}


def ydata(line: Line2D) -> np.ndarray:
    """Return the y-data of a line as a float array."""
    return np.asarray(line.get_ydata(), dtype=float)


def band_levels(ax: Axes) -> list[float]:
    """Return the sorted levels of the +-du_max lines of an axis."""
    return sorted(float(ydata(ln)[0]) for ln in ax.get_lines() if ln.get_gid() == plots.BAND_GID)


def test_plot_runs_writes_four_pngs(runs: list[Trajectory], tmp_path: Path) -> None:
    paths = plots.plot_runs(runs, tmp_path / "figs")
    assert [p.name for p in paths] == list(plots.FILE_NAMES)
    assert [p.stem for p in paths] == plots.figure_stems(runs)
    assert paths[-1].name == "fig5_thrusts.png"
    for path in paths:
        assert path.is_file()
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        img = mpimg.imread(path)
        assert img.ndim == 3 and img.shape[2] in (3, 4)
        assert img.shape[0] > 300 and img.shape[1] > 300
        assert np.ptp(img[..., :3]) > 0.5  # not a blank canvas


def test_empty_list_raises(tmp_path: Path) -> None:
    for func in (plots.footprints_figure, plots.states_figure, plots.increments_figure):
        with pytest.raises(ValueError):
            func([])
    with pytest.raises(ValueError):
        plots.plot_runs([], tmp_path)
    assert not list(tmp_path.iterdir())


def test_increments_content(runs: list[Trajectory]) -> None:
    """A row of panels per run (legend order, top first), a column per thruster."""
    fig = plots.increments_figure(runs)
    axes = fig.get_axes()
    assert len(axes) == 3 * 4
    for k, ax in enumerate(axes):
        j, i = divmod(k, 4)  # run j, thruster i
        lines = run_lines(ax)
        assert list(lines) == [runs[j].name]
        line = lines[runs[j].name]
        np.testing.assert_allclose(ydata(line), np.diff(runs[j].u[:, i]))
        np.testing.assert_allclose(np.asarray(line.get_xdata(), dtype=float), runs[j].t[1:K])
        assert band_levels(ax) == [-100.0, 100.0]
        assert any(p.get_gid() == "du_max" for p in ax.patches)  # shaded band
    assert [ax.get_ylabel().split("\n")[0] for ax in axes[::4]] == ["pd", "nmpc", "inmpc"]


def test_increments_distinct_limits_draw_each() -> None:
    runs = [make_traj("nmpc", du_max=100.0), make_traj("inmpc", du_max=40.0)]
    fig = plots.increments_figure(runs)
    axes = fig.get_axes()
    assert band_levels(axes[0]) == [-100.0, 100.0]
    assert band_levels(axes[4]) == [-40.0, 40.0]  # inmpc's row: its own limit
    (legend,) = fig.legends
    labels = [t.get_text() for t in legend.get_texts()]
    assert (
        labels[:2] == ["nmpc", "inmpc"]
        and sum("= 100 N" in x or "= 40 N" in x for x in labels) == 2
    )


def test_colours_follow_the_paper(runs: list[Trajectory]) -> None:
    runs = [*runs, make_traj("other", name="mystery")]
    for fig in (plots.states_figure(runs), plots.increments_figure(runs)):
        lines = {n: ln for ax in fig.get_axes() for n, ln in run_lines(ax).items()}
        assert to_rgba(lines["pd"].get_color()) == to_rgba("black")
        assert to_rgba(lines["nmpc"].get_color()) == to_rgba("blue")
        assert to_rgba(lines["inmpc"].get_color()) == to_rgba("red")
        assert to_rgba(lines["mystery"].get_color()) not in {
            to_rgba(c) for c in ("black", "blue", "red")
        }


def test_states_plot_the_error_state(runs: list[Trajectory]) -> None:
    shifted = make_traj("nmpc", seed=2)
    object.__setattr__(shifted, "target", np.array([1.0, -2.0, np.pi / 2]))
    fig = plots.states_figure([shifted])
    axes = fig.get_axes()
    assert len(axes) == 6
    labels = [ax.get_ylabel() for ax in axes]
    assert set(labels) == set(plots.STATE_LABELS)
    assert "error" in fig.get_suptitle()
    for j, label in enumerate(plots.STATE_LABELS):
        ax = axes[labels.index(label)]
        np.testing.assert_allclose(ydata(run_lines(ax)["nmpc"]), shifted.error[:, j])


def test_footprints_headings_and_markers(runs: list[Trajectory]) -> None:
    fig = plots.footprints_figure(runs)
    (ax,) = fig.get_axes()
    assert ax.get_aspect() == 1.0
    lines = run_lines(ax)
    np.testing.assert_allclose(
        np.asarray(lines["inmpc"].get_xydata(), dtype=float), runs[2].x[:, :2]
    )
    quivers = [c for c in ax.collections if isinstance(c, Quiver)]
    assert len(quivers) == len(runs) + 1  # one per run plus the target heading
    q = quivers[0]
    # arrows point along psi measured counter-clockwise from the x axis
    angles = np.arctan2(np.asarray(q.V), np.asarray(q.U))
    starts = np.asarray(q.get_offsets())
    idx = [int(np.argmin(np.abs(runs[0].x[:, 0] - s[0]))) for s in starts]
    np.testing.assert_allclose(angles, runs[0].x[idx, 2], atol=1e-12)
    leg = ax.get_legend()
    assert leg is not None
    legend = [txt.get_text() for txt in leg.get_texts()]
    assert {"pd", "nmpc", "inmpc", "target", "start"} <= set(legend)


def test_no_pyplot_figures_leak(runs: list[Trajectory], tmp_path: Path) -> None:
    import matplotlib.pyplot as plt

    before = len(plt.get_fignums())
    plots.plot_runs(runs[:1], tmp_path, dpi=30)  # a leak would leave at least one figure
    assert isinstance(plots.footprints_figure(runs), Figure)
    assert len(plt.get_fignums()) == before


def test_a_force_adds_the_fourth_figure_in_the_target_frame(tmp_path: Path) -> None:
    """w is logged in the body frame; Fig. 4 draws R(psi) w, against the estimate w_hat."""
    import dataclasses

    base = make_traj("inmpc")
    psi = base.error[:K, 2]
    w_target = np.array([50.0, -20.0, 3.0])
    w_body = np.array([[c * 50.0 + s * -20.0, -s * 50.0 + c * -20.0, 3.0] for c, s in
                       zip(np.cos(psi), np.sin(psi), strict=True)])  # fmt: skip
    run = dataclasses.replace(base, w=w_body, w_hat=np.tile(w_target, (K, 1)))
    assert np.allclose(plots.target_frame_force(run), w_target)
    paths = plots.plot_runs([run], tmp_path)
    names = ["fig1_footprints", "fig2_states", "fig3_increments", "fig4_disturbance"]
    assert [p.name for p in paths] == [f"{n}.png" for n in [*names, "fig5_thrusts"]]
    assert plots.DISTURBANCE_FILE == "fig4_disturbance.png"
    fig = plots.disturbance_figure([run])
    x_axis = fig.axes[0]
    assert [ln.get_gid() for ln in x_axis.get_lines()][:2] == ["w", None]
    assert np.allclose(ydata(x_axis.get_lines()[0]), 50.0)  # the true force, target frame
    assert not plots.has_disturbance([base])


# --- the scales: what a run did stays visible ---------------------------------------------


def with_u(traj: Trajectory, u: np.ndarray, **config: Any) -> Trajectory:
    """The run with thrusts ``u`` and more ``limits`` keys."""
    import dataclasses

    limits = traj.config["limits"] | config
    return dataclasses.replace(traj, u=u, config=traj.config | {"limits": limits})


def row_ylabels(fig: Figure, m: int = 4) -> list[str]:
    return [ax.get_ylabel() for ax in fig.axes[::m]]


def test_fig3_increments_far_inside_the_band_keep_their_own_scale() -> None:
    """The PD row's 1 N increments against +-100 N: scaled to them, the band said off scale;
    a row that reaches the band keeps it in view."""
    rng = np.random.default_rng(4)
    small = np.cumsum(rng.uniform(-1.0, 1.0, size=(K, 4)), axis=0)  # |du| <= 1 N
    runs = [with_u(make_traj("pd"), small), make_traj("inmpc", seed=3)]
    fig = plots.increments_figure(runs)
    peak = np.abs(runs[0].du).max()
    low, high = fig.axes[0].get_ylim()
    assert peak <= max(-low, high) <= 3 * peak  # the increments fill the row
    assert "band off scale" in row_ylabels(fig)[0]
    assert band_levels(fig.axes[0]) == [-100.0, 100.0]  # drawn, beyond the row's scale
    low, high = fig.axes[4].get_ylim()
    assert low < -100.0 and high > 100.0  # inmpc: |du| up to 80 N, band in view
    assert "off scale" not in row_ylabels(fig)[1]


def test_fig4_a_constant_force_is_read_against_zero() -> None:
    """A current's constant 12 N: the axis spans 0..12 N, not 11.5..12.5 N, and says 12 N."""
    import dataclasses

    base = make_traj("pd")
    run = dataclasses.replace(base, w=np.tile([12.0, -5.0, 0.0], (K, 1)), x=base.x * 0.0)
    fig = plots.disturbance_figure([run])
    for ax, value in zip(fig.axes, (12.0, -5.0), strict=False):
        low, high = ax.get_ylim()
        assert low <= 0.0 <= high and high - low >= abs(value)
        (label,) = [t.get_text() for t in ax.texts if t.get_gid() == "w-value"]
        assert label.startswith(f"{value:g} N")


def limit_levels(ax: Axes) -> list[float]:
    gid = plots.LIMITS_GID
    return sorted(float(ydata(ln)[0]) for ln in ax.get_lines() if ln.get_gid() == gid)


def test_fig5_draws_each_thrust_against_its_limits(runs: list[Trajectory]) -> None:
    """u_i of each run over [u_min_i, u_max_i], a row per run; asymmetric limits as given."""
    runs = [*runs[:2], with_u(runs[2], runs[2].u, u_min=[-40.0, -40.0, -80.0, -80.0])]
    fig = plots.thrusts_figure(runs)
    assert len(fig.axes) == 3 * 4
    for k, ax in enumerate(fig.axes):
        j, i = divmod(k, 4)
        (line,) = run_lines(ax).values()
        np.testing.assert_allclose(ydata(line), runs[j].u[:, i])
        assert line.get_drawstyle() == "steps-post"  # held over each sample
    assert limit_levels(fig.axes[0]) == [-500.0, 500.0]
    assert limit_levels(fig.axes[8]) == [-40.0, 500.0]
    assert limit_levels(fig.axes[11]) == [-80.0, 500.0]
    (legend,) = fig.legends
    labels = [t.get_text() for t in legend.get_texts()]
    assert labels[:3] == ["pd", "nmpc", "inmpc"]
    assert "limits ±500 N" in labels and "limits -40..500, -80..500 N" in labels


def test_fig5_small_thrusts_keep_their_own_scale_and_a_fault_shows_what_was_delivered() -> None:
    import dataclasses

    base = make_traj("pd")
    u = np.full((K, 4), 20.0)
    delivered = u * np.array([1.0, 0.0, 1.0, 1.0])  # thruster 2 dead
    run = dataclasses.replace(with_u(base, u), u_delivered=delivered)
    fig = plots.thrusts_figure([run])
    low, high = fig.axes[0].get_ylim()
    assert low <= 0.0 and 20.0 < high < 60.0  # not a line along a +-500 N band
    assert "limits off scale" in fig.axes[0].get_ylabel()
    assert [ax.get_lines()[-1].get_gid() == "delivered" for ax in fig.axes] == [
        False,
        True,
        False,
        False,
    ]
