"""The NMPC with incremental input constraints, problem (19).

The decision variables are the generalized forces tau over the horizon; the applied
thrusts are u = B+ tau(0), eq. (10). Constraints: ||tau||_inf <= tau_max (19c),
||f(x, tau)||_inf <= H at every predicted step (19d), ||tau(0) - tau_a(x(0))||_inf <=
Delta tau_max (19e) and the contraction (19f).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import casadi as ca
import numpy as np
from pydantic import Field

from auvdp_cli.control.nmpc import NMPC, NMPCSpec, Symbolic, _Constraints
from auvdp_cli.model.allocation import allocate, scenario_box
from auvdp_cli.model.vehicle import NTAU, Vehicle, vehicle_of
from auvdp_cli.scenario.controllers import ControllerSpec
from auvdp_cli.scenario.schema import Scenario
from auvdp_cli.scenario.values import Positive


class INMPCSpec(NMPCSpec):
    """Problem (19): forces as decision variables with the incremental input constraints."""

    kind: str = Field(
        description="`inmpc`: problem (19), forces as decision variables with the "
        "incremental input constraints"
    )
    H: Positive = Field(200.0, title="H", description="bound of (19d), ||f(x, tau)||_inf <= H")
    tau_max: Positive | None = Field(
        None,
        title="τ_max [N]",
        description="|tau_i| <= tau_max (19c); none: u_max / ||B+||_inf (318.1 with the "
        "default limits), eq. (11), following the limits",
    )
    dtau_max: Positive | None = Field(
        None,
        title="Δτ_max [N]",
        description="|tau_i(t_k) - tau_i(t_k-1)| <= dtau_max (19e); none: du_max / "
        "(2 ||B+||_inf) (31.8 with the default limits), the first term of (21), following "
        "the limits",
    )


def derived_limits(spec: INMPCSpec, scenario: Scenario, vehicle: Vehicle) -> tuple[float, float]:
    """(tau_max, Delta tau_max): the config's values, or the paper's derivations
    u_max / ||B+||_inf of (11) and Delta u_max / (2 ||B+||_inf), the first term of (21),
    with u_max the inner symmetric bound of the thrust box."""
    b_plus = vehicle.b_plus
    u_max = scenario_box(scenario).inner
    tau_max = spec.tau_max if spec.tau_max is not None else u_max / b_plus
    dtau_max = spec.dtau_max if spec.dtau_max is not None else scenario.limits.du_max / (2 * b_plus)
    return float(tau_max), float(dtau_max)


class IncrementalNMPC(NMPC):
    """Problem (19): forces as decision variables, thrusts by pseudo-inverse allocation."""

    Spec = INMPCSpec
    colour = "red"
    code_name = "inmpc"

    @classmethod
    def unused_keys(cls, entry: Mapping[str, Any]) -> dict[str, tuple[str, str]]:
        """``limits.du_max`` when ``dtau_max`` is pinned; ``limits.u_max`` and ``u_min``
        when ``tau_max`` is (its thrusts are B+ tau, bounded through tau_max alone)."""
        unused: dict[str, tuple[str, str]] = {}
        for pinned, keys in (("dtau_max", ["du_max"]), ("tau_max", ["u_max", "u_min"])):
            if entry.get(pinned) is not None:
                why = f"{entry['name']} pins {pinned} = {entry[pinned]:g}, which does not follow it"
                fix = f"free it: --set controllers.{entry['name']}.{pinned}=null"
                unused |= {f"limits.{key}": (why, fix) for key in keys}
        return unused

    @classmethod
    def residuals(cls, run: Any, scenario: Scenario, spec: ControllerSpec) -> dict[str, np.ndarray]:
        """(4c) and (19f) as for ``nmpc``, and the rows of (19) at stage 0: ``tau``,
        max |tau_i| - tau_max (19c); ``f``, max |f(x, tau)|_i - H at the measured state
        (19d); ``dtau``, max |tau - h(x)|_i - Delta tau_max (19e) (NaN on fallback steps)."""
        assert isinstance(spec, INMPCSpec)
        vehicle = vehicle_of(scenario)
        tau_max, dtau_max = derived_limits(spec, scenario, vehicle)
        n = run.tau.shape[0]
        zero = np.zeros((NTAU, n))
        xdot = np.asarray(vehicle.dynamics.map(n)(run.x_meas.T, run.tau.T, zero)).T
        dtau = np.where(run.fallback, np.nan, np.abs(run.tau - run.h).max(axis=1) - dtau_max)
        return {
            **super().residuals(run, scenario, spec),
            "tau": np.abs(run.tau).max(axis=1) - tau_max,
            "f": np.abs(xdot).max(axis=1) - spec.H,
            "dtau": dtau,
        }

    def __init__(self, spec: INMPCSpec, scenario: Scenario, vehicle: Vehicle) -> None:
        self.tau_max, self.dtau_max = derived_limits(spec, scenario, vehicle)
        self.H = spec.H
        super().__init__(spec, scenario, vehicle)

    def _input_bound(self) -> tuple[np.ndarray, np.ndarray]:
        return np.full(NTAU, -self.tau_max), np.full(NTAU, self.tau_max)  # (19c)

    def _input_scale(self) -> float:
        return self.tau_max

    def _stage_constraints(
        self, k: int, x: Symbolic, tau: Symbolic, w: Symbolic, c: _Constraints
    ) -> None:
        if k == 0:  # h(x) = tau_a(x) - w, the paper's tau_a for w = 0
            c.add(tau + w - self._tau_a(x), -self.dtau_max, self.dtau_max)  # (19e)
            self._contraction(x, tau, w, c)  # (19f)
        c.add(self.vehicle.dynamics(x, tau, w), -self.H, self.H, soft=k > 0)  # (19d)

    def _thrusts(self, z0: np.ndarray) -> np.ndarray:
        return allocate(self.vehicle, z0)  # (10)

    def _candidate_values(self) -> np.ndarray:
        return np.array([self.tau_max])

    def _candidate_of(
        self, x: Symbolic, w: Symbolic, kp: Symbolic, kd: Symbolic, c: Symbolic
    ) -> Symbolic:
        """The feasible candidate (33), h(x) = tau_a(x) - w, within the box (19c)."""
        return ca.fmin(ca.fmax(self.law.tau_a_of(x, kp, kd) - w, -c[0]), c[0])

    def _fallback_thrusts(self, x: np.ndarray, w: np.ndarray) -> np.ndarray:
        return allocate(self.vehicle, self._candidate_input(x, w))
