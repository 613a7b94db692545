"""The library API behind the CLI, for notebooks and scripts.

>>> from auvdp_cli.api import load_scenario, run_scenario, read_run
>>> scenario = load_scenario("configs/paper.yaml", ["auxiliary.kp=5"])
>>> runs = run_scenario(scenario, "results/paper-kp5")
>>> read_run("results/paper-kp5/inmpc.h5").metrics["settling_time"]
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, MutableMapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from auvdp_cli.analysis import verdicts
from auvdp_cli.analysis.conditions import check_scenario
from auvdp_cli.analysis.time_bound import with_time_bound
from auvdp_cli.analysis.verdicts import CONSEQUENCE, FLAG_COLUMNS, condition_flags
from auvdp_cli.atomic import output_folder
from auvdp_cli.control import Controller, logged_entry
from auvdp_cli.control.incremental import INMPCSpec
from auvdp_cli.errors import AuvdpError, ConfigError
from auvdp_cli.experiment.run import RunProgress
from auvdp_cli.experiment.run import run_controller as experiment_run
from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.model.vehicle import Vehicle
from auvdp_cli.scenario.controllers import ControllerSpec
from auvdp_cli.scenario.load import load_scenario, scenario_from_dict
from auvdp_cli.scenario.schema import Scenario
from auvdp_cli.store.runs import folder_order, read_run, read_runs, run_files, write_run
from auvdp_cli.store.summary import run_rows, write_summary
from auvdp_cli.timing import add, phase
from auvdp_cli.viz.options import FigureOptions

if TYPE_CHECKING:  # the studies' and the checks' modules: imported by the functions using them
    from auvdp_cli.analysis.check import RunCheck
    from auvdp_cli.study.grid import Axis, Point
    from auvdp_cli.study.sweep import SweepProgress

__all__ = [
    "load_scenario",
    "read_run",
    "read_runs",
    "run_controller",
    "run_scenario",
    "sweep_scenario",
]


def run_controller(
    scenario: Scenario,
    entry: str | Controller,
    vehicle: Vehicle | None = None,
    progress: RunProgress | None = None,
    bound: bool = True,
) -> Trajectory:
    """Run a controller's closed loop, add the metrics (without ``bound``, all but the two
    of :func:`with_time_bound`). ``entry``: the name of an entry of the scenario, built
    here, or a controller built by the caller (an instance of a
    :class:`~auvdp_cli.control.Controller` subclass), whose run logs the scenario with its
    own entry."""
    traj = experiment_run(scenario, entry, vehicle, progress)
    return with_time_bound(traj, scenario) if bound else traj


def run_scenario(
    scenario: Scenario,
    out_dir: str | Path | None = None,
    *,
    controllers: Sequence[Controller] = (),
    force: bool = False,
    plots: bool = True,
    progress: RunProgress | None = None,
    figures: FigureOptions | None = None,
    timings: MutableMapping[str, float] | None = None,
) -> list[Trajectory]:
    """Run every controller of a scenario, then each of ``controllers`` (objects the
    caller built, instances of :class:`~auvdp_cli.control.Controller` subclasses, say in a
    notebook; see :func:`with_controllers`); with ``out_dir``, write the run files
    ``<name>.h5`` (and ``<name>.log`` for a run its controller failed, see
    :func:`auvdp_cli.store.runs.write_run`), ``summary.csv``
    (:mod:`auvdp_cli.store.summary`) and (unless ``plots=False``) the three figures (four
    under a disturbance) as ``figures`` says (formats, dpi, style; default PNG). The table
    and the figures list the scenario's entries in its order, then the objects, then the
    folder's other runs in their previous order. ``timings`` gets the wall seconds of each
    phase (:func:`_timed_run`, the bound, the run files, the summary with the conditions of
    each run, the figures).

    A run that its controller fails (a step that raises, returns no finite thrusts or
    passes ``run_timeout``) ends there with a ``failed: ...`` or ``timed out: ...``
    status, as a diverged run does, and the others run.

    Raises
    ------
    ConfigError
        If an object is no controller, or names repeat, before anything runs.
    AuvdpError
        If ``out_dir`` holds run files of a different scenario and ``force`` is False.
    """
    whole = with_controllers(scenario, controllers)
    if out_dir is not None:
        output_folder(out_dir)
    if out_dir is not None and not force:
        refuse_foreign_results(whole, Path(out_dir))
    runs = []
    entries: list[str | Controller] = [*(c.name for c in scenario.controllers), *controllers]
    for entry in entries:
        traj = _timed_run(scenario, entry, progress, timings)
        with phase(timings, "minimum-time bound"):
            traj = with_time_bound(traj, scenario)
        if out_dir is not None:
            with phase(timings, "run files"):
                write_run(traj, Path(out_dir) / f"{traj.name}.h5")
        runs.append(traj)
    if out_dir is not None:  # the folder's table and figures show all of its runs
        with phase(timings, "summary.csv"):
            order = [*(c.name for c in whole.controllers), *folder_order(out_dir)]
            stored = read_runs(out_dir, order, written=runs)
            write_summary(summary_rows(stored), out_dir)
        if plots:
            with phase(timings, "figures"):
                from auvdp_cli.viz.figures import plot_runs  # matplotlib: only to draw

                plot_runs(stored, Path(out_dir), **(figures or FigureOptions()).keywords())
    return runs


def with_controllers(scenario: Scenario, controllers: Sequence[Controller]) -> Scenario:
    """The scenario with the entries of controller objects after its own (each object's
    :func:`~auvdp_cli.control.logged_entry`, as its run logs it), validated as a scenario
    file is, so that the runs' files load again.

    Raises
    ------
    ConfigError
        For an object that is not a Controller with a ControllerSpec, a name that an entry
        or another object has, and an entry that does not load again (its class not found
        by its kind, a class defined inside a function say, or its spec not valid).
    """
    own = [c.name for c in scenario.controllers]
    names = list(own)
    problems = []
    for i, c in enumerate(controllers):
        if not (isinstance(c, Controller) and isinstance(getattr(c, "spec", None), ControllerSpec)):
            problem = f"expected a Controller with a ControllerSpec, got {type(c).__name__}"
        elif c.spec.name in names:
            taken = "an entry of the scenario" if c.spec.name in own else "another object"
            problem = f"the name {c.spec.name!r} is taken by {taken} (give its spec another name)"
        else:
            names.append(c.spec.name)
            continue
        problems.append((f"controllers[{i}]", problem))
    if problems:
        raise ConfigError(problems, "run_scenario")
    if not controllers:
        return scenario
    entries = [*scenario.controllers, *(logged_entry(c) for c in controllers)]
    whole = scenario.model_copy(update={"controllers": entries}).to_dict()
    return scenario_from_dict(whole, source="run_scenario")


def _timed_run(
    scenario: Scenario,
    entry: str | Controller,
    progress: RunProgress | None,
    timings: MutableMapping[str, float] | None,
) -> Trajectory:
    """:func:`run_controller` without the bound; ``timings`` gets ``build NAME``, the time
    to the end of the first step (for an entry built here, the solver's construction,
    mostly), and ``closed loop NAME``, the other steps and the metrics."""
    if timings is None:
        return run_controller(scenario, entry, progress=progress, bound=False)
    start = time.perf_counter()
    first: list[float] = []

    def step(name: str, k: int, total: int) -> None:
        if not first:
            first.append(time.perf_counter())
        if progress is not None:
            progress(name, k, total)

    traj = run_controller(scenario, entry, progress=step, bound=False)
    end = time.perf_counter()
    built = first[0] if first else end
    add(timings, f"build {traj.name}", built - start)
    add(timings, f"closed loop {traj.name}", end - built)
    return traj


def summary_rows(runs: Sequence[Trajectory]) -> list[dict[str, Any]]:
    """The rows of ``summary.csv`` for runs of a run folder (:func:`run_rows`), with the
    conditions of each run's own scenario."""
    return run_rows(runs, [run_conditions(r) for r in runs])


