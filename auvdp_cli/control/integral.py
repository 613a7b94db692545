"""The integral term of the PID-type auxiliary law, with anti-windup by clamping.

tau_i = -R^T(psi) K_i zeta, where zeta integrates the pose error eta over time (target
frame). Under a constant force w fixed in the earth frame, the loop comes to rest at eta = 0
with K_i zeta = w: offset-free. The clamp |K_i zeta| <= integral_limit (per axis) keeps the
term from winding up while the thrusters saturate.
"""

from __future__ import annotations

import numpy as np

from auvdp_cli.model.lyapunov import gain_matrix
from auvdp_cli.model.vehicle import rotation
from auvdp_cli.scenario.schema import Auxiliary


class IntegralTerm:
    """The integral state of one run; zero force when K_i = 0."""

    def __init__(self, gains: Auxiliary, dt: float) -> None:
        self.Ki = np.diag(gain_matrix(gains.ki) if np.any(gains.ki) else np.zeros((3, 3)))
        self.limit = gains.integral_limit
        self.dt = dt
        self._active = bool(np.any(self.Ki > 0))
        self.reset()

    @property
    def active(self) -> bool:
        """Whether the law has an integral term at all."""
        return self._active

    def reset(self) -> None:
        """Zero the integral."""
        self.zeta = np.zeros(3)

    def force(self, e: np.ndarray) -> np.ndarray:
        """tau_i at the error state e (6,), body frame, shape (3,)."""
        if not self._active:
            return np.zeros(3)
        return -rotation(float(e[2])).T @ (self.Ki * self.zeta)

    def update(self, e: np.ndarray) -> None:
        """Integrate the pose error over one sampling period, then clamp (anti-windup)."""
        if not self.active:
            return
        self.zeta = self.zeta + self.dt * np.asarray(e[:3], dtype=float)
        cap = np.divide(self.limit, self.Ki, out=np.zeros(3), where=self.Ki > 0)
        self.zeta = np.clip(self.zeta, -cap, cap)
