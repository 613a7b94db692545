"""The library API behind the CLI, for notebooks and scripts.

>>> from auvdp_cli.api import load_scenario, run_scenario, read_run
>>> scenario = load_scenario("configs/paper.yaml", ["auxiliary.kp=5"])
>>> runs = run_scenario(scenario, "results/paper-kp5")
>>> read_run("results/paper-kp5/inmpc.h5").metrics["settling_time"]
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from auvdp_cli.config import Scenario, load_scenario
from auvdp_cli.controllers import make_controller
from auvdp_cli.errors import AuvdpError
from auvdp_cli.metrics import compute_metrics
from auvdp_cli.plots import plot_runs
from auvdp_cli.simulate import simulate
from auvdp_cli.store import read_run, read_runs, run_files, write_run, write_summary
from auvdp_cli.trajectory import Trajectory
from auvdp_cli.vehicle import FALCON, Vehicle

#: progress(controller name, steps done, steps in all)
RunProgress = Callable[[str, int, int], None]

__all__ = ["load_scenario", "read_run", "read_runs", "run_controller", "run_scenario"]


def run_controller(
    scenario: Scenario,
    name: str,
    vehicle: Vehicle = FALCON,
    progress: RunProgress | None = None,
) -> Trajectory:
    """Build the named controller of the scenario, run its closed loop, add the metrics."""
    (spec,) = scenario.only([name]).controllers
    controller = make_controller(spec, scenario, vehicle)
    step = None if progress is None else (lambda k, total: progress(name, k, total))
    traj = simulate(scenario, controller, vehicle, step)
    return Trajectory(**{**traj.__dict__, "metrics": compute_metrics(traj)})


def run_scenario(
    scenario: Scenario,
    out_dir: str | Path | None = None,
    *,
    force: bool = False,
    plots: bool = True,
    progress: RunProgress | None = None,
) -> list[Trajectory]:
    """Run every controller of a scenario; with ``out_dir``, write the run files
    ``<name>.h5``, ``summary.csv`` and (unless ``plots=False``) the three figures.

    Raises
    ------
    AuvdpError
        If ``out_dir`` holds run files of a different scenario and ``force`` is False.
    """
    if out_dir is not None and not force:
        _refuse_foreign_results(scenario, Path(out_dir))
    runs = []
    for spec in scenario.controllers:
        traj = run_controller(scenario, spec.name, progress=progress)
        if out_dir is not None:
            write_run(traj, Path(out_dir) / f"{traj.name}.h5")
        runs.append(traj)
    if out_dir is not None:  # the folder's table and figures show all of its runs
        order = {c.name: i for i, c in enumerate(scenario.controllers)}
        stored = sorted(read_runs(out_dir), key=lambda r: (order.get(r.name, len(order)), r.name))
        write_summary(stored, Path(out_dir) / "summary.csv")
        if plots:
            plot_runs(stored, Path(out_dir))
    return runs


def _refuse_foreign_results(scenario: Scenario, out_dir: Path) -> None:
    """A folder holds the runs of one scenario: a rerun may replace them (all or some, by
    --only), a different scenario may not mix its runs in."""
    mine = scenario.to_dict()
    entries = {c["name"]: c for c in mine.pop("controllers")}
    for path in run_files(out_dir):
        try:
            theirs = read_run(path).config
        except AuvdpError:
            theirs = {}
        entry = (theirs.pop("controllers", None) or [{}])[0]
        name = entry.get("name")
        if theirs != mine or (name in entries and entry != entries[name]):
            raise AuvdpError(
                f"{path} holds the results of another scenario; choose another --out "
                "or pass --force to replace them"
            )
