"""The ``auvdp`` command line: a thin Typer layer over :mod:`auvdp_cli.api`."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any, Optional

import typer
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.text import Text

from auvdp_cli import __version__
from auvdp_cli.atomic import output_folder
from auvdp_cli.cli import tables
from auvdp_cli.errors import AuvdpError
from auvdp_cli.experiment import interrupt
from auvdp_cli.scenario.schema import Scenario
from auvdp_cli.viz.options import FigureOptions

app = typer.Typer(
    name="auvdp",
    help="Dynamic positioning of AUVs with Lyapunov-based NMPC (Shen and Shi).",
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

PlotsOpt = Annotated[bool, typer.Option("--plots/--no-plots", help="Draw the figures.")]
FormatOpt = Annotated[
    Optional[list[str]],
    typer.Option(
        "--format",
        help="Figure file formats: png, pdf, svg; comma-separated or repeated (default: png).",
    ),
]
DpiOpt = Annotated[
    Optional[int],
    typer.Option("--dpi", help="Resolution of PNG figures (default: 150; 300 for paper styles)."),
]
StyleOpt = Annotated[
    str,
    typer.Option(
        "--style",
        help="Figure look: default, paper (3.5 in, one column) or paper-wide (7 in).",
    ),
]


def _scenario(config: Path, overrides: list[str] | None, only: list[str] | None) -> Scenario:
    """The scenario of a command: the file, its --set overrides, its --only subset."""
    from auvdp_cli.scenario.load import load_scenario

    scenario = load_scenario(config, overrides or [])
    return scenario.only(only) if only else scenario


@contextmanager
def _reported() -> Iterator[None]:
    """Turn the tool's own errors into one line per problem and exit code 2, and Ctrl-C or
    SIGTERM into exit code 130 (also one that arrived where it could not be raised)."""
    interrupt.clear()
    try:
        with interrupt.on_sigterm():
            yield
            if interrupt.pending():
                raise KeyboardInterrupt
    except AuvdpError as exc:
        for line in str(exc).splitlines():
            errors.print(Text.assemble(("error: ", "bold red"), line))
        raise typer.Exit(exc.exit_code) from None
    except KeyboardInterrupt:
        interrupt.clear()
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
    """Dynamic positioning of AUVs with Lyapunov-based NMPC."""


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
    plots: PlotsOpt = True,
    formats: FormatOpt = None,
    dpi: DpiOpt = None,
    style: StyleOpt = "default",
) -> None:
    """Run the closed loops of a scenario: HDF5 logs, summary.csv and the paper's figures."""
    from auvdp_cli import api

    with _reported():
        figure_options = FigureOptions.from_cli(formats, dpi, style)
        scenario = _scenario(config, overrides, only)
        out_dir = output_folder(out if out is not None else Path("results") / scenario.name)
        if not force:
            api.refuse_foreign_results(scenario, out_dir)
        _warn(api.condition_warnings(scenario))
        with _progress() as advance:
            runs = api.run_scenario(
                scenario,
                out_dir,
                force=force,
                plots=plots,
                progress=advance,
                figures=figure_options,
            )
        console.print(tables.summary_table(runs, title=f"{scenario.name}: {out_dir}"))
        figures = ""
        if plots:
            from auvdp_cli.viz.figures import has_disturbance

            figures = f" and {4 if has_disturbance(runs) else 3} figures"
        console.print(f"wrote {len(runs)} run files, summary.csv{figures} to {out_dir}/")


@app.command()
def sweep(
    config: ConfigArg,
    grid: Annotated[
        Optional[list[str]],
        typer.Option(
            "--grid",
            "-g",
            help="Swept key and values: KEY=V1,V2,... or KEY=a:b:step "
            "or KEY=linspace(a,b,n) (repeatable: Cartesian product).",
        ),
    ] = None,
    zipped: Annotated[
        Optional[list[str]],
        typer.Option(
            "--zip",
            "-z",
            help="Keys that move together, one axis: KEY=V1,V2,... "
            "(repeatable, same number of values each; replaces the YAML zip group).",
        ),
    ] = None,
    overrides: SetOpt = None,
    only: OnlyOpt = None,
    workers: Annotated[
        Optional[int], typer.Option("--workers", "-w", min=1, help="Processes [default: CPUs].")
    ] = None,
    executor: Annotated[
        str, typer.Option("--executor", "-e", help="local (processes) or dask.")
    ] = "local",
    scheduler: Annotated[
        Optional[str],
        typer.Option("--scheduler", help="Dask scheduler address [default: a LocalCluster]."),
    ] = None,
    out: Annotated[
        Optional[Path], typer.Option("--out", "-o", help="Folder [default: results/NAME-sweep].")
    ] = None,
    force: Annotated[
        bool,
        typer.Option("--force", help="Start --out afresh if it holds another study (or no sweep)."),
    ] = False,
    plots: PlotsOpt = True,
    formats: FormatOpt = None,
    dpi: DpiOpt = None,
    style: StyleOpt = "default",
) -> None:
    """Run a parameter study: every point of the grids for every controller, resumable."""
    from auvdp_cli import api

    with _reported():
        figure_options = FigureOptions.from_cli(formats, dpi, style)
        scenario = _scenario(config, overrides, only)
        out_dir = output_folder(
            out if out is not None else Path("results") / f"{scenario.name}-sweep"
        )
        _warn(api.sweep_warnings(scenario, grid or [], zipped or []))
        for note in api.sweep_notes(scenario, grid or [], zipped or []):
            errors.print(Text.assemble(("note: ", "yellow"), note))
        with _sweep_progress() as advance:
            rows = api.sweep_scenario(
                scenario,
                out_dir,
                grids=grid or [],
                zips=zipped or [],
                executor=executor,
                workers=workers,
                scheduler=scheduler,
                plots=plots,
                progress=advance,
                force=force,
                notify=console.print,
                figures=figure_options,
            )
        console.print(tables.sweep_table(rows))
        failed = sum(1 for r in rows if r["status"] != "ok")
        console.print(f"{len(rows)} runs ({failed} not ok): {out_dir}/summary.csv, runs/")