def run_conditions(run: Trajectory) -> dict[str, int]:
    """Which of the paper's conditions hold for a stored run's own scenario."""
    scenario = scenario_from_dict(run.config, source=f"run {run.name}")
    return condition_flags(scenario, run.name)


def refuse_foreign_results(scenario: Scenario, out_dir: Path) -> None:
    """A folder holds the runs of one scenario: a rerun may replace them (all or some, by
    --only), a different scenario may not mix its runs in."""
    mine = scenario.to_dict()
    entries = {c["name"]: c for c in mine.pop("controllers")}
    for path in run_files(out_dir):
        try:  # resolved again: files from before a key existed read with its default
            theirs = scenario_from_dict(read_run(path).config).to_dict()
        except AuvdpError as exc:  # damaged, or not ours: never overwritten unasked
            raise AuvdpError(
                f"{exc}; choose another --out, or pass --force to run there anyway (a file "
                "of the same name is replaced)"
            ) from None
        entry = (theirs.pop("controllers", None) or [{}])[0]
        name = entry.get("name")
        if theirs != mine or (name in entries and entry != entries[name]):
            raise AuvdpError(
                f"{path} holds the results of another scenario; choose another --out "
                "or pass --force to replace them"
            )


def plan_sweep(
    scenario: Scenario, grids: Sequence[str] = (), zips: Sequence[str] = ()
) -> tuple[list[Axis], list[Point]]:
    """The axes and the validated points of a study; an axis that changes no selected
    controller's closed loop is refused (:func:`auvdp_cli.study.effects.refuse_idle_axes`).

    Raises
    ------
    ConfigError
        For a point that is not a valid scenario, or an axis that changes nothing.
    """
    from auvdp_cli.study import effects
    from auvdp_cli.study.grid import build_axes, expand

    axes = build_axes(scenario, grids, zips)
    points = expand(scenario, axes)
    effects.refuse_idle_axes(points, axes)
    return axes, points


