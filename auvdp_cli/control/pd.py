"""The multivariate nonlinear PD law (5) with pseudo-inverse allocation (10)."""

from __future__ import annotations

import time
from collections.abc import Mapping
from functools import cache
from typing import Any

import casadi as ca
import numpy as np
from pydantic import Field

from auvdp_cli.control.base import Controller, StaticLaw, StepInfo, StepInput
from auvdp_cli.control.integral import IntegralTerm
from auvdp_cli.model.allocation import allocate, scenario_box
from auvdp_cli.model.lyapunov import AuxiliaryLaw, tau_a_function
from auvdp_cli.model.vehicle import NTAU, NX, Vehicle
from auvdp_cli.scenario.controllers import ControllerSpec
from auvdp_cli.scenario.schema import Scenario


class PDSpec(ControllerSpec):
    """The multivariate nonlinear PD law (5) with allocation (10), saturated to u_max."""

    kind: str = Field(
        description="`pd`: the multivariate nonlinear PD law (5) with allocation (10), "
        "saturated to u_max"
    )


class PD(Controller):
    """u = sat(B+ tau_a(x)) into the thrust box: the auxiliary law alone, the paper's baseline (with
    ``auxiliary.ki`` > 0 the PID-type law: tau_a(x) + tau_i)."""

    Spec = PDSpec
    colour = "black"
    theory = True

    @classmethod
    def unused_keys(cls, entry: Mapping[str, Any]) -> dict[str, tuple[str, str]]:
        """``limits.du_max``: the PD law never imposes it."""
        why = f"{entry['name']} ({entry['kind']}) only measures its increments against it"
        return {"limits.du_max": (why, "sweep it for inmpc entries (--only inmpc)")}

    def __init__(self, spec: PDSpec, scenario: Scenario, vehicle: Vehicle) -> None:
        super().__init__(spec, scenario, vehicle)
        self.vehicle = vehicle
        self.box = scenario_box(scenario)
        self.law = AuxiliaryLaw(vehicle, scenario.auxiliary)
        self.integral = IntegralTerm(scenario.auxiliary, scenario.dt)

    def reset(self) -> None:
        """Zero the integral term (the PD law itself is static)."""
        self.integral.reset()

    def step(self, inp: StepInput) -> tuple[np.ndarray, StepInfo]:
        """Thrusts for the error state inp.e (6,)."""
        start, e = time.perf_counter(), inp.e
        tau_a = self.law.tau(e)
        u = allocate(self.vehicle, tau_a + self.integral.force(e), self.box)
        self.integral.update(e)
        return u, StepInfo(solve_time=time.perf_counter() - start, h=tau_a)

    def static_law(self) -> StaticLaw | None:
        """The law (5) with allocation (10) as a Function of e and [kp, kd, B+, the box];
        None with an integral term (the law then has a state)."""
        if self.integral.active:
            return None
        B_pinv, box = self.vehicle.B_pinv, self.box
        values = np.concatenate([self.law.gains, B_pinv.ravel(order="F"), box.lo, box.hi])
        return StaticLaw(_law_function(self.vehicle.n_thrusters), values)


@cache
def _law_function(m: int) -> ca.Function:
    """(e, p) -> (u, tau_a) of :meth:`PD.step` for m thrusters, the numbers in p: one
    Function of the process for every vehicle, gain and limit."""
    e, p = ca.SX.sym("e", NX), ca.SX.sym("p", 6 + 5 * m)
    tau_a = tau_a_function()(e, p[:3], p[3:6])
    B_pinv = ca.reshape(p[6 : 6 + NTAU * m], m, NTAU)
    lo, hi = p[6 + NTAU * m : 6 + 4 * m], p[6 + 4 * m :]
    u = ca.fmin(ca.fmax(ca.mtimes(B_pinv, tau_a), lo), hi)
    return ca.Function("pd_law", [e, p], [u, tau_a], ["e", "p"], ["u", "h"])
