"""Tests of :mod:`auvdp_cli.experiment.metrics` on small hand-built trajectories: every
expected value is worked out by hand in the comments."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from auvdp_cli.experiment.metrics import TOLERANCE, compute_metrics, settling_time
from auvdp_cli.experiment.trajectory import Trajectory

DT = 0.1


def make(
    x: Any,
    u: Any,
    *,
    dt: float = DT,
    u_max: float = 500.0,
    du_max: float = 100.0,
    settle_position: float = 0.1,
    settle_heading: float = 0.05,
    steady_window: float = 10.0,
    **arrays: Any,
) -> Trajectory:
    """A run of K = len(u) steps with the states x (K+1 rows, inertial frame, target at the
    origin: the error state is x itself) and the thrusts u (K rows); the other per-step
    arrays default to a clean solved run (no fallback, zero rates) unless given."""
    x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
    K = len(u)
    assert x.shape == (K + 1, 6) and u.shape == (K, 4)
    per_step: dict[str, Any] = {
        "fallback": np.zeros(K, dtype=bool),
        "solve_time": np.full(K, 1e-3),
        "lyapunov_rate": np.zeros(K),
        "lyapunov_rate_aux": np.zeros(K),
    }
    for key, value in arrays.items():
        per_step[key] = np.asarray(value)
    config = {
        "dt": dt,
        "limits": {"u_max": u_max, "du_max": du_max},
        "metrics": {
            "settle_position": settle_position,
            "settle_heading": settle_heading,
            "steady_window": steady_window,
        },
    }
    return Trajectory(
        name="run",
        controller="inmpc",
        t=dt * np.arange(K + 1),
        x=x,
        u=u,
        tau=np.zeros((K, 3)),
        w=np.zeros((K, 3)),
        iterations=np.ones(K, dtype=int),
        success=np.ones(K, dtype=bool),
        V=np.zeros(K + 1),
        target=np.zeros(3),
        config=config,
        **per_step,
    )


def states(positions: list[tuple[float, float]], heading: float | list[float] = 0.0) -> np.ndarray:
    """States at rest at the given (x, y) positions and heading(s)."""
    x = np.zeros((len(positions), 6))
    x[:, :2] = positions
    x[:, 2] = heading
    return x


def still(K: int) -> np.ndarray:
    """K samples of zero thrust."""
    return np.zeros((K, 4))


# --- settling_time -------------------------------------------------------------------


T5 = np.array([0.0, 0.1, 0.2, 0.3, 0.4])


def test_settling_time_is_the_start_of_the_last_stay_in_the_band() -> None:
    # |position error| per sample: 1.0, 0.05, 0.2, 0.05, 0.0 against 0.1: inside at
    # t = 0.1, out again at t = 0.2 (it leaves the band once), inside from t = 0.3 on: 0.3
    e = states([(1.0, 0.0), (0.05, 0.0), (0.0, 0.2), (0.03, 0.04), (0.0, 0.0)])
    assert settling_time(T5, e, 0.1, 0.05) == 0.3


def test_settling_time_is_nan_when_the_last_sample_is_outside() -> None:
    # inside at t = 0.1..0.3, outside at the last sample (0.2 m > 0.1 m): not settled
    e = states([(1.0, 0.0), (0.05, 0.0), (0.0, 0.0), (0.0, 0.0), (0.2, 0.0)])
    assert math.isnan(settling_time(T5, e, 0.1, 0.05))


def test_settling_time_counts_the_heading_and_the_band_edge() -> None:
    # positions all inside (0.1 m is on the edge: <= counts as inside); the heading
    # 0.06 rad > 0.05 rad at t = 0.2 keeps that sample outside: settled from t = 0.3
    e = states([(0.1, 0.0)] * 5, heading=[0.0, 0.0, 0.06, -0.05, 0.0])
    assert settling_time(T5, e, 0.1, 0.05) == pytest.approx(0.3)
    # inside from the first sample: the first sample time
    assert settling_time(T5, states([(0.0, 0.0)] * 5), 0.1, 0.05) == 0.0


def test_compute_metrics_uses_the_configured_band() -> None:
    # positions 1.0, 0.5, 0.3, 0.3 m: with a 0.4 m band settled from t = 0.2 s; with the
    # default 0.1 m band not settled
    x = states([(1.0, 0.0), (0.0, 0.5), (0.3, 0.0), (0.0, 0.3)])
    assert compute_metrics(make(x, still(3), settle_position=0.4))["settling_time"] == 0.2
    assert math.isnan(compute_metrics(make(x, still(3)))["settling_time"])


# --- position errors -----------------------------------------------------------------


def test_iae_final_and_steady_state_errors_of_a_4_sample_run() -> None:
    # |position error| at t = 0, 0.1, 0.2, 0.3: 5 (a 3-4-5 triangle), 1, 0, 2
    x = states([(3.0, 4.0), (1.0, 0.0), (0.0, 0.0), (0.0, -2.0)])
    m = compute_metrics(make(x, still(3), steady_window=0.15))
    # trapezoid rule: 0.1 * ((5 + 1)/2 + (1 + 0)/2 + (0 + 2)/2) = 0.1 * 4.5 = 0.45 m s
    assert m["iae"] == pytest.approx(0.45, rel=1e-12)
    assert m["final_position_error"] == 2.0
    # the last 0.15 s: the samples at t >= 0.3 - 0.15, i.e. t = 0.2 and 0.3: (0 + 2)/2 = 1
    assert m["steady_state_error"] == pytest.approx(1.0, rel=1e-12)


def test_iae_ignores_heading_and_velocities() -> None:
    # positions 0, 0, 0.2 m: 0.1 * ((0 + 0)/2 + (0 + 0.2)/2) = 0.01 m s, whatever psi, u, v, r
    x = states([(0.0, 0.0), (0.0, 0.0), (0.0, 0.2)], heading=[0.0, 1.0, -2.0])
    x[:, 3:] = [0.5, -0.5, 0.1]
    assert compute_metrics(make(x, still(2)))["iae"] == pytest.approx(0.01, rel=1e-12)


# --- thrusts and increments ----------------------------------------------------------


def test_max_increment_and_increment_violations() -> None:
    # increments u_k - u_{k-1} (du_max = 100 N, violations beyond 100 (1 + 1e-6) N):
    #   [100, 0, 0, 0]          at the limit: no violation
    #   [0, -100 (1 + 1e-7), 0, 0] within the tolerance: no violation
    #   [0, 0, 101, 0]          1 % over: a violation
    #   [250, 0, 0, -250]       two thrusters over: one violating increment
    du = np.array(
        [
            [100.0, 0.0, 0.0, 0.0],
            [0.0, -100.0 * (1 + 1e-7), 0.0, 0.0],
            [0.0, 0.0, 101.0, 0.0],
            [250.0, 0.0, 0.0, -250.0],
        ]
    )
    u0 = np.array([10.0, 20.0, 30.0, 40.0])
    u = np.vstack([u0, u0 + np.cumsum(du, axis=0)])
    m = compute_metrics(make(states([(0.0, 0.0)] * 6), u))
    assert m["max_abs_du"] == 250.0  # 360 - 110 and -210 - 40, exact in floats
    assert m["du_violations"] == 2
    assert m["u_violations"] == 0 and m["max_abs_u"] == 360.0  # 10 + 100 + 250


def test_one_sample_has_no_increment() -> None:
    m = compute_metrics(make(states([(0.0, 0.0)] * 2), [[300.0, 0.0, 0.0, 0.0]]))
    assert m["max_abs_du"] == 0.0 and m["du_violations"] == 0


def test_control_energy_is_dt_times_the_sum_of_squared_thrusts() -> None:
    # |u_0|^2 = 1 + 4 = 5, |u_1|^2 = 9 + 16 = 25; dt = 0.5 s: 0.5 * 30 = 15 N^2 s
    u = [[1.0, 2.0, 0.0, 0.0], [0.0, 0.0, 3.0, -4.0]]
    m = compute_metrics(make(states([(0.0, 0.0)] * 3), u, dt=0.5))
    assert m["control_energy"] == pytest.approx(15.0, rel=1e-12)


def test_thrust_violations_allow_the_relative_tolerance() -> None:
    # u_max = 500 N, violations beyond 500 (1 + 1e-6) N:
    #   500 (1 + 1e-7): float noise of the solver, not a violation; 505 = 500 * 1.01: one;
    #   a sample with two thrusters at 600 N counts once
    assert TOLERANCE == 1e-6
    u = [
        [500.0, 0.0, 0.0, 0.0],
        [500.0 * (1 + 1e-7), 0.0, 0.0, 0.0],
        [0.0, -500.0 * 1.01, 0.0, 0.0],
        [0.0, 0.0, 600.0, -600.0],
    ]
    m = compute_metrics(make(states([(0.0, 0.0)] * 5), u, du_max=1e4))
    assert m["u_violations"] == 2
    assert m["max_abs_u"] == 600.0
    assert m["du_violations"] == 0  # du_max = 10 kN here


# --- solver steps --------------------------------------------------------------------


def test_contraction_violations_count_only_solved_steps() -> None:
    # residual rate - rate_aux against the slack 1e-6 max(1, |rate_aux|):
    #   k = 0: 0                          no
    #   k = 1: -9 - (-10) = 1 > 1e-6 * 10 a violation
    #   k = 2: 1e-7 - 0 = 1e-7 <= 1e-6    no (the absolute floor of the slack)
    #   k = 3: 1 <= 1e-6 * 2e6 = 2        no (the relative slack)
    #   k = 4: 5, but a fallback step     not counted
    rate_aux = np.array([-10.0, -10.0, 0.0, -2e6, -10.0])
    rate = np.array([-10.0, -9.0, 1e-7, -2e6 + 1.0, -5.0])
    fallback = np.array([False, False, False, False, True])
    run = make(
        states([(0.0, 0.0)] * 6),
        still(5),
        lyapunov_rate=rate,
        lyapunov_rate_aux=rate_aux,
        fallback=fallback,
    )
    m = compute_metrics(run)
    assert m["contraction_violations"] == 1
    assert m["fallbacks"] == 1
    assert m["max_contraction_residual"] == 1.0  # k = 1 and 3; the fallback's 5 left out


def test_solve_time_median_p95_and_max() -> None:
    # sorted 0.01, 0.02, 0.03, 0.04, 0.10 s: median 0.03; the 95th percentile interpolates
    # linearly at position 0.95 (5 - 1) = 3.8: 0.04 + 0.8 (0.10 - 0.04) = 0.088; max 0.10
    solve_time = [0.03, 0.10, 0.01, 0.04, 0.02]
    m = compute_metrics(make(states([(0.0, 0.0)] * 6), still(5), solve_time=solve_time))
    assert m["solve_time_median"] == pytest.approx(0.03, rel=1e-12)
    assert m["solve_time_p95"] == pytest.approx(0.088, rel=1e-12)
    assert m["solve_time_max"] == 0.10


def test_counts_are_ints_and_the_rest_floats() -> None:
    """The types the run files and summaries keep (ints stay ints in summary.csv)."""
    m = compute_metrics(make(states([(1.0, 0.0), (0.5, 0.0), (0.0, 0.0)]), still(2)))
    for key in ("fallbacks", "u_violations", "du_violations", "contraction_violations"):
        assert type(m[key]) is int, key
    for key in ("settling_time", "iae", "max_abs_u", "control_energy", "solve_time_median"):
        assert type(m[key]) is float, key


def test_a_run_without_a_step_is_measured_and_tabled() -> None:
    """A run whose controller failed its first step: the start, and no thrusts."""
    run = make(states([(3.0, 4.0)]), still(0))
    m = compute_metrics(run)
    assert m["final_position_error"] == m["steady_state_error"] == 5.0
    assert m["iae"] == m["max_abs_u"] == m["max_abs_du"] == m["fallbacks"] == 0
    assert math.isnan(m["settling_time"]) and math.isnan(m["solve_time_median"])
    assert m["du_sign_flips"] == 0 and math.isnan(m["u_hf_share"])
    pytest.importorskip("pandas")
    assert run.to_pandas()["x"].tolist() == [3.0]
