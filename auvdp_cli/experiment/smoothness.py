"""Smoothness of a sampled command: how much it chatters (see docs/explanation/smoothness.md).

Three measures, each of a signal s_k sampled every dt (a thrust u_i, the yaw rate r):

- the *high-frequency share*: the share of the power of s - mean(s) at frequencies above
  half the Nyquist frequency, |f| > 1 / (4 dt), from the periodogram |DFT|^2 over both
  signs of f (so that the shares of all frequencies add up to 1, by Parseval). A signal that
  alternates sign every sample has all its power at the Nyquist frequency (share 1); a
  smooth transient has almost none there (the PD law of the paper scenario: 0.3%).
- the *sign flips* of the increments d_k = s_k - s_{k-1}: the number of k with
  d_k d_{k+1} < 0 and both |d_k| and |d_{k+1}| above a threshold (1 N for thrusts), so that
  a flicker within the solver's tolerance is not counted.
- the *total variation* sum_k |d_k|: the distance the command travels (N for a thrust).
"""

from __future__ import annotations

import numpy as np

#: increments smaller than this are not counted as sign flips (N for thrusts)
FLIP_THRESHOLD_THRUST = 1.0
#: the same for the yaw rate, rad/s per sample
FLIP_THRESHOLD_YAW_RATE = 1e-3


def high_frequency_share(s: np.ndarray, dt: float) -> float:
    """Share of the power of s - mean(s) above half the Nyquist frequency, f > 1/(4 dt).

    Parameters
    ----------
    s : ndarray, shape (K,) or (K, m)
        Samples; with m columns the powers of all columns are pooled.
    dt : float
        Sampling period, s.

    Returns
    -------
    float
        In [0, 1]; NaN for a constant signal or fewer than two samples.
    """
    s = _columns(s)
    if len(s) < 2 or np.ptp(s) == 0.0:
        return float("nan")
    K = len(s)
    power = np.abs(np.fft.rfft(s - s.mean(axis=0), axis=0)) ** 2
    power[1 : (K + 1) // 2] *= 2  # each of these bins stands for +f and -f (Parseval)
    f = np.fft.rfftfreq(K, dt)
    return float(power[f > 0.25 / dt].sum() / power.sum())


def sign_flips(s: np.ndarray, threshold: float) -> np.ndarray:
    """Per column, the k with d_k d_{k+1} < 0 and |d_k|, |d_{k+1}| > threshold, where
    d_k = s_k - s_{k-1}.

    Parameters
    ----------
    s : ndarray, shape (K,) or (K, m)

    Returns
    -------
    ndarray of int, shape (m,)
    """
    d = np.diff(_columns(s), axis=0)
    big = np.abs(d) > threshold
    flips = (d[1:] * d[:-1] < 0) & big[1:] & big[:-1]
    return flips.sum(axis=0).astype(int)


def total_variation(s: np.ndarray) -> np.ndarray:
    """Per column, sum_k |s_k - s_{k-1}|; shape (m,)."""
    return np.abs(np.diff(_columns(s), axis=0)).sum(axis=0)


def _columns(s: np.ndarray) -> np.ndarray:
    """Samples (K,) or (K, m) as (K, 1) or (K, m), K = 0 (a run that ended at once) too."""
    s = np.asarray(s, dtype=float)
    return s[:, None] if s.ndim == 1 else s


def smoothness_metrics(u: np.ndarray, r: np.ndarray, dt: float) -> dict[str, float]:
    """The smoothness metrics of a run's thrusts u (K, m) and yaw rate r (K+1,).

    Returns
    -------
    dict
        ``u_hf_share`` (the m thrusts pooled), ``du_sign_flips`` (worst thruster, count),
        ``du_sign_flip_rate`` (worst thruster, per second of the run), ``u_total_variation``
        (worst thruster, N), per thruster ``du_sign_flips_<i>`` and ``u_total_variation_<i>``
        (i = 1..m), and for the yaw rate ``r_hf_share``, ``r_sign_flips`` (increments above
        1e-3 rad/s) and ``r_total_variation`` (rad/s).
    """
    u = np.asarray(u, dtype=float)
    flips = sign_flips(u, FLIP_THRESHOLD_THRUST)
    tv = total_variation(u)
    duration = len(u) * dt
    out: dict[str, float] = {
        "u_hf_share": high_frequency_share(u, dt),
        "du_sign_flips": int(flips.max(initial=0)),
        "du_sign_flip_rate": float(flips.max(initial=0) / duration) if duration else 0.0,
        "u_total_variation": float(tv.max(initial=0.0)),
    }
    for i, (n, v) in enumerate(zip(flips, tv, strict=True), start=1):
        out[f"du_sign_flips_{i}"] = int(n)
        out[f"u_total_variation_{i}"] = float(v)
    out |= {
        "r_hf_share": high_frequency_share(r, dt),
        "r_sign_flips": int(sign_flips(r, FLIP_THRESHOLD_YAW_RATE).max(initial=0)),
        "r_total_variation": float(total_variation(r).max(initial=0.0)),
    }
    return out
