"""An LQR for dynamic positioning, as an auvdp controller kind: the whole plug-in.

The law is u = sat(B+ tau), tau = -K z with z the error state e, its position turned into
the body frame (:func:`body_error`): K is the infinite-horizon discrete LQR gain of the
vehicle's model linearized at the target (e = 0, tau = 0, no external force) and sampled
with the scenario's dt, for the stage cost e^T Q e + rho tau^T R tau (the paper's (4a)
weights by default). It sees only the error state: no constraint, no Lyapunov guarantee,
a baseline to compare the paper's controllers with.

A scenario names it as ``kind: lqr`` (the entry point in this package's pyproject.toml)
or as ``kind: auvdp_lqr:LQR``.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import casadi as ca
import numpy as np
from pydantic import Field

from auvdp_cli.control import Controller, StepInfo, StepInput
from auvdp_cli.model.allocation import allocate, scenario_box
from auvdp_cli.model.lyapunov import AuxiliaryLaw
from auvdp_cli.model.vehicle import NTAU, NX, Vehicle
from auvdp_cli.scenario.controllers import ControllerSpec
from auvdp_cli.scenario.schema import Scenario


class LQRSpec(ControllerSpec):
    """The keys of an ``lqr`` entry."""

    kind: str = Field(description="`lqr`: the discrete LQR of the model linearized at the target")
    Q: list[float] = Field(
        [1e4, 1e4, 1e2, 1e1, 1e1, 1e1],
        min_length=NX,
        max_length=NX,
        description="diagonal state weight (the paper's Q)",
    )
    R: list[float] = Field(
        [5e-3, 5e-3, 5e-2],
        min_length=NTAU,
        max_length=NTAU,
        description="diagonal weight of the force tau (the paper's R)",
    )
    rho: float = Field(1.0, gt=0, description="scales R: larger is gentler")


class LQR(Controller):
    """u = sat(B+ tau), tau = -K z (see the module's docstring)."""

    Spec = LQRSpec
    colour = "tab:green"

    @classmethod
    def unused_keys(cls, entry: Mapping[str, Any]) -> dict[str, tuple[str, str]]:
        """``limits.du_max``: the law never imposes it (the runs are measured against it)."""
        why = f"{entry['name']} (lqr) only measures its increments against it"
        return {"limits.du_max": (why, "sweep a key of the lqr entry, such as rho")}

    def __init__(self, spec: LQRSpec, scenario: Scenario, vehicle: Vehicle) -> None:
        super().__init__(spec, scenario, vehicle)
        self.vehicle, self.box = vehicle, scenario_box(scenario)
        self.law = AuxiliaryLaw(vehicle, scenario.auxiliary)  # h(x), for the logs
        A, B = linearized(vehicle, scenario.dt)
        self.K = lqr_gain(A, B, np.diag(spec.Q), spec.rho * np.diag(spec.R))

    def step(self, inp: StepInput) -> tuple[np.ndarray, StepInfo]:
        """Thrusts for the error state inp.e."""
        start = time.perf_counter()
        u = allocate(self.vehicle, -self.K @ body_error(inp.e), self.box)
        return u, StepInfo(solve_time=time.perf_counter() - start, h=self.law.tau(inp.e))


def body_error(e: np.ndarray) -> np.ndarray:
    """The error state with its position in the body frame, [R(psi)^T p, psi, nu]: the
    linearization's coordinates at every heading (the pose error's kinematics are then
    the same at every psi, as in the DP laws of the paper's (5))."""
    c, s = np.cos(e[2]), np.sin(e[2])
    return np.array([c * e[0] + s * e[1], -s * e[0] + c * e[1], *e[2:]])


def linearized(vehicle: Vehicle, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """A = dF/dx and B = dF/dtau of the sampled model F at x = 0, tau = 0, w = 0."""
    F = vehicle.discretize(dt)
    x, tau = ca.SX.sym("x", NX), ca.SX.sym("tau", NTAU)
    x_next = F(x, tau, ca.DM.zeros(NTAU))
    jac = ca.Function("linearized", [x, tau], [ca.jacobian(x_next, x), ca.jacobian(x_next, tau)])
    A, B = jac(np.zeros(NX), np.zeros(NTAU))
    return np.array(A), np.array(B)


def lqr_gain(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """K = (R + B^T P B)^-1 B^T P A with P the stabilizing solution of the discrete
    algebraic Riccati equation, by its fixed-point iteration from P = Q."""
    P = Q
    for _ in range(100_000):
        K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        nxt = Q + A.T @ P @ (A - B @ K)
        if np.allclose(nxt, P, rtol=1e-12, atol=0.0):
            return K
        P = 0.5 * (nxt + nxt.T)
    raise RuntimeError("the Riccati iteration did not converge")
