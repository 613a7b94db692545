"""The library API behind the CLI, for notebooks and scripts.

>>> from auvdp_cli.api import load_scenario, run_scenario, read_run
>>> scenario = load_scenario("configs/paper.yaml", ["auxiliary.kp=5"])
>>> runs = run_scenario(scenario, "results/paper-kp5")
>>> read_run("results/paper-kp5/inmpc.h5").metrics["settling_time"]
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from auvdp_cli.analysis.check import RunCheck, check_runs
from auvdp_cli.analysis.conditions import check_scenario
from auvdp_cli.analysis.conditions import warnings as theory_warnings
from auvdp_cli.analysis.minimum_time import minimum_time, with_time_bound
from auvdp_cli.errors import AuvdpError
from auvdp_cli.experiment.run import RunProgress
from auvdp_cli.experiment.run import run_controller as experiment_run
from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.model.vehicle import Vehicle
from auvdp_cli.scenario.load import load_scenario, scenario_from_dict
from auvdp_cli.scenario.schema import Scenario
from auvdp_cli.store.runs import read_run, read_runs, run_files, write_run
from auvdp_cli.store.summary import run_rows, write_summary
from auvdp_cli.study.executors import make_executor
from auvdp_cli.study.sweep import SweepProgress, build_axes, expand, load_sweep, run_sweep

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
    name: str,
    vehicle: Vehicle | None = None,
    progress: RunProgress | None = None,
    bound: bool = True,
) -> Trajectory:
    """Build the named controller of the scenario, run its closed loop, add the metrics
    (without ``bound``, all but the two of :func:`with_time_bound`)."""
    traj = experiment_run(scenario, name, vehicle, progress)
    return with_time_bound(traj, scenario) if bound else traj


def run_scenario(
    scenario: Scenario,
    out_dir: str | Path | None = None,
    *,
    force: bool = False,
    plots: bool = True,
    progress: RunProgress | None = None,
) -> list[Trajectory]:
    """Run every controller of a scenario; with ``out_dir``, write the run files
    ``<name>.h5``, ``summary.csv`` (:mod:`auvdp_cli.store.summary`) and (unless
    ``plots=False``) the three figures (four under a disturbance).

    Raises
    ------
    AuvdpError
        If ``out_dir`` holds run files of a different scenario and ``force`` is False.
    """
    if out_dir is not None and not force:
        refuse_foreign_results(scenario, Path(out_dir))
    runs = []
    for spec in scenario.controllers:
        traj = run_controller(scenario, spec.name, progress=progress)
        if out_dir is not None:
            write_run(traj, Path(out_dir) / f"{traj.name}.h5")
        runs.append(traj)
    if out_dir is not None:  # the folder's table and figures show all of its runs
        from auvdp_cli.viz.figures import plot_runs  # matplotlib: not in sweep workers

        order = {c.name: i for i, c in enumerate(scenario.controllers)}
        stored = sorted(read_runs(out_dir), key=lambda r: (order.get(r.name, len(order)), r.name))
        write_summary(run_rows(stored), out_dir)
        if plots:
            plot_runs(stored, Path(out_dir))
    return runs


def refuse_foreign_results(scenario: Scenario, out_dir: Path) -> None:
    """A folder holds the runs of one scenario: a rerun may replace them (all or some, by
    --only), a different scenario may not mix its runs in."""
    mine = scenario.to_dict()
    entries = {c["name"]: c for c in mine.pop("controllers")}
    for path in run_files(out_dir):
        try:  # resolved again: files from before a key existed read with its default
            theirs = scenario_from_dict(read_run(path).config).to_dict()
        except AuvdpError:
            theirs = {}
        entry = (theirs.pop("controllers", None) or [{}])[0]
        name = entry.get("name")
        if theirs != mine or (name in entries and entry != entries[name]):
            raise AuvdpError(
                f"{path} holds the results of another scenario; choose another --out "
                "or pass --force to replace them"
            )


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
) -> list[dict[str, Any]]:
    """Run a parameter study (see :mod:`auvdp_cli.study.sweep`); returns the summary rows.

    ``grids`` and ``zips`` are ``KEY=V1,V2,...`` items adding to (or replacing keys of) the
    scenario's ``sweep:`` section. Finished points (files in ``out_dir/runs``) are not run
    again.
    """
    axes = build_axes(scenario, grids, zips)
    points = expand(scenario, axes)
    out = Path(out_dir)
    rows = run_sweep(points, axes, out, make_executor(executor, workers, scheduler), progress)
    if plots:
        from auvdp_cli.viz.sweep_figures import plot_sweep

        plot_sweep(rows, axes, out)
    return rows


def sweep_notes(
    scenario: Scenario, grids: Sequence[str] = (), zips: Sequence[str] = ()
) -> list[str]:
    """Warnings about a sweep that may not do what it seems to."""
    keys = {k for axis in build_axes(scenario, grids, zips) for k in axis.keys}
    notes = []
    for c in scenario.controllers:
        fixed = [k for k in ("tau_max", "dtau_max") if getattr(c, k, None) is not None]
        follows = {"tau_max": "limits.u_max", "dtau_max": "limits.du_max"}
        for k in fixed:
            own = f"controllers.{c.name}.{k}"
            if follows[k] in keys and own not in keys:
                notes.append(
                    f"{own} is fixed at {getattr(c, k)}: it does not follow {follows[k]}; "
                    f"pass --set {own}=null to derive it"
                )
    return notes


def redraw(path: str | Path) -> list[tuple[Path, list[Path]]]:
    """Redraw the figures of every run folder and sweep folder at or below ``path``, from
    the stored files alone; returns each folder with the files written."""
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
    done = [(f, plot_runs(read_runs(f), f)) for f in folders]
    for folder in sweeps:
        axes, rows = load_sweep(folder)
        done.append((folder, plot_sweep(rows, axes, folder)))
    return done


def check(scenario: Scenario, bound: bool = False) -> dict[str, Any]:
    """The paper's conditions for a scenario (:func:`check_scenario`) as JSON-able data;
    with ``bound``, also the minimum times of :mod:`auvdp_cli.analysis.minimum_time`."""
    report = check_scenario(scenario).to_json_dict()
    if bound:
        report["bound"] = {
            "minimum_time": minimum_time(scenario),
            "minimum_time_with_increments": minimum_time(scenario, with_increments=True),
        }
    return report


def check_folder(path: str | Path) -> list[RunCheck]:
    """The a-posteriori check of a run folder or a sweep folder (its ``runs/``)."""
    folder = Path(path)
    if (folder / "sweep.yaml").exists():
        folder = folder / "runs"
    runs = read_runs(folder)
    if not runs:
        raise AuvdpError(f"{path}: no run files (*.h5) in it")
    return check_runs(runs)


def condition_warnings(scenario: Scenario) -> list[str]:
    """One line per condition of the paper that the scenario violates."""
    return theory_warnings(check_scenario(scenario))
