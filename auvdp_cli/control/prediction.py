"""The NMPC's prediction over one sampling period with the period as an input:
F(x, tau, w, dt) -> x_next, so that compiled stage code serves every dt.

The same integrators as :meth:`auvdp_cli.model.vehicle.Vehicle.discretize` (explicit RK4
or Euler, ``substeps`` steps a period), on the same f(x, tau, w) of (3); a test checks
that both give the same state.
"""

from __future__ import annotations

import casadi as ca

from auvdp_cli.model.vehicle import NTAU, NX, Vehicle


def sampled_dynamics(vehicle: Vehicle, substeps: int = 1, method: str = "rk4") -> ca.Function:
    """F(x, tau, w, dt) -> x_next under a zero-order hold, an SX function.

    Parameters
    ----------
    vehicle : Vehicle
        Supplies f(x, tau, w) of (3).
    substeps : int
        Integration steps inside one period.
    method : {"rk4", "euler"}
    """
    f = vehicle.dynamics
    x, tau, w = ca.SX.sym("x", NX), ca.SX.sym("tau", NTAU), ca.SX.sym("w", NTAU)
    dt = ca.SX.sym("dt")
    h = dt / substeps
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
    return ca.Function("F", [x, tau, w, dt], [xk], ["x", "tau", "w", "dt"], ["x_next"])
