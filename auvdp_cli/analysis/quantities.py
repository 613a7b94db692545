"""The quantities the paper's conditions are made of: the region of attraction (17), the
damping bound (30), and the Lipschitz constant Lambda of tau_a, (28) sampled and (29)
bounded (see :mod:`auvdp_cli.analysis.conditions` for how each is used)."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from auvdp_cli.analysis import disk_cache
from auvdp_cli.model.lyapunov import AuxiliaryLaw
from auvdp_cli.model.vehicle import NTAU, NX, Vehicle

SQRT2 = math.sqrt(2.0)


def roa_radius(kp: float, kd: float, u_max: float, b_plus: float) -> float:
    """Radius of the region of attraction (17): u_max / (sqrt2 b+ (kp + sqrt2 kd)), in the
    units of the state x (m, rad, m/s, rad/s mixed)."""
    return u_max / (SQRT2 * b_plus * (kp + SQRT2 * kd))


def damping_bound(vehicle: Vehicle, x0_norm: float) -> tuple[float, float]:
    """(d0_bar, d_bar) of Lemma 2, eq. (30): d_bar = sqrt3 d0_bar ||x(0)||_2, N s/m.

    d0_bar = max(D_u + X_u / ||x(0)||, D_v + Y_v / ||x(0)||, D_r + N_r / ||x(0)||) is
    infinite at x(0) = 0, where d_bar = sqrt3 max(X_u, Y_v, N_r). With a full linear
    damping D, max(D_u, D_v, D_r) ||x(0)|| + ||D||_2 takes the place of the maximum (an
    upper bound of the same role).
    """
    pairs = ((vehicle.D_u, vehicle.X_u), (vehicle.D_v, vehicle.Y_v), (vehicle.D_r, vehicle.N_r))
    d_bar = math.sqrt(3.0) * max(quad * x0_norm + lin for quad, lin in pairs)
    if any(vehicle.D_coupling):  # a full linear D: its spectral norm bounds ||D v|| / ||v||
        linear = float(np.linalg.norm(vehicle.D_linear, 2))
        d_bar = math.sqrt(3.0) * (max(q for q, _ in pairs) * x0_norm + linear)
    d0_bar = d_bar / (math.sqrt(3.0) * x0_norm) if x0_norm > 0 else math.inf
    return d0_bar, d_bar


def lambda_f_bound(kp: float, kd: float, radius: float) -> float:
    """sqrt6 Lambda_F, eqs. (28)-(29): the paper's bound on ||grad tau_a||_F over the ball
    of that radius, sqrt6 sqrt(3 kp^2 + 3 kd^2 + 2 kp^2 radius^2), N per unit of x."""
    return math.sqrt(6.0) * math.sqrt(3 * kp**2 + 3 * kd**2 + 2 * kp**2 * radius**2)


def lambda_sampled(law: AuxiliaryLaw, radius: float, samples: int = 20000, seed: int = 0) -> float:
    """Sampled estimate of Lambda of (28): sup of ||grad tau_a(x)||_inf over the ball
    ||x||_2 <= radius, from below.

    Half the points are uniform in the 6-ball, half uniform on its sphere; the best 16 are
    then improved by a seeded local random search that stays in the ball. Computed once
    per gains, radius, samples and seed, and kept on disk (:mod:`.disk_cache`: a run
    checks its scenario's conditions for each of its closed loops, a sweep at each point).
    """
    inputs = {
        "gains": law.gains.tolist(),
        "radius": radius,
        "samples": samples,
        "seed": seed,
        "casadi": ca.CasadiMeta.version(),
        "code": disk_cache.source_hash(__name__, "auvdp_cli.model.lyapunov"),
    }
    return disk_cache.number(
        "lambda-sampled", inputs, lambda: _lambda_sampled(law, radius, samples, seed)
    )


def _lambda_sampled(law: AuxiliaryLaw, radius: float, samples: int, seed: int) -> float:
    x = ca.SX.sym("x", NX)
    jac = ca.Function("grad_tau_a", [x], [ca.jacobian(law.tau_a(x), x)])
    rng = np.random.default_rng(seed)
    half = max(samples // 2, 1)
    directions = rng.standard_normal((2 * half, NX))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    radii = np.concatenate([radius * rng.random(half) ** (1 / NX), np.full(half, radius)])
    points = directions * radii[:, None]
    values = _row_sum_norms(jac, points)
    best = np.argsort(values)[-16:]
    return _local_search(jac, points[best], values[best], radius, rng)


def _row_sum_norms(jac: ca.Function, points: np.ndarray) -> np.ndarray:
    """||J(x)||_inf (max absolute row sum) at each row of points (n, 6)."""
    n = points.shape[0]
    out = np.asarray(jac.map(n)(points.T))  # (3, 6 n), the n Jacobians side by side
    return np.abs(out.reshape(NTAU, n, NX)).sum(axis=2).max(axis=0)


def _local_search(
    jac: ca.Function,
    points: np.ndarray,
    values: np.ndarray,
    radius: float,
    rng: np.random.Generator,
    rounds: int = 40,
    tries: int = 32,
) -> float:
    """Improve the points by random steps projected onto the ball; the best value found."""
    points, values = points.copy(), values.copy()
    m = points.shape[0]
    step = 0.2 * radius
    for _ in range(rounds):
        trial = points[:, None, :] + step * rng.standard_normal((m, tries, NX))
        norms = np.linalg.norm(trial, axis=2, keepdims=True)
        trial *= np.minimum(1.0, radius / np.maximum(norms, 1e-300))
        trial_values = _row_sum_norms(jac, trial.reshape(-1, NX)).reshape(m, tries)
        j = trial_values.argmax(axis=1)
        better = trial_values[np.arange(m), j] > values
        points[better] = trial[better, j[better]]
        values[better] = trial_values[better, j[better]]
        step *= 0.85
    return float(values.max())
