"""The plant at sea: disturbances, model mismatch, measurement noise, faults, divergence."""

from __future__ import annotations

import numpy as np
import pytest

from auvdp_cli.analysis.quantities import roa_radius
from auvdp_cli.api import load_scenario, run_controller
from auvdp_cli.experiment.metrics import TOLERANCE
from auvdp_cli.experiment.trajectory import error_state
from auvdp_cli.model.plant import Plant, plant_vehicle
from auvdp_cli.model.vehicle import FALCON, rotation
from auvdp_cli.study.grid import build_axes
from tests.conftest import CONFIGS

SMOKE = str(CONFIGS / "smoke.yaml")
CURRENT = str(CONFIGS / "current.yaml")
MISMATCH = str(CONFIGS / "mismatch.yaml")
MONTECARLO = str(CONFIGS / "montecarlo.yaml")


def test_same_seeds_give_the_same_run_bit_for_bit() -> None:
    noisy = [
        "duration=2.0",
        "disturbance.noise_std=[20, 20, 2]",
        "disturbance.seed=4",
        "measurement.noise_std=[0.05, 0.05, 0.01, 0.01, 0.01, 0.01]",
    ]
    a = run_controller(load_scenario(SMOKE, noisy), "inmpc")
    b = run_controller(load_scenario(SMOKE, noisy), "inmpc")
    assert np.array_equal(a.x, b.x) and np.array_equal(a.w, b.w) and np.array_equal(a.u, b.u)
    c = run_controller(load_scenario(SMOKE, [*noisy, "disturbance.seed=5"]), "inmpc")
    assert not np.array_equal(a.w, c.w)


def test_an_inertial_force_is_rotated_into_the_body_frame() -> None:
    r = run_controller(
        load_scenario(SMOKE, ["duration=1.0", "disturbance.constant=[50, 20, 3]"]), "pd"
    )
    for k in range(len(r.u)):
        expected = rotation(r.x[k, 2]).T @ np.array([50.0, 20.0, 3.0])
        assert np.allclose(r.w[k], expected)
    body = run_controller(
        load_scenario(
            SMOKE, ["duration=1.0", "disturbance.constant=[50, 20, 3]", "disturbance.frame=body"]
        ),
        "pd",
    )
    assert np.allclose(body.w, [50.0, 20.0, 3.0])


def test_waves_are_the_sum_of_sinusoids() -> None:
    s = load_scenario(
        SMOKE,
        [
            "disturbance.frame=body",
            "disturbance.waves=[{amplitude: [10, 0, 1], period: 4.0, phase: 0.5}]",
        ],
    )
    plant = Plant(s)
    for t in (0.0, 0.7, 3.3):
        expected = np.array([10.0, 0.0, 1.0]) * np.sin(2 * np.pi * t / 4.0 + 0.5)
        assert np.allclose(plant.external_force(t, np.zeros(6)), expected)


@pytest.fixture(scope="module")
def current() -> dict:
    s = load_scenario(CURRENT)
    return {name: run_controller(s, name) for name in ("pd", "nmpc", "inmpc")}


@pytest.mark.slow
def test_under_a_constant_current_the_nmpcs_stay_near_the_target_within_limits(
    current: dict,
) -> None:
    for name in ("nmpc", "inmpc"):
        r = current[name]
        m = r.metrics
        assert r.status == "ok" and m["fallbacks"] == 0 and m["contraction_violations"] == 0
        assert np.max(np.abs(r.u)) <= 500.0 * (1 + TOLERANCE)
        pos = np.hypot(r.error[:, 0], r.error[:, 1])
        tail = pos[r.t >= r.t[-1] - 10.0]
        assert tail.max() < 5.0 and tail[-1] <= tail[0] + 1e-3  # a bounded neighbourhood
        assert m["steady_state_error"] == pytest.approx(tail.mean())
    assert current["inmpc"].metrics["du_violations"] == 0


@pytest.mark.slow
def test_pd_offset_under_a_current_is_w_over_kp() -> None:
    """At rest, -R^T K_p eta balances the body-frame force R^T w: |eta| = |w| / k_p."""
    r = run_controller(load_scenario(CURRENT, ["duration=200"]), "pd")
    assert r.metrics["final_position_error"] == pytest.approx(np.hypot(50, 50) / 10, rel=0.01)


