"""The ``auvdp`` command line: a thin Typer layer over :mod:`auvdp_cli.api`."""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich import box
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
)
from rich.table import Table
from rich.text import Text

from auvdp_cli import __version__
from auvdp_cli.errors import AuvdpError
from auvdp_cli.trajectory import Trajectory

app = typer.Typer(
    name="auvdp",
    help="Dynamic positioning of the Falcon AUV with Lyapunov-based NMPC (Shen and Shi).",
    context_settings={"help_option_names": ["-h", "--help"]},
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
# Logs and CI pipes get a width that fits the summary table; terminals keep their own.
# User text (paths, names, values) is never read as rich markup.
_WIDTH = {} if sys.stdout.isatty() else {"width": 120}
console = Console(markup=False, highlight=False, **_WIDTH)  # type: ignore[arg-type]
errors = Console(stderr=True, markup=False, highlight=False, **_WIDTH)  # type: ignore[arg-type]

ConfigArg = Annotated[
    Path, typer.Argument(help="Scenario YAML file, e.g. configs/paper.yaml.", show_default=False)
]
SetOpt = Annotated[
    Optional[list[str]],
    typer.Option("--set", "-s", help="Override a key by dotted path: KEY=VALUE (YAML value)."),
]
OnlyOpt = Annotated[
    Optional[list[str]], typer.Option("--only", help="Run only this controller (repeatable).")
]


@contextmanager
def _reported() -> Iterator[None]:
    """Turn the tool's own errors into one line per problem and exit code 2."""
    try:
        yield
    except AuvdpError as exc:
        for line in str(exc).splitlines():
            errors.print(Text.assemble(("error: ", "bold red"), line))
        raise typer.Exit(exc.exit_code) from None
    except KeyboardInterrupt:
        errors.print("interrupted: finished run files are kept")
        raise typer.Exit(130) from None


def _version(value: bool) -> None:
    if value:
        console.print(f"auvdp {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Show version.")
    ] = False,
) -> None:
    """Dynamic positioning of the Falcon AUV with Lyapunov-based NMPC."""


@app.command()
def run(
    config: ConfigArg,
    out: Annotated[
        Optional[Path], typer.Option("--out", "-o", help="Output folder [default: results/NAME].")
    ] = None,
    overrides: SetOpt = None,
    only: OnlyOpt = None,
    force: Annotated[
        bool, typer.Option("--force", help="Replace results of another scenario in --out.")
    ] = False,
    plots: Annotated[bool, typer.Option("--plots/--no-plots", help="Draw the figures.")] = True,
) -> None:
    """Run the closed loops of a scenario: HDF5 logs, summary.csv and the paper's figures."""
    from auvdp_cli import api

    with _reported():
        scenario = api.load_scenario(config, overrides or [])
        if only:
            scenario = scenario.only(only)
        out_dir = out if out is not None else Path("results") / scenario.name
        with _progress() as advance:
            runs = api.run_scenario(scenario, out_dir, force=force, plots=plots, progress=advance)
        console.print(summary_table(runs, title=f"{scenario.name}: {out_dir}"))
        console.print(
            f"wrote {len(runs)} run files, summary.csv"
            f"{' and 3 figures' if plots else ''} to {out_dir}/"
        )


@app.command()
def plot(
    path: Annotated[
        Path, typer.Argument(help="A run folder, or a folder of them (e.g. results/).")
    ],
) -> None:
    """Redraw the figures of run folders from their HDF5 files alone."""
    from auvdp_cli.plots import plot_runs
    from auvdp_cli.store import read_runs, run_files

    with _reported():
        if not path.is_dir():
            raise AuvdpError(f"{path}: no such folder")
        folders = sorted({p.parent for p in path.rglob("*.h5") if run_files(p.parent)})
        if not folders:
            raise AuvdpError(f"{path}: no run files (*.h5) in it or below it")
        for folder in folders:
            written = plot_runs(read_runs(folder), folder)
            console.print(f"{folder}/: {', '.join(p.name for p in written)}")


@contextmanager
def _progress() -> Iterator[Callable[[str, int, int], None]]:
    """A progress bar per controller; yields the api's progress callback."""
    bar = Progress(
        TextColumn("{task.description:>8}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
        transient=not sys.stdout.isatty(),
    )
    tasks: dict[str, TaskID] = {}

    def advance(name: str, k: int, total: int) -> None:
        if name not in tasks:
            tasks[name] = bar.add_task(name, total=total)
        bar.update(tasks[name], completed=k)

    with bar:
        yield advance


def summary_table(runs: Sequence[Trajectory], title: str = "") -> Table:
    """The runs' main metrics as a rich table."""
    table = Table(title=title, box=box.SIMPLE_HEAD, pad_edge=False)
    columns = [
        ("run", None),
        ("kind", None),
        ("status", None),
        ("settle s", "settling_time"),
        ("IAE m·s", "iae"),
        ("max|u| N", "max_abs_u"),
        ("max|Δu| N", "max_abs_du"),
        ("fallback", "fallbacks"),
        ("Δu>max", "du_violations"),
        ("solve ms", "solve_time_median"),
    ]
    for header, key in columns:
        table.add_column(header, justify="left" if key is None else "right")
    for r in runs:
        cells = [r.name, r.controller, r.status]
        for _, key in columns[3:]:
            value = r.metrics.get(key, float("nan"))  # type: ignore[arg-type]
            cells.append(_fmt(1e3 * value if key == "solve_time_median" else value))
        table.add_row(*cells)
    return table


def _fmt(value: float) -> str:
    if isinstance(value, int):
        return str(value)
    return "-" if math.isnan(value) else f"{value:.3g}" if abs(value) < 1e4 else f"{value:.0f}"
