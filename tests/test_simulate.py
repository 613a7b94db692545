"""The closed loop: zero-order hold, target frame, logging, golden short runs."""

from __future__ import annotations

import numpy as np
import pytest

from auvdp_cli.api import load_scenario, run_controller
from auvdp_cli.experiment.trajectory import error_state
from auvdp_cli.model.vehicle import FALCON, rotation
from tests.conftest import CONFIGS, rk4_hand

SMOKE = str(CONFIGS / "smoke.yaml")


def test_logged_steps_agree_with_fine_integration() -> None:
    r = run_controller(load_scenario(SMOKE, ["duration=1.0"]), "inmpc")
    for k in (0, 4, 9):
        fine = rk4_hand(r.x[k], r.tau[k], 0.1, 2000)
        assert np.max(np.abs(r.x[k + 1] - fine)) < 1e-4


def test_log_shapes_and_tau_equals_B_u() -> None:
    r = run_controller(load_scenario(SMOKE, ["duration=0.5"]), "nmpc")
    K = 5
    assert r.t.shape == (K + 1,) and r.x.shape == (K + 1, 6) and r.u.shape == (K, 4)
    assert np.allclose(r.t, 0.1 * np.arange(K + 1))
    assert np.allclose(r.tau, r.u @ FALCON.B_matrix.T)
    assert np.array_equal(r.w, np.zeros((K, 3)))
    assert r.fallback.dtype == bool and r.iterations.dtype.kind == "i"


def test_target_frame_makes_the_loop_invariant_to_the_target_pose() -> None:
    """Moving and turning the target with the start gives the same error trajectory."""
    base = run_controller(load_scenario(SMOKE, ["duration=2.0"]), "pd")
    target = np.array([10.0, -4.0, 2.5])
    R = rotation(target[2])
    x0 = np.array(base.x[0])
    x0[:2] = target[:2] + (R @ np.r_[x0[:2], 0.0])[:2]
    x0[2] += target[2]
    moved = run_controller(
        load_scenario(SMOKE, ["duration=2.0", f"target={target.tolist()}", f"x0={x0.tolist()}"]),
        "pd",
    )
    assert np.allclose(moved.error, base.error, atol=1e-9)


def test_error_state_wraps_heading_and_rotates_position() -> None:
    e = error_state(np.array([1.0, 1.0, 3.0, 0.1, 0.2, 0.3]), np.array([1.0, 0.0, -3.0]))
    assert e[2] == pytest.approx(6.0 - 2 * np.pi)
    assert np.allclose(e[:2], rotation(-3.0).T[:2, :2] @ np.array([0.0, 1.0]))
    assert np.allclose(e[3:], [0.1, 0.2, 0.3])


@pytest.mark.parametrize(
    ("name", "expected", "atol"),
    [
        # closed form: only float noise
        ("pd", [-4.797593, 4.686227, -1.127991, 0.338519, 0.075889, 0.211309], 1e-5),
        # optimizers: within what another solver tolerance or platform may change
        ("nmpc", [-4.424568, 4.155308, -0.96163, 0.528399, 0.058243, 0.097452], 2e-3),
        ("inmpc", [-4.768825, 4.599873, -1.32813, 0.365817, 0.12025, 0.066304], 2e-3),
    ],
)
def test_golden_short_runs(name: str, expected: list[float], atol: float) -> None:
    """State after 2 s of the paper scenario: regression values of the first implementation
    (IPOPT backend, RK4 prediction, 20 RK4 plant steps per sample)."""
    r = run_controller(load_scenario(SMOKE, ["duration=2.0"]), name)
    assert np.allclose(r.x[-1], expected, atol=atol)
