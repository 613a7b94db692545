"""One closed-loop run of a scenario's controller, in memory: build, simulate, measure."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from auvdp_cli.control import Controller, make_controller
from auvdp_cli.experiment.metrics import compute_metrics
from auvdp_cli.experiment.simulate import simulate
from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.model.vehicle import Vehicle
from auvdp_cli.scenario.schema import Scenario

#: progress(controller name, steps done, steps in all)
RunProgress = Callable[[str, int, int], None]


def run_controller(
    scenario: Scenario,
    entry: str | Controller,
    vehicle: Vehicle | None = None,
    progress: RunProgress | None = None,
) -> Trajectory:
    """Run the closed loop of a controller and add the metrics
    of :func:`auvdp_cli.experiment.metrics.compute_metrics` (the minimum-time bound is
    attached by the callers that gather runs: :mod:`auvdp_cli.api`, :mod:`auvdp_cli.study`).

    ``entry`` is the name of an entry of the scenario, built here (for its vehicle, unless
    another nominal model is given), or a controller built by the caller, whose run logs
    the scenario with the controller's own entry in place of the scenario's.
    """
    if isinstance(entry, str):
        (spec,) = scenario.only([entry]).controllers
        entry = make_controller(spec, scenario, vehicle)
    name = entry.spec.name
    step = None if progress is None else (lambda k, total: progress(name, k, total))
    traj = simulate(scenario, entry, vehicle, step)
    metrics = compute_metrics(traj) | residual_metrics(traj, scenario, entry)
    return Trajectory(**{**traj.__dict__, "metrics": metrics})


def residual_metrics(
    traj: Trajectory, scenario: Scenario, controller: Controller
) -> dict[str, float]:
    """``residual_<row>``: the largest excess over the run of each constraint that the
    controller's kind imposes on its input at the measured state (``Controller.residuals``;
    <= 0: held at every step), in the row's units; none for a run without a step."""
    if traj.u.shape[0] == 0:
        return {}
    rows = type(controller).residuals(traj, scenario, controller.spec)
    return {f"residual_{k}": float(np.nanmax(v, initial=-np.inf)) for k, v in rows.items()}
