"""The ``auvdp`` command line: a thin Typer layer over :mod:`auvdp_cli.api`.

Each command imports the api (CasADi, numpy, h5py, pydantic) in its body, and matplotlib
only when it draws, so that ``auvdp --version``, ``--help`` and shell completion start at
once. ``--quiet`` and ``--verbose`` belong to the commands that report progress (run,
sweep, plot), written after the command like its other options.
"""

from __future__ import annotations

import atexit
import gc
import shlex
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal, Optional

import typer
from typer.core import TyperGroup

from auvdp_cli import __version__
from auvdp_cli.atomic import output_folder
from auvdp_cli.cli import configs, tables
from auvdp_cli.cli.command import (
    Command,
    ConfigArg,
    DpiOpt,
    FormatOpt,
    JsonOpt,
    LabelOpt,
    OnlyOpt,
    PlotsOpt,
    QuietOpt,
    SetOpt,
    StyleOpt,
    TickFormatOpt,
    VerboseOpt,
    group,
)
from auvdp_cli.cli.output import Output, session
from auvdp_cli.cli.shipped import complete, resolve
from auvdp_cli.errors import AuvdpError
from auvdp_cli.timing import phase
from auvdp_cli.viz.options import FigureOptions

if TYPE_CHECKING:
    from auvdp_cli.scenario.schema import Scenario


class _Auvdp(TyperGroup):
    """The command group, which answers a sweep rerun with nothing to do from its words
    (:func:`_replay_sweep`) before it converts any value: Typer converts them with pydantic,
    whose import alone takes longer than that answer."""

    def parse_args(self, ctx: Any, args: list[str]) -> list[str]:
        if args[:1] == ["sweep"] and not ctx.resilient_parsing:  # not while completing
            _replay_sweep(self.get_command(ctx, "sweep"), ctx, args[1:])
        return super().parse_args(ctx, args)


app = group(
    "auvdp",
    help="Dynamic positioning of AUVs with Lyapunov-based NMPC (Shen and Shi).",
    no_args_is_help=True,
    add_completion=True,
    pretty_exceptions_enable=False,
    cls=_Auvdp,
)
app.add_typer(configs.app)

# At exit the interpreter's last garbage collections walk every object the libraries made
# (some 56,000 after a run: pydantic's validators, Typer's commands, CasADi's functions),
# to free memory that the operating system takes back anyway: 0.1 to 0.2 s of a command's
# wall time. Frozen (gc.freeze), they are left to it. atexit calls this last, after the
# handlers registered later (the cache's temporary folder, the sweep's workers).
atexit.register(gc.freeze)


def _scenario(config: str, overrides: list[str] | None, only: list[str] | None) -> Scenario:
    """The scenario of a command: the file (or shipped name), its --set overrides, its
    --only subset."""
    from auvdp_cli.scenario.load import load_scenario

    scenario = load_scenario(resolve(config), overrides or [])
    return scenario.only(only) if only else scenario


def _folder(out: Path | None, default: str) -> Path:
    """The output folder, ``--out`` or ``results/<default>``, checked before any work."""
    return output_folder(out if out is not None else Path("results") / default)


def _warn_conditions(
    output: Output,
    which: str,
    cost: str,
    config: str,
    overrides: list[str] | None,
    where: str = "",
) -> None:
    """One warning line: which of the paper's conditions fail, what that costs, and the
    ``auvdp check`` command that says why and how to fix them (``where``: at which point of
    a sweep, e.g. "the first")."""
    sets = [a for item in overrides or [] for a in ("--set", item)]
    check = shlex.join(["auvdp", "check", config, *sets])
    at = f" at {where} point where they fail" if where else ""
    output.warn(
        f"the paper's conditions {which} do not hold, so {cost}; why, and how to fix them"
        f"{at}: {check}"
    )


def _version(value: bool) -> None:
    if value:
        typer.echo(f"auvdp {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Show version.")
    ] = False,
) -> None:
    """Dynamic positioning of AUVs with Lyapunov-based NMPC."""


