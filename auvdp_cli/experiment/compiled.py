"""The closed loop of a static law (:class:`~auvdp_cli.control.base.StaticLaw`, the PD law
(5) among them) as one compiled recurrence: ``CHUNK`` samples a C call.

A sample is what the Python loop of :mod:`.simulate` does: the
measured state x + noise, its error state, the law's thrusts, the delivered thrusts, the
external force (rotated into the body frame when it is fixed in the earth frame) and the
plant's period. Written once as a CasADi Function and accumulated over a chunk of samples
(``mapaccum``), it runs through its generated C code (:class:`~auvdp_cli.model.native.Native`)
with the numbers as parameters: one compiled loop for every gain, limit, target and dt of a
vehicle. What does not depend on the state (the noise, the force's own frame, the faults) is
drawn before, from the plant's streams in the loop's order (:meth:`.Plant.schedule`).

The numbers are those of the Python loop up to rounding (its products and sums in another
order). Each sample logs the chunk's wall time divided by its samples as its solve time;
the run stops at the first diverged state as the Python loop does, checks its wall-clock
limit and reports progress after each chunk.
"""

from __future__ import annotations

import math
import time
from functools import lru_cache
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from auvdp_cli.control.base import Controller, StaticLaw
from auvdp_cli.experiment import failures, interrupt
from auvdp_cli.experiment.failures import Ending
from auvdp_cli.experiment.runlog import RunLog
from auvdp_cli.model.native import Native
from auvdp_cli.model.plant import Plant
from auvdp_cli.model.vehicle import NTAU, NX, Vehicle, lagged_period, rotation
from auvdp_cli.scenario.schema import Scenario

if TYPE_CHECKING:
    from collections.abc import Callable

#: Samples a C call: long enough that the call's price vanishes, short enough that a
#: diverged run wastes little and progress moves.
CHUNK = 50