@pytest.mark.slow
def test_with_20_percent_model_error_all_three_reach_the_target() -> None:
    s = load_scenario(MISMATCH)
    heavier = plant_vehicle(s)
    assert heavier.M_udot == pytest.approx(1.2 * FALCON.M_udot)
    assert heavier.D_v == pytest.approx(1.2 * FALCON.D_v)
    for name in ("pd", "nmpc", "inmpc"):
        r = run_controller(s, name)
        assert r.status == "ok" and np.isfinite(r.metrics["settling_time"]), name
        assert r.metrics["final_position_error"] < 0.1


def test_a_failed_thruster_delivers_nothing_from_its_start() -> None:
    base = ["duration=2.0"]
    fault = [*base, "faults=[{thruster: 2, start: 1.0, capacity: 0.0}]"]
    healthy = run_controller(load_scenario(SMOKE, base), "nmpc")
    broken = run_controller(load_scenario(SMOKE, fault), "nmpc")
    before = broken.t[:-1] < 1.0
    assert np.array_equal(broken.u_delivered[before], broken.u[before])
    assert np.all(broken.u_delivered[~before, 1] == 0.0)
    assert np.array_equal(
        broken.u_delivered[~before][:, [0, 2, 3]], broken.u[~before][:, [0, 2, 3]]
    )
    k = int(np.argmax(~before))
    assert np.array_equal(broken.x[: k + 1], healthy.x[: k + 1])
    assert not np.allclose(broken.x[-1], healthy.x[-1])


def test_measurement_noise_reaches_the_controller_not_the_log_of_x() -> None:
    std = [0.05, 0.05, 0.01, 0.02, 0.02, 0.01]
    r = run_controller(load_scenario(SMOKE, ["duration=30", f"measurement.noise_std={std}"]), "pd")
    noise = r.x_meas - r.x[:-1]
    assert np.allclose(noise.std(axis=0), std, rtol=0.2)
    clean = run_controller(load_scenario(SMOKE, ["duration=1.0"]), "pd")
    assert np.array_equal(clean.x_meas, clean.x[:-1])


def test_divergence_stops_the_run_and_says_so() -> None:
    r = run_controller(load_scenario(SMOKE, ["metrics.divergence_bound=7.0"]), "pd")
    assert r.status.startswith("diverged: |error| = 7.") and len(r.u) == 1
    assert np.linalg.norm(error_state(r.x[-1], r.target)) > 7.0


def test_monte_carlo_samples_lie_in_the_region_of_attraction() -> None:
    s = load_scenario(MONTECARLO)
    (axis,) = build_axes(s)
    assert axis.keys == ("x0", "disturbance.seed", "measurement.seed")
    assert len(axis.values) == 20 and len({v[1] for v in axis.values}) == 20
    radius = roa_radius(10.0, 10.0, 500.0, FALCON.b_plus)
    for x0, _, _ in axis.values:
        assert np.linalg.norm(x0) <= radius and np.all(np.asarray(x0)[3:] == 0)
    assert build_axes(load_scenario(MONTECARLO))[0] == axis  # seeded


@pytest.mark.slow
def test_the_integral_term_removes_the_offset_under_a_current() -> None:
    """PID-type auxiliary law: the 7.07 m offset of the PD law goes to (almost) zero."""
    s = load_scenario(CURRENT, ["duration=300", "auxiliary.ki=0.5"])
    r = run_controller(s, "pd")
    assert r.metrics["steady_state_error"] < 0.05
    assert r.metrics["max_abs_u"] <= 500.0


def test_anti_windup_clamps_the_integral_force() -> None:
    from auvdp_cli.control.integral import IntegralTerm

    s = load_scenario(SMOKE, ["auxiliary.ki=[1, 2, 0]", "auxiliary.integral_limit=5"])
    term = IntegralTerm(s.auxiliary, 0.1)
    for _ in range(1000):
        term.update(np.array([10.0, -10.0, 3.0, 0, 0, 0]))
    assert np.allclose(term.Ki * term.zeta, [5.0, -5.0, 0.0])
    assert np.allclose(np.abs(term.force(np.zeros(6))), [5.0, 5.0, 0.0])
