"""The closed loop: the plant integrates (3) accurately, the controller acts on the error.

Each sampling period holds the command constant (zero-order hold) while the plant's RK4
integrator takes ``plant.substeps`` steps of the same CasADi model the NMPCs predict with
(scaled by ``plant.mismatch`` when the scenario asks for a model error).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from auvdp_cli.control.base import Controller, StepInput
from auvdp_cli.experiment import compiled, failures, interrupt
from auvdp_cli.experiment.failures import Ending
from auvdp_cli.experiment.runlog import RunLog
from auvdp_cli.experiment.trajectory import Trajectory, error_state
from auvdp_cli.model.lyapunov import AuxiliaryLaw
from auvdp_cli.model.plant import Plant
from auvdp_cli.model.vehicle import NX, Vehicle, rotation, vehicle_of
from auvdp_cli.scenario.schema import Scenario

Progress = Callable[[int, int], None]


def simulate(
    scenario: Scenario,
    controller: Controller,
    vehicle: Vehicle | None = None,
    progress: Progress | None = None,
) -> Trajectory:
    """Run one closed loop of ``scenario.duration`` seconds.

    Parameters
    ----------
    scenario : Scenario
        Start, target, sampling period, plant, disturbance, noise, faults and the run's
        wall-clock limit; its resolved form, with the controller's own entry, is logged.
    controller : Controller
        Built once (by :func:`auvdp_cli.control.make_controller`, or by the caller); reset
        here.
    vehicle : Vehicle, optional
        The controllers' (nominal) model, default the scenario's vehicle; the plant is this
        with ``plant.mismatch``.
    progress : callable, optional
        Called as ``progress(k, K)`` after each step.

    Returns
    -------
    Trajectory
        With status ``"ok"``, or the samples up to the step where the run ended and why:
        ``"diverged: ..."``, ``"failed: ..."`` (the controller's reset or step raised, or a
        step returned something other than m finite thrusts and a StepInfo) or
        ``"timed out: ..."`` (:mod:`auvdp_cli.experiment.failures`; its ``log`` then holds
        the traceback).
    """
    vehicle = vehicle or vehicle_of(scenario)
    log = RunLog(scenario.steps, vehicle.n_thrusters)
    law = controller.static_law()
    if law is not None and not vehicle.thruster_lag:  # the compiled loop has no lag
        n, ending = compiled.closed_loop(scenario, controller, law, vehicle, log, progress)
    else:
        n, ending = _closed_loop(scenario, controller, vehicle, log, progress)
    log.lyapunov(
        n,
        AuxiliaryLaw(vehicle, scenario.auxiliary),
        vehicle,
        scenario.target if ending.status == "ok" else None,
    )
    return log.trajectory(n, scenario, controller, vehicle, ending)


def _closed_loop(
    scenario: Scenario,
    controller: Controller,
    vehicle: Vehicle,
    log: RunLog,
    progress: Progress | None,
) -> tuple[int, Ending]:
    """Fill in ``log``; returns the steps taken and how the run ended."""
    K, m, name = scenario.steps, vehicle.n_thrusters, controller.spec.name
    plant = Plant(scenario, vehicle)
    target = np.asarray(scenario.target, dtype=float)
    bound = scenario.metrics.divergence_bound
    log.x[0] = scenario.x0
    plant.reset()
    reference = np.tile(target, (controller.preview + 1, 1))  # DP: the target, held
    reference.setflags(write=False)
    still = np.zeros_like(reference)
    still.setflags(write=False)
    nothing = np.zeros(m)
    noise, forces, capacity = plant.schedule(K)  # what does not depend on the state
    noisy, faults, rotates = not plant.exact, bool(scenario.faults), plant.rotates
    B, bound2 = plant.vehicle.B_matrix, bound * bound * (1 - 1e-9)
    lags = bool(plant.vehicle.thruster_lag)
    sample = (  # x_next and its error, one C call
        compiled.lagged_sample(plant.vehicle, scenario.plant.substeps)
        if lags
        else compiled.plant_sample(plant.period)
    )
    thrust = np.zeros(m)  # the lagged thrusts: idle at the start
    q = np.concatenate([[scenario.dt], target])
    k, t = 0, 0.0
    e_next: np.ndarray | None = None  # the error at x[k], when the controller sees x[k]
    try:
        with interrupt.closed_loop(scenario.run_timeout):
            try:
                controller.reset()
            except Exception as exc:
                return 0, failures.raised(f"{name}.reset", exc, 0.0)
            for k in range(K):
                t = k * scenario.dt
                x = log.x[k]
                x_meas = log.x_meas[k] = x + noise[k] if noisy else x
                e = e_next if e_next is not None else error_state(x_meas, target)
                delivered = log.u_delivered[k - 1] if k > 0 else nothing
                inp = StepInput(t, x_meas.copy(), e, reference, still, delivered.copy())
                try:
                    out = controller.step(inp)
                except Exception as exc:
                    return k, failures.raised(f"{name}.step", exc, t)
                except interrupt.TimedOut as exc:
                    return k, failures.timed_out(name, exc, t, f"{name}.step")
                wrong = failures.problem(out, m)
                if wrong:
                    return k, failures.returned(f"{name}.step", out, wrong, t)
                u, info = out
                log.u[k], log.e[k], log.h[k] = u, e, info.h  # h: the controller's own h(x)
                if info.w_hat is not None:
                    log.w_hat[k] = info.w_hat
                log.fallback[k], log.success[k] = info.fallback, info.success
                log.backend[k] = info.backend
                log.solve_time[k], log.iterations[k] = info.solve_time, info.iterations
                command = capacity[k] * u if faults else u
                w = log.w[k] = rotation(float(x[2])).T @ forces[k] if rotates else forces[k]
                if lags:  # the thrusts follow the command with their lag: their mean is logged
                    after = sample(x, thrust, command, w, q)
                    thrust, log.u_delivered[k] = (
                        after[2 * NX + 1 : 2 * NX + 1 + m],
                        after[2 * NX + 1 + m :],
                    )
                else:
                    log.u_delivered[k] = command
                    after = sample(x, B @ command, w, q)
                log.x[k + 1] = after[:NX]
                interrupt.check()
                if progress is not None:
                    progress(k + 1, K)
                e_next, status = (  # NaN fails the first test: the second decides
                    (after[NX : 2 * NX], "ok")
                    if after[2 * NX] <= bound2
                    else failures.diverged(log.x[k + 1], target, bound, t + scenario.dt)
                )
                if status != "ok":
                    return k + 1, Ending(status)
                if noisy:  # the controller sees x[k + 1] with noise: its own error state
                    e_next = None
    except interrupt.TimedOut as exc:  # in the loop's own code (or in reset)
        return k, failures.timed_out(name, exc, t)
    return K, Ending("ok")