def closed_loop(
    scenario: Scenario,
    controller: Controller,
    law: StaticLaw,
    vehicle: Vehicle,
    log: RunLog,
    progress: Callable[[int, int], None] | None,
) -> tuple[int, Ending]:
    """Fill in ``log`` as the Python loop does; returns the steps taken and how the run
    ended."""
    K, m, name = scenario.steps, vehicle.n_thrusters, controller.spec.name
    plant = Plant(scenario, vehicle)
    plant.reset()
    target = np.asarray(scenario.target, dtype=float)
    noise, w, capacity = plant.schedule(K)
    padded = -(-K // CHUNK) * CHUNK
    columns = np.zeros((padded, NX + NTAU + m))
    columns[:K] = np.hstack([noise, w, capacity])
    q = np.concatenate([[scenario.dt], target, plant.vehicle.B_matrix.ravel(order="F")])
    chunk = _chunk(plant.period, law.function, m, plant.rotates)
    bound = scenario.metrics.divergence_bound
    log.x[0] = scenario.x0
    k = 0
    try:
        with interrupt.closed_loop(scenario.run_timeout):
            try:
                controller.reset()
            except Exception as exc:
                return 0, failures.raised(f"{name}.reset", exc, 0.0)
            for k in range(0, K, CHUNK):
                n = min(CHUNK, K - k)
                start = time.perf_counter()
                try:
                    out = chunk(log.x[k], columns[k : k + CHUNK].ravel(), law.parameters, q)
                except Exception as exc:
                    return k, failures.raised(f"{name}.step", exc, k * scenario.dt)
                rows = out.reshape(CHUNK, -1)[:n]  # a sample's outputs are one column
                log.solve_time[k : k + n] = (time.perf_counter() - start) / n
                _fill(log, k, n, rows, m)
                for j in _suspects(log.x[k + 1 : k + n + 1], target, bound):
                    _, status = failures.diverged(
                        log.x[k + j + 1], target, bound, (k + j) * scenario.dt + scenario.dt
                    )
                    if status != "ok":
                        return k + j + 1, Ending(status)
                interrupt.check()
                if progress is not None:
                    progress(k + n, K)
    except interrupt.TimedOut as exc:
        return k, failures.timed_out(name, exc, k * scenario.dt)
    return K, Ending("ok")


def _fill(log: RunLog, k: int, n: int, rows: np.ndarray, m: int) -> None:
    """The log's rows k..k+n-1 (and x up to k+n) from a chunk's outputs, a sample a row:
    [x_next, x_meas, e, u, h, u_delivered, w]."""
    parts = np.split(rows, np.cumsum([NX, NX, NX, m, NTAU, m]), axis=1)
    x_next, x_meas, e, u, h, delivered, w = parts
    log.x[k + 1 : k + n + 1] = x_next
    log.x_meas[k : k + n], log.e[k : k + n] = x_meas, e
    log.u[k : k + n], log.h[k : k + n] = u, h
    log.u_delivered[k : k + n], log.w[k : k + n] = delivered, w
    log.backend[k : k + n] = "closed-form"


def _suspects(x: np.ndarray, target: np.ndarray, bound: float) -> np.ndarray:
    """The rows of x (n, 6) that may have diverged: not finite, or the error's size above
    the bound (within rounding: the Python loop's test decides)."""
    with np.errstate(invalid="ignore", over="ignore"):
        d = x.copy()
        d[:, :2] -= target[:2]
        d[:, 2] = np.minimum(np.abs(np.mod(d[:, 2] - target[2] + np.pi, 2 * np.pi) - np.pi), np.pi)
        size = np.sqrt(np.sum(d * d, axis=1))  # R(psi_t) keeps |p - p_t|
        return np.flatnonzero(~np.isfinite(size) | (size > bound * (1 - 1e-9)))


@lru_cache(maxsize=16)
def _chunk(period: ca.Function, law: ca.Function, m: int, rotates: bool) -> Native:
    """CHUNK samples of the loop: (x0, columns (9 + m, CHUNK), law's p, q) -> the samples'
    outputs, one column each, compiled once per plant, law and frame in a process."""
    x, col = ca.SX.sym("x", NX), ca.SX.sym("col", NX + NTAU + m)
    p, q = ca.SX.sym("p", law.numel_in(1)), ca.SX.sym("q", 4 + NTAU * m)
    noise, w, capacity = col[:NX], col[NX : NX + NTAU], col[NX + NTAU :]
    dt, target, B = q[0], q[1:4], ca.reshape(q[4:], NTAU, m)
    x_meas = x + noise
    e = error_expression(x_meas, target)
    u, h = law(e, p)
    delivered = capacity * u
    if rotates:
        w = ca.mtimes(rotation(x[2]).T, w)
    x_next = period(x, ca.mtimes(B, delivered), w, dt)
    sample = ca.Function(
        "sample", [x, col, p, q], [x_next, ca.vertcat(x_next, x_meas, e, u, h, delivered, w)]
    )
    x0, cols = ca.MX.sym("x0", NX), ca.MX.sym("cols", col.numel(), CHUNK)
    p0, q0 = ca.MX.sym("p", p.numel()), ca.MX.sym("q", q.numel())
    accumulated = sample.mapaccum("samples", CHUNK)
    _, outputs = accumulated(x0, cols, ca.repmat(p0, 1, CHUNK), ca.repmat(q0, 1, CHUNK))
    return Native(ca.Function("auvdp_loop", [x0, cols, p0, q0], [outputs]), ("-O2",))


@lru_cache(maxsize=16)
def plant_sample(period: ca.Function) -> Native:
    """The Python loop's one C call a sample: (x, tau, w, [dt, target]) -> [x_next, its
    error state, the error's squared size] for the plant's period F(x, tau, w, dt)."""
    x, tau, w, q = (
        ca.SX.sym("x", NX),
        ca.SX.sym("tau", NTAU),
        ca.SX.sym("w", NTAU),
        ca.SX.sym("q", 4),
    )
    x_next = period(x, tau, w, q[0])
    e = error_expression(x_next, q[1:])
    outputs = ca.vertcat(x_next, e, ca.sumsqr(e))
    return Native(ca.Function("auvdp_sample", [x, tau, w, q], [outputs]), ("-O2",))


@lru_cache(maxsize=16)
def lagged_sample(vehicle: Vehicle, substeps: int) -> Native:
    """:func:`plant_sample` with the thrusters' lag: (x, f, u, w, [dt, target]) -> [x_next,
    its error state, the error's squared size, f_next, the thrusts' mean over the period]
    (:func:`~auvdp_cli.model.vehicle.lagged_period`)."""
    m = vehicle.n_thrusters
    x, f, u = ca.SX.sym("x", NX), ca.SX.sym("f", m), ca.SX.sym("u", m)
    w, q = ca.SX.sym("w", NTAU), ca.SX.sym("q", 4)
    out = lagged_period(vehicle, substeps)(x, f, u, w, q[0])
    e = error_expression(out[:NX], q[1:])
    outputs = ca.vertcat(out[:NX], e, ca.sumsqr(e), out[NX:])
    return Native(ca.Function("auvdp_lagged_sample", [x, f, u, w, q], [outputs]), ("-O2",))


def error_expression(x: ca.SX, target: ca.SX) -> ca.SX:
    """:func:`~auvdp_cli.experiment.trajectory.error_state` as a CasADi expression: the
    position error in the target frame, the heading error wrapped to (-pi, pi] as Python's
    ``%`` does it, the velocities."""
    rot_t = rotation(target[2])[:2, :2]
    position = ca.mtimes(rot_t.T, x[:2] - target[:2])
    a = x[2] - target[2] + math.pi
    mod = ca.fmod(a, 2 * math.pi)
    mod = ca.if_else(mod < 0, mod + 2 * math.pi, mod)
    heading = mod - math.pi
    heading = ca.if_else(heading == -math.pi, math.pi, heading)
    return ca.vertcat(position, heading, x[3:])
