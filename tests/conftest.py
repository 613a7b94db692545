"""Shared test settings and helpers.

No timing in any assertion, hypothesis' deadline included (the machines are shared and
noisy; timing belongs to `make bench`). Config files are named from the repository root
(``CONFIGS``), so that the tests pass from any working directory. The hand-written model
and laws below are shared by several test modules (no test module imports another).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from hypothesis import settings

from auvdp_cli.model.vehicle import rotation

settings.register_profile("auvdp", deadline=None)
settings.load_profile("auvdp")

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
DATA = Path(__file__).resolve().parent / "data"

# --- error states and the auxiliary law (5), by hand -------------------------------------

TOL = 1e-6
# error states: the paper's start, and moving ones where the contraction constraint binds
STATES = [
    np.array([-5.0, 5.0, -np.pi / 2, 0.0, 0.0, 0.0]),
    np.array([-3.0, 2.0, -0.8, 0.4, 0.1, 0.2]),
    np.array([0.5, -0.4, 0.3, -0.2, 0.15, -0.3]),
]


def tau_a_hand(e: np.ndarray, kp: float = 10.0, kd: float = 10.0) -> np.ndarray:
    """The auxiliary law tau_a = -R^T (kp eta + kd R v)."""
    R = rotation(e[2])
    return -R.T @ (kp * e[:3] + kd * R @ e[3:])


# --- the Falcon's model (3), by hand ---------------------------------------------------

# falcon.md, written out again here so that the tests do not read the module under test
M = np.diag([116 + 167.6, 116 + 477.2, 13.1 + 15.9])
LIN = np.array([26.9, 35.8, 3.5])
QUAD = np.array([241.3, 503.8, 76.9])


def f_hand(x: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Eq. (3) written out element by element."""
    psi, (u, v, r) = x[2], x[3:]
    c, s = np.cos(psi), np.sin(psi)
    Mu, Mv, _ = np.diag(M)
    Cv = np.array([-Mv * v * r, Mu * u * r, Mv * v * u - Mu * u * v])
    Dv = (LIN + QUAD * np.abs(x[3:])) * x[3:]
    return np.concatenate([[c * u - s * v, s * u + c * v, r], (tau - Cv - Dv) / np.diag(M)])


def rk4_hand(x: np.ndarray, tau: np.ndarray, dt: float, n: int) -> np.ndarray:
    """n classical RK4 steps of f_hand over dt (a fine integration when n is large)."""
    h = dt / n
    for _ in range(n):
        k1 = f_hand(x, tau)
        k2 = f_hand(x + h / 2 * k1, tau)
        k3 = f_hand(x + h / 2 * k2, tau)
        k4 = f_hand(x + h * k3, tau)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x
