"""The closed loop: the plant integrates (3) accurately, the controller acts on the error.

Each sampling period holds the command constant (zero-order hold) while the plant's RK4
integrator takes ``plant.substeps`` steps of the same CasADi model the NMPCs predict with.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from auvdp_cli import interrupt
from auvdp_cli.allocation import generalized_force
from auvdp_cli.config import Scenario
from auvdp_cli.controllers.auxiliary import AuxiliaryLaw
from auvdp_cli.controllers.base import Controller
from auvdp_cli.trajectory import Trajectory, error_state
from auvdp_cli.vehicle import FALCON, NTAU, NU, Vehicle

Progress = Callable[[int, int], None]


def simulate(
    scenario: Scenario,
    controller: Controller,
    vehicle: Vehicle = FALCON,
    progress: Progress | None = None,
) -> Trajectory:
    """Run one closed loop of ``scenario.duration`` seconds.

    Parameters
    ----------
    scenario : Scenario
        Start, target, sampling period, plant settings; its resolved form is logged.
    controller : Controller
        Built once by :func:`auvdp_cli.controllers.make_controller`; reset here.
    vehicle : Vehicle
        The plant's model.
    progress : callable, optional
        Called as ``progress(k, K)`` after each step.

    Returns
    -------
    Trajectory
        With status ``"ok"``, or ``"diverged: ..."`` and the samples up to that point.
    """
    K = scenario.steps
    plant = vehicle.discretize(scenario.dt, scenario.plant.substeps, "rk4")
    law = AuxiliaryLaw(vehicle, scenario.auxiliary)
    target = np.asarray(scenario.target, dtype=float)
    x = np.zeros((K + 1, 6))
    x[0] = scenario.x0
    u = np.zeros((K, NU))
    w = np.zeros((K, NTAU))
    fallback = np.zeros(K, dtype=bool)
    success = np.ones(K, dtype=bool)
    solve_time = np.zeros(K)
    iterations = np.zeros(K, dtype=np.int64)
    V = np.zeros(K + 1)
    rate = np.zeros(K)
    rate_aux = np.zeros(K)
    status = "ok"
    controller.reset()
    k = 0
    with interrupt.closed_loop():
        for k in range(K):
            e = error_state(x[k], target)
            u[k], info = controller.step(e)
            tau = generalized_force(vehicle, u[k])
            V[k] = law.lyapunov(e)
            rate[k] = law.lyapunov_rate(e, tau)
            rate_aux[k] = law.lyapunov_rate(e, law.tau(e))
            fallback[k], success[k] = info.fallback, info.success
            solve_time[k], iterations[k] = info.solve_time, info.iterations
            x[k + 1] = np.asarray(plant(x[k], tau, w[k])).ravel()
            interrupt.check()
            if progress is not None:
                progress(k + 1, K)
            if not np.all(np.isfinite(x[k + 1])):
                status = f"diverged: non-finite state at t={(k + 1) * scenario.dt:g} s"
                break
    n = k + 1  # steps taken
    V[n] = law.lyapunov(error_state(x[n], target)) if status == "ok" else np.nan
    spec = scenario.only([controller.name])
    return Trajectory(
        name=controller.name,
        controller=controller.kind,
        t=scenario.dt * np.arange(n + 1),
        x=x[: n + 1],
        u=u[:n],
        tau=generalized_force(vehicle, u[:n]),
        w=w[:n],
        fallback=fallback[:n],
        solve_time=solve_time[:n],
        iterations=iterations[:n],
        success=success[:n],
        V=V[: n + 1],
        lyapunov_rate=rate[:n],
        lyapunov_rate_aux=rate_aux[:n],
        target=target,
        config=spec.to_dict(),
        status=status,
    )
