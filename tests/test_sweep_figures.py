"""The sweep figures mark what a plain heatmap hides: violations, failed or missing runs,
runs that never settled; their colour scale spans real values only. Synthetic summary
rows, no closed-loop run."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.artist import Artist
from matplotlib.figure import Figure
from matplotlib.image import AxesImage
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle

from auvdp_cli.study.grid import Axis
from auvdp_cli.viz.sweep_figures import (
    COLORBAR_GID,
    NO_RUN_GID,
    NOT_OK_GID,
    NOT_SETTLED_GID,
    NOTE_GID,
    VIOLATION_GID,
    Cell,
    plot_sweep,
    point_cell,
    sweep_cells,
    sweep_figure,
)

NAN = math.nan
KP = Axis(("auxiliary.kp",), ((5,), (10,)))
DU = Axis(("limits.du_max",), ((50,), (100,)))
KD = Axis(("auxiliary.kd",), ((1,), (2,)))


def row(
    name: str = "nmpc",
    *,
    settling: float = 10.0,
    du: float = 40.0,
    status: str = "ok",
    u_violations: float = 0,
    du_violations: float = 0,
    contraction_violations: float = 0,
    **values: Any,
) -> dict[str, Any]:
    """A summary row; ``values`` are the swept keys with '.' written as '__'."""
    r: dict[str, Any] = {"run_id": f"id-{name}-{sorted(values.items())}", "name": name}
    r["kind"] = name
    r |= {k.replace("__", "."): v for k, v in values.items()}
    r["status"] = status
    r |= {"settling_time": settling, "max_abs_du": du, "fallbacks": 0}
    r |= {
        "u_violations": u_violations,
        "du_violations": du_violations,
        "contraction_violations": contraction_violations,
    }
    return r


def grid_rows(name: str = "nmpc", **changes: dict[str, Any]) -> list[dict[str, Any]]:
    """The 2x2 grid kp x du_max; ``changes["kp,du"]`` overrides fields of that point."""
    out = []
    for s, (kp, du_max) in enumerate([(5, 50), (10, 50), (5, 100), (10, 100)]):
        fields: dict[str, Any] = {"settling": 10.0 + s, "du": 40.0 + s}
        fields |= changes.get(f"p{kp}_{du_max}", {})
        out.append(row(name, auxiliary__kp=kp, limits__du_max=du_max, **fields))
    return out


def with_gid(fig: Figure, gid: str) -> list[Artist]:
    return list(fig.findobj(lambda a: a.get_gid() == gid))


def cells_of(artists: list[Artist]) -> set[tuple[int, int]]:
    """(column, row) of the cells that marks sit in (Line2D points or Rectangles)."""
    found: set[tuple[int, int]] = set()
    for a in artists:
        if isinstance(a, Rectangle):
            x, y = a.get_xy()
            found.add((round(float(x) + 0.5), round(float(y) + 0.5)))
        elif isinstance(a, Line2D):
            xs, ys = np.asarray(a.get_xdata(), float), np.asarray(a.get_ydata(), float)
            found |= {(round(x - 0.3), round(y - 0.27)) for x, y in zip(xs, ys, strict=True)}
    return found


def panel_axes(fig: Figure) -> list[Any]:
    return [ax for ax in fig.axes if ax.get_gid() != COLORBAR_GID]


def panel_texts(ax: Any) -> list[str]:
    return [t.get_text() for t in ax.texts]


# --- the cells -----------------------------------------------------------------------


def test_only_the_point_with_du_violations_is_marked() -> None:
    rows = grid_rows(p10_50={"du_violations": 3})
    cells = sweep_cells(rows, "settling_time", "nmpc", [KP, DU])
    marked = [[c.violation for c in line] for line in cells]
    assert marked == [[False, True], [False, False]]  # [du index][kp index]
    assert cells[0][1] == Cell(11.0, "value", True, False)
    assert [[c.value for c in line] for line in cells] == [[10.0, 11.0], [12.0, 13.0]]


@pytest.mark.parametrize("count", ["u_violations", "du_violations", "contraction_violations"])
def test_each_count_marks_a_violation(count: str) -> None:
    one: dict[str, Any] = {count: 1}
    unknown: dict[str, Any] = {count: NAN}  # a point that did not run
    assert point_cell([row("nmpc", **one)], "settling_time", {"name": "nmpc"}).violation
    assert not point_cell([row("nmpc", **unknown)], "settling_time", {"name": "nmpc"}).violation


def test_a_failed_run_and_a_missing_row_are_not_ok_without_a_value() -> None:
    rows = grid_rows(p5_100={"status": "error: x", "settling": NAN})
    rows = [r for r in rows if not (r["auxiliary.kp"] == 10 and r["limits.du_max"] == 100)]
    cells = sweep_cells(rows, "settling_time", "nmpc", [KP, DU])
    assert [[c.not_ok for c in line] for line in cells] == [[False, False], [True, True]]
    assert cells[1][0].state == "no-run" and math.isnan(cells[1][0].value)
    missing = cells[1][1]  # no row: not run
    assert (missing.state, missing.not_ok, missing.violation) == ("no-run", True, False)


def test_a_failed_run_with_metrics_gives_no_value() -> None:
    """A diverged run's settling time is no value of the point."""
    cell = point_cell([row(status="diverged: |x| > 1e3", settling=3.0)], "settling_time", {})
    assert cell.state == "no-run" and cell.not_ok and math.isnan(cell.value)