def sweep_scenario(
    scenario: Scenario,
    out_dir: str | Path,
    *,
    grids: Sequence[str] = (),
    zips: Sequence[str] = (),
    executor: str = "local",
    workers: int | None = None,
    scheduler: str | None = None,
    plots: bool = True,
    progress: SweepProgress | None = None,
    force: bool = False,
    notify: Callable[[str], None] | None = None,
    figures: FigureOptions | None = None,
) -> list[dict[str, Any]]:
    """Run a parameter study (see :mod:`auvdp_cli.study.sweep`); returns the summary rows.

    ``grids`` and ``zips`` are ``KEY=V1,V2,...`` items adding to (or replacing keys of) the
    scenario's ``sweep:`` section. Finished points (files in ``out_dir/runs``) are not run
    again. A folder holding another study is refused unless ``force``, which starts it
    afresh. ``notify`` gets one line on what is left to do. ``figures``: the formats, dpi,
    style, axis labels and tick format of the figures (default PNG).
    """
    from auvdp_cli.study.executors import make_executor
    from auvdp_cli.study.folder import study_id
    from auvdp_cli.study.sweep import run_sweep

    axes, points = plan_sweep(scenario, grids, zips)
    out = output_folder(out_dir)
    rows = run_sweep(
        points,
        axes,
        out,
        make_executor(executor, workers, scheduler),
        progress,
        study=study_id(scenario.to_dict(), axes),
        force=force,
        notify=notify,
    )
    if plots:
        from auvdp_cli.viz.sweep_figures import plot_sweep

        plot_sweep(rows, axes, out, **(figures or FigureOptions()).sweep_keywords())
    return rows


def sweep_warnings(
    scenario: Scenario, grids: Sequence[str] = (), zips: Sequence[str] = ()
) -> list[str]:
    """One line per condition of the paper that fails at some point of the study, e.g.
    ``"(21) fails at 18 of 18 runs (the increment bound of Theorem 2 is not guaranteed)"``."""
    return [
        f"{eq} fails at {failing} of {runs} runs ({CONSEQUENCE[eq]})"
        for eq, failing, runs in sweep_failures(scenario, grids, zips)
    ]


def sweep_failures(
    scenario: Scenario, grids: Sequence[str] = (), zips: Sequence[str] = ()
) -> list[tuple[str, int, int]]:
    """The conditions of the paper that fail at some run of the study: (equation, runs
    where it fails, runs)."""
    from auvdp_cli.study.sweep import point_conditions

    _, points = plan_sweep(scenario, grids, zips)
    flags = [f for f in map(point_conditions, points) if f]  # {}: not a valid run
    failures = [
        (eq, sum(1 for f in flags if not f[column]), len(flags))
        for eq, column in FLAG_COLUMNS.items()
    ]
    return [f for f in failures if f[1]]


def first_failing_point(
    scenario: Scenario, grids: Sequence[str] = (), zips: Sequence[str] = ()
) -> list[str]:
    """The axis values of the study's first point where one of the paper's conditions fails,
    as ``KEY=VALUE`` overrides (``[]`` if they hold at every point): what ``auvdp check``
    needs, beside the scenario, to say why and how to fix them there."""
    from auvdp_cli.study.sweep import point_conditions

    _, points = plan_sweep(scenario, grids, zips)
    for point in points:
        flags = point_conditions(point)
        if flags and not all(flags.values()):
            return [f"{key}={json.dumps(value)}" for key, value in point.values.items()]
    return []


