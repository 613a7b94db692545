"""Figures for a paper: vector formats and a resolution (``--format``, ``--dpi``), the
paper styles (column widths, no text under 8 pt, no titles), Fig. 3 readable (a panel row
per run), legends outside the data and in the config's order in every command, and the
guide's example (docs/how-to/figures.md). Runs from the golden files, and one made from them."""

from __future__ import annotations

import csv
import dataclasses
import re
import struct
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.text import Text
from typer.testing import CliRunner, Result

from auvdp_cli.cli.app import app
from auvdp_cli.errors import ConfigError
from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.store.runs import read_run, write_run
from auvdp_cli.study.grid import Axis
from auvdp_cli.viz import figures, sweep_figures
from auvdp_cli.viz.options import FigureOptions
from tests.conftest import CONFIGS, DATA, ROOT

DU_MAX = 100.0
STEMS = ("fig1_footprints", "fig2_states", "fig3_increments", "fig5_thrusts")
WIDTHS = {"paper": 3.5, "paper-wide": 7.0}
KP = Axis(("auxiliary.kp",), ((5,), (10,)))
DU = Axis(("limits.du_max",), ((50,), (100,)))


def golden(name: str) -> Trajectory:
    return read_run(DATA / f"smoke-{name}.auvdp-run-2.h5")


@pytest.fixture(scope="module")
def runs() -> list[Trajectory]:
    """pd, an nmpc that leaves the band by 900 N at first, inmpc (within the band)."""
    pd_run, inmpc = golden("pd"), golden("inmpc")
    u = np.array(inmpc.u)
    u[1:, 0] -= 900.0  # a -900 N increment of thruster 1 at t_1
    nmpc = dataclasses.replace(inmpc, name="nmpc", controller="nmpc", u=u)
    return [pd_run, nmpc, inmpc]


@pytest.fixture(scope="module")
def forced(runs: list[Trajectory]) -> Trajectory:
    K = len(runs[2].u)
    return dataclasses.replace(runs[2], w=np.tile([50.0, -20.0, 3.0], (K, 1)))


def invoke(*args: str | Path) -> Result:
    return CliRunner().invoke(app, [str(a) for a in args])


def png_size(path: Path) -> tuple[int, int]:
    width, height = struct.unpack(">II", path.read_bytes()[16:24])
    return width, height


def assert_clean_error(result: Result, *messages: str) -> None:
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output and result.output.startswith("error: ")
    for message in messages:
        assert message in result.output


def texts(fig: Figure) -> list[Text]:
    """Every visible, non-empty text of a drawn figure (tick labels included)."""
    fig.canvas.draw()
    return [t for t in fig.findobj(Text) if t.get_visible() and t.get_text().strip()]


def assert_legends_outside_the_axes(fig: Figure) -> None:
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    boxes = [ax.get_window_extent(renderer) for ax in fig.axes]
    legends = list(fig.legends)
    assert legends, "no figure legend"
    for legend in legends:
        box = legend.get_window_extent(renderer)
        assert not any(box.overlaps(b) for b in boxes)


def sweep_rows(names: tuple[str, ...] = ("nmpc", "inmpc")) -> list[dict[str, Any]]:
    rows = []
    for name in names:
        for s, (kp, du_max) in enumerate([(5, 50), (10, 50), (5, 100), (10, 100)]):
            rows.append(
                {"run_id": f"{name}{s}", "name": name, "kind": name, "auxiliary.kp": kp}
                | {"limits.du_max": du_max, "status": "ok", "settling_time": 10.0 + s}
                | {"max_abs_du": 40.0 + s, "u_violations": 0, "du_violations": int(s == 1)}
                | {"contraction_violations": 0}
            )
    return rows


RUN_FIGURES: list[Callable[..., Figure]] = [
    figures.footprints_figure,
    figures.states_figure,
    figures.increments_figure,
    figures.disturbance_figure,
    figures.thrusts_figure,
]


# --- formats and resolution -------------------------------------------------------------