def test_an_ok_run_without_settling_time_is_not_settled() -> None:
    cell = point_cell([row(settling=NAN)], "settling_time", {"name": "nmpc"})
    assert (cell.state, cell.not_ok, cell.violation) == ("not-settled", False, False)


def test_averaging_over_a_further_axis_pools_the_marks() -> None:
    rows = [
        row(auxiliary__kp=5, limits__du_max=50, auxiliary__kd=1, settling=10.0),
        row(auxiliary__kp=5, limits__du_max=50, auxiliary__kd=2, settling=14.0),
        # one unsettled point makes the cell not settled, not a mean of the settled one
        row(auxiliary__kp=10, limits__du_max=50, auxiliary__kd=1, settling=8.0),
        row(auxiliary__kp=10, limits__du_max=50, auxiliary__kd=2, settling=NAN),
        # a violation in one point marks the cell
        row(auxiliary__kp=5, limits__du_max=100, auxiliary__kd=1, settling=6.0),
        row(auxiliary__kp=5, limits__du_max=100, auxiliary__kd=2, settling=7.0, u_violations=2),
        # a failed point marks the cell; the value is that of the ok one
        row(auxiliary__kp=10, limits__du_max=100, auxiliary__kd=1, settling=9.0),
        row(auxiliary__kp=10, limits__du_max=100, auxiliary__kd=2, status="error: x"),
    ]
    cells = sweep_cells(rows, "settling_time", "nmpc", [KP, DU, KD])
    assert cells[0][0] == Cell(12.0, "value", False, False)
    assert cells[0][1].state == "not-settled" and math.isnan(cells[0][1].value)
    assert cells[1][0] == Cell(6.5, "value", True, False)
    assert cells[1][1] == Cell(9.0, "value", False, True)


# --- the heatmaps --------------------------------------------------------------------


def test_heatmap_marks_sit_in_their_cells() -> None:
    rows = grid_rows(p10_50={"du_violations": 3}, p5_100={"status": "error: x"})
    fig = sweep_figure(rows, [KP, DU], "settling_time", "settling time [s]")
    assert cells_of(with_gid(fig, VIOLATION_GID)) == {(1, 0)}
    assert cells_of(with_gid(fig, NOT_OK_GID)) == {(0, 1)}
    assert cells_of(with_gid(fig, NO_RUN_GID)) == {(0, 1)}
    assert with_gid(fig, NOT_SETTLED_GID) == []
    (panel,) = panel_axes(fig)
    texts = panel_texts(panel)
    assert {"10", "11", "13", "no run"} <= set(texts) and "12" not in texts


def test_the_colour_scale_spans_the_finite_values_of_all_panels() -> None:
    rows = grid_rows("nmpc", p10_100={"settling": NAN})
    rows += grid_rows("inmpc", p5_50={"settling": 4.5}, p10_50={"status": "error: x"})
    fig = sweep_figure(rows, [KP, DU], "settling_time", "settling time [s]")
    panels = panel_axes(fig)
    assert [ax.get_title() for ax in panels] == ["nmpc", "inmpc"]
    for ax in panels:
        (image,) = [a for a in ax.get_children() if isinstance(a, AxesImage)]
        assert image.get_clim() == (4.5, 13.0)  # nmpc 10..12 (13 not settled), inmpc 4.5..13
    assert len(with_gid(fig, COLORBAR_GID)) == 1
    assert cells_of(with_gid(fig, NOT_SETTLED_GID)) == {(1, 1)}
    assert "n.s." in panel_texts(panels[0])
    assert with_gid(fig, NOTE_GID) == []


def test_no_settled_run_draws_no_colour_bar_and_says_so() -> None:
    rows = grid_rows("nmpc") + grid_rows("inmpc")[:3]  # inmpc at kp 10, du_max 100: no row
    rows = [r | {"settling_time": NAN} for r in rows]  # short runs: none settled
    fig = sweep_figure(rows, [KP, DU], "settling_time", "settling time [s]")
    assert len(fig.axes) == 2 and with_gid(fig, COLORBAR_GID) == []
    notes = with_gid(fig, NOTE_GID)
    assert [n.get_text() for n in notes] == ["no run settled", "no run settled"]  # type: ignore[attr-defined]
    assert len(with_gid(fig, NOT_SETTLED_GID)) == 4 + 3
    assert cells_of(with_gid(fig, NO_RUN_GID)) == {(1, 1)}  # inmpc's missing row


def test_the_other_metric_keeps_its_colour_bar() -> None:
    rows = [r | {"settling_time": NAN} for r in grid_rows()]
    fig = sweep_figure(rows, [KP, DU], "max_abs_du", "max |Δu| [N]")
    assert len(with_gid(fig, COLORBAR_GID)) == 1
    (image,) = [a for a in panel_axes(fig)[0].get_children() if isinstance(a, AxesImage)]
    assert image.get_clim() == (40.0, 43.0)


