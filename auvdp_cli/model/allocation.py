"""Thrust allocation: the thrust box, the pseudo-inverse solution u = B+ tau of eq. (10),
and the least-norm thrusts of an attainable force."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from auvdp_cli.model.native import Native
from auvdp_cli.model.vehicle import Vehicle
from auvdp_cli.scenario.schema import Scenario


@dataclass(frozen=True)
class ThrustBox:
    """The thrust limits u_min <= u <= u_max, one pair per thruster, N.

    ``inner`` is the largest symmetric box |u_i| <= inner inside it: the paper's u_max
    wherever its theory assumes symmetric limits.
    """

    lo: np.ndarray
    hi: np.ndarray

    @property
    def inner(self) -> float:
        """min over the thrusters of min(u_max_i, -u_min_i), N."""
        return float(min(self.hi.min(), (-self.lo).min()))

    @property
    def symmetric(self) -> bool:
        """Whether the box is |u_i| <= u_max with one u_max for every thruster."""
        return bool(np.all(self.hi == self.hi[0]) and np.all(self.lo == -self.hi))

    def clip(self, u: np.ndarray) -> np.ndarray:
        """u saturated into the box."""
        return np.minimum(np.maximum(u, self.lo), self.hi)  # np.clip's result, sooner


def thrust_box(u_max: float | list[float], u_min: list[float] | None, m: int) -> ThrustBox:
    """The box of the limits ``limits.u_max`` (a number or one per thruster) and
    ``limits.u_min`` (one per thruster, default -u_max) for m thrusters."""
    hi = np.array(np.broadcast_to(np.asarray(u_max, dtype=float), (m,)))
    lo = -hi if u_min is None else np.asarray(u_min, dtype=float)
    return ThrustBox(lo, hi)


def scenario_box(scenario: Scenario) -> ThrustBox:
    """The thrust box of a scenario, sized by its vehicle."""
    limits = scenario.limits
    return thrust_box(limits.u_max, limits.u_min, scenario.vehicle.n_thrusters)


def allocate(vehicle: Vehicle, tau: np.ndarray, box: ThrustBox | None = None) -> np.ndarray:
    """Thrusts u = B+ tau, shape (m,), optionally saturated into the box.

    Parameters
    ----------
    vehicle : Vehicle
        Supplies B+.
    tau : ndarray, shape (3,)
        Generalized force, N and N m.
    box : ThrustBox, optional
        Thrust limits; no saturation when None.
    """
    u = vehicle.B_pinv @ np.asarray(tau, dtype=float)
    return u if box is None else box.clip(u)


def generalized_force(vehicle: Vehicle, u: np.ndarray) -> np.ndarray:
    """tau = B u for thrusts u of shape (..., m); returns shape (..., 3)."""
    return np.asarray(u, dtype=float) @ vehicle.B_matrix.T


def null_basis(vehicle: Vehicle) -> np.ndarray:
    """Orthonormal basis N of the null space of B (B N = 0), shape (m, m - 3)."""
    return np.linalg.svd(vehicle.B_matrix)[2][3:].T


def attainable_set(vehicle: Vehicle, box: ThrustBox) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(G, g_lo, g_hi) with {B u : u in the box} = {tau : g_lo <= G tau <= g_hi}.

    The attainable set is a zonotope, the sum of the segments [lo_i b_i, hi_i b_i] of the
    columns b_i of B. Its facets are normal to b_k x b_l for the pairs of columns that are
    not parallel (C(m, 2) pairs at most), and the bounds along a normal n are the support
    values sum_i min/max(n.b_i lo_i, n.b_i hi_i). Each row is scaled so that its bounds
    are half the mean width of the box apart from its centre, which keeps the rows of the
    scaled NLP of order one.
    """
    B = vehicle.B_matrix
    m = B.shape[1]
    half = float(np.mean(box.hi - box.lo)) / 2
    rows: list[np.ndarray] = []
    lows: list[float] = []
    highs: list[float] = []
    pairs = [(k, j) for k in range(m) for j in range(k + 1, m)]
    for k, j in reversed(pairs):  # for m = 4, the order of the pairs (i, j) eliminating s
        n = np.cross(B[:, k], B[:, j])
        if np.linalg.norm(n) < 1e-9 * np.linalg.norm(B[:, k]) * np.linalg.norm(B[:, j]):
            continue  # parallel columns: no facet of their own
        reach = n @ B  # n . b_i
        lo = float(np.minimum(reach * box.lo, reach * box.hi).sum())
        hi = float(np.maximum(reach * box.lo, reach * box.hi).sum())
        scale = half / ((hi - lo) / 2)
        if any(np.allclose(scale * n, r) or np.allclose(-scale * n, r) for r in rows):
            continue  # the same facet pair again
        rows.append(scale * n)
        lows.append(scale * lo)
        highs.append(scale * hi)
    return np.array(rows), np.array(lows), np.array(highs)


