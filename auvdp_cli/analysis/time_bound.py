"""The minimum-time reference of a run's metrics: ``time_bound`` (the time-optimal manoeuvre
of :mod:`auvdp_cli.analysis.minimum_time` on the plant's vehicle) and ``settling_ratio``,
solved once per distinct problem and kept on disk (:mod:`auvdp_cli.analysis.disk_cache`).

Runs that differ only in what the bound does not read (du_max, the controllers, the sea)
share one bound; a rerun finds it on disk.
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca

from auvdp_cli.analysis import disk_cache
from auvdp_cli.errors import SolverError
from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.model.plant import plant_vehicle
from auvdp_cli.scenario.schema import Scenario


def with_time_bound(traj: Trajectory, scenario: Scenario) -> Trajectory:
    """The run with the metrics ``time_bound`` (:func:`time_bound`) and ``settling_ratio``
    (settling time over it) added. A sweep's client adds them, once per distinct bound,
    rather than every worker computing the same bound."""
    metrics = dict(traj.metrics)
    metrics["time_bound"] = time_bound(scenario)
    metrics["settling_ratio"] = settling_ratio(metrics["settling_time"], metrics["time_bound"])
    return Trajectory(**{**traj.__dict__, "metrics": metrics})


def settling_ratio(settling_time: float, bound: float) -> float:
    """The settling time over the minimum-time bound; NaN where it is not defined: a bound
    of 0 (the vehicle starts at rest at its target, station keeping: there is nothing to
    travel) or NaN (the bound's problem failed), and a run that never settles."""
    return settling_time / bound if bound > 0 else math.nan


#: the modules whose code computes :func:`time_bound` (part of its cache key)
_CODE = (
    __name__,
    "auvdp_cli.analysis.minimum_time",
    "auvdp_cli.experiment.trajectory",
    "auvdp_cli.model.allocation",
    "auvdp_cli.model.lyapunov",
    "auvdp_cli.model.plant",
    "auvdp_cli.model.vehicle",
)


def time_bound(scenario: Scenario) -> float:
    """The minimum time (s) in which the plant's thrusters can bring the vehicle from x0 to
    rest at the target (:func:`minimum_time`, u within the thrust box, no disturbance); NaN
    if that problem fails.

    Solved once per distinct problem, which :func:`bound_problem` reduces the scenario to:
    the result is kept in a file of :mod:`auvdp_cli.analysis.disk_cache`, keyed by that
    problem, the CasADi version and the code that solves it.
    """
    problem = bound_problem(scenario)
    return disk_cache.number("minimum-time", _bound_inputs(problem), lambda: _bound(problem))


def time_bound_key(scenario: Scenario) -> str:
    """The cache key of :func:`time_bound` for a scenario."""
    return disk_cache.key(_bound_inputs(bound_problem(scenario)))


def bound_problem(scenario: Scenario) -> Scenario:
    """The scenario reduced to what :func:`time_bound` reads, every other key at its
    default: x0, target, dt, the gains kp and kd (the PD rollout of the first guess, with
    the plant's RK4 substeps), u_max and u_min, the vehicle and the plant. Solved on this
    reduced scenario, the bound cannot depend on a key outside its cache key."""
    full = scenario.to_dict()
    return Scenario.model_validate(
        {
            "name": "bound",
            "duration": full["dt"],
            "dt": full["dt"],
            "x0": full["x0"],
            "target": full["target"],
            "auxiliary": {k: full["auxiliary"][k] for k in ("kp", "kd")},
            "limits": {k: full["limits"][k] for k in ("u_max", "u_min")},
            "vehicle": full["vehicle"],
            "plant": full["plant"],
            "controllers": [{"kind": "pd"}],
        }
    )


def _bound_inputs(problem: Scenario) -> dict[str, Any]:
    return {
        "problem": problem.to_dict(),
        "casadi": ca.CasadiMeta.version(),
        "code": disk_cache.source_hash(*_CODE),
    }


def _bound(problem: Scenario) -> float:
    from auvdp_cli.analysis.minimum_time import minimum_time  # a solve: only on a cache miss

    try:
        return minimum_time(problem, plant_vehicle(problem))
    except SolverError:
        return float("nan")