@app.command(
    cls=Command, short_help="Run a scenario's closed loops: run files, summary and figures."
)
def run(
    config: ConfigArg,
    out: Annotated[
        Optional[Path],
        typer.Option(
            "--out", "-o", metavar="DIR", help="Output folder.", show_default="results/NAME"
        ),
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
    as_json: JsonOpt = False,
    quiet: QuietOpt = False,
    verbose: VerboseOpt = False,
) -> None:
    """Run the closed loops of a scenario: HDF5 logs, summary.csv and the paper's figures."""
    with session(quiet, verbose, as_json) as (output, seconds):
        figure_options = FigureOptions.from_cli(formats, dpi, style)
        with phase(seconds, "imports"):
            from auvdp_cli import api
        with phase(seconds, "scenario and conditions"):
            scenario = _scenario(config, overrides, only)
            out_dir = _folder(out, scenario.name)
            if not force:
                api.refuse_foreign_results(scenario, out_dir)
            failing = api.failing_conditions(scenario)
        if failing:
            cost = api.consequences(failing)
            _warn_conditions(output, ", ".join(failing), cost, config, overrides)
        with output.run_progress() as advance:
            runs = api.run_scenario(
                scenario,
                out_dir,
                force=force,
                plots=plots,
                progress=advance,
                figures=figure_options,
                timings=seconds,
            )
        if as_json:
            output.json({"out": str(out_dir), "runs": api.summary_rows(runs)})
        output.result(tables.summary_table(runs, f"{scenario.name}: {out_dir}", out_dir))
        for warning, line in api.increment_verdicts(scenario, runs):
            (output.warn if warning else output.note)(line)
        if any(r.metrics.get("time_bound") == 0 for r in runs):
            output.note(
                "settling_ratio is not defined (NaN): the vehicle starts at rest at its target, "
                "so the minimum-time bound is 0"
            )
        figures = ""
        if plots:
            from auvdp_cli.viz.figures import figure_stems

            figures = f" and {len(figure_stems(runs))} figures"
        output.closing(f"wrote {len(runs)} run files, summary.csv{figures} to {out_dir}/")


@app.command(cls=Command, short_help="Run a parameter study over grids of keys (resumable).")
def sweep(
    ctx: typer.Context,
    config: ConfigArg,
    grid: Annotated[
        Optional[list[str]],
        typer.Option(
            "--grid",
            "-g",
            metavar="KEY=VALUES",
            help="Swept key and values: KEY=V1,V2,... or KEY=a:b:step "
            "or KEY=linspace(a,b,n) (repeatable: Cartesian product).",
            show_default=False,
        ),
    ] = None,
    zipped: Annotated[
        Optional[list[str]],
        typer.Option(
            "--zip",
            "-z",
            metavar="KEY=VALUES",
            help="Keys that move together, one axis: KEY=V1,V2,... "
            "(repeatable, same number of values each; replaces the YAML zip group).",
            show_default=False,
        ),
    ] = None,
    overrides: SetOpt = None,
    only: OnlyOpt = None,
    workers: Annotated[
        Optional[int],
        typer.Option("--workers", "-w", metavar="N", min=1, help="Processes.", show_default="CPUs"),
    ] = None,
    executor: Annotated[
        Literal["local", "dask"],
        typer.Option(
            "--executor",
            "-e",
            metavar="[local|dask]",
            help="Where the runs go: local processes, or a Dask cluster.",
        ),
    ] = "local",
    scheduler: Annotated[
        Optional[str],
        typer.Option(
            "--scheduler",
            metavar="ADDRESS",
            help="Dask scheduler address, e.g. tcp://head-node:8786.",
            show_default="a LocalCluster",
        ),
    ] = None,
    out: Annotated[
        Optional[Path],
        typer.Option(
            "--out", "-o", metavar="DIR", help="Folder.", show_default="results/NAME-sweep"
        ),
    ] = None,
    force: Annotated[
        bool,
        typer.Option("--force", help="Start --out afresh if it holds another study (or no sweep)."),
    ] = False,
    plots: PlotsOpt = True,
    formats: FormatOpt = None,
    dpi: DpiOpt = None,
    style: StyleOpt = "default",
    labels: LabelOpt = None,
    tick_format: TickFormatOpt = None,
    as_json: JsonOpt = False,
    quiet: QuietOpt = False,
    verbose: VerboseOpt = False,
) -> None:
    """Run a parameter study: every point of the grids for every controller, resumable."""
    from auvdp_cli.cli import replay  # its hashing: only for a sweep

    stamp = "" if force else ctx.meta.get(_REPLAY_KEY, "")  # see _replay_sweep
    with session(quiet, verbose, as_json) as (output, seconds):
        figure_options = FigureOptions.from_cli(formats, dpi, style, labels, tick_format)
        with phase(seconds, "imports"):
            from auvdp_cli import api
        with phase(seconds, "scenario, plan and conditions"):
            scenario = _scenario(config, overrides, only)
            out_dir = _folder(out, f"{scenario.name}-sweep")
            failing = api.sweep_failures(scenario, grid or [], zipped or [])
            notes = api.sweep_notes(scenario, grid or [], zipped or [])
        answer: dict[str, Any] = {"warning": None, "notes": notes}
        if failing:
            where = ", ".join(f"{eq} at {n} of {runs} runs" for eq, n, runs in failing)
            cost = api.consequences([eq for eq, _, _ in failing])
            at = api.first_failing_point(scenario, grid or [], zipped or [])
            answer["warning"] = [where, cost, at]
        _print_sweep(output, config, overrides, answer)
        with phase(seconds, "runs, bound, files and figures"), output.sweep_progress() as advance:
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
                notify=output.note,
                figures=figure_options,
            )
        answer |= {"out": str(out_dir), "rows": rows}
        _print_sweep(output, config, overrides, answer, as_json)
        if stamp and all((out_dir / "runs" / f"{r['run_id']}.h5").is_file() for r in rows):
            replay.save(out_dir, stamp, answer)