def least_norm_thrusts(vehicle: Vehicle, tau: np.ndarray, box: ThrustBox) -> np.ndarray:
    """argmin |u|_2 s.t. B u = tau, u in the box, for an attainable tau; shape (m,)
    (:class:`LeastNormThrusts`, which a controller makes once)."""
    return LeastNormThrusts(vehicle, box)(tau)


class LeastNormThrusts:
    """argmin |u|_2 s.t. B u = tau, u in the box, for an attainable tau, of one vehicle and
    box: what does not change from one force to the next (the null space of B, an SVD) made
    once.

    u = B+ tau + N s with N an orthonormal basis of the null space of B, so |u|^2 =
    |B+ tau|^2 + |s|^2: the smallest s within the box's constraints. One null direction
    (m = 4) is an interval in closed form; more are a small QP; none (m = 3) is B^-1 tau.
    """

    def __init__(self, vehicle: Vehicle, box: ThrustBox) -> None:
        self.B_pinv, self.box, self.N = vehicle.B_pinv, box, null_basis(vehicle)
        if self.N.shape[1] == 1:  # one null direction: the interval of s, compiled
            n = self.N[:, 0]
            moving = tuple(bool(abs(v) > 1e-12) for v in n)  # the others bound no s
            self._interval = Native(_interval_function(moving))
            self._values = np.concatenate([n, box.lo, box.hi])

    def __call__(self, tau: np.ndarray) -> np.ndarray:
        """The thrusts of the force tau (3,), N."""
        box, N = self.box, self.N
        a = self.B_pinv @ np.asarray(tau, dtype=float)
        if N.shape[1] == 0:
            return box.clip(a)
        if N.shape[1] == 1:
            return self._interval(a, self._values)
        qp = _null_space_qp(N.shape[0], N.shape[1])
        sol = qp(h=ca.DM.eye(N.shape[1]), a=ca.DM(N), lba=box.lo - a, uba=box.hi - a)
        return box.clip(a + N @ np.asarray(sol["x"]).ravel())


@lru_cache(maxsize=8)
def _interval_function(moving: tuple[bool, ...]) -> ca.Function:
    """(a, [n, lo, hi]) -> u = clip(a + s n), s the point of the interval {s : lo <= a + s n
    <= hi over the moving thrusters} nearest 0 (its middle when rounding empties it): the
    same operations as numpy's elementwise ones, so the same numbers."""
    m = len(moving)
    a, p = ca.SX.sym("a", m), ca.SX.sym("p", 3 * m)
    n, lo, hi = p[:m], p[m : 2 * m], p[2 * m :]
    lows, highs = [], []
    for i in (i for i in range(m) if moving[i]):
        first, second = (lo[i] - a[i]) / n[i], (hi[i] - a[i]) / n[i]
        lows.append(ca.fmin(first, second))
        highs.append(ca.fmax(first, second))
    s_lo, s_hi = lows[0], highs[0]
    for low, high in zip(lows[1:], highs[1:], strict=True):
        s_lo, s_hi = ca.fmax(s_lo, low), ca.fmin(s_hi, high)
    s = ca.if_else(s_lo <= s_hi, ca.fmin(ca.fmax(0.0, s_lo), s_hi), 0.5 * (s_lo + s_hi))
    u = ca.fmin(ca.fmax(a + s * n, lo), hi)
    return ca.Function("least_norm_interval", [a, p], [u])


@lru_cache(maxsize=8)
def _null_space_qp(m: int, d: int) -> ca.Function:
    """min 1/2 |s|^2 s.t. lba <= N s <= uba, N of shape (m, d): CasADi's active-set QP."""
    sparsity = {"h": ca.Sparsity.dense(d, d), "a": ca.Sparsity.dense(m, d)}
    options = {"print_iter": False, "print_header": False, "error_on_fail": False}
    return ca.conic("least_norm", "qrqp", sparsity, options)
