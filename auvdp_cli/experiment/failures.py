"""How a closed loop ends when its controller fails it: a step (or the reset before the
first) that raises, a step that returns anything but ``(u, StepInfo)`` with u m finite
numbers, and a run still going at its wall-clock limit (``run_timeout``).

Each is an :class:`Ending`: the run's status, one line that names the controller,
what failed, the problem and the sample time (``failed: smc.step raised ZeroDivisionError
(division by zero) at t=3.2 s``), and the text of the run's log file, that status with the
traceback, or the value returned, below it.
"""

from __future__ import annotations

import math
import traceback
from dataclasses import dataclass

import numpy as np

from auvdp_cli.control.base import StepInfo
from auvdp_cli.experiment.trajectory import error_state


@dataclass(frozen=True)
class Ending:
    """How a run ended.

    Attributes
    ----------
    status : str
        ``"ok"`` or why not, one line: ``"diverged: ..."`` (:func:`diverged`),
        ``"failed: ..."`` or ``"timed out: ..."`` (here).
    log : str
        The text of the run's log file: for a failed or timed-out run its status, then the
        traceback or the value returned; "" for the others.
    """

    status: str
    log: str = ""


def problem(out: object, m: int) -> str:
    """What is wrong with what a step returned ("" when it is ``(u, StepInfo)`` with u an
    array of m finite numbers): the loop's one check of each step, cheap when it holds."""
    if not (type(out) is tuple and len(out) == 2 and isinstance(out[1], StepInfo)):
        return f"returned {_kind(out)}, expected (u, StepInfo)"
    u = out[0]
    if not isinstance(u, np.ndarray) or u.dtype.kind not in "fiu":
        return f"returned u of type {_kind(u)}, expected an array of {m} numbers"
    if u.shape != (m,):
        return f"returned shape {u.shape}, expected ({m},)"
    if all(map(math.isfinite, u.tolist())):  # a few numbers: sooner than numpy's test
        return ""
    return "returned NaN" if np.isnan(u).any() else "returned inf"


def returned(who: str, out: object, problem: str, t: float) -> Ending:
    """A step that returned something wrong (``problem``, from :func:`problem`)."""
    status = f"failed: {who} {problem} at t={t:g} s"
    with np.printoptions(threshold=20):
        return Ending(status, f"{status}\n\n{who} returned:\n{out!r}\n")


def raised(who: str, exc: Exception, t: float) -> Ending:
    """A step (or reset) that raised ``exc`` at the sample time t."""
    lines = str(exc).strip().splitlines()
    message = f" ({lines[0]})" if lines else ""
    status = f"failed: {who} raised {type(exc).__name__}{message} at t={t:g} s"
    return Ending(status, _with_traceback(status, exc))


def timed_out(name: str, exc: BaseException, t: float, where: str = "") -> Ending:
    """A run that reached its time limit (``exc.args[0]``, s) at the sample time t,
    ``where`` it was then (``smc.step``; "" for the loop's own code)."""
    inside = f", in {where}" if where else ""
    status = f"timed out: the run of {name} reached run_timeout = {exc.args[0]:g} s at t={t:g} s"
    return Ending(status + inside, _with_traceback(status + inside, exc))


def _with_traceback(status: str, exc: BaseException) -> str:
    return f"{status}\n\n{''.join(traceback.format_exception(exc))}"


def _kind(value: object) -> str:
    if type(value) is tuple:
        return f"a tuple of {len(value)}"
    return type(value).__name__


def diverged(
    x: np.ndarray, target: np.ndarray, bound: float, t: float
) -> tuple[np.ndarray | None, str]:
    """The error state at x and "ok", or None and why the run diverged there: a state not
    finite, or an error larger than ``metrics.divergence_bound``."""
    e = error_state(x, target)
    size = math.sqrt(float(e @ e))  # np.linalg.norm(e), without its checks
    if size <= bound:  # x finite (NaN and inf fail this test)
        return e, "ok"
    if not np.all(np.isfinite(x)):
        return None, f"diverged: non-finite state at t={t:g} s"
    return None, f"diverged: |error| = {size:.3g} > {bound:g} at t={t:g} s"
