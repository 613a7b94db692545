"""The Lyapunov-based NMPC of problem (4), and the shared machinery of problem (19).

The NLP is a multiple-shooting transcription with stage-wise ordered variables
``[z_0, x_1, z_1, x_2, ..., z_{N-1}, x_N]`` (z the decision input of a stage), built once
with the parameter x(t); each step only passes the measured error state and a warm start.
The cost integral (4a) is discretized with the rectangle rule over the piecewise-constant
inputs S(delta):  J = delta sum_k (|x_k|_Q^2 + |tau_k|_R^2) + |x_N|_P^2.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from auvdp_cli.allocation import allocate
from auvdp_cli.config import NMPCSpec, Scenario, as_matrix
from auvdp_cli.controllers.auxiliary import AuxiliaryLaw
from auvdp_cli.controllers.base import StepInfo
from auvdp_cli.errors import SolverError
from auvdp_cli.vehicle import NTAU, NU, NX, Vehicle

_IPOPT_DEFAULTS: dict[str, object] = {
    "print_level": 0,
    "sb": "yes",
    "max_iter": 200,
    "bound_relax_factor": 0.0,  # bounds (4c)/(19c) held exactly, not within 1e-8
    "warm_start_init_point": "yes",
}


@dataclass
class _Constraints:
    """Rows g of the NLP with their bounds, gathered while transcribing."""

    g: list[ca.MX] = field(default_factory=list)
    lb: list[float] = field(default_factory=list)
    ub: list[float] = field(default_factory=list)

    def add(self, expr: ca.MX, lb: float, ub: float) -> None:
        self.g.append(expr)
        self.lb += [lb] * expr.numel()
        self.ub += [ub] * expr.numel()


class NMPC:
    """Problem (4): the thrusts u over the horizon are the decision variables.

    Subclasses change what a stage's decision variable is (:meth:`_to_tau`), its bounds
    (:meth:`_input_bound`), the stage constraints (:meth:`_stage_constraints`), and how the
    first input becomes thrusts (:meth:`_thrusts`).
    """

    kind = "nmpc"
    nz = NU

    def __init__(self, spec: NMPCSpec, scenario: Scenario, vehicle: Vehicle) -> None:
        self.name = spec.name
        self.spec = spec
        self.vehicle = vehicle
        self.dt = scenario.dt
        self.u_max = scenario.limits.u_max
        self.law = AuxiliaryLaw(vehicle, scenario.auxiliary)
        self.horizon = spec.horizon
        self.predict = vehicle.discretize(
            scenario.dt, spec.prediction.substeps, spec.prediction.method
        )
        self._solver, self._lbx, self._ubx, self._lbg, self._ubg = self._build()
        self.reset()

    # --- the parts (19) changes ------------------------------------------------------

    def _to_tau(self, z: Any) -> Any:
        """Generalized force of a stage's decision variable (MX or DM): tau = B u."""
        return ca.mtimes(ca.DM(self.vehicle.B_matrix), z)

    def _input_bound(self) -> float:
        """Box bound of every decision input: |u_i| <= u_max, (4c)."""
        return self.u_max

    def _stage_constraints(self, k: int, x: ca.MX, tau: ca.MX, c: _Constraints) -> None:
        """Constraints of stage k beyond the dynamics; (4) has only the contraction (4d)."""
        if k == 0:
            self._contraction(x, tau, c)

    def _thrusts(self, z0: np.ndarray) -> np.ndarray:
        """Thrusts to apply from the first decision input."""
        return z0

    def _candidate_input(self, x: np.ndarray) -> np.ndarray:
        """The theorem's feasible candidate at x: h(x) = B+ tau_a(x), (13)."""
        return allocate(self.vehicle, self.law.tau(x), self.u_max)

    # --- shared ----------------------------------------------------------------------

    def _contraction(self, x0: ca.MX, tau0: ca.MX, c: _Constraints) -> None:
        """(4d)/(19f): dV/dx f(x(0), tau(0)) <= dV/dx f(x(0), tau_a(x(0)))."""
        c.add(self.law.rate(x0, tau0) - self.law.rate(x0, self.law.tau_a(x0)), -ca.inf, 0.0)

    def _build(self) -> tuple[ca.Function, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        Q = ca.DM(as_matrix(self.spec.Q, NX))
        R = ca.DM(as_matrix(self.spec.R, NTAU))
        P = ca.DM(as_matrix(self.spec.P, NX))
        x0 = ca.MX.sym("x0", NX)
        w = ca.DM.zeros(NTAU)
        variables, lbx, ubx = [], [], []
        c = _Constraints()
        cost = ca.MX(0)
        xk = x0
        bound = self._input_bound()
        for k in range(self.horizon):
            zk = ca.MX.sym(f"z{k}", self.nz)
            x_next = ca.MX.sym(f"x{k + 1}", NX)
            variables += [zk, x_next]
            lbx += [-bound] * self.nz + [-np.inf] * NX
            ubx += [bound] * self.nz + [np.inf] * NX
            tau = self._to_tau(zk)
            cost += self.dt * (ca.bilin(Q, xk, xk) + ca.bilin(R, tau, tau))
            self._stage_constraints(k, xk, tau, c)
            c.add(self.predict(xk, tau, w) - x_next, 0.0, 0.0)
            xk = x_next
        cost += ca.bilin(P, xk, xk)
        nlp = {"x": ca.vertcat(*variables), "p": x0, "f": cost, "g": ca.vertcat(*c.g)}
        ipopt = {**_IPOPT_DEFAULTS, **self.spec.solver_options}
        opts: dict[str, Any] = {"print_time": False, "ipopt": ipopt}
        try:
            solver = ca.nlpsol(f"{self.kind}_{self.name}", "ipopt", nlp, opts)
        except RuntimeError as exc:
            raise SolverError(f"controller {self.name!r}: cannot build the solver: {exc}") from None
        return solver, *(np.array(a, dtype=float) for a in (lbx, ubx, c.lb, c.ub))  # type: ignore[return-value]

    def reset(self) -> None:
        """Forget the warm start."""
        self._guess: np.ndarray | None = None
        self._lam_x: np.ndarray | None = None
        self._lam_g: np.ndarray | None = None

    def _rollout(self, x: np.ndarray) -> np.ndarray:
        """Initial guess: the candidate solution (13)/(33), the auxiliary law rolled out."""
        guess = []
        for _ in range(self.horizon):
            z = self._candidate_input(x)
            tau = self._to_tau(ca.DM(z))
            x = np.asarray(self.predict(x, tau, np.zeros(NTAU))).ravel()
            guess += [z, x]
        return np.concatenate(guess)

    def _shift(self, v: np.ndarray) -> np.ndarray:
        """Drop the first stage [z_0, x_1] of a stage-ordered vector and repeat the last."""
        stage = self.nz + NX
        return np.concatenate([v[stage:], v[-stage:]])

    def step(self, e: np.ndarray) -> tuple[np.ndarray, StepInfo]:
        """Solve the NLP at the error state e (6,); thrusts of the first stage."""
        e = np.asarray(e, dtype=float)
        if self._guess is None:
            self._guess = self._rollout(e)
        args: dict[str, Any] = {
            "x0": self._guess,
            "p": e,
            "lbx": self._lbx,
            "ubx": self._ubx,
            "lbg": self._lbg,
            "ubg": self._ubg,
        }
        if self._lam_x is not None:
            args |= {"lam_x0": self._lam_x, "lam_g0": self._lam_g}
        start = time.perf_counter()
        result = self._solver(**args)
        elapsed = time.perf_counter() - start
        stats = self._solver.stats()
        sol = np.asarray(result["x"], dtype=float).ravel()
        ok = bool(stats["success"]) and bool(np.all(np.isfinite(sol)))
        info = dict(
            solve_time=elapsed,
            iterations=int(stats.get("iter_count", 0)),
            success=ok,
            status=str(stats.get("return_status", "")),
        )
        if not ok:
            self.reset()
            u = self._thrusts(self._candidate_input(e))
            return u, StepInfo(fallback=True, **info)  # type: ignore[arg-type]
        self._guess = self._shift(sol)
        self._lam_x = self._shift(np.asarray(result["lam_x"]).ravel())
        self._lam_g = np.asarray(result["lam_g"]).ravel()  # rows are not uniform per stage
        return self._thrusts(sol[: self.nz]), StepInfo(**info)  # type: ignore[arg-type]
