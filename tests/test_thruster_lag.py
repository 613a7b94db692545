"""The thrusters' first-order lag in the plant (issue 30): f_i' = (u_i - f_i) / T_i under the
held command, integrated with the vehicle; the run logs the thrusts' mean over each period."""

from __future__ import annotations

import numpy as np

from auvdp_cli.api import load_scenario, run_controller
from auvdp_cli.model.vehicle import lagged_period, vehicle_of
from tests.conftest import CONFIGS

THRUSTERS = [
    {"x": 0.3, "y": 0.2, "angle": 37},
    {"x": 0.3, "y": -0.2, "angle": -37},
    {"x": -0.3, "y": 0.2, "angle": 143},
    {"x": -0.3, "y": -0.2, "angle": -143},
]


def with_lag(T: list[float]) -> list[str]:
    entries = [t | {"time_constant": T_i} for t, T_i in zip(THRUSTERS, T, strict=True)]
    text = ", ".join("{" + ", ".join(f"{k}: {v}" for k, v in e.items()) + "}" for e in entries)
    return ["vehicle.B=null", f"vehicle.thrusters=[{text}]", "duration=6"]


def test_the_lag_follows_the_exact_first_order_response() -> None:
    """With the vehicle held still by the numbers (a period of zero length for x is not at
    stake), each thrust approaches its command as u + (f0 - u) exp(-t/T), and its mean over
    the period is the integral of that."""
    vehicle = vehicle_of(load_scenario(str(CONFIGS / "paper.yaml"), with_lag([0.5, 1.0, 0.0, 2.0])))
    F = lagged_period(vehicle, 20)
    f0, u, dt = np.array([10.0, -20.0, 5.0, 0.0]), np.array([100.0, 50.0, -30.0, 80.0]), 0.1
    out = np.asarray(F(np.zeros(6), f0, u, np.zeros(3), dt)).ravel()
    f_next, mean = out[6:10], out[10:]
    T = np.array([0.5, 1.0, np.nan, 2.0])
    decay = np.exp(-dt / T)
    expected = np.where(np.isnan(T), u, u + (f0 - u) * decay)
    expected_mean = np.where(np.isnan(T), u, u + (f0 - u) * T / dt * (1 - decay))
    np.testing.assert_allclose(f_next, expected, rtol=1e-9)
    np.testing.assert_allclose(mean, expected_mean, rtol=1e-9)


def test_a_short_lag_is_no_lag_and_a_long_one_slows_the_vehicle() -> None:
    plain = run_controller(load_scenario(str(CONFIGS / "paper.yaml"), with_lag([0, 0, 0, 0])), "pd")
    short = run_controller(load_scenario(str(CONFIGS / "paper.yaml"), with_lag([1e-3] * 4)), "pd")
    long = run_controller(load_scenario(str(CONFIGS / "paper.yaml"), with_lag([2.0] * 4)), "pd")
    np.testing.assert_allclose(short.x, plain.x, atol=2e-3)
    assert np.abs(long.x - plain.x).max() > 0.05
    # the delivered thrusts lag the commands: the first is a tenth of a period's response
    assert np.all(np.abs(long.u_delivered[0]) < 0.1 * np.abs(long.u[0]) + 1e-9)
    np.testing.assert_allclose(plain.u_delivered, plain.u)


def test_the_logged_delivery_is_what_the_next_step_sees() -> None:
    from auvdp_cli.control import make_controller
    from auvdp_cli.experiment.simulate import simulate

    scenario = load_scenario(str(CONFIGS / "paper.yaml"), with_lag([1.0] * 4))
    (spec,) = scenario.only(["pd"]).controllers
    controller = make_controller(spec, scenario)
    seen, inner = [], controller.step

    def step(inp):
        seen.append(inp.u_delivered.copy())
        return inner(inp)

    controller.step = step  # type: ignore[method-assign]
    run = simulate(scenario, controller)
    np.testing.assert_array_equal(np.array(seen[1:]), run.u_delivered[:-1])
    assert not seen[0].any()


def test_the_lagged_vehicle_matches_a_fine_joint_integration() -> None:
    """x and f integrated together by a fine RK4 (numpy, the model's f(x, tau, w)), over 30
    periods of commands that change every period."""
    vehicle = vehicle_of(load_scenario(str(CONFIGS / "paper.yaml"), with_lag([0.3, 0.7, 0.0, 1.5])))
    F, dyn = lagged_period(vehicle, 20), vehicle.dynamics
    B, T = vehicle.B_matrix, np.array([0.3, 0.7, 0.0, 1.5])
    rng = np.random.default_rng(7)
    x, f = np.array([1.0, -1.0, 0.4, 0.2, -0.1, 0.05]), np.zeros(4)
    xr, fr = x.copy(), f.copy()
    w, dt, n = np.array([5.0, -3.0, 1.0]), 0.1, 400
    for _ in range(30):
        u = rng.normal(size=4) * 150
        out = np.asarray(F(x, f, u, w, dt)).ravel()
        x, f = out[:6], out[6:10]

        def rhs(z, u=u):
            thrust = np.where(T > 0, z[6:], u)
            rate = np.where(T > 0, (u - z[6:]) / np.where(T > 0, T, 1), 0)
            return np.concatenate([np.asarray(dyn(z[:6], B @ thrust, w)).ravel(), rate])

        z, h = np.concatenate([xr, fr]), dt / n
        for _ in range(n):
            k1 = rhs(z)
            k2 = rhs(z + h / 2 * k1)
            k3 = rhs(z + h / 2 * k2)
            k4 = rhs(z + h * k3)
            z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        xr, fr = z[:6], np.where(T > 0, z[6:], u)
    np.testing.assert_allclose(x, xr, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(f, fr, rtol=1e-8, atol=1e-8)
