"""Fossen's 3-DOF model with a full M and D (issue 30): the vehicle section's matrices, their
checks, C(v) of a full M, and the plant against an independent numpy integration."""

from __future__ import annotations

import numpy as np
import pytest

from auvdp_cli.api import load_scenario
from auvdp_cli.errors import ConfigError
from auvdp_cli.model.vehicle import vehicle_of
from tests.conftest import CONFIGS

# MSS supply.m (Fossen, Sagatun and Sorensen 1996): the linear low-speed DP model
SUPPLY_M = [[6.7644e6, 0, 0], [0, 1.13412e7, -3.40157e7], [0, -3.40157e7, 4.45238e9]]
SUPPLY_D = [[7.7071e4, 0, 0], [0, 2.54679e5, -2.03416e6], [0, -6.72585e5, 3.85007e8]]


def supply(coriolis: str, quadratic: list[float] | None = None) -> list[str]:
    return [
        f"vehicle.mass={SUPPLY_M}",
        f"vehicle.linear_damping={SUPPLY_D}",
        f"vehicle.quadratic_damping={quadratic or [0, 0, 0]}",
        f"vehicle.coriolis={coriolis}",
    ]


def reference_period(M, D, quad, coriolis, x, tau, dt, steps):
    """A fine RK4 of x' = [R(psi) v, M^-1 (tau - C(v) v - D v - diag(quad |v|) v)] in numpy."""
    M, D, quad = np.asarray(M, float), np.asarray(D, float), np.asarray(quad, float)
    Minv = np.linalg.inv(M)

    def f(x):
        psi, nu = x[2], x[3:]
        c, s = np.cos(psi), np.sin(psi)
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        a = M @ nu
        C = np.array([[0, 0, -a[1]], [0, 0, a[0]], [a[1], -a[0], 0]]) if coriolis else 0 * M
        nu_dot = Minv @ (tau - C @ nu - D @ nu - quad * np.abs(nu) * nu)
        return np.concatenate([R @ nu, nu_dot])

    h = dt / steps
    for _ in range(steps):
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


@pytest.mark.parametrize("coriolis", ["none", "from-mass"])
def test_the_plant_of_a_full_matrix_vessel_matches_an_independent_integration(
    coriolis: str,
) -> None:
    quad = [2e4, 5e4, 1e8]
    scenario = load_scenario(str(CONFIGS / "paper.yaml"), supply(coriolis, quad))
    vehicle = vehicle_of(scenario)
    assert vehicle.coupled and vehicle.coriolis == (coriolis == "from-mass")
    tau = np.array([3e5, 2e5, -4e7])  # N, N, N m: a few knots and degrees a second in 60 s
    F = vehicle.discretize(0.1, 1, "rk4")
    x = np.array([1.0, -2.0, 0.3, 0.5, 0.2, 0.01])
    expected = x.copy()
    for _ in range(600):
        x = np.asarray(F(x, tau, np.zeros(3))).ravel()
        expected = reference_period(
            SUPPLY_M, SUPPLY_D, quad, coriolis == "from-mass", expected, tau, 0.1, 20
        )
    np.testing.assert_allclose(x, expected, rtol=1e-6, atol=1e-6 * np.abs(expected).max())
    assert np.abs(x[3:]).max() > 0.1  # it moved: the test is not of a vessel at rest


def test_c_of_a_full_mass_is_skew_symmetric_and_does_no_work() -> None:
    vehicle = vehicle_of(load_scenario(str(CONFIGS / "paper.yaml"), supply("from-mass")))
    rng = np.random.default_rng(30)
    for _ in range(20):
        nu = rng.normal(size=3)
        C = vehicle.C(nu)
        np.testing.assert_allclose(C, -C.T, atol=0)
        assert abs(nu @ C @ nu) <= 1e-9 * np.abs(vehicle.M).max()
        a = vehicle.M @ nu
        np.testing.assert_allclose(
            C @ nu, [-a[1] * nu[2], a[0] * nu[2], a[1] * nu[0] - a[0] * nu[1]]
        )
    assert not vehicle_of(load_scenario(str(CONFIGS / "paper.yaml"), supply("none"))).C(nu).any()


def test_the_full_matrices_are_the_given_ones_and_m_underbar_their_eigenvalue() -> None:
    vehicle = vehicle_of(load_scenario(str(CONFIGS / "paper.yaml"), supply("none")))
    np.testing.assert_array_equal(vehicle.M, SUPPLY_M)
    np.testing.assert_array_equal(vehicle.D_linear, SUPPLY_D)
    assert vehicle.m_underbar == pytest.approx(min(np.linalg.eigvalsh(SUPPLY_M)))


@pytest.mark.parametrize(
    ("override", "words"),
    [
        ("vehicle.mass=[[1, 0, 0], [0, 2, 0.5], [0, 0.4, 3]]", "M must be symmetric"),
        ("vehicle.mass=[[1, 0, 0], [0, 1, 2], [0, 2, 1]]", "positive definite (property P-1"),
        ("vehicle.linear_damping=[[1, 0, 0], [0, 1, 5], [0, 0, 1]]", "D + D^T must be positive"),
        ("vehicle.mass=[[1, 0], [0, 1]]", "vehicle.mass"),
    ],
)
def test_bad_matrices_are_refused_with_the_property_they_break(override: str, words: str) -> None:
    with pytest.raises(ConfigError) as info:
        load_scenario(str(CONFIGS / "paper.yaml"), [override])
    assert words in str(info.value)


def test_a_diagonal_given_as_a_matrix_is_the_diagonal_model() -> None:
    plain = vehicle_of(load_scenario(str(CONFIGS / "paper.yaml")))
    as_matrix = vehicle_of(
        load_scenario(
            str(CONFIGS / "paper.yaml"),
            [f"vehicle.mass={np.diag(plain.M.diagonal()).tolist()}"],
        )
    )
    assert as_matrix == plain and not as_matrix.coupled


@pytest.mark.parametrize(
    ("preset", "M", "D", "B_yaw"),
    [
        ("supply", SUPPLY_M, SUPPLY_D, [30, 22, -22, -30, -8, 8]),
        (
            "cybership2",
            [[25.8, 0, 0], [0, 33.8, 1.0115], [0, 1.0115, 2.76]],
            [[2.0, 0, 0], [0, 7.0, 0.1], [0, 0.1, 0.5]],
            [0.075, -0.075, 0.465],
        ),
    ],
)
def test_the_ship_presets_are_their_sources_models(preset, M, D, B_yaw) -> None:
    """MSS supply.m with the Python Vehicle Simulator's thrusters; MSS initCS2.m's thrust-
    producing actuators (docs/reference/vehicles/)."""
    scenario = load_scenario(str(CONFIGS / "paper.yaml"), [f"vehicle.preset={preset}"])
    vehicle = vehicle_of(scenario)
    np.testing.assert_array_equal(vehicle.M, M)
    np.testing.assert_array_equal(vehicle.D_linear, D)
    assert not vehicle.coriolis and (vehicle.D_u, vehicle.D_v, vehicle.D_r) == (0, 0, 0)
    np.testing.assert_allclose(vehicle.B_matrix[2], B_yaw, atol=1e-12)
    assert scenario.vehicle.coriolis == "none"  # logged with the run: it reruns as it ran