@app.command()
def check(
    path: Annotated[
        Path,
        typer.Argument(
            help="A scenario YAML, or a finished run or sweep folder.", show_default=False
        ),
    ],
    overrides: SetOpt = None,
    as_json: Annotated[bool, typer.Option("--json", help="One JSON object on stdout.")] = False,
    bound: Annotated[
        bool, typer.Option("--bound", help="Also solve the minimum-time problem.")
    ] = False,
) -> None:
    """The paper's feasibility and stability conditions for a scenario (a report: exit 0
    whether they hold or not), or what the runs of a folder measured against them."""
    from auvdp_cli import api

    with _reported():
        if path.is_dir():
            rows = api.check_folder(path)
            if as_json:
                _print_json([r.to_json_dict() for r in rows])
            else:
                console.print(tables.runs_check_table(rows))
            return
        report = api.check(_scenario(path, overrides, None), bound=bound)
        if as_json:
            _print_json(report)
            return
        console.print(tables.quantities_table(report))
        console.print(tables.conditions_table(report))


def _warn(lines: Sequence[str]) -> None:
    for line in lines:
        errors.print(Text.assemble(("warning: ", "yellow"), line))


def _print_json(data: Any) -> None:
    import json

    console.out(json.dumps(data, indent=2, allow_nan=True), highlight=False)


@app.command()
def bench(
    config: Annotated[Path, typer.Argument(help="Scenario YAML.")] = Path("configs/paper.yaml"),
    as_json: Annotated[bool, typer.Option("--json", help="One JSON object on stdout.")] = False,
    sweep: Annotated[
        bool, typer.Option("--sweep/--no-sweep", help="Also time 8 sweep runs on 1 and 2 workers.")
    ] = False,
    backends: Annotated[
        Optional[list[str]], typer.Option("--backend", help="Only this backend (repeatable).")
    ] = None,
    horizons: Annotated[
        str, typer.Option("--horizons", help="Horizons N of the scaling table, comma-separated.")
    ] = "5,10,20,40",
) -> None:
    """Per-step solve times of each NMPC backend on a scenario, side by side, and the
    horizon scaling (timing lives here, never in the tests)."""
    from auvdp_cli.bench.solvers import format_bench, run_bench
    from auvdp_cli.bench.sweep import format_speedup, parallel_speedup
    from auvdp_cli.control.nlp.backends import BACKENDS

    with _reported():
        if not config.exists():
            raise AuvdpError(f"{config}: file not found")
        try:
            ns = [int(n) for n in horizons.split(",")]
        except ValueError:
            raise AuvdpError(
                f"--horizons: expected whole numbers like 5,10,20, got {horizons!r}"
            ) from None
        unknown = [b for b in backends or [] if b not in BACKENDS]
        if unknown:
            raise AuvdpError(f"--backend: unknown {', '.join(unknown)}; use {', '.join(BACKENDS)}")
        result = run_bench(str(config), backends, ns)
        if sweep:
            result.sweep = parallel_speedup()
        if as_json:
            _print_json(result.to_json_dict())
            return
        console.out(format_bench(result), highlight=False)
        if result.sweep is not None:
            console.out(format_speedup(result.sweep), highlight=False)


@app.command()
def plot(
    path: Annotated[
        Path, typer.Argument(help="A run folder, or a folder of them (e.g. results/).")
    ],
    formats: FormatOpt = None,
    dpi: DpiOpt = None,
    style: StyleOpt = "default",
) -> None:
    """Redraw the figures of run and sweep folders from their HDF5 files alone."""
    from auvdp_cli import api

    with _reported():
        figure_options = FigureOptions.from_cli(formats, dpi, style)
        for folder, written in api.redraw(path, figure_options):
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


@contextmanager
def _sweep_progress() -> Iterator[Callable[[int, int, int], None]]:
    """One bar for the sweep: runs done / total, failures, ETA."""
    bar = Progress(
        TextColumn("sweep"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[failed]}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=console,
        transient=not sys.stdout.isatty(),
    )
    task = bar.add_task("sweep", total=None, failed="")

    def advance(done: int, total: int, failed: int) -> None:
        bar.update(task, completed=done, total=total, failed=f"{failed} failed" if failed else "")

    with bar:
        yield advance
