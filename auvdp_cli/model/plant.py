"""The simulated vehicle as the controllers meet it at sea: the plant's own model
(possibly not the controllers'), the external force w of (1), measurement noise and
thruster faults. Everything is seeded: the same scenario gives the same run, bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
from functools import cached_property, lru_cache

import casadi as ca
import numpy as np

from auvdp_cli.model.native import Native
from auvdp_cli.model.vehicle import NTAU, Vehicle, rotation, vehicle_of
from auvdp_cli.scenario.schema import Scenario


def plant_vehicle(scenario: Scenario, nominal: Vehicle | None = None) -> Vehicle:
    """The nominal vehicle (default: the scenario's) with the scenario's ``plant.mismatch``
    factors applied."""
    nominal = nominal or vehicle_of(scenario)
    m = scenario.plant.mismatch
    M, lin, quad = (
        np.broadcast_to(np.asarray(f, float), (3,))
        for f in (m.M, m.linear_damping, m.quadratic_damping)
    )
    B = nominal.B_matrix * np.broadcast_to(np.asarray(m.B, float), (nominal.n_thrusters,))
    return dataclasses.replace(
        nominal,
        M_udot=nominal.M_udot * M[0],
        M_vdot=nominal.M_vdot * M[1],
        M_rdot=nominal.M_rdot * M[2],
        X_u=nominal.X_u * lin[0],
        Y_v=nominal.Y_v * lin[1],
        N_r=nominal.N_r * lin[2],
        D_u=nominal.D_u * quad[0],
        D_v=nominal.D_v * quad[1],
        D_r=nominal.D_r * quad[2],
        B=tuple(tuple(float(b) for b in row) for row in B),
        # off-diagonal entries by sqrt(f_i f_j): S M S and S D S with S = diag(sqrt f)
        M_coupling=tuple(  # type: ignore[arg-type]
            c * math.sqrt(M[i] * M[j]) for c, (i, j) in zip(nominal.M_coupling, _UPPER, strict=True)
        ),
        D_coupling=tuple(  # type: ignore[arg-type]
            c * math.sqrt(lin[i] * lin[j])
            for c, (i, j) in zip(nominal.D_coupling, _OFF, strict=True)
        ),
    )


_UPPER = ((0, 1), (0, 2), (1, 2))  # the entries of Vehicle.M_coupling
_OFF = ((0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1))  # those of Vehicle.D_coupling


class Plant:
    """One sampling period of the true vehicle: ``x_next = step(x, u, w)``.

    Parameters
    ----------
    scenario : Scenario
        Supplies dt, ``plant``, ``disturbance``, ``measurement`` and ``faults``.
    nominal : Vehicle, optional
        The controllers' model (default: the scenario's vehicle); the plant applies
        ``plant.mismatch`` to it.
    """

    def __init__(self, scenario: Scenario, nominal: Vehicle | None = None) -> None:
        self.vehicle = plant_vehicle(scenario, nominal)
        self.dt = scenario.dt
        self._F = _period(self.vehicle, scenario.plant.substeps)
        self._B = self.vehicle.B_matrix
        self._dist = scenario.disturbance
        self._meas = scenario.measurement
        self._faults = scenario.faults
        self._noise_std = np.asarray(self._meas.noise_std, dtype=float)
        self._exact = not self._noise_std.any()
        self._force_std = np.asarray(self._dist.noise_std, dtype=float)
        self._constant = np.asarray(self._dist.constant, dtype=float)
        still = self._dist.frame == "body" or not self._constant.any()
        self._held = still and not (self._dist.waves or self._force_std.any())
        self.reset()

    def reset(self) -> None:
        """Restart the random streams (disturbance and measurement noise) from their seeds."""
        self._dist_rng = np.random.default_rng(self._dist.seed)
        self._meas_rng = np.random.default_rng(self._meas.seed)

    @property
    def exact(self) -> bool:
        """Whether :meth:`measure` returns x itself (no measurement noise)."""
        return self._exact

    def measure(self, x: np.ndarray) -> np.ndarray:
        """The state the controller sees: x plus Gaussian noise, shape (6,)."""
        if self._exact:
            return x.copy()
        return x + self._noise_std * self._meas_rng.standard_normal(6)

    @property
    def rotates(self) -> bool:
        """Whether :meth:`external_force` rotates a force fixed in the earth frame into the
        body frame (the one part of it that depends on the state)."""
        return self._dist.frame == "inertial" and not self._held

    def external_force(self, t: float, x: np.ndarray) -> np.ndarray:
        """w over [t, t + dt) in the body frame, shape (3,), N and N m."""
        if self._held:  # the same force at every sample
            return self._constant.copy()
        w = self._unrotated_force(t)
        if self.rotates:  # the force is fixed in the earth frame: rotate into the body
            w = rotation(float(x[2])).T @ w
        return w

    def _unrotated_force(self, t: float) -> np.ndarray:
        """w at t in the disturbance's own frame (one draw of its noise)."""
        w = self._constant.copy()
        for wave in self._dist.waves:
            w += np.asarray(wave.amplitude) * np.sin(2 * np.pi * t / wave.period + wave.phase)
        if self._force_std.any():
            w += self._force_std * self._dist_rng.standard_normal(NTAU)
        return w

    def schedule(self, K: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What the first K samples draw or compute that does not depend on the state, all
        at once, from the same streams in the same order as K calls of :meth:`measure`,
        :meth:`external_force` and :meth:`delivered` (after :meth:`reset`): the measurement
        noise (K, 6), w in the disturbance's frame (K, 3; rotated a sample at a time when
        :attr:`rotates`) and the thrusters' capacity (K, m)."""
        if self._exact:
            noise = np.zeros((K, 6))
        else:
            noise = self._noise_std * self._meas_rng.standard_normal((K, 6))
        t = np.arange(K) * self.dt
        if self._held:
            w = np.tile(self._constant, (K, 1))
        else:
            w = np.array([self._unrotated_force(float(tk)) for tk in t]).reshape(K, NTAU)
        capacity = np.ones((K, self.vehicle.n_thrusters))
        for fault in self._faults:
            column = capacity[:, fault.thruster - 1]
            column[t >= fault.start] = np.minimum(column[t >= fault.start], fault.capacity)
        return noise, w, capacity

    def delivered(self, t: float, u: np.ndarray) -> np.ndarray:
        """The thrusts the thrusters produce for the command u at time t, shape (m,)."""
        if not self._faults:
            return u.copy()
        capacity = np.ones(self.vehicle.n_thrusters)
        for fault in self._faults:
            if t >= fault.start:
                capacity[fault.thruster - 1] = min(capacity[fault.thruster - 1], fault.capacity)
        return capacity * u

    def step(self, x: np.ndarray, u: np.ndarray, w: np.ndarray) -> np.ndarray:
        """The state one sampling period later under the delivered thrusts u and force w
        (a sample at a time; the closed loop advances with
        :func:`auvdp_cli.experiment.compiled.plant_sample`)."""
        return self._step(x, self._B @ u, w, self.dt)

    @cached_property
    def _step(self) -> Native:
        """The period's compiled code, made on the first :meth:`step`."""
        return Native(self._F)

    @property
    def period(self) -> ca.Function:
        """One sampling period, F(x, tau, w, dt) -> x_next (SX)."""
        return self._F


@lru_cache(maxsize=32)
def _period(vehicle: Vehicle, substeps: int) -> ca.Function:
    """One sampling period of RK4, F(x, tau, w, dt) -> x_next, once per vehicle in a process
    (its compiled code serves every dt)."""
    return vehicle.sampled(substeps, "rk4")