#: Where the group leaves a sweep's replay key for the command (in the context's meta).
_REPLAY_KEY = "auvdp.sweep-replay"
#: The parameters of a sweep that its answer follows from, beside its scenario file's
#: bytes: not those of how it runs (--workers, --executor, --scheduler) or prints.
_REPLAY_OPTIONS = (
    "config", "grid", "zipped", "overrides", "only", "out", "plots", "formats", "dpi",
    "style", "labels", "tick_format",
)  # fmt: skip


def _replay_sweep(command: Any, ctx: Any, words: list[str]) -> None:
    """Answer ``auvdp sweep WORDS`` from its folder's record when it has nothing to do, and
    exit; else leave its replay key in ``ctx.meta`` (for :func:`sweep` to record its
    answer under) and return. The words are only split into options by click's parser,
    not converted (the key follows them as written: ``--out x`` and ``--out ./x`` are two
    keys); words that do not parse, ``--force`` and ``--help`` replay nothing."""
    from auvdp_cli.cli import replay

    parser = command.make_parser(command.context_class(command, info_name="sweep", parent=ctx))
    try:
        options, _, _ = parser.parse_args(args=list(words))
    except typer.TyperException:  # a usage error: the usual path says what is wrong
        return
    config = options.get("config")
    if not isinstance(config, str) or options.get("force") or options.get("help"):
        return
    keyed = {name: options.get(name) for name in _REPLAY_OPTIONS} | {"cwd": str(Path.cwd())}
    stamp = _replay_key(config, keyed)
    ctx.meta[_REPLAY_KEY] = stamp
    out, overrides = options.get("out"), options.get("overrides")
    known = _replay_folder(None if out is None else Path(out), config, overrides)
    recorded = replay.load(known, stamp) if known is not None and stamp else None
    if recorded is None:
        return
    flags = [bool(options.get(name)) for name in ("quiet", "verbose", "as_json")]
    with session(*flags) as (output, _):
        _print_sweep(output, config, overrides, recorded, flags[2], done=True)
    raise typer.Exit()


def _replay_key(config: str, options: dict[str, Any]) -> str:
    """The replay key of the sweep, "" (no replay) when its scenario file cannot be read:
    the usual path then says why, in its own words."""
    from auvdp_cli.cli import replay

    try:
        return replay.key(resolve(config), options)
    except (OSError, AuvdpError):
        return ""