@pytest.mark.slow  # the run figures written again (fast: test_plots.py's three PNGs)
def test_plot_runs_writes_each_format(runs: list[Trajectory], tmp_path: Path) -> None:
    # one run: the files' formats do not depend on how many runs each figure draws
    paths = figures.plot_runs(runs[2:], tmp_path, formats=("png", "pdf", "svg"), dpi=30)
    assert [p.name for p in paths] == [f"{s}.{f}" for s in STEMS for f in ("png", "pdf", "svg")]
    for path in paths:
        data = path.read_bytes()
        if path.suffix == ".pdf":
            assert data.startswith(b"%PDF")
        elif path.suffix == ".svg":
            assert ET.parse(path).getroot().tag == "{http://www.w3.org/2000/svg}svg"
        else:
            assert data.startswith(b"\x89PNG\r\n\x1a\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in paths)


@pytest.mark.slow  # draws the three figures three times
def test_dpi_sets_the_pixels_of_a_png(runs: list[Trajectory], tmp_path: Path) -> None:
    one = runs[2:]  # the figures' sizes do not depend on how many runs they draw
    figures.plot_runs(one, tmp_path / "a", dpi=40)
    figures.plot_runs(one, tmp_path / "b", dpi=80)
    assert png_size(tmp_path / "a" / "fig2_states.png") == (400, 300)  # 10 x 7.5 in
    assert png_size(tmp_path / "b" / "fig2_states.png") == (800, 600)
    paper = figures.plot_runs(one, tmp_path / "c", style="paper")  # 300 dpi by default
    assert png_size(paper[1])[0] == 1050  # 3.5 in


@pytest.mark.parametrize(
    ("options", "words"),
    [
        ({"formats": ("jpg",)}, "unknown format 'jpg'"),
        ({"formats": ()}, "none given"),
        ({"dpi": 0}, "0 is not a whole number from 20 to 1200"),
        ({"dpi": 1e9}, "is not a whole number"),
        ({"style": "papr"}, "did you mean 'paper'"),
    ],
)
def test_bad_options_are_config_errors_and_nothing_is_written(
    runs: list[Trajectory], tmp_path: Path, options: dict[str, Any], words: str
) -> None:
    with pytest.raises(ConfigError, match=re.escape(words)):
        figures.plot_runs(runs, tmp_path / "figs", **options)
    with pytest.raises(ConfigError, match=re.escape(words)):
        sweep_figures.plot_sweep(sweep_rows(), [KP, DU], tmp_path / "figs", **options)
    assert not (tmp_path / "figs").exists()


def test_format_options_split_at_commas_and_name_the_flag() -> None:
    options = FigureOptions.from_cli(["png,PDF", " svg ", "pdf"], None, None)
    assert options.formats == ("png", "pdf", "svg") and options.resolution == 150
    assert FigureOptions.from_cli(None, 600, "paper").resolution == 600
    with pytest.raises(ConfigError) as info:
        FigureOptions.from_cli(["png,tiff"], 10, "wide")
    assert [p for p, _ in info.value.problems] == ["--format", "--dpi", "--style"]


@pytest.mark.slow  # a second test that writes the sweep's figures (fast: test_sweep_figures.py)
def test_sweep_figures_in_vector_formats(tmp_path: Path) -> None:
    paths = sweep_figures.plot_sweep(sweep_rows(), [KP, DU], tmp_path, formats=("svg", "pdf"))
    names = [p.name for p in paths]
    assert names == [
        f"sweep_{m}.{f}" for m in ("settling_time", "max_abs_du") for f in ("svg", "pdf")
    ]
    assert ET.parse(paths[0]).getroot().tag.endswith("svg")
    assert paths[1].read_bytes().startswith(b"%PDF")


def test_the_default_sweep_heatmap_is_readable(tmp_path: Path) -> None:
    """It was 504 x 456 px with 8 pt cell values; now 840 x 630 px, the values at 10 pt."""
    (path, _) = sweep_figures.plot_sweep(sweep_rows(("inmpc",)), [KP, DU], tmp_path)
    width, height = png_size(path)
    assert width >= 800 and height >= 600
    fig = sweep_figures.sweep_figure(sweep_rows(("inmpc",)), [KP, DU], "settling_time", "t [s]")
    values = fig.axes[0].texts  # the cells' values
    assert [t.get_text() for t in values] == ["10", "11", "12", "13"]
    assert min(t.get_fontsize() for t in values) >= 10


# --- the paper styles ---------------------------------------------------------------------


# paper-wide is the same rules at another width: the slow tier draws it
@pytest.mark.parametrize("style", ["paper", pytest.param("paper-wide", marks=pytest.mark.slow)])
def test_paper_styles_fix_the_width_fonts_and_drop_titles(
    runs: list[Trajectory], forced: Trajectory, style: str
) -> None:
    drawn = [make([*runs[:2], forced], style=style) for make in RUN_FIGURES]
    lines = sweep_figures.sweep_figure(sweep_rows(), [KP], "settling_time", "t [s]", style)
    heat = sweep_figures.sweep_figure(sweep_rows(), [KP, DU], "max_abs_du", "|du| [N]", style)
    for fig in [*drawn, lines, heat]:
        width, height = fig.get_size_inches()
        assert width == WIDTHS[style] and height <= 9.0
        sizes = {t.get_text(): t.get_fontsize() for t in texts(fig)}
        assert min(sizes.values()) >= 8.0, sizes
        assert set(sizes.values()) == {8.0}, sizes  # every text at the style's size
        assert fig.get_suptitle() == ""
    assert drawn[0].axes[0].get_title() == ""  # no title standing in for a caption
    assert [ax.get_title() for ax in heat.axes if ax.get_title()] == ["nmpc", "inmpc"]


def test_the_default_style_keeps_its_titles(runs: list[Trajectory]) -> None:
    assert "error" in figures.states_figure(runs).get_suptitle()
    assert tuple(figures.states_figure(runs).get_size_inches()) == (10.0, 7.5)


# --- Fig. 3 and the legends ---------------------------------------------------------------


def test_fig3_gives_each_run_its_own_row_and_scale(runs: list[Trajectory]) -> None:
    fig = figures.increments_figure(runs, style="paper")
    m = runs[0].u.shape[1]
    assert len(fig.axes) == len(runs) * m
    rows = [fig.axes[j * m : (j + 1) * m] for j in range(len(runs))]
    for row, run in zip(rows, runs, strict=True):
        for ax in row:  # one run per panel: nothing drawn over it
            assert [
                ln.get_gid() for ln in ax.get_lines() if str(ln.get_gid()).startswith("run:")
            ] == [f"run:{run.name}"]
    low, high = rows[2][0].get_ylim()  # inmpc: its band fills the panel
    assert -1.5 * DU_MAX < low < -DU_MAX and DU_MAX < high < 1.5 * DU_MAX
    assert rows[1][0].get_ylim()[0] < -900.0  # nmpc's spike stays in its own row


@pytest.mark.parametrize("style", ["default", pytest.param("paper", marks=pytest.mark.slow)])
def test_legends_stand_outside_the_data(
    runs: list[Trajectory], forced: Trajectory, style: str
) -> None:
    for make in RUN_FIGURES[1:]:
        assert_legends_outside_the_axes(make([*runs[:2], forced], style=style))
    for axes in ([KP], [KP, DU]):
        assert_legends_outside_the_axes(
            sweep_figures.sweep_figure(sweep_rows(), axes, "settling_time", "t [s]", style)
        )


def test_legends_follow_the_order_of_the_runs(runs: list[Trajectory]) -> None:
    order = [runs[2], runs[0], runs[1]]  # inmpc, pd, nmpc
    names = [r.name for r in order]
    for make in (figures.states_figure, figures.increments_figure):
        (legend,) = make(order).legends
        assert [t.get_text() for t in legend.get_texts()][:3] == names
    (legend,) = [a.get_legend() for a in figures.footprints_figure(order).axes]
    assert [t.get_text() for t in legend.get_texts()][:3] == names


# --- the commands -------------------------------------------------------------------------


@pytest.fixture
def run_folder(tmp_path: Path) -> Path:
    folder = tmp_path / "runs"
    for name in ("pd", "inmpc"):
        write_run(golden(name), folder / f"{name}.h5")
    return folder


@pytest.mark.slow  # the formats are test_plot_runs_writes_each_format's; the command's flags here
def test_plot_writes_vector_files(run_folder: Path) -> None:
    result = invoke("plot", run_folder, "--format", "pdf", "--format", "svg", "--style", "paper")
    assert result.exit_code == 0, result.output
    for stem in STEMS:
        assert (run_folder / f"{stem}.pdf").read_bytes().startswith(b"%PDF")
        assert ET.parse(run_folder / f"{stem}.svg").getroot().tag.endswith("svg")
    assert not list(run_folder.glob("*.png"))


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--format", "png,jpg"], "--format: unknown format 'jpg' (did you mean 'png'?)"),
        (["--dpi", "5"], "--dpi: 5 is not a whole number from 20 to 1200"),
        (["--style", "journal"], "--style: unknown style 'journal'"),
    ],
)
def test_bad_figure_options_are_refused_before_any_work(
    run_folder: Path, tmp_path: Path, args: list[str], message: str
) -> None:
    assert_clean_error(invoke("plot", run_folder, *args), message)
    assert sorted(p.name for p in run_folder.iterdir()) == ["inmpc.h5", "pd.h5"]
    out = tmp_path / "never"
    assert_clean_error(invoke("run", CONFIGS / "smoke.yaml", "--out", out, *args), message)
    sweep = ["sweep", CONFIGS / "paper-sweep.yaml", "--out", out]
    assert_clean_error(invoke(*sweep, *args), message)
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--label", "limits.du_max"], "--label: 'limits.du_max' is not KEY=TEXT"),
        (["--tick-format", ".2q"], "--tick-format: '.2q' is not a format spec for numbers"),
    ],
)
def test_bad_sweep_figure_options_are_refused_before_any_work(
    run_folder: Path, tmp_path: Path, args: list[str], message: str
) -> None:
    assert_clean_error(invoke("plot", run_folder, *args), message)
    assert sorted(p.name for p in run_folder.iterdir()) == ["inmpc.h5", "pd.h5"]
    out = tmp_path / "never"
    assert_clean_error(invoke("sweep", CONFIGS / "paper-sweep.yaml", "--out", out, *args), message)
    assert not out.exists()


