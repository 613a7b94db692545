"""The auxiliary DP law (5), its Lyapunov function (6) and the rate dV/dx f(x, tau).

The same law is the PD baseline and the h(x) of both NMPCs' contraction constraints.
"""

from __future__ import annotations

from functools import cache, cached_property
from typing import Any

import casadi as ca
import numpy as np

from auvdp_cli.model.native import Native
from auvdp_cli.model.vehicle import NTAU, NX, Vehicle, rotation
from auvdp_cli.scenario.schema import Auxiliary


def gain_matrix(gain: float | list[float]) -> np.ndarray:
    """K = k I for a scalar gain, diag(k) for three diagonal entries, shape (3, 3)."""
    return np.diag(np.broadcast_to(np.asarray(gain, dtype=float), (3,)))


class AuxiliaryLaw:
    """tau_a(x) = -R^T(psi) (K_p eta + K_d eta_dot), eq. (5), with V of eq. (6).

    All functions take the error state x (6,), the target at the origin.

    Attributes
    ----------
    tau_a : casadi.Function
        x -> tau_a (3,), eq. (5); eta_dot = R(psi) v by (2).
    V : casadi.Function
        x -> V = 1/2 v^T M v + 1/2 eta^T K_p eta, eq. (6).
    rate : casadi.Function
        (x, tau) -> dV/dx f(x, tau), the left-hand side of (4d) and (19f), in W.
    tau_a_of, rate_of : casadi.Function
        The same with the diagonals of the gains as inputs, (x, kp, kd) -> tau_a and
        (x, tau, kp) -> rate: an NLP that takes the gains as parameters compiles once for
        every gain.
    gains : ndarray, shape (6,)
        The diagonals of K_p and K_d, the values of those inputs.
    """

    def __init__(self, vehicle: Vehicle, gains: Auxiliary) -> None:
        self.vehicle = vehicle
        self.Kp = gain_matrix(gains.kp)
        self.Kd = gain_matrix(gains.kd)
        self.gains = np.concatenate([np.diag(self.Kp), np.diag(self.Kd)])
        x = ca.SX.sym("x", NX)
        tau = ca.SX.sym("tau", NTAU)
        kp = ca.SX.sym("kp", 3)
        eta, nu = x[0:3], x[3:6]
        V = 0.5 * ca.bilin(ca.DM(vehicle.M), nu, nu) + 0.5 * ca.sum1(kp * eta * eta)
        dV = ca.jacobian(V, x)
        xdot = vehicle.dynamics(x, tau, ca.DM.zeros(NTAU))
        self.tau_a_of = tau_a_function()  # the Function that tau() calls as C, too
        self.rate_of = ca.Function(
            "rate", [x, tau, kp], [ca.mtimes(dV, xdot)], ["x", "tau", "kp"], ["rate"]
        )
        Kp, Kd = ca.DM(np.diag(self.Kp)), ca.DM(np.diag(self.Kd))
        V_of = ca.Function("V", [x, kp], [V])
        self.tau_a = ca.Function("tau_a", [x], [self.tau_a_of(x, Kp, Kd)], ["x"], ["tau_a"])
        self.V = ca.Function("V", [x], [V_of(x, Kp)], ["x"], ["V"])
        self.rate = ca.Function(
            "rate", [x, tau], [self.rate_of(x, tau, Kp)], ["x", "tau"], ["rate"]
        )

    def tau(self, x: np.ndarray) -> np.ndarray:
        """tau_a(x) as an array, shape (3,): one C call (:mod:`auvdp_cli.model.native`)."""
        return self._tau(x, self.gains[:3], self.gains[3:])

    @cached_property
    def _tau(self) -> Native:
        return Native(self.tau_a_of)

    def lyapunov(self, x: np.ndarray) -> float:
        """V(x)."""
        return float(self.V(x))

    def lyapunov_rate(self, x: np.ndarray, tau: np.ndarray) -> float:
        """dV/dx f(x, tau)."""
        return float(self.rate(x, tau))


def _tau_a(x: Any, kp: Any, kd: Any) -> Any:
    """tau_a of (5) as a CasADi expression of the error state and the gains' diagonals."""
    eta, nu = x[0:3], x[3:6]
    R = rotation(x[2])
    eta_dot = ca.mtimes(R, nu)
    return -ca.mtimes(R.T, kp * eta + kd * eta_dot)


@cache
def tau_a_function() -> ca.Function:
    """(x, kp, kd) -> tau_a, one Function of the process (its compiled code serves every
    vehicle and gain)."""
    x, kp, kd = ca.SX.sym("x", NX), ca.SX.sym("kp", 3), ca.SX.sym("kd", 3)
    return ca.Function("tau_a", [x, kp, kd], [_tau_a(x, kp, kd)], ["x", "kp", "kd"], ["tau_a"])
