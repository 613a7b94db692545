"""A vehicle in the horizontal plane: eqs. (1)-(3) of the paper.

This module is the single source of truth for the vehicle model. One symbolic CasADi
function of the dynamics, :func:`dynamics`, drives the plant integrator, the NMPC
predictions and the theory checks. A :class:`Vehicle` is built from a scenario's
``vehicle`` section (:func:`vehicle_of`); the presets' numbers are in
:mod:`auvdp_cli.scenario.vehicle`, their sources in ``docs/reference/vehicles/``.

The state is ``x = [x, y, psi, u, v, r]`` (m, m, rad, m/s, m/s, rad/s), the generalized
force ``tau = [F_u, F_v, F_r]`` (N, N, N m), the thrusts ``u`` (m horizontal thrusters, N).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from auvdp_cli.scenario.vehicle import VehicleSpec

if TYPE_CHECKING:
    from auvdp_cli.scenario.schema import Scenario

NX = 6  # state size
NTAU = 3  # generalized force size


@dataclass(frozen=True)
class Vehicle:
    """Parameters of the 3-DOF model (1)-(3).

    Attributes
    ----------
    M_udot, M_vdot, M_rdot : float
        Inertia including added mass, kg and kg m^2 (M = diag of these, P-1).
    X_u, Y_v, N_r : float
        Linear damping, positive numbers.
    D_u, D_v, D_r : float
        Quadratic damping, positive numbers.
    B : tuple of tuples, shape (3, m)
        Thrust configuration matrix, tau = B u, for m >= 3 thrusters.
    """

    M_udot: float
    M_vdot: float
    M_rdot: float
    X_u: float
    Y_v: float
    N_r: float
    D_u: float
    D_v: float
    D_r: float
    B: tuple[tuple[float, ...], ...]

    @classmethod
    def from_spec(cls, spec: VehicleSpec) -> Vehicle:
        """The vehicle a scenario's (resolved) ``vehicle`` section describes."""
        (M_u, M_v, M_r), (X_u, Y_v, N_r) = spec.mass, spec.linear_damping
        D_u, D_v, D_r = spec.quadratic_damping
        return cls(
            M_udot=float(M_u),
            M_vdot=float(M_v),
            M_rdot=float(M_r),
            X_u=float(X_u),
            Y_v=float(Y_v),
            N_r=float(N_r),
            D_u=float(D_u),
            D_v=float(D_v),
            D_r=float(D_r),
            B=tuple(tuple(float(b) for b in row) for row in spec.B_matrix),
        )

    @property
    def n_thrusters(self) -> int:
        """m, the number of thrusters (columns of B)."""
        return len(self.B[0])

    @property
    def M(self) -> np.ndarray:
        """Inertia matrix M, shape (3, 3)."""
        return np.diag([self.M_udot, self.M_vdot, self.M_rdot])

    @property
    def B_matrix(self) -> np.ndarray:
        """Thrust configuration matrix B, shape (3, m)."""
        return np.array(self.B, dtype=float)

    @cached_property
    def B_pinv(self) -> np.ndarray:
        """Moore-Penrose pseudo-inverse B+ = B^T (B B^T)^-1, shape (m, 3), eq. (10)."""
        B = self.B_matrix
        return B.T @ np.linalg.inv(B @ B.T)

    @property
    def b_plus(self) -> float:
        """||B+||_inf, the maximum absolute row sum of B+ (the paper's b-bar-plus)."""
        return float(np.abs(self.B_pinv).sum(axis=1).max())

    @property
    def m_underbar(self) -> float:
        """Smallest eigenvalue of M (property P-1)."""
        return float(min(self.M_udot, self.M_vdot, self.M_rdot))

    def C(self, nu):
        """Coriolis and centripetal matrix C(v), skew-symmetric (P-2)."""
        u, v = nu[0], nu[1]
        z = 0 * u
        rows = [
            [z, z, -self.M_vdot * v],
            [z, z, self.M_udot * u],
            [self.M_vdot * v, -self.M_udot * u, z],
        ]
        return _matrix(rows, nu)

    def D(self, nu):
        """Damping matrix D(v) = diag(X_u, Y_v, N_r) + diag(D_u|u|, D_v|v|, D_r|r|) (P-4)."""
        u, v, r = nu[0], nu[1], nu[2]
        z = 0 * u
        rows = [
            [self.X_u + self.D_u * _abs(u), z, z],
            [z, self.Y_v + self.D_v * _abs(v), z],
            [z, z, self.N_r + self.D_r * _abs(r)],
        ]
        return _matrix(rows, nu)

    @cached_property
    def dynamics(self) -> ca.Function:
        """f(x, tau, w) -> xdot, eq. (3) with the external force w of eq. (1).

        Inputs x (6), tau (3) in N and N m, w (3) in the body frame; output xdot (6).
        """
        x = ca.SX.sym("x", NX)
        tau = ca.SX.sym("tau", NTAU)
        w = ca.SX.sym("w", NTAU)
        psi, nu = x[2], x[3:6]
        nu_dot = ca.solve(
            ca.DM(self.M), tau + w - ca.mtimes(self.C(nu), nu) - ca.mtimes(self.D(nu), nu)
        )
        xdot = ca.vertcat(ca.mtimes(rotation(psi), nu), nu_dot)
        return ca.Function("f", [x, tau, w], [xdot], ["x", "tau", "w"], ["xdot"])

    def discretize(self, dt: float, substeps: int = 1, method: str = "rk4") -> ca.Function:
        """One sampling period of (3) under a zero-order hold: F(x, tau, w) -> x_next.

        Parameters
        ----------
        dt : float
            Sampling period delta, s.
        substeps : int
            Integration steps inside one period.
        method : {"rk4", "euler"}
            Explicit Runge-Kutta of order 4, or explicit Euler.
        """
        x = ca.MX.sym("x", NX)
        tau = ca.MX.sym("tau", NTAU)
        w = ca.MX.sym("w", NTAU)
        xk = _integrate(self.dynamics, x, tau, w, dt / substeps, substeps, method)
        return ca.Function("F", [x, tau, w], [xk], ["x", "tau", "w"], ["x_next"]).expand()

    def sampled(self, substeps: int = 1, method: str = "rk4") -> ca.Function:
        """The same period with the period as an input, F(x, tau, w, dt) -> x_next (SX), so
        that compiled stage code serves every dt."""
        x, tau, w = ca.SX.sym("x", NX), ca.SX.sym("tau", NTAU), ca.SX.sym("w", NTAU)
        dt = ca.SX.sym("dt")
        xk = _integrate(self.dynamics, x, tau, w, dt / substeps, substeps, method)
        return ca.Function("F", [x, tau, w, dt], [xk], ["x", "tau", "w", "dt"], ["x_next"])


