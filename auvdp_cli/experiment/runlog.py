"""The arrays a closed loop fills in, sample by sample, and what it makes of them after
the loop: V and its rates, and the run's :class:`~.trajectory.Trajectory`."""

from __future__ import annotations

import numpy as np

from auvdp_cli.control import logged_entry
from auvdp_cli.control.base import Controller
from auvdp_cli.experiment.failures import Ending
from auvdp_cli.experiment.trajectory import Trajectory, error_state
from auvdp_cli.model.allocation import generalized_force
from auvdp_cli.model.lyapunov import AuxiliaryLaw
from auvdp_cli.model.vehicle import NTAU, Vehicle
from auvdp_cli.scenario.schema import Scenario


class RunLog:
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
