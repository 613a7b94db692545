"""The multivariate nonlinear PD law (5) with pseudo-inverse allocation (10)."""

from __future__ import annotations

import time

import numpy as np

from auvdp_cli.allocation import allocate
from auvdp_cli.config import PDSpec, Scenario
from auvdp_cli.controllers.auxiliary import AuxiliaryLaw
from auvdp_cli.controllers.base import StepInfo
from auvdp_cli.controllers.integral import IntegralTerm
from auvdp_cli.vehicle import Vehicle


class PD:
    """u = sat(B+ tau_a(x), u_max): the auxiliary law alone, the paper's baseline (with
    ``auxiliary.ki`` > 0 the PID-type law: tau_a(x) + tau_i)."""

    kind = "pd"

    def __init__(self, spec: PDSpec, scenario: Scenario, vehicle: Vehicle) -> None:
        self.name = spec.name
        self.vehicle = vehicle
        self.u_max = scenario.limits.u_max
        self.law = AuxiliaryLaw(vehicle, scenario.auxiliary)
        self.integral = IntegralTerm(scenario.auxiliary, scenario.dt)

    def reset(self) -> None:
        """Zero the integral term (the PD law itself is static)."""
        self.integral.reset()

    def step(self, e: np.ndarray) -> tuple[np.ndarray, StepInfo]:
        """Thrusts for the error state e (6,)."""
        start = time.perf_counter()
        u = allocate(self.vehicle, self.law.tau(e) + self.integral.force(e), self.u_max)
        self.integral.update(e)
        return u, StepInfo(solve_time=time.perf_counter() - start)