def test_three_axes_draw_the_first_two_and_mark_any_point() -> None:
    rows = [
        row(auxiliary__kp=kp, limits__du_max=du, auxiliary__kd=kd, du_violations=int(kd == 2))
        for kp in (5, 10)
        for du in (50, 100)
        for kd in (1, 2)
        if not (kp == 5 and du == 50 and kd == 2)  # that point has no row
    ]
    fig = sweep_figure(rows, [KP, DU, KD], "settling_time", "settling time [s]")
    assert cells_of(with_gid(fig, VIOLATION_GID)) == {(1, 0), (0, 1), (1, 1)}
    assert with_gid(fig, NOT_OK_GID) == []  # a missing kd point does not undo the cell
    assert fig.get_suptitle() == "settling time [s] (mean over $k_{d}$)"


# --- the lines -----------------------------------------------------------------------


def line_rows() -> list[dict[str, Any]]:
    return [
        row(auxiliary__kp=5, settling=12.0),
        row(auxiliary__kp=10, settling=NAN, du_violations=3),
        row(auxiliary__kp=20, settling=8.0, contraction_violations=1),
        row(auxiliary__kp=40, status="diverged: |x| > 1e3"),
    ]


def test_lines_mark_violations_unsettled_and_failed_points() -> None:
    kp = Axis(("auxiliary.kp",), ((5,), (10,), (20,), (40,)))
    fig = sweep_figure(line_rows(), [kp], "settling_time", "settling time [s]")
    (ax,) = fig.axes
    (line,) = [a for a in ax.get_lines() if a.get_label() == "nmpc"]
    assert np.array_equal(line.get_ydata(), [12.0, NAN, 8.0, NAN], equal_nan=True)
    violations = with_gid(fig, VIOLATION_GID)
    points = {
        (float(x), float(y))
        for v in violations
        for x, y in zip(v.get_xdata(), v.get_ydata(), strict=True)  # type: ignore[attr-defined]
    }
    strip = 0.035
    assert points == {(20.0, 8.0), (10.0, strip)}  # at the value, or in the bottom strip
    (unsettled,) = with_gid(fig, NOT_SETTLED_GID)
    assert list(unsettled.get_xdata()) == [10.0]  # type: ignore[attr-defined]
    (failed,) = with_gid(fig, NOT_OK_GID)
    assert list(failed.get_xdata()) == [40.0]  # type: ignore[attr-defined]
    low, _ = ax.get_ylim()
    assert low < 8.0 - 0.05 * (12.0 - 8.0)  # room for the strip under the values
    (legend,) = fig.legends  # under the axes, outside the data
    labels = [t.get_text() for t in legend.get_texts()]
    assert labels[0] == "nmpc" and any("constraint violated" in t for t in labels)
    assert "not settled" in labels and any("status not ok" in t for t in labels)


def test_lines_without_a_settled_run_say_so() -> None:
    kp = Axis(("auxiliary.kp",), ((5,), (10,)))
    rows = [row(auxiliary__kp=5, settling=NAN), row(auxiliary__kp=10, settling=NAN)]
    fig = sweep_figure(rows, [kp], "settling_time", "settling time [s]")
    assert [t.get_text() for t in with_gid(fig, NOTE_GID)] == ["no run settled"]  # type: ignore[attr-defined]
    (unsettled,) = with_gid(fig, NOT_SETTLED_GID)
    assert list(unsettled.get_xdata()) == [5.0, 10.0]  # type: ignore[attr-defined]


# --- the files -----------------------------------------------------------------------


def test_plot_sweep_writes_both_files(tmp_path: Path) -> None:
    rows = grid_rows(p10_50={"du_violations": 3, "settling": NAN}, p5_100={"status": "error: x"})
    written = plot_sweep(rows, [KP, DU], tmp_path)
    assert [p.name for p in written] == ["sweep_settling_time.png", "sweep_max_abs_du.png"]
    for path in written:
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in written)


def test_plot_sweep_over_one_axis_and_nothing(tmp_path: Path) -> None:
    kp = Axis(("auxiliary.kp",), ((5,), (10,), (20,), (40,)))
    assert len(plot_sweep(line_rows(), [kp], tmp_path)) == 2
    assert plot_sweep(line_rows(), [], tmp_path / "none") == []
    assert plot_sweep([], [kp], tmp_path / "none") == []


def test_figure_sizes_are_kept() -> None:
    """The default look's sizes (at 150 dpi): 4.6 in per panel and 1 in for the colour bar."""
    two = sweep_figure(grid_rows("a") + grid_rows("b"), [KP, DU], "max_abs_du", "x")
    assert tuple(two.get_size_inches()) == pytest.approx((10.2, 4.2))
    kp = Axis(("auxiliary.kp",), ((5,), (10,), (20,), (40,)))
    one = sweep_figure(line_rows(), [kp], "max_abs_du", "x")
    assert tuple(one.get_size_inches()) == pytest.approx((6.4, 4.6))
