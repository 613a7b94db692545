"""Shared test settings and helpers.

No timing in any assertion, hypothesis' deadline included (the machines are shared and
noisy; timing belongs to `make bench`). Config files are named from the repository root
(``CONFIGS``), so that the tests pass from any working directory. The hand-written model
and laws below are shared by several test modules (no test module imports another).
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

from auvdp_cli.model.vehicle import rotation

# Deterministic: the same examples on every run (CI included), so that a run's verdict never
# depends on a draw; HYPOTHESIS_PROFILE=explore draws new ones (to hunt for bugs).
settings.register_profile("auvdp", deadline=None, derandomize=True)
settings.register_profile("explore", deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "auvdp"))

# The command line's tables are as wide as $COLUMNS, else 120 columns (logs and pipes): the
# tests read the 120-column text, or pass COLUMNS themselves, whatever terminal runs them.
# pytest-xdist's workers, for one, inherit COLUMNS=80 from their start-up.
for _name in ("COLUMNS", "LINES"):
    os.environ.pop(_name, None)

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
DATA = Path(__file__).resolve().parent / "data"

# --- the paper scenario's controllers -----------------------------------------------------


def paper_scenario(*overrides: str):
    """configs/paper.yaml with ``--set``-style overrides."""
    from auvdp_cli.scenario.load import load_scenario

    return load_scenario(str(CONFIGS / "paper.yaml"), list(overrides))


def build_controller(name: str, *overrides: str):
    """The paper scenario's controller entry ``name`` (after the overrides), and the
    scenario."""
    from auvdp_cli.control import make_controller

    s = paper_scenario(*overrides)
    (spec,) = s.only([name]).controllers
    return make_controller(spec, s), s


# --- error states and the auxiliary law (5), by hand -------------------------------------

TOL = 1e-6
# error states: the paper's start, and moving ones where the contraction constraint binds
STATES = [
    np.array([-5.0, 5.0, -np.pi / 2, 0.0, 0.0, 0.0]),
    np.array([-3.0, 2.0, -0.8, 0.4, 0.1, 0.2]),
    np.array([0.5, -0.4, 0.3, -0.2, 0.15, -0.3]),
]


def step(ctrl, e: np.ndarray):
    """One step of a controller at the error state e (the target at the origin, nothing
    delivered yet)."""
    from auvdp_cli.control.base import StepInput

    return ctrl.step(StepInput.at(e, ctrl.vehicle.n_thrusters, preview=ctrl.preview))


def tau_a_hand(e: np.ndarray, kp: float = 10.0, kd: float = 10.0) -> np.ndarray:
    """The auxiliary law tau_a = -R^T (kp eta + kd R v)."""
    R = rotation(e[2])
    return -R.T @ (kp * e[:3] + kd * R @ e[3:])


# --- the Falcon's model (3), by hand ---------------------------------------------------

# falcon.md, written out again here so that the tests do not read the module under test
M_U, M_V, M_R = 116 + 167.6, 116 + 477.2, 13.1 + 15.9  # m - X_udot, m - Y_vdot, I_z - N_rdot
M = np.diag([M_U, M_V, M_R])
LIN = np.array([26.9, 35.8, 3.5])  # X_u, Y_v, N_r
QUAD = np.array([241.3, 503.8, 76.9])  # D_u, D_v, D_r


def _f(s: Sequence[float], tau: Sequence[float]) -> tuple[float, ...]:
    """Eq. (3) written out element by element, on plain floats (a fine integration calls
    it some 10^4 times: numpy's per-call overhead would dominate)."""
    _, _, psi, u, v, r = s
    c, sn = math.cos(psi), math.sin(psi)
    (X_u, Y_v, N_r), (D_u, D_v, D_r) = LIN.tolist(), QUAD.tolist()
    # C(v) v = [-M_V v r, M_U u r, M_V v u - M_U u v]; D(v) v = (lin + quad |v|) v
    return (
        c * u - sn * v,
        sn * u + c * v,
        r,
        (tau[0] + M_V * v * r - (X_u + D_u * abs(u)) * u) / M_U,
        (tau[1] - M_U * u * r - (Y_v + D_v * abs(v)) * v) / M_V,
        (tau[2] - (M_V * v * u - M_U * u * v) - (N_r + D_r * abs(r)) * r) / M_R,
    )


def _floats(a: np.ndarray) -> tuple[float, ...]:
    return tuple(float(v) for v in np.asarray(a).ravel())


def _plus(s: Sequence[float], h: float, k: Sequence[float]) -> tuple[float, ...]:
    """s + h k, element by element."""
    return tuple(a + h * b for a, b in zip(s, k, strict=True))


def f_hand(x: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Eq. (3) written out element by element: xdot = f(x, tau), shape (6,)."""
    return np.array(_f(_floats(x), _floats(tau)))


def rk4_hand(x: np.ndarray, tau: np.ndarray, dt: float, n: int) -> np.ndarray:
    """n classical RK4 steps of f_hand over dt (a fine integration when n is large)."""
    h = dt / n
    s, t = _floats(x), _floats(tau)
    for _ in range(n):
        k1 = _f(s, t)
        k2 = _f(_plus(s, h / 2, k1), t)
        k3 = _f(_plus(s, h / 2, k2), t)
        k4 = _f(_plus(s, h, k3), t)
        slope = tuple(
            b1 + 2 * b2 + 2 * b3 + b4 for b1, b2, b3, b4 in zip(k1, k2, k3, k4, strict=True)
        )
        s = _plus(s, h / 6, slope)
    return np.array(s)


# --- child processes -----------------------------------------------------------------

#: Seconds after which a child process that has not done what a test waits for is taken
#: for hung. Only a guard against a test hanging for ever: far beyond any wait of the
#: suite even on a loaded machine, it decides no outcome.
HANG = 600.0


def wait_for(condition: Callable[[], bool], *procs: subprocess.Popen, what: str) -> None:
    """Poll (every 10 ms) until ``condition()`` holds: what a test waits for, instead of
    sleeping a fixed time. Fails at once if one of ``procs`` exits before (the condition
    cannot come any more; its log says why), and after :data:`HANG` seconds."""
    end = time.monotonic() + HANG
    while not condition():
        exited = [p for p in procs if p.poll() is not None]
        if exited and not condition():
            codes = ", ".join(f"{p.args!r} exited with {p.returncode}" for p in exited)
            pytest.fail(f"waiting for {what}: {codes}")
        if time.monotonic() > end:
            pytest.fail(f"waiting for {what}: not after {HANG:g} s, a hung process?")
        time.sleep(0.01)


def stop(proc: subprocess.Popen, grace: float = 60.0) -> None:
    """Terminate a child process started with ``start_new_session=True`` and wait for it;
    if it is still there after ``grace`` s, kill its process group (its own children too).
    Clean-up only: decides no outcome."""
    if proc.poll() is None:
        proc.terminate()
    try:
        proc.wait(timeout=grace)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


#: ``python -c`` code: the auvdp command line, as the installed script runs it, made to stop
#: at a known point. The first closed loop that starts once a file matches the glob ARMED
#: writes the file MARKER at its first step and waits there until signal SIGNUM has reached
#: the process (the tool's own handler runs: in a loop it only notes the signal), then goes
#: on; the loop's next check raises. A test waits for MARKER and then sends the signal, so
#: the signal always arrives inside that closed loop, however loaded the machine is.
#: Arguments: ARMED MARKER SIGNUM and then the auvdp arguments.
SIGNAL_IN_LOOP = r"""
import glob, signal, sys, time
from contextlib import contextmanager
from pathlib import Path

from auvdp_cli.experiment import interrupt

armed, marker, signum = sys.argv[1], Path(sys.argv[2]), int(sys.argv[3])
sys.argv = ["auvdp", *sys.argv[4:]]
# Ctrl-C as a terminal delivers it: a process started with SIGINT ignored (it inherits
# that from whoever started it) rightly never sees it, and the test would measure nothing
signal.signal(signal.SIGINT, signal.default_int_handler)
state = {"armed": False, "done": False}
closed_loop, check = interrupt.closed_loop, interrupt.check


@contextmanager
def watched_loop(*args):
    state["armed"] = not state["done"] and bool(glob.glob(armed))
    with closed_loop(*args):
        yield


def watched_check():
    if state["armed"] and not state["done"]:
        state["done"] = True
        got = []
        handler = signal.getsignal(signum)

        def note(n, frame):
            got.append(n)
            handler(n, frame)

        signal.signal(signum, note)
        marker.write_text("inside a closed loop\n")
        try:
            while not got:
                time.sleep(0.01)
        finally:
            signal.signal(signum, handler)
    check()


interrupt.closed_loop, interrupt.check = watched_loop, watched_check
from auvdp_cli.cli.app import app

sys.exit(app())
"""


def auvdp_signalled_in_loop(
    armed: Path | str, marker: Path, signum: int, *args: Path | str
) -> list[str]:
    """The command of :data:`SIGNAL_IN_LOOP`: ``auvdp ARGS`` that waits for ``signum`` in
    the first closed loop started once a file matches ``armed``, after writing ``marker``."""
    return [sys.executable, "-c", SIGNAL_IN_LOOP, str(armed), str(marker), str(int(signum)),
            *map(str, args)]  # fmt: skip


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The longest test first, the README's in a fresh clone (tests/test_readme.py, about
    two minutes): the workers of ``make test`` (xdist, a module each) then run the rest
    beside it, rather than it alone at the end."""
    items.sort(key=lambda item: item.nodeid.split("::")[0] != "tests/test_readme.py")
