"""Thrust allocation: the Moore-Penrose pseudo-inverse solution u = B+ tau, eq. (10)."""

from __future__ import annotations

import numpy as np

from auvdp_cli.model.vehicle import Vehicle


def allocate(vehicle: Vehicle, tau: np.ndarray, u_max: float | None = None) -> np.ndarray:
    """Thrusts u = B+ tau, shape (4,), optionally saturated to |u_i| <= u_max.

    Parameters
    ----------
    vehicle : Vehicle
        Supplies B+.
    tau : ndarray, shape (3,)
        Generalized force, N and N m.
    u_max : float, optional
        Thrust limit, N; no saturation when None.
    """
    u = vehicle.B_pinv @ np.asarray(tau, dtype=float)
    return u if u_max is None else np.clip(u, -u_max, u_max)


def generalized_force(vehicle: Vehicle, u: np.ndarray) -> np.ndarray:
    """tau = B u for thrusts u of shape (..., 4); returns shape (..., 3)."""
    return np.asarray(u, dtype=float) @ vehicle.B_matrix.T