def _integrate(f: ca.Function, x: Any, tau: Any, w: Any, h: Any, substeps: int, method: str) -> Any:
    """``substeps`` explicit steps of length h of x' = f(x, tau, w): RK4 or Euler."""
    xk = x
    for _ in range(substeps):
        if method == "rk4":
            k1 = f(xk, tau, w)
            k2 = f(xk + h / 2 * k1, tau, w)
            k3 = f(xk + h / 2 * k2, tau, w)
            k4 = f(xk + h * k3, tau, w)
            xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        elif method == "euler":
            xk = xk + h * f(xk, tau, w)
        else:
            raise ValueError(f"unknown integration method {method!r}")
    return xk


def rotation(psi):
    """R(psi) of eq. (2), numpy or CasADi."""
    c, s = _cos(psi), _sin(psi)
    z = 0 * psi
    return _matrix([[c, -s, z], [s, c, z], [z, z, 1 + z]], psi)


def wrap_angle(a):
    """Wrap an angle (or array of angles) to (-pi, pi]."""
    if isinstance(a, float):  # one angle (np.float64 too): Python's % is numpy's np.mod
        w = (a + math.pi) % (2 * math.pi) - math.pi
        return np.float64(math.pi if w == -math.pi else w)
    a = np.asarray(a, dtype=float)
    w = np.mod(a + np.pi, 2 * np.pi) - np.pi
    return np.where(w == -np.pi, np.pi, w)


def _is_casadi(x) -> bool:
    return isinstance(x, (ca.SX, ca.MX, ca.DM))


def _matrix(rows, like):
    if _is_casadi(like):
        return ca.vertcat(*[ca.horzcat(*row) for row in rows])
    return np.array(rows, dtype=float)


def _abs(a):
    return ca.fabs(a) if _is_casadi(a) else np.abs(a)


def _cos(a):
    return ca.cos(a) if _is_casadi(a) else np.cos(a)


def _sin(a):
    return ca.sin(a) if _is_casadi(a) else np.sin(a)


#: The paper's vehicle, the default preset (for tests and examples; the code takes the
#: vehicle from the scenario).
FALCON = Vehicle.from_spec(VehicleSpec())


def vehicle_of(scenario: Scenario) -> Vehicle:
    """The nominal vehicle of a scenario (the controllers' model), built once per distinct
    ``vehicle`` section."""
    return _vehicle(json.dumps(scenario.vehicle.model_dump(mode="json"), sort_keys=True))


def vehicle_of_config(config: Mapping[str, Any]) -> Vehicle:
    """The vehicle of a resolved scenario given as plain data (a run file's config); a
    config from before scenarios had a ``vehicle`` section is the Falcon's."""
    return _vehicle(json.dumps(config.get("vehicle") or {}, sort_keys=True))


@lru_cache(maxsize=64)
def _vehicle(spec: str) -> Vehicle:
    return Vehicle.from_spec(VehicleSpec.model_validate(json.loads(spec)))