def _replay_folder(out: Path | None, config: str, overrides: list[str] | None) -> Path | None:
    """The folder of a sweep before its scenario is loaded: ``--out``, or the scenario's
    name read from its file's first ``name:`` line (None when an override may change it)."""
    if out is not None:
        return out
    if any(item.startswith("name=") for item in overrides or []):
        return None
    try:
        lines = resolve(config).read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError, AuvdpError):
        return None
    names = [line[5:].split("#")[0].strip() for line in lines if line.startswith("name:")]
    return Path("results") / f"{names[0]}-sweep" if len(names) == 1 and names[0] else None


def _print_sweep(
    output: Output,
    config: str,
    overrides: list[str] | None,
    answer: dict[str, Any],
    as_json: bool = False,
    done: bool = False,
) -> None:
    """What a sweep prints: before the runs (``answer`` without rows) the conditions'
    warning and the notes; after them the rows (and, for a rerun answered from the
    folder's record, ``done``, both and the line that there is nothing to run)."""
    if "rows" not in answer or done:
        if answer["warning"]:
            where, cost, at = answer["warning"]
            _warn_conditions(output, where, cost, config, [*(overrides or []), *at], "the first")
        for note in answer["notes"]:
            output.note(note)
    if "rows" not in answer:
        return
    rows, out_dir = answer["rows"], answer["out"]
    if done:
        output.note(f"{len(rows)} of {len(rows)} runs already done, nothing to run")
    if as_json:
        output.json({"out": out_dir, "runs": rows})
    output.result(tables.sweep_table(rows))
    failed = sum(1 for r in rows if r["status"] != "ok")
    output.closing(f"{len(rows)} runs ({failed} not ok): {out_dir}/summary.csv, runs/")


