"""The multivariate nonlinear PD law (5) with pseudo-inverse allocation (10)."""

from __future__ import annotations

import time

import numpy as np

from auvdp_cli.control.base import StepInfo
from auvdp_cli.control.integral import IntegralTerm
from auvdp_cli.model.allocation import allocate, scenario_box
from auvdp_cli.model.lyapunov import AuxiliaryLaw
from auvdp_cli.model.vehicle import Vehicle
from auvdp_cli.scenario.controllers import PDSpec
from auvdp_cli.scenario.schema import Scenario


class PD:
    """u = sat(B+ tau_a(x)) into the thrust box: the auxiliary law alone, the paper's baseline (with
    ``auxiliary.ki`` > 0 the PID-type law: tau_a(x) + tau_i)."""

    kind = "pd"

    def __init__(self, spec: PDSpec, scenario: Scenario, vehicle: Vehicle) -> None:
        self.name = spec.name
        self.vehicle = vehicle
        self.box = scenario_box(scenario)
        self.law = AuxiliaryLaw(vehicle, scenario.auxiliary)
        self.integral = IntegralTerm(scenario.auxiliary, scenario.dt)

    def reset(self) -> None:
        """Zero the integral term (the PD law itself is static)."""
        self.integral.reset()

    def step(self, e: np.ndarray) -> tuple[np.ndarray, StepInfo]:
        """Thrusts for the error state e (6,)."""
        start = time.perf_counter()
        tau_a = self.law.tau(e)
        u = allocate(self.vehicle, tau_a + self.integral.force(e), self.box)
        self.integral.update(e)
        return u, StepInfo(solve_time=time.perf_counter() - start, h=tau_a)
