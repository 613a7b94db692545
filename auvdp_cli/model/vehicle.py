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
    M_coupling : tuple of 3 floats
        The off-diagonal entries M_12, M_13, M_23 of a symmetric M (Fossen's 3-DOF model;
        zero in the paper's).
    D_coupling : tuple of 6 floats
        The off-diagonal entries D_12, D_13, D_21, D_23, D_31, D_32 of the linear damping
        (which need not be symmetric), as positive-damping numbers like X_u.
    coriolis : bool
        Whether C(v) of the mass matrix acts (False: a linear DP model, as MSS ``supply.m``).
    thruster_lag : tuple of floats
        Each thruster's time constant T_i, s, of the first-order lag of its thrust f_i on
        its command u_i, f_i' = (u_i - f_i) / T_i (0: none); empty when no thruster lags.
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
    M_coupling: tuple[float, float, float] = (0.0, 0.0, 0.0)
    D_coupling: tuple[float, float, float, float, float, float] = (0.0,) * 6
    coriolis: bool = True
    thruster_lag: tuple[float, ...] = ()

    @classmethod
    def from_spec(cls, spec: VehicleSpec) -> Vehicle:
        """The vehicle a scenario's (resolved) ``vehicle`` section describes."""
        M, D = spec.mass_matrix, spec.damping_matrix
        D_u, D_v, D_r = spec.quadratic_damping
        return cls(
            M_udot=float(M[0, 0]),
            M_vdot=float(M[1, 1]),
            M_rdot=float(M[2, 2]),
            X_u=float(D[0, 0]),
            Y_v=float(D[1, 1]),
            N_r=float(D[2, 2]),
            D_u=float(D_u),
            D_v=float(D_v),
            D_r=float(D_r),
            B=tuple(tuple(float(b) for b in row) for row in spec.B_matrix),
            M_coupling=(float(M[0, 1]), float(M[0, 2]), float(M[1, 2])),
            D_coupling=tuple(float(D[i, j]) for i, j in _OFF_DIAGONAL),  # type: ignore[arg-type]
            coriolis=spec.coriolis == "from-mass",
            thruster_lag=spec.time_constants if any(spec.time_constants) else (),
        )

    @property
    def coupled(self) -> bool:
        """Whether M or the linear damping has off-diagonal entries (the paper's are
        diagonal)."""
        return any(self.M_coupling) or any(self.D_coupling)

    @property
    def n_thrusters(self) -> int:
        """m, the number of thrusters (columns of B)."""
        return len(self.B[0])

    @property
    def M(self) -> np.ndarray:
        """Inertia matrix M, rigid body plus added mass, symmetric, shape (3, 3)."""
        M = np.diag([self.M_udot, self.M_vdot, self.M_rdot])
        M[0, 1], M[0, 2], M[1, 2] = self.M_coupling
        M[1, 0], M[2, 0], M[2, 1] = self.M_coupling
        return M

    @property
    def D_linear(self) -> np.ndarray:
        """The linear damping matrix, shape (3, 3) (D(v) at v = 0)."""
        D = np.diag([self.X_u, self.Y_v, self.N_r])
        for (i, j), d in zip(_OFF_DIAGONAL, self.D_coupling, strict=True):
            D[i, j] = d
        return D

    @cached_property
    def B_matrix(self) -> np.ndarray:
        """Thrust configuration matrix B, shape (3, m), read-only (made once: a step uses
        it)."""
        B = np.array(self.B, dtype=float)
        B.setflags(write=False)
        return B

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
        if not any(self.M_coupling):
            return float(min(self.M_udot, self.M_vdot, self.M_rdot))
        return float(np.linalg.eigvalsh(self.M)[0])

    def C(self, nu):
        """Coriolis and centripetal matrix C(v) of M, skew-symmetric (P-2): with a = M v,
        [[0, 0, -a_2], [0, 0, a_1], [a_2, -a_1, 0]] (Fossen's 3-DOF form); zero without
        ``coriolis``."""
        M, z = self.M, 0 * nu[0]
        if not self.coriolis:
            return _matrix([[z, z, z], [z, z, z], [z, z, z]], nu)
        # -a_i as the sum of -M_ij v_j: the paper's (-M_vdot) v for a diagonal M
        a1, a2, minus_a1, minus_a2 = (_dot(row, nu) for row in (M[0], M[1], -M[0], -M[1]))
        rows = [[z, z, minus_a2], [z, z, a1], [a2, minus_a1, z]]
        return _matrix(rows, nu)

    def D(self, nu):
        """Damping matrix D(v) = D_linear + diag(D_u|u|, D_v|v|, D_r|r|) (P-4)."""
        quadratic = (self.D_u * _abs(nu[0]), self.D_v * _abs(nu[1]), self.D_r * _abs(nu[2]))
        D, z = self.D_linear, 0 * nu[0]
        rows = [[float(D[i, j]) + z if D[i, j] else z for j in range(3)] for i in range(3)]
        for i in range(3):
            rows[i][i] = float(D[i, i]) + quadratic[i]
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


def lagged_period(vehicle: Vehicle, substeps: int) -> ca.Function:
    """One sampling period of the vehicle and its thrusters' lag under a held command:
    F(x, f, u, w, dt) -> [x_next; f_next; f_mean], f the thrusts (those without lag follow u
    at once) and f_mean their mean over the period.

    The lag f_i' = (u_i - f_i) / T_i is linear under the held u: f_i(s) = u_i + (f_i - u_i)
    exp(-s / T_i) exactly, at any T_i (a lag shorter than a substep needs no small step), and
    RK4 integrates the vehicle under the thrusts at its stages' times."""
    m, lag = vehicle.n_thrusters, [float(T) for T in vehicle.thruster_lag]
    x, f, u = ca.SX.sym("x", NX), ca.SX.sym("f", m), ca.SX.sym("u", m)
    w, dt = ca.SX.sym("w", NTAU), ca.SX.sym("dt")
    B = ca.DM(vehicle.B_matrix)

    def thrusts(s: Any) -> Any:  # at the time s after the period's start
        return ca.vertcat(
            *[u[i] + (f[i] - u[i]) * ca.exp(-s / lag[i]) if lag[i] > 0 else u[i] for i in range(m)]
        )

    def xdot(xk: Any, s: Any) -> Any:
        return vehicle.dynamics(xk, ca.mtimes(B, thrusts(s)), w)

    h, xk = dt / substeps, x
    for j in range(substeps):
        s = j * h
        k1 = xdot(xk, s)
        k2 = xdot(xk + h / 2 * k1, s + h / 2)
        k3 = xdot(xk + h / 2 * k2, s + h / 2)
        k4 = xdot(xk + h * k3, s + h)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    mean = ca.vertcat(
        *[
            u[i] + (f[i] - u[i]) * lag[i] / dt * (1 - ca.exp(-dt / lag[i])) if lag[i] > 0 else u[i]
            for i in range(m)
        ]
    )
    out = ca.vertcat(xk, thrusts(dt), mean)
    return ca.Function("F_lag", [x, f, u, w, dt], [out], ["x", "f", "u", "w", "dt"], ["out"])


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


#: The off-diagonal (row, column) pairs of a 3 x 3 matrix, in the order of ``D_coupling``.
_OFF_DIAGONAL = ((0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1))


def _dot(row, nu):
    """sum_j row_j nu_j over the nonzero row_j (an SX expression keeps no zero terms)."""
    terms = [float(c) * nu[j] for j, c in enumerate(row) if c]
    total = terms[0] if terms else 0 * nu[0]
    for term in terms[1:]:
        total = total + term
    return total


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
