"""The time-optimal bound: how fast any controller could bring the vehicle to rest at the
target, with |u_i| <= u_max for every thruster (and, optionally, the increments (18)).

Two problems over the thrusts u (tau = B u, the plant model (3) of
:attr:`Vehicle.dynamics`), from the initial error x(0) to the error state 0:

- **without increments** (:func:`minimum_time`, ``with_increments=False``): free final time
  T by direct multiple shooting, N equal intervals of length T / N with a constant thrust
  on each, RK4 inside each interval, minimize T subject to |u_i| <= u_max and x_N = 0.
  Initialized from a rollout of the scenario's PD law (5), its path time-scaled onto a first
  guess of T. Piecewise-constant thrusts make this an upper estimate of the continuous
  minimum that decreases towards it with N (3.5219 s at N = 60, 3.5207 s at N = 120 for
  configs/paper.yaml).
- **with increments** (``with_increments=True``): the thrusts are held over samples of the
  scenario's dt and |u_i(t_k) - u_i(t_k-1)| <= du_max, so the time is K dt for the least
  number of samples K. For each K, a feasibility problem on the same model, discretized by
  :meth:`Vehicle.discretize`, with x_K = 0; bisection over K, valid since a feasible K
  stays feasible at K + 1 (hold the vehicle at rest one sample longer). Searched above the
  time without increments (increments only remove controls), from that solution.

Choices: the first command is free (``u_prev=None``), as the runs measure increments
("the first command is compared with nothing") and as (19e) constrains tau(0) against
tau_a(x(0)) only; pass ``u_prev`` (e.g. zeros) to constrain it. "At rest" includes staying
there: after T the thrusts may be any holding command with B u = 0 (the null space of B),
reached from the last command within du_max. Settling times of the runs are to a tolerance
(0.1 m, 0.05 rad), this bound is to rest exactly, so it is a reference rather than a strict
lower bound of them.

An open-loop time-optimal manoeuvre is sensitive: in fast surge the Munk moment
(M_vdot - M_udot) u v makes the yaw-sway motion unstable (about 5 /s at 2.4 m/s), so
the thrusts replayed through a finer integrator drift from rest by centimetres; the
minimum time itself is insensitive to the integrator (the same to 1e-6 s with 2, 4 or 8
RK4 substeps).

configs/paper.yaml: 3.52 s without increments; 3.9 s (39 samples) with du_max = 100 N, or
4.0 s from u_prev = 0; against settling times of 57.5 s (PD), 28.7 s (NMPC) and 30.1 s
(incremental NMPC).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from auvdp_cli.errors import SolverError
from auvdp_cli.experiment.trajectory import error_state
from auvdp_cli.model.allocation import ThrustBox, allocate, scenario_box
from auvdp_cli.model.lyapunov import AuxiliaryLaw
from auvdp_cli.model.vehicle import NTAU, NX, Vehicle, vehicle_of
from auvdp_cli.scenario.schema import Scenario

_IPOPT: dict[str, Any] = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False}
_OK = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@dataclass(frozen=True)
class MinimumTime:
    """A time-optimal rest-to-rest manoeuvre.

    Attributes
    ----------
    time : float
        The minimum time, s.
    t : ndarray, shape (n+1,)
        Interval boundaries, s.
    x : ndarray, shape (n+1, 6)
        Error state at those times (target frame), ``x[-1]`` = 0.
    u : ndarray, shape (n, m)
        Thrust held over each interval, N.
    with_increments : bool
        Whether |u_k - u_k-1| <= du_max per sample was imposed.
    """

    time: float
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    with_increments: bool


def minimum_time(
    scenario: Scenario,
    vehicle: Vehicle | None = None,
    with_increments: bool = False,
    *,
    intervals: int = 60,
    substeps: int = 4,
    u_prev: np.ndarray | None = None,
) -> float:
    """The shortest time, s, to bring the vehicle from x(0) to rest at the target.

    See :func:`solve_minimum_time` for the parameters.
    """
    return solve_minimum_time(
        scenario, vehicle, with_increments, intervals=intervals, substeps=substeps, u_prev=u_prev
    ).time


def solve_minimum_time(
    scenario: Scenario,
    vehicle: Vehicle | None = None,
    with_increments: bool = False,
    *,
    intervals: int = 60,
    substeps: int = 4,
    u_prev: np.ndarray | None = None,
) -> MinimumTime:
    """The time-optimal manoeuvre from x(0) (the error of ``x0`` from ``target``) to rest.

    Parameters
    ----------
    scenario : Scenario
        x0, target, ``limits.u_max`` (N), ``limits.du_max`` (N per sample) and ``dt`` (s).
    vehicle : Vehicle, optional
        The model (3) and B; default: the scenario's vehicle.
    with_increments : bool
        Also impose |u_i(t_k) - u_i(t_k-1)| <= du_max on samples of length dt.
    intervals : int
        N, the shooting intervals of the free-final-time problem.
    substeps : int
        RK4 steps per interval (per sample with increments).
    u_prev : ndarray, shape (m,), optional
        The command before the first one, N; None leaves the first command free.

    Raises
    ------
    SolverError
        If IPOPT finds no solution.
    ValueError
        If ``intervals`` or ``substeps`` is below 1.
    """
    if intervals < 1 or substeps < 1:
        raise ValueError(f"intervals and substeps must be >= 1, got {intervals}, {substeps}")
    vehicle = vehicle or vehicle_of(scenario)
    x0 = error_state(np.array(scenario.x0), np.array(scenario.target))
    box = scenario_box(scenario)
    if not np.any(x0):
        empty = np.zeros((0, vehicle.n_thrusters))
        return MinimumTime(0.0, np.zeros(1), x0[None, :], empty, with_increments)
    free = _free_time(scenario, vehicle, x0, intervals, substeps)
    if not with_increments:
        return free
    problem = _Samples(vehicle, x0, box, scenario.limits.du_max, scenario.dt, substeps, u_prev)
    return _fewest_samples(problem, free)


# --- free final time, no increments ----------------------------------------------------


def _rk4(vehicle: Vehicle, x: Any, tau: Any, h: Any, substeps: int) -> Any:
    """RK4 of (3) over a step h (symbolic), ``substeps`` steps, no external force."""
    f, w, dh = vehicle.dynamics, ca.DM.zeros(NTAU), h / substeps
    for _ in range(substeps):
        k1 = f(x, tau, w)
        k2 = f(x + dh / 2 * k1, tau, w)
        k3 = f(x + dh / 2 * k2, tau, w)
        k4 = f(x + dh * k3, tau, w)
        x = x + dh / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def _free_time(
    scenario: Scenario, vehicle: Vehicle, x0: np.ndarray, n: int, substeps: int
) -> MinimumTime:
    """min T s.t. x_{k+1} = F(x_k, B u_k, T/n), u_k in the box, x_0 = x(0), x_n = 0.

    Variables T, x_1..x_n-1 and w_k = u_k / u_scale (u_scale the largest u_max_i); RK4 of
    :attr:`Vehicle.dynamics`.
    """
    box = scenario_box(scenario)
    u_scale, m = float(box.hi.max()), vehicle.n_thrusters
    xs, ws, hs = ca.SX.sym("x", NX), ca.SX.sym("w", m), ca.SX.sym("h")
    tau = ca.mtimes(ca.DM(vehicle.B_matrix), u_scale * ws)
    step = ca.Function("step", [xs, ws, hs], [_rk4(vehicle, xs, tau, hs, substeps)])
    T, X, W = ca.MX.sym("T"), ca.MX.sym("X", NX, n - 1), ca.MX.sym("W", m, n)
    states = ca.horzcat(ca.DM(x0), X, ca.DM.zeros(NX))
    gaps = step.map(n)(states[:, :-1], W, T / n) - states[:, 1:]
    nlp: dict[str, Any] = {"x": ca.vertcat(T, ca.vec(X), ca.vec(W)), "f": T, "g": ca.vec(gaps)}
    solver = ca.nlpsol("minimum_time", "ipopt", nlp, {**_IPOPT, "ipopt.max_iter": 500})
    free = np.full(NX * (n - 1), np.inf)
    lbx = np.concatenate([[1e-3], -free, np.tile(box.lo / u_scale, n)])
    ubx = np.concatenate([[1e5], free, np.tile(box.hi / u_scale, n)])
    path, t_path = _pd_rollout(scenario, vehicle, x0)
    status = ""
    for factor in (1.0, 3.0):  # a second, slower first guess if the first fails
        T0 = factor * _time_guess(vehicle, x0, box.inner)
        guess = _retimed(path, t_path, n, T0)[1:-1]
        z0 = np.concatenate([[T0], guess.ravel(), np.zeros(m * n)])
        sol = solver(x0=z0, lbx=lbx, ubx=ubx, lbg=0.0, ubg=0.0)
        status = solver.stats()["return_status"]
        if status in _OK:
            z = np.asarray(sol["x"]).ravel()
            T_opt = float(z[0])
            x = np.vstack([x0, z[1 : 1 + NX * (n - 1)].reshape(n - 1, NX), np.zeros(NX)])
            u = u_scale * z[1 + NX * (n - 1) :].reshape(n, m)
            return MinimumTime(T_opt, np.linspace(0, T_opt, n + 1), x, u, False)
    raise SolverError(
        f"minimum time from x(0) = {np.round(x0, 4).tolist()} with {n} intervals: IPOPT: {status}"
    )


def _pd_rollout(
    scenario: Scenario, vehicle: Vehicle, x0: np.ndarray, max_time: float = 600.0
) -> tuple[np.ndarray, np.ndarray]:
    """The error path under the saturated PD law (5), (10) until it is 1e-3 of x(0)."""
    law = AuxiliaryLaw(vehicle, scenario.auxiliary)
    plant = vehicle.discretize(scenario.dt, scenario.plant.substeps)
    states, limit = [x0], 1e-3 * np.linalg.norm(x0)
    while np.linalg.norm(states[-1]) > limit and len(states) * scenario.dt < max_time:
        e = states[-1]
        tau = vehicle.B_matrix @ allocate(vehicle, law.tau(e), scenario_box(scenario))
        states.append(np.asarray(plant(e, tau, np.zeros(NTAU))).ravel())
    return np.array(states), scenario.dt * np.arange(len(states))


def _retimed(path: np.ndarray, t_path: np.ndarray, n: int, T: float) -> np.ndarray:
    """The path resampled at n+1 equal steps and run in time T (velocities scaled), (n+1, 6)."""
    t = np.linspace(0.0, t_path[-1], n + 1)
    x = np.column_stack([np.interp(t, t_path, path[:, i]) for i in range(NX)])
    x[:, 3:] *= t_path[-1] / T if t_path[-1] > 0 else 0.0
    return x


def _time_guess(vehicle: Vehicle, x0: np.ndarray, u_max: float) -> float:
    """A first guess of T, s: rest-to-rest bang-bang without drag at the weakest
    acceleration, plus the time to stop the initial velocities (u_max: the inner symmetric
    bound of the thrust box)."""
    force = u_max * np.abs(vehicle.B_matrix).sum(axis=1)  # largest F_u, F_v, F_r
    accel = force / np.diag(vehicle.M)
    travel = max(np.hypot(x0[0], x0[1]) / min(accel[0], accel[1]), abs(x0[2]) / accel[2])
    return 1.5 * (2 * math.sqrt(travel) + float(np.sum(np.abs(x0[3:]) / accel)))


# --- per-sample increments: fewest samples ---------------------------------------------


class _Samples:
    """Feasibility of reaching rest in K samples of dt with u in the box and |Delta u| <=
    du_max, then holding it with a command in the null space of B. Thrusts are scaled by
    the largest u_max_i."""

    def __init__(
        self,
        vehicle: Vehicle,
        x0: np.ndarray,
        box: ThrustBox,
        du_max: float,
        dt: float,
        substeps: int,
        u_prev: np.ndarray | None,
    ) -> None:
        self.vehicle, self.x0, self.box, self.dt = vehicle, x0, box, dt
        self.u_scale, self.m = float(box.hi.max()), vehicle.n_thrusters
        self.ratio = du_max / self.u_scale  # increment bound in units of u_scale
        self.w_prev = None if u_prev is None else np.asarray(u_prev, dtype=float) / self.u_scale
        F = vehicle.discretize(dt, substeps)
        xs, ws = ca.SX.sym("x", NX), ca.SX.sym("w", self.m)
        tau = ca.mtimes(ca.DM(vehicle.B_matrix), self.u_scale * ws)
        self.step = ca.Function("sample", [xs, ws], [F(xs, tau, ca.DM.zeros(NTAU))]).expand()

    def solve(self, K: int, guess: MinimumTime) -> MinimumTime | None:
        """The solution reaching rest at sample K, or None if IPOPT finds none.

        Variables x_1..x_K-1 (x_0 = x(0), x_K = 0), w_0..w_K-1 = u / u_scale and the holding
        command w_K; constraints: the samples of (3), B w_K = 0 and every increment.
        """
        m = self.m
        X, W = ca.MX.sym("X", NX, K - 1), ca.MX.sym("W", m, K + 1)
        states = ca.horzcat(ca.DM(self.x0), X, ca.DM.zeros(NX))
        gaps = self.step.map(K)(states[:, :-1], W[:, :-1]) - states[:, 1:]
        hold = ca.mtimes(ca.DM(self.vehicle.B_matrix), W[:, K])
        steps = W[:, 1:] - W[:, :-1]
        if self.w_prev is not None:
            steps = ca.horzcat(W[:, 0] - self.w_prev, steps)
        g = ca.vertcat(ca.vec(gaps), hold, ca.vec(steps))
        n_eq = NX * K + NTAU
        bound = np.concatenate([np.zeros(n_eq), np.full(g.numel() - n_eq, self.ratio)])
        nlp: dict[str, Any] = {
            "x": ca.vertcat(ca.vec(X), ca.vec(W)),
            "f": ca.sumsqr(W) / K,
            "g": g,
        }
        solver = ca.nlpsol("fewest_samples", "ipopt", nlp, {**_IPOPT, "ipopt.max_iter": 150})
        free = np.full(NX * (K - 1), np.inf)
        lbx = np.concatenate([-free, np.tile(self.box.lo / self.u_scale, K + 1)])
        ubx = np.concatenate([free, np.tile(self.box.hi / self.u_scale, K + 1)])
        x_guess, w_guess = _on_samples(guess, K, self.dt)
        z0 = np.concatenate([x_guess[1:-1].ravel(), w_guess.ravel() / self.u_scale, np.zeros(m)])
        sol = solver(x0=z0, lbx=lbx, ubx=ubx, lbg=-bound, ubg=bound)
        if solver.stats()["return_status"] not in _OK:
            return None
        z = np.asarray(sol["x"]).ravel()
        x = np.vstack([self.x0, z[: NX * (K - 1)].reshape(K - 1, NX), np.zeros(NX)])
        u = self.u_scale * z[NX * (K - 1) :].reshape(K + 1, m)[:K]
        return MinimumTime(round(K * self.dt, 12), self.dt * np.arange(K + 1), x, u, True)


def _on_samples(guess: MinimumTime, K: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """A manoeuvre retimed to K samples of dt: states (K+1, 6) and thrusts (K, m), N."""
    x = _retimed(guess.x, guess.t, K, K * dt)
    mid = (np.arange(K) + 0.5) * guess.time / K
    index = np.clip(np.searchsorted(guess.t, mid) - 1, 0, len(guess.u) - 1)
    return x, guess.u[index]


def _fewest_samples(problem: _Samples, free: MinimumTime) -> MinimumTime:
    """Bisection over K: below K dt < T_free (infeasible: increments only remove
    controls), above a horizon found by doubling the margin."""
    dt = problem.dt
    lo = max(math.ceil(free.time / dt - 1e-9) - 1, 0)
    margin = max(4, math.ceil(1 / problem.ratio))  # samples from zero to full thrust
    best = problem.solve(lo + margin, free)
    for _ in range(5):
        if best is not None:
            break
        margin *= 2
        best = problem.solve(lo + margin, free)
    if best is None:
        raise SolverError(
            f"minimum time with increments: no manoeuvre of {(lo + margin) * dt:g} s or less "
            f"found from x(0) = {np.round(problem.x0, 4).tolist()}"
        )
    hi = lo + margin
    while hi - lo > 1:
        mid = (lo + hi) // 2
        trial = problem.solve(mid, best)
        lo, hi, best = (lo, mid, trial) if trial is not None else (mid, hi, best)
    return best