def sweep_notes(
    scenario: Scenario, grids: Sequence[str] = (), zips: Sequence[str] = ()
) -> list[str]:
    """Notes on how the study runs: controllers whose points share closed loops (run once,
    measured per point)."""
    from auvdp_cli.study import effects

    _, points = plan_sweep(scenario, grids, zips)
    return effects.shared_notes(points)


def redraw(path: str | Path, figures: FigureOptions | None = None) -> list[tuple[Path, list[Path]]]:
    """Redraw the figures of every run folder and sweep folder at or below ``path``, from
    the stored files alone, as ``figures`` says (formats, dpi, style; the sweep figures'
    axis labels and tick format; default PNG); returns
    each folder with the files written. A run folder's legend order is that of its
    ``summary.csv`` (the order ``auvdp run`` drew), then by file name."""
    from auvdp_cli.study.sweep import load_sweep
    from auvdp_cli.viz.figures import plot_runs
    from auvdp_cli.viz.sweep_figures import plot_sweep

    root = Path(path)
    if not root.is_dir():
        raise AuvdpError(f"{root}: no such folder")
    sweeps = sorted({p.parent for p in root.rglob("sweep.yaml")})
    inside = {s / "runs" for s in sweeps} | set(sweeps)
    folders = sorted({p.parent for p in root.rglob("*.h5")} - inside)
    if not folders and not sweeps:
        raise AuvdpError(f"{root}: no run files (*.h5) in it or below it")
    options = figures or FigureOptions()
    keywords = options.keywords()
    done = [(f, plot_runs(read_runs(f, folder_order(f)), f, **keywords)) for f in folders]
    for folder in sweeps:
        axes, rows = load_sweep(folder)
        done.append((folder, plot_sweep(rows, axes, folder, **options.sweep_keywords())))
    return done


def check(scenario: Scenario, bound: bool = False) -> dict[str, Any]:
    """The paper's conditions for a scenario (:func:`check_scenario`) and their joint fix
    (:func:`joint_fix`, under ``"fix"``) as JSON-able data; with ``bound``, also the
    minimum times of :mod:`auvdp_cli.analysis.minimum_time`."""
    from auvdp_cli.analysis.fix import joint_fix
    from auvdp_cli.analysis.minimum_time import minimum_time

    conditions = check_scenario(scenario)
    report = conditions.to_json_dict()
    report["fix"] = joint_fix(scenario, conditions).to_json_dict()
    if bound:
        report["bound"] = {
            "minimum_time": minimum_time(scenario),
            "minimum_time_with_increments": minimum_time(scenario, with_increments=True),
        }
    return report


def check_folder(path: str | Path) -> list[RunCheck]:
    """The a-posteriori check of a run folder or a sweep folder (its ``runs/``), the runs
    in the scenario's order of the entries (that of the folder's ``summary.csv``; without
    one, by file name)."""
    from auvdp_cli.analysis.check import check_runs

    folder = Path(path)
    order = folder_order(folder)  # the scenario's order of the entries, as summary.csv has it
    if (folder / "sweep.yaml").exists():
        folder = folder / "runs"
    runs = read_runs(folder, order)
    if not runs:
        raise AuvdpError(f"{path}: no run files (*.h5) in it")
    return check_runs(runs)


#: The conditions that concern problem (19) alone: of no matter to a scenario without an
#: inmpc entry (say after ``--only nmpc``).
INMPC_CONDITIONS = frozenset({"(11)", "(21)", "(21) bound", "(31)", "(32)"})


def failing_conditions(scenario: Scenario) -> list[str]:
    """The equations of the paper's conditions that the scenario violates and that concern
    one of its controllers, e.g. ``["(21)", "(32)"]``: those of (19) only with an inmpc
    entry."""
    failing = [c.eq for c in check_scenario(scenario).violated]
    if not any(isinstance(c, INMPCSpec) for c in scenario.controllers):
        failing = [eq for eq in failing if eq not in INMPC_CONDITIONS]
    return failing


def consequences(failing: Sequence[str]) -> str:
    """What the failing conditions cost, in a phrase: see
    :func:`auvdp_cli.analysis.verdicts.consequences`."""
    return verdicts.consequences(failing)


def increment_verdicts(scenario: Scenario, runs: Sequence[Trajectory]) -> list[tuple[bool, str]]:
    """What each run of an inmpc entry did with du_max against what (21) guarantees:
    ``(is_warning, line)`` pairs, see :func:`auvdp_cli.analysis.verdicts.increment_verdicts`."""
    return verdicts.increment_verdicts(scenario, runs)
