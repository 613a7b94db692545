"""Scalar metrics of a closed-loop run, computed from its Trajectory alone."""

from __future__ import annotations

import numpy as np

from auvdp_cli.experiment.smoothness import smoothness_metrics
from auvdp_cli.experiment.trajectory import Trajectory

#: Relative and absolute slack of the constraint checks (solver tolerance, float noise).
TOLERANCE = 1e-6


def settling_time(t: np.ndarray, e: np.ndarray, pos_tol: float, head_tol: float) -> float:
    """First time after which |position error| <= pos_tol and |heading error| <= head_tol
    at every later sample; NaN if the last sample is not within both.

    Parameters
    ----------
    t : ndarray, shape (K+1,)
    e : ndarray, shape (K+1, 6)
        Error state (target frame, heading wrapped).
    """
    inside = (np.hypot(e[:, 0], e[:, 1]) <= pos_tol) & (np.abs(e[:, 2]) <= head_tol)
    if not inside[-1]:
        return float("nan")
    outside = np.flatnonzero(~inside)
    return float(t[outside[-1] + 1]) if outside.size else float(t[0])


def compute_metrics(traj: Trajectory) -> dict[str, float]:
    """The run's metrics.

    Returns
    -------
    dict
        ``settling_time`` (s), ``iae`` (integral of the position error norm, m s),
        ``final_position_error`` (m), ``steady_state_error`` (mean position error over the
        last ``metrics.steady_window`` seconds, m), ``max_abs_u`` (N), ``max_abs_du`` (N, between
        consecutive samples), ``control_energy`` (dt sum_k |u_k|^2, N^2 s), ``fallbacks``,
        ``u_violations`` (samples with some u_i outside [u_min_i, u_max_i]),
        ``du_violations`` (increments with some |Delta u_i| > du_max),
        ``contraction_violations`` (non-fallback steps where dV/dx f(x, tau) exceeds
        dV/dx f(x, h(x))), ``max_contraction_residual`` (W),
        ``solve_time_median``, ``solve_time_p95``, ``solve_time_max`` (s), and the
        smoothness metrics of :func:`auvdp_cli.experiment.smoothness.smoothness_metrics`
        (``u_hf_share``, ``du_sign_flips``, ``u_total_variation``, ...).
    """
    cfg = traj.config["metrics"]
    e = traj.error
    pos = np.hypot(e[:, 0], e[:, 1])
    du = np.abs(traj.du)
    residual = traj.lyapunov_rate - traj.lyapunov_rate_aux
    slack = TOLERANCE * np.maximum(1.0, np.abs(traj.lyapunov_rate_aux))
    solved = ~traj.fallback
    u_min, u_max = traj.u_bounds
    outside = (traj.u > u_max * (1 + TOLERANCE)) | (traj.u < u_min * (1 + TOLERANCE))
    return {
        "settling_time": settling_time(traj.t, e, cfg["settle_position"], cfg["settle_heading"]),
        "iae": float(np.trapezoid(pos, traj.t)),
        "final_position_error": float(pos[-1]),
        "steady_state_error": float(np.mean(pos[traj.t >= traj.t[-1] - cfg["steady_window"]])),
        "max_abs_u": float(np.abs(traj.u).max(initial=0.0)),
        "max_abs_du": float(du.max(initial=0.0)),
        "control_energy": float(traj.dt * np.sum(traj.u**2)),
        "fallbacks": int(traj.fallback.sum()),
        "u_violations": int(np.any(outside, axis=1).sum()),
        "du_violations": int(np.any(du > traj.du_max * (1 + TOLERANCE), axis=1).sum()),
        "contraction_violations": int(np.sum(solved & (residual > slack))),
        "max_contraction_residual": float(residual[solved].max(initial=-np.inf)),
        **_solve_times(traj.solve_time),
        **smoothness_metrics(traj.u, traj.x[:, 5], traj.dt),
    }


def _solve_times(times: np.ndarray) -> dict[str, float]:
    """The median, 95th percentile and largest of the steps' times, s (NaN without a step:
    a run whose controller failed its first)."""
    if times.size == 0:
        return dict.fromkeys(("solve_time_median", "solve_time_p95", "solve_time_max"), np.nan)
    return {
        "solve_time_median": float(np.median(times)),
        "solve_time_p95": float(np.percentile(times, 95)),
        "solve_time_max": float(times.max()),
    }
