"""The model (1)-(3) and its properties P-1..P-5, against hand computations."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from auvdp_cli.model.lyapunov import AuxiliaryLaw
from auvdp_cli.model.vehicle import FALCON, rotation, wrap_angle
from auvdp_cli.scenario.load import load_scenario
from auvdp_cli.scenario.schema import Auxiliary
from tests.conftest import CONFIGS, LIN, QUAD, M, f_hand, rk4_hand

# falcon.md, written out again here (M, LIN, QUAD and f_hand: tests/conftest.py)
B = np.array(
    [
        [0.7974, 0.8643, 0.8127, 0.8270],
        [0.6032, 0.5029, -0.5824, -0.5610],
        [0.2945, -0.3302, -0.2847, 0.3505],
    ]
)

finite = st.floats(-3.0, 3.0)
states = st.lists(finite, min_size=6, max_size=6).map(np.array)
forces = st.lists(st.floats(-400.0, 400.0), min_size=3, max_size=3).map(np.array)


PLANT = FALCON.discretize(0.1, load_scenario(str(CONFIGS / "paper.yaml")).plant.substeps)


def test_parameters_match_falcon_md() -> None:
    assert np.allclose(FALCON.M, M)
    assert FALCON.m_underbar == pytest.approx(29.0)
    assert np.allclose(FALCON.B_matrix, B)


def test_pseudo_inverse_numbers_of_the_paper() -> None:
    b_plus = np.abs(np.linalg.pinv(B)).sum(axis=1).max()
    assert FALCON.b_plus == pytest.approx(b_plus, rel=1e-12)
    assert FALCON.b_plus == pytest.approx(1.5717, abs=5e-5)
    assert round(500 / FALCON.b_plus) == 318  # tau_max of Section V, eq. (11)
    assert 100 / (2 * FALCON.b_plus) == pytest.approx(31.8, abs=0.05)  # Delta tau_max
    assert np.allclose(B @ FALCON.B_pinv, np.eye(3))  # P-5: B B^T invertible


@given(states)
def test_coriolis_is_skew_symmetric(x: np.ndarray) -> None:
    C = FALCON.C(x[3:])
    assert np.allclose(C, -C.T)  # P-2
    assert abs(x[3:] @ C @ x[3:]) < 1e-9


@given(states)
def test_damping_is_positive_definite(x: np.ndarray) -> None:
    assert np.linalg.eigvalsh(FALCON.D(x[3:])).min() > 0  # P-4


@given(finite, states)
def test_rotation_is_orthogonal_and_preserves_length(psi: float, x: np.ndarray) -> None:
    R = rotation(psi)
    assert np.allclose(R.T @ R, np.eye(3))  # P-3
    assert np.linalg.norm(R @ x[3:]) == pytest.approx(np.linalg.norm(x[3:]))


@settings(max_examples=50)
@given(states, forces)
def test_dynamics_match_the_hand_written_model(x: np.ndarray, tau: np.ndarray) -> None:
    got = np.asarray(FALCON.dynamics(x, tau, np.zeros(3))).ravel()
    assert np.allclose(got, f_hand(x, tau), rtol=1e-10, atol=1e-10)


def test_external_force_enters_like_tau() -> None:
    x = np.array([1.0, -2.0, 0.3, 0.2, -0.1, 0.05])
    w = np.array([50.0, -20.0, 3.0])
    a = np.asarray(FALCON.dynamics(x, np.zeros(3), w))
    b = np.asarray(FALCON.dynamics(x, w, np.zeros(3)))
    assert np.allclose(a, b)


@settings(max_examples=25)
@given(states, forces)
def test_plant_step_matches_fine_rk4(x: np.ndarray, tau: np.ndarray) -> None:
    """The issue's accuracy contract: one logged step within 1e-4 of a fine integration."""
    got = np.asarray(PLANT(x, tau, np.zeros(3))).ravel()
    assert np.max(np.abs(got - rk4_hand(x, tau, 0.1, 2000))) < 1e-4


def test_euler_prediction_is_coarser_than_rk4() -> None:
    x = np.array([-5.0, 5.0, -np.pi / 2, 0.4, 0.1, 0.5])
    tau = np.array([200.0, -100.0, 40.0])
    exact = rk4_hand(x, tau, 0.1, 2000)
    err = {
        m: np.abs(np.asarray(FALCON.discretize(0.1, 1, m)(x, tau, np.zeros(3))).ravel() - exact)
        for m in ("euler", "rk4")
    }
    assert err["rk4"].max() < err["euler"].max() / 100


@settings(max_examples=50)
@given(states, st.floats(0.5, 20.0), st.floats(0.5, 20.0))
def test_lyapunov_rate_under_the_pd_law_is_eq_9(x: np.ndarray, kp: float, kd: float) -> None:
    """dV/dt = -v^T (D(v) + R^T K_d R) v <= 0 under tau = tau_a(x)."""
    law = AuxiliaryLaw(FALCON, Auxiliary(kp=kp, kd=kd))
    nu = x[3:]
    R = rotation(x[2])
    D = np.diag(LIN + QUAD * np.abs(nu))
    expected = -nu @ (D + R.T @ (kd * np.eye(3)) @ R) @ nu
    got = law.lyapunov_rate(x, law.tau(x))
    assert got == pytest.approx(expected, rel=1e-9, abs=1e-9)
    assert got <= 1e-12


@settings(max_examples=50)
@given(states, forces)
def test_contraction_constraint_reduces_to_v_dot_force_difference(
    x: np.ndarray, tau: np.ndarray
) -> None:
    """(4d): dV/dx f(x, tau) - dV/dx f(x, tau_a) = v^T (tau - tau_a), by P-2 and (5)."""
    law = AuxiliaryLaw(FALCON, Auxiliary(kp=10.0, kd=10.0))
    lhs = law.lyapunov_rate(x, tau) - law.lyapunov_rate(x, law.tau(x))
    assert lhs == pytest.approx(x[3:] @ (tau - law.tau(x)), rel=1e-9, abs=1e-9)


def test_auxiliary_law_is_eq_27() -> None:
    x, y, psi, u, v, r = 1.0, -2.0, 0.7, 0.3, -0.2, 0.1
    kp, kd = 10.0, 4.0
    c, s = np.cos(psi), np.sin(psi)
    expected = [
        -kp * x * c - kp * y * s - kd * u,
        kp * x * s - kp * y * c - kd * v,
        -kp * psi - kd * r,
    ]
    law = AuxiliaryLaw(FALCON, Auxiliary(kp=kp, kd=kd))
    assert np.allclose(law.tau(np.array([x, y, psi, u, v, r])), expected)


def test_lyapunov_function_is_eq_6() -> None:
    law = AuxiliaryLaw(FALCON, Auxiliary(kp=3.0, kd=1.0))
    x = np.array([1.0, 2.0, -0.5, 0.1, 0.2, 0.3])
    expected = 0.5 * x[3:] @ M @ x[3:] + 0.5 * 3.0 * x[:3] @ x[:3]
    assert law.lyapunov(x) == pytest.approx(expected)


@pytest.mark.parametrize(
    ("angle", "wrapped"),
    [
        (0.0, 0.0),
        (np.pi, np.pi),
        (-np.pi, np.pi),
        (3 * np.pi / 2, -np.pi / 2),
        (7.0, 7.0 - 2 * np.pi),
    ],
)
def test_wrap_angle_to_half_open_interval(angle: float, wrapped: float) -> None:
    assert wrap_angle(angle) == pytest.approx(wrapped)