@app.command(
    cls=Command, short_help="The paper's conditions for a scenario, or what runs measured."
)
def check(
    path: Annotated[
        str,
        typer.Argument(
            metavar="PATH",
            help="A scenario YAML (or a shipped scenario's name), or a finished run or sweep "
            "folder.",
            autocompletion=complete,
            show_default=False,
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
    with session(as_json=as_json) as (output, _):
        from auvdp_cli import api

        if Path(path).is_dir():
            rows = api.check_folder(path)
            if as_json:
                output.json([r.to_json_dict() for r in rows])
            else:
                output.result(tables.runs_check_table(rows))
                for r in rows:
                    if not r.theory:
                        output.note(f"{r.name}: no theory conditions known for kind {r.kind!r}")
            return
        report = api.check(_scenario(path, overrides, None), bound=bound)
        if as_json:
            output.json(report)
            return
        output.result(tables.quantities_table(report))
        output.result(tables.conditions_table(report))
        output.lines(tables.fix_lines(report["fix"], report["quantities"]))


@app.command(cls=Command, short_help="Solve times of the NMPC backends, and their horizon scaling.")
def bench(
    config: Annotated[
        str,
        typer.Argument(
            metavar="CONFIG",
            help="A scenario YAML, or the name of a shipped one.",
            autocompletion=complete,
        ),
    ] = "paper",
    overrides: SetOpt = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="One JSON object on stdout: every measured number.")
    ] = False,
    verbose: Annotated[
        bool,
        typer.Option(
            "--verbose",
            "-v",
            help="Every column (wide): percentiles, first step, iterations, cost J, build "
            "times, constraint residuals and each horizon's row.",
        ),
    ] = False,
    sweep: Annotated[
        bool,
        typer.Option(
            "--sweep/--no-sweep", help="Also time 8 runs of the paper-sweep on 1 and 2 workers."
        ),
    ] = False,
    backends: Annotated[
        Optional[list[str]],
        typer.Option(
            "--backend", metavar="NAME", help="Only this backend (repeatable).", show_default=False
        ),
    ] = None,
    horizons: Annotated[
        str,
        typer.Option("--horizons", metavar="N,N,...", help="Horizons N of the scaling table."),
    ] = "5,10,20,40",
    peers: Annotated[
        Optional[list[str]],
        typer.Option(
            "--peer",
            metavar="NAME",
            help="Also acados as a peer: acados-rti or acados-sqp (repeatable; needs "
            "`make acados`). --backend takes these names too.",
            show_default=False,
        ),
    ] = None,
    peer_options: Annotated[
        Optional[list[str]],
        typer.Option(
            "--peer-option",
            metavar="KEY=VALUE",
            help="An option of the acados peer, e.g. shift=true, cond_N=5, max_iter=50 "
            "(repeatable; see docs/how-to/acados-peer.md).",
            show_default=False,
        ),
    ] = None,
    cold_cache: Annotated[
        bool,
        typer.Option(
            "--cold-cache",
            help="Build every controller on an empty compiled-code cache of its own, so that "
            "the build column is the cold build time (sqp at N = 40 takes minutes).",
        ),
    ] = False,
    repeat: Annotated[
        int,
        typer.Option(
            "--repeat",
            metavar="R",
            min=1,
            help="Run each closed loop R times; each step's time is the smallest of the R "
            "(the same computation each time: what the machine added to one loop drops out).",
        ),
    ] = 1,
) -> None:
    """Per-step solve times of each NMPC backend on a scenario, side by side, and the
    horizon scaling (timing lives here, never in the tests): a table of 80 columns with
    its legend; -v every column, --json every number."""
    with session(as_json=as_json) as (output, _):
        from auvdp_cli.bench.peer import PEERS, add_peers, parse_options, peer_python
        from auvdp_cli.bench.solvers import format_bench, run_bench
        from auvdp_cli.bench.sweep import format_speedup, parallel_speedup
        from auvdp_cli.cli import bench_tables
        from auvdp_cli.control.nlp.backends import BACKENDS

        path = resolve(config)
        if not path.is_file():
            raise AuvdpError(f"{config}: file not found")
        _scenario(config, overrides, None)  # a bad key or value stops it before any run
        try:
            ns = [int(n) for n in horizons.split(",")]
        except ValueError:
            raise AuvdpError(
                f"--horizons: expected whole numbers like 5,10,20, got {horizons!r}"
            ) from None
        unknown = [b for b in backends or [] if b not in (*BACKENDS, *PEERS)]
        if unknown:
            known = ", ".join((*BACKENDS, *PEERS))
            raise AuvdpError(f"--backend: unknown {', '.join(unknown)}; use {known}")
        unknown = [p for p in peers or [] if p not in PEERS]
        if unknown:
            raise AuvdpError(f"--peer: unknown {', '.join(unknown)}; use {', '.join(PEERS)}")
        chosen = [b for b in backends or [] if b in PEERS] + list(peers or [])
        asked = list(dict.fromkeys(chosen))
        own = [b for b in backends or [] if b in BACKENDS]
        options = parse_options(peer_options or [])  # bad options stop it before any run
        if asked:
            peer_python()  # and so does a missing peer (naming `make acados`)
        result = (
            None
            if backends and not own
            else run_bench(str(path), own or None, ns, cold_cache, repeat, overrides or [])
        )
        if asked or result is None:
            result = add_peers(
                result, str(path), asked, ns, options, repeat=repeat, overrides=overrides or []
            )
        if sweep:
            result.sweep = parallel_speedup(str(resolve("paper-sweep")))
        if as_json:
            output.json(result.to_json_dict())
            return
        if not verbose:
            output.result(bench_tables.bench_tables(result))
            return
        output.stdout.out(format_bench(result), highlight=False)
        if result.sweep is not None:
            output.stdout.out(format_speedup(result.sweep), highlight=False)


@app.command(cls=Command, short_help="Redraw the figures of run and sweep folders.")
def plot(
    path: Annotated[
        Path,
        typer.Argument(
            metavar="PATH",
            help="A run or sweep folder, or a folder of them (e.g. results/).",
            show_default=False,
        ),
    ],
    formats: FormatOpt = None,
    dpi: DpiOpt = None,
    style: StyleOpt = "default",
    labels: LabelOpt = None,
    tick_format: TickFormatOpt = None,
    quiet: QuietOpt = False,
    verbose: VerboseOpt = False,
) -> None:
    """Redraw the figures of run and sweep folders from their HDF5 files alone."""
    with session(quiet, verbose) as (output, seconds):
        figure_options = FigureOptions.from_cli(formats, dpi, style, labels, tick_format)
        with phase(seconds, "imports"):
            from auvdp_cli import api
        with phase(seconds, "figures"):
            done = api.redraw(path, figure_options)
        for folder, written in done:
            output.closing(f"{folder}/: {', '.join(p.name for p in written)}")
