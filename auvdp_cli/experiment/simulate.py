"""The closed loop: the plant integrates (3) accurately, the controller acts on the error.

Each sampling period holds the command constant (zero-order hold) while the plant's RK4
integrator takes ``plant.substeps`` steps of the same CasADi model the NMPCs predict with
(scaled by ``plant.mismatch`` when the scenario asks for a model error).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from auvdp_cli.control import logged_entry
from auvdp_cli.control.base import Controller, StepInput
from auvdp_cli.experiment import failures, interrupt
from auvdp_cli.experiment.failures import Ending
from auvdp_cli.experiment.trajectory import Trajectory, error_state
from auvdp_cli.model.allocation import generalized_force
from auvdp_cli.model.lyapunov import AuxiliaryLaw
from auvdp_cli.model.plant import Plant
from auvdp_cli.model.vehicle import NTAU, Vehicle, vehicle_of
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
    log = _Log(scenario.steps, vehicle.n_thrusters)
    n, ending = _closed_loop(scenario, controller, vehicle, log, progress)
    law = AuxiliaryLaw(vehicle, scenario.auxiliary)
    log.lyapunov(n, law, vehicle, scenario.target if ending.status == "ok" else None)
    return log.trajectory(n, scenario, controller, vehicle, ending)


def _closed_loop(
    scenario: Scenario,
    controller: Controller,
    vehicle: Vehicle,
    log: _Log,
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
                log.x_meas[k] = plant.measure(log.x[k])
                e = e_next if e_next is not None else error_state(log.x_meas[k], target)
                delivered = log.u_delivered[k - 1] if k > 0 else nothing
                inp = StepInput(t, log.x_meas[k].copy(), e, reference, still, delivered.copy())
                try:
                    out = controller.step(inp)
                except Exception as exc:
                    return k, failures.raised(f"{name}.step", exc, t)
                except interrupt.TimedOut as exc:
                    return k, failures.timed_out(name, exc, t, f"{name}.step")
                wrong = failures.problem(out, m)
                if wrong:
                    return k, failures.returned(f"{name}.step", out, wrong, t)
                log.u[k], info = out
                log.e[k] = e
                if info.w_hat is not None:
                    log.w_hat[k] = info.w_hat
                log.h[k] = info.h  # the controller's own h(x)
                log.fallback[k], log.success[k] = info.fallback, info.success
                log.backend[k] = info.backend
                log.solve_time[k], log.iterations[k] = info.solve_time, info.iterations
                log.u_delivered[k] = plant.delivered(t, log.u[k])
                log.w[k] = plant.external_force(t, log.x[k])
                log.x[k + 1] = plant.step(log.x[k], log.u_delivered[k], log.w[k])
                interrupt.check()
                if progress is not None:
                    progress(k + 1, K)
                e_next, status = _diverged(log.x[k + 1], target, bound, t + scenario.dt)
                if status != "ok":
                    return k + 1, Ending(status)
                if not plant.exact:
                    e_next = None
    except interrupt.TimedOut as exc:  # in the loop's own code (or in reset)
        return k, failures.timed_out(name, exc, t)
    return K, Ending("ok")


def _diverged(
    x: np.ndarray, target: np.ndarray, bound: float, t: float
) -> tuple[np.ndarray | None, str]:
    """The error state at x and "ok", or None and why the run diverged there."""
    if not np.all(np.isfinite(x)):
        return None, f"diverged: non-finite state at t={t:g} s"
    e = error_state(x, target)
    size = math.sqrt(float(e @ e))  # np.linalg.norm(e), without its checks
    if size > bound:
        return None, f"diverged: |error| = {size:.3g} > {bound:g} at t={t:g} s"
    return e, "ok"


class _Log:
    """The arrays a run fills in, sample by sample, and those that do not feed back (V and
    its rates), from them after the loop."""

    def __init__(self, K: int, m: int) -> None:
        self.x = np.zeros((K + 1, 6))
        self.x_meas = np.zeros((K, 6))
        self.e = np.zeros((K, 6))
        self.u = np.zeros((K, m))
        self.u_delivered = np.zeros((K, m))
        self.w = np.zeros((K, NTAU))
        self.w_hat = np.zeros((K, NTAU))
        self.h = np.zeros((K, NTAU))
        self.backend = np.full(K, "", dtype=object)
        self.fallback = np.zeros(K, dtype=bool)
        self.success = np.ones(K, dtype=bool)
        self.solve_time = np.zeros(K)
        self.iterations = np.zeros(K, dtype=np.int64)
        self.V = np.full(K + 1, np.nan)
        self.rate = np.zeros(K)
        self.rate_aux = np.zeros(K)

    def lyapunov(
        self, n: int, law: AuxiliaryLaw, vehicle: Vehicle, target: list[float] | None
    ) -> None:
        """V (6) at the first n error states, and at the last true state when ``target`` is
        given (a run that ended "ok"); dV/dx f(x, tau) under the thrusts applied and under
        the controller's h(x): each one mapped call over the n steps."""
        if target is not None:
            self.V[n] = law.lyapunov(error_state(self.x[n], np.asarray(target, dtype=float)))
        if n == 0:
            return
        e, tau = self.e[:n].T, generalized_force(vehicle, self.u[:n]).T
        self.V[:n] = _values(law.V.map(n)(e))
        self.rate[:n] = _values(law.rate.map(n)(e, tau))
        self.rate_aux[:n] = _values(law.rate.map(n)(e, self.h[:n].T))

    def trajectory(
        self, n: int, scenario: Scenario, controller: Controller, vehicle: Vehicle, ending: Ending
    ) -> Trajectory:
        """The first n steps as a Trajectory, its config the scenario with the controller's
        own entry (:func:`auvdp_cli.control.logged_entry`)."""
        entry = logged_entry(controller)
        return Trajectory(
            name=entry.name,
            controller=entry.kind,
            t=scenario.dt * np.arange(n + 1),
            x=self.x[: n + 1],
            u=self.u[:n],
            tau=generalized_force(vehicle, self.u[:n]),
            w=self.w[:n],
            fallback=self.fallback[:n],
            solve_time=self.solve_time[:n],
            iterations=self.iterations[:n],
            success=self.success[:n],
            V=self.V[: n + 1],
            lyapunov_rate=self.rate[:n],
            lyapunov_rate_aux=self.rate_aux[:n],
            target=np.asarray(scenario.target, dtype=float),
            config=scenario.model_copy(update={"controllers": [entry]}).to_dict(),
            status=ending.status,
            log=ending.log,
            x_meas=self.x_meas[:n],
            u_delivered=self.u_delivered[:n],
            w_hat=self.w_hat[:n],
            h=self.h[:n],
            backend=self.backend[:n].astype(str),
        )


def _values(row: object) -> np.ndarray:
    """A mapped scalar function's (1, n) result as an array of shape (n,)."""
    return np.asarray(row, dtype=float).ravel()