def test_run_and_plot_draw_the_runs_in_the_config_order(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Entries that are not in alphabetical order keep their order when redrawn."""
    names = ["zulu", "alpha", "mike"]
    config = tmp_path / "order.yaml"
    text = (CONFIGS / "smoke.yaml").read_text(encoding="utf-8").split("controllers:")[0]
    entries = "".join(f"  - {{kind: pd, name: {n}}}\n" for n in names)
    config.write_text(f"{text}controllers:\n{entries}", encoding="utf-8")
    drawn: list[list[str]] = []

    def spy(runs: list[Trajectory], *args: Any, **kwargs: Any) -> list[Path]:
        drawn.append([r.name for r in runs])  # the order given; the legends keep it (above)
        return []

    monkeypatch.setattr(figures, "plot_runs", spy)
    out = tmp_path / "out"
    ran = invoke("run", config, "--out", out, "--set", "duration=0.3", "--dpi", "30")
    assert ran.exit_code == 0, ran.output
    assert invoke("plot", out, "--dpi", "30").exit_code == 0
    assert drawn == [names, names]
    with (out / "summary.csv").open(newline="", encoding="utf-8") as f:
        assert [row["name"] for row in csv.DictReader(f)] == names
    (out / "summary.csv").unlink()  # without the folder's index: by file name
    assert invoke("plot", out, "--dpi", "30").exit_code == 0
    assert drawn[-1] == sorted(names)


# --- the guide ----------------------------------------------------------------------------


def test_the_guide_lists_every_figure_function() -> None:
    guide = (ROOT / "docs" / "how-to" / "figures.md").read_text(encoding="utf-8")
    public = [n for n in figures.__all__ if callable(getattr(figures, n))]
    public += ["plot_sweep", "sweep_figure", "FigureOptions"]
    assert [n for n in public if f"`{n}" not in guide] == []


@pytest.mark.slow  # docs/figures.md's example, at 600 dpi
def test_the_guide_example_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    guide = (ROOT / "docs" / "how-to" / "figures.md").read_text(encoding="utf-8")
    (code,) = re.findall(r"```python\n(.*?)```", guide, flags=re.DOTALL)
    for name in ("inmpc", "pd"):  # a folder sorted otherwise than the legend order
        write_run(golden(name), tmp_path / "results" / "smoke" / f"{name}.h5")
    monkeypatch.chdir(tmp_path)
    scope: dict[str, Any] = {}
    exec(compile(code, "docs/how-to/figures.md", "exec"), scope)
    assert [p.name for p in scope["written"]] == [f"{s}.{f}" for s in STEMS for f in ("pdf", "png")]
    assert [r.name for r in scope["runs"]] == ["pd", "inmpc"]
    assert png_size(tmp_path / "paper-figures" / "fig1_footprints.png")[0] == 3.5 * 600
    assert (tmp_path / "fig3_wide.pdf").read_bytes().startswith(b"%PDF")
