"""The sweep figures' axes in words: labels from the schema (Δu_max [N], not limits.du_max),
compact ticks (133.3, not 133.333333333), a legend of the marks that appear only, and the
user's own labels and tick format (API and --label / --tick-format). Synthetic rows."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from matplotlib.figure import Figure

from auvdp_cli.errors import ConfigError
from auvdp_cli.study.grid import Axis
from auvdp_cli.viz.labels import axis_label, key_label, tick_texts
from auvdp_cli.viz.options import FigureOptions
from auvdp_cli.viz.sweep_figures import COLORBAR_GID, LEGEND_GID, plot_sweep, sweep_figure
from tests.conftest import CONFIGS

THIRDS = Axis(("limits.du_max",), tuple((float(v),) for v in np.linspace(100, 200, 4)))
GAINS = Axis(("auxiliary.kp", "auxiliary.kd"), ((5, 5), (10, 10)))
H = Axis(("controllers.inmpc.H",), ((150,), (200,)))


def rows(**marks: Any) -> list[dict[str, Any]]:
    """inmpc over THIRDS x GAINS; ``marks``: fields of the first point's row."""
    out = []
    for s, du in enumerate(v for (v,) in THIRDS.values):
        for kp, kd in GAINS.values:
            r = {"run_id": f"{s}-{kp}", "name": "inmpc", "kind": "inmpc", "limits.du_max": du}
            r |= {"auxiliary.kp": kp, "auxiliary.kd": kd, "status": "ok"}
            r |= {"settling_time": 10.0 + s, "max_abs_du": 40.0 + s, "u_violations": 0}
            r |= {"du_violations": 0, "contraction_violations": 0}
            out.append(r | (marks if not out else {}))
    return out


def panels(fig: Figure) -> list[Any]:
    return [ax for ax in fig.axes if ax.get_gid() != COLORBAR_GID]


def marks_legend(fig: Figure) -> list[str]:
    found = [lg for lg in fig.legends if lg.get_gid() == LEGEND_GID]
    return [t.get_text() for lg in found for t in lg.get_texts()]


# --- labels and ticks ---------------------------------------------------------------------


def test_keys_are_named_by_the_schema_and_unknown_keys_by_themselves() -> None:
    assert key_label("limits.du_max") == r"$Δu_{max}$ [N]"
    assert key_label("auxiliary.kp") == r"$k_{p}$"
    assert key_label("controllers.inmpc.H") == "H"
    assert key_label("controllers.mine.H", kinds_of={"mine": "inmpc"}) == "H"
    assert key_label("controllers.1.horizon") == "N"
    assert key_label("x0.2") == r"$x_{0}$[2]"
    assert key_label("disturbance.waves.0.period") == "wave period [s]"
    assert key_label("no.such.key") == "no.such.key"
    assert axis_label(GAINS) == r"$k_{p}$ = $k_{d}$"


def test_every_key_the_shipped_sweeps_sweep_has_a_label() -> None:
    for path in CONFIGS.glob("*sweep*.yaml"):
        sweep = yaml.safe_load(path.read_text(encoding="utf-8"))["sweep"]
        keys = [*sweep.get("grid", {}), *sweep.get("zip", {})]
        assert keys and [k for k in keys if key_label(k) == k] == [], path.name


def test_the_users_labels_win() -> None:
    mine = {"limits.du_max": "du_max (N)", "auxiliary.kp = auxiliary.kd": "gains"}
    assert axis_label(THIRDS, mine) == "du_max (N)"
    assert axis_label(GAINS, mine) == "gains"
    assert axis_label(GAINS, {"auxiliary.kp": "$K$"}) == r"$K$ = $k_{d}$"


def test_ticks_are_compact_in_the_grid_order_and_stay_distinct() -> None:
    assert tick_texts([v for (v,) in THIRDS.values]) == ["100", "133.3", "166.7", "200"]
    assert tick_texts([200.0, 100.0, 150.0]) == ["200", "100", "150"]  # the grid's order
    assert tick_texts([141.666666667, 141.67]) == ["141.667", "141.67"]
    assert tick_texts([1e4, 2.5e5, 0.005, 1e-5]) == ["10000", "2.5e5", "0.005", "1e-5"]
    assert tick_texts([[0, 1.25], "a", True]) == ["[0, 1.25]", "a", "True"]
    assert tick_texts([133.333333333, 2], ".1f") == ["133.3", "2.0"]


