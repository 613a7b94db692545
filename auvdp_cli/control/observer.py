"""An estimate of a constant external force w, for offset-free NMPC.

Under a constant force the NMPCs of the paper settle with an offset: their prediction
model has w = 0, so the predicted rest is where the thrusts are zero, and the vehicle rests
where the thrusts balance w. With an estimate w_hat fed to the prediction model (and to
h(x), see :mod:`.nmpc`), the predicted rest is the true one.

The estimate lives in the target frame, where an ocean current is constant; the body
frame sees w_b = R(psi)^T w_hat. Each sample compares the measured velocity v_k with the
velocity the prediction model gave from the previous state and applied force,
v_hat_k = F_v(x_{k-1}, tau_{k-1}, R(psi_{k-1})^T w_hat). To first order in the force error
(the model's velocity responds to a force through delta M^-1),

    w_hat <- w_hat + L R(psi_k) M (v_k - v_hat_k) / delta,

so that L = 1 recovers a constant w in one sample on an exact model, and 0 < L < 1 filters
measurement noise (the estimate's time constant is about delta / L). Model mismatch and
thruster faults are seen as a force too, which is the point: the estimate takes up any
constant residual.
"""

from __future__ import annotations

from typing import Annotated

import casadi as ca
import numpy as np
from pydantic import Field

from auvdp_cli.model.vehicle import NTAU, Vehicle, rotation
from auvdp_cli.scenario.values import Positive, Record


def body_force(w_hat, psi):
    """R(psi)^T w_hat: the target-frame force in the body frame (numpy or CasADi)."""
    if isinstance(psi, ca.SX | ca.MX):
        return ca.mtimes(rotation(psi).T, w_hat)
    return rotation(float(psi)).T @ np.asarray(w_hat, dtype=float)


class DisturbanceEstimate(Record):
    """An estimate w_hat of a constant external force, fed to the NMPC's prediction model
    and h(x) for offset-free DP (see auvdp_cli/control/observer.py)."""

    gain: Annotated[Positive, Field(le=1)] = Field(
        0.2,
        title="observer gain L",
        description="observer gain L in (0, 1]; 1: a constant force in one sample",
    )
    limit: Positive | None = Field(
        None,
        title="w_hat limit [N]",
        description="clamps each component, |w_hat_i| <= limit, N and N m; none: no clamp",
    )


class DisturbanceObserver:
    """The estimate w_hat (3,) of one run, target frame; zero until the second sample.

    Parameters
    ----------
    spec : DisturbanceEstimate
        ``gain`` L and the per-axis clamp ``limit``.
    vehicle : Vehicle
        The controller's model (its M).
    predict : casadi.Function
        The controller's one-sample prediction F(x, tau, w_b) -> x_next.
    dt : float
        Sampling period delta.
    """

    def __init__(
        self, spec: DisturbanceEstimate, vehicle: Vehicle, predict: ca.Function, dt: float
    ) -> None:
        self.gain = spec.gain
        self.limit = np.inf if spec.limit is None else spec.limit
        self.M = vehicle.M
        self.predict = predict
        self.dt = dt
        self.reset()

    def reset(self) -> None:
        """Zero the estimate and forget the previous sample."""
        self.w_hat = np.zeros(NTAU)
        self._previous: tuple[np.ndarray, np.ndarray] | None = None

    def body(self, e: np.ndarray) -> np.ndarray:
        """The estimate in the body frame at the error state e (6,)."""
        return body_force(self.w_hat, e[2])

    def update(self, e: np.ndarray) -> np.ndarray:
        """Correct the estimate with the state e (6,) just measured; the new w_hat."""
        if self._previous is not None:
            e_prev, tau_prev = self._previous
            x_pred = self.predict(e_prev, tau_prev, self.body(e_prev))
            v_pred = np.asarray(x_pred, dtype=float).ravel()[3:]
            force = self.M @ (np.asarray(e[3:], dtype=float) - v_pred) / self.dt
            correction = self.gain * (rotation(float(e[2])) @ force)
            self.w_hat = np.clip(self.w_hat + correction, -self.limit, self.limit)
        return self.w_hat

    def applied(self, e: np.ndarray, tau: np.ndarray) -> None:
        """Record the state and the force B u applied over the next sample."""
        self._previous = (np.asarray(e, dtype=float).copy(), np.asarray(tau, dtype=float))
