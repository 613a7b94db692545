"""One closed-loop run of a scenario's controller, in memory: build, simulate, measure."""

from __future__ import annotations

from collections.abc import Callable

from auvdp_cli.control import make_controller
from auvdp_cli.experiment.metrics import compute_metrics
from auvdp_cli.experiment.simulate import simulate
from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.model.vehicle import Vehicle
from auvdp_cli.scenario.schema import Scenario

#: progress(controller name, steps done, steps in all)
RunProgress = Callable[[str, int, int], None]


def run_controller(
    scenario: Scenario,
    name: str,
    vehicle: Vehicle | None = None,
    progress: RunProgress | None = None,
) -> Trajectory:
    """Build the named controller of the scenario (for its vehicle, unless another nominal
    model is given), run its closed loop and add the metrics
    of :func:`auvdp_cli.experiment.metrics.compute_metrics` (the minimum-time bound is
    attached by the callers that gather runs: :mod:`auvdp_cli.api`, :mod:`auvdp_cli.study`).
    """
    (spec,) = scenario.only([name]).controllers
    controller = make_controller(spec, scenario, vehicle)
    step = None if progress is None else (lambda k, total: progress(name, k, total))
    traj = simulate(scenario, controller, vehicle, step)
    return Trajectory(**{**traj.__dict__, "metrics": compute_metrics(traj)})