def test_the_heatmap_draws_the_labels_and_ticks() -> None:
    fig = sweep_figure(rows(), [THIRDS, GAINS], "settling_time", "t [s]")
    ax = panels(fig)[0]
    assert ax.get_xlabel() == r"$Δu_{max}$ [N]" and ax.get_ylabel() == r"$k_{p}$ = $k_{d}$"
    assert [t.get_text() for t in ax.get_xticklabels()] == ["100", "133.3", "166.7", "200"]
    fig = sweep_figure(
        rows(), [THIRDS, GAINS], "settling_time", "t [s]", labels={"limits.du_max": "du (N)"},
        tick_format=".0f",
    )  # fmt: skip
    ax = panels(fig)[0]
    assert ax.get_xlabel() == "du (N)"
    assert [t.get_text() for t in ax.get_xticklabels()] == ["100", "133", "167", "200"]


def test_the_line_plot_ticks_its_values() -> None:
    fig = sweep_figure(rows(), [THIRDS], "settling_time", "t [s]")
    (ax,) = fig.axes
    assert ax.get_xlabel() == r"$Δu_{max}$ [N]"
    assert [t.get_text() for t in ax.get_xticklabels()] == ["100", "133.3", "166.7", "200"]


# --- the legend of the marks --------------------------------------------------------------


def test_the_legend_lists_only_the_marks_that_appear() -> None:
    assert marks_legend(sweep_figure(rows(), [THIRDS, GAINS], "max_abs_du", "x")) == []
    violated = sweep_figure(rows(du_violations=1), [THIRDS, GAINS], "max_abs_du", "x")
    assert marks_legend(violated) == ["constraint violated (u, Δu or contraction)"]
    unsettled = rows(settling_time=float("nan"))
    assert marks_legend(sweep_figure(unsettled, [THIRDS, GAINS], "settling_time", "x")) == [
        "not settled"
    ]
    lines = sweep_figure(rows(), [THIRDS], "max_abs_du", "x")
    assert marks_legend(lines) == ["inmpc"]  # the line only


def test_without_marks_the_paper_heatmap_gives_the_axes_the_room() -> None:
    def panel_height(fig: Figure) -> float:
        fig.draw_without_rendering()
        return float(panels(fig)[0].get_position().height)

    clean = sweep_figure(rows(), [THIRDS, GAINS], "max_abs_du", "x", "paper")
    marked = sweep_figure(rows(status="error: x"), [THIRDS, GAINS], "max_abs_du", "x", "paper")
    assert marks_legend(clean) == [] and len(marks_legend(marked)) == 2  # not ok, no run
    assert panel_height(clean) > 1.15 * panel_height(marked)


# --- the options --------------------------------------------------------------------------


def test_plot_sweep_takes_labels_and_a_tick_format(tmp_path: Path) -> None:
    written = plot_sweep(rows(), [THIRDS, GAINS], tmp_path, labels={"x": "y"}, tick_format=".2f")
    assert [p.name for p in written] == ["sweep_settling_time.png", "sweep_max_abs_du.png"]
    with pytest.raises(ConfigError, match=re.escape("tick_format: '.2q' is not a format spec")):
        plot_sweep(rows(), [THIRDS, GAINS], tmp_path / "no", tick_format=".2q")
    assert not (tmp_path / "no").exists()


def test_the_cli_options_are_checked_and_named() -> None:
    given = ["limits.du_max=Δu (N) = max", "auxiliary.kp = auxiliary.kd=$k_p = k_d$"]
    options = FigureOptions.from_cli(None, None, None, given, ".1f")
    assert options.sweep_keywords()["labels"] == {
        "limits.du_max": "Δu (N) = max",
        "auxiliary.kp = auxiliary.kd": "$k_p = k_d$",
    }
    assert options.sweep_keywords()["tick_format"] == ".1f"
    assert "labels" not in options.keywords()  # plot_runs has no swept axes
    with pytest.raises(ConfigError) as caught:
        FigureOptions.from_cli(None, None, None, ["limits.du_max"], "%.1f")
    text = str(caught.value)
    assert "--tick-format: '%.1f' is not a format spec" in text
    assert "--label: 'limits.du_max' is not KEY=TEXT" in text
