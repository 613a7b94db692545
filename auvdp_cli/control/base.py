"""What every controller is: built once from the config, then stepped."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class StepInfo:
    """What one controller step reports besides the thrusts.

    Attributes
    ----------
    solve_time : float
        Wall-clock seconds of the step (for an NMPC the solve, the roll-out of its initial
        guess included when there is no warm start).
    iterations : int
        Solver iterations (0 for a closed-form law).
    success : bool
        Whether the solver reported success (True for a closed-form law).
    fallback : bool
        Whether the step applied the auxiliary law instead of a solver result.
    status : str
        The solver's return status, or ``"closed-form"``.
    h : ndarray of shape (3,)
        The candidate h(x) = tau_a(x) - R(psi)^T w_hat of the step, body frame, N and N m:
        the force whose Lyapunov rate bounds the applied one in (4d)/(19f), and the centre
        of (19e). tau_a(x) of (5) for the PD law and for an NMPC without a force estimate.
    backend : str
        What produced the command: the NLP backend that solved the step (``"sqp"``,
        ``"rti"``, ``"ipopt"``), ``"fallback"`` when the candidate was applied instead,
        ``"closed-form"`` for a control law.
    w_hat : ndarray of shape (3,), optional
        The controller's estimate of a constant external force (target frame) this step
        used, when it has one.
    """

    solve_time: float
    h: np.ndarray
    iterations: int = 0
    success: bool = True
    fallback: bool = False
    status: str = "closed-form"
    backend: str = "closed-form"
    w_hat: np.ndarray | None = None


class Controller(Protocol):
    """A DP controller acting on the error state (the target at the origin).

    ``step(e)`` takes the error state e = [x, y, psi, u, v, r] in the target frame, shape
    (6,), and returns the m thrusts to apply over the next sampling period, shape (m,),
    with a :class:`StepInfo`.
    """

    name: str
    kind: str

    def reset(self) -> None:
        """Forget warm starts and previous commands before a new run."""

    def step(self, e: np.ndarray) -> tuple[np.ndarray, StepInfo]:
        """Thrusts u (m,) in N for the error state e (6,)."""
        ...
