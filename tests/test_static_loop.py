"""The compiled closed loop of a static law (:mod:`auvdp_cli.experiment.compiled`): the
Python loop's run, up to rounding, under every plant feature (noise, waves, a force fixed in
the earth frame, faults), and the same ending when the run diverges. No timing here."""

from __future__ import annotations

import numpy as np
import pytest

from auvdp_cli.api import load_scenario
from auvdp_cli.control import make_controller
from auvdp_cli.control.base import StepInput
from auvdp_cli.experiment import compiled
from auvdp_cli.experiment.simulate import simulate
from auvdp_cli.experiment.trajectory import error_state
from auvdp_cli.model.plant import Plant
from auvdp_cli.model.vehicle import vehicle_of
from tests.conftest import CONFIGS

FIELDS = ("x", "u", "h", "x_meas", "u_delivered", "w", "V", "lyapunov_rate")


def both_loops(config: str, overrides: list[str] = ()) -> tuple:
    """The PD entry's run through the compiled loop and through the Python loop."""
    scenario = load_scenario(str(CONFIGS / config), list(overrides))
    (pd,) = [c for c in scenario.controllers if c.kind == "pd"][:1]
    scenario = scenario.model_copy(update={"controllers": [pd]})
    controller = make_controller(pd, scenario, vehicle_of(scenario))
    assert controller.static_law() is not None
    fast = simulate(scenario, controller)
    controller.static_law = lambda: None  # type: ignore[method-assign]
    slow = simulate(scenario, controller)
    return fast, slow


@pytest.mark.parametrize(
    ("config", "overrides"),
    [
        ("paper.yaml", []),
        ("noise.yaml", []),
        ("fault.yaml", []),
        ("current.yaml", []),
        (
            "montecarlo.yaml",
            [
                "controllers.2={kind: pd}",
                "disturbance.frame=inertial",
                "x0=[-3, 2, 1, 0, 0, 0]",
                "auxiliary.kp=[5, 6, 7]",
            ],
        ),
        ("paper.yaml", ["duration=7.3", "limits.u_max=[100, 200, 300, 400]"]),
    ],
)
def test_the_compiled_loop_is_the_python_loop_up_to_rounding(
    config: str, overrides: list[str]
) -> None:
    fast, slow = both_loops(config, overrides)
    assert fast.status == slow.status == "ok"
    for name in FIELDS:
        a, b = getattr(fast, name), getattr(slow, name)
        assert a.shape == b.shape, name
        scale = max(1.0, float(np.nanmax(np.abs(b))))
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * scale, err_msg=name)
    assert (fast.backend == "closed-form").all()
    assert (fast.solve_time > 0).all()


def test_a_diverging_run_ends_at_the_same_step_with_the_same_status() -> None:
    fast, slow = both_loops(
        "paper.yaml", ["disturbance.constant=[3000, 0, 0]", "metrics.divergence_bound=30"]
    )
    assert slow.status.startswith("diverged")
    assert fast.status == slow.status
    assert len(fast.t) == len(slow.t) < 601
    np.testing.assert_allclose(fast.x[:-1], slow.x[:-1], rtol=1e-9, atol=1e-9)


def test_the_schedule_draws_what_the_samples_would_draw() -> None:
    scenario = load_scenario(str(CONFIGS / "montecarlo.yaml"), ["disturbance.frame=inertial"])
    scenario = scenario.model_copy(
        update={"faults": load_scenario(str(CONFIGS / "fault.yaml")).faults}
    )
    K, x = 120, np.zeros(6)
    plant = Plant(scenario)
    noise, w, capacity = plant.schedule(K)
    plant.reset()
    u = np.arange(1.0, plant.vehicle.n_thrusters + 1)
    for k in range(K):
        t = k * scenario.dt
        assert np.array_equal(plant.measure(x), x + noise[k])
        assert np.array_equal(plant.external_force(t, x), w[k])  # psi = 0: R = I
        assert np.array_equal(plant.delivered(t, u), capacity[k] * u)
    assert plant.rotates


def test_the_error_expression_is_error_state() -> None:
    import casadi as ca

    x, target = ca.SX.sym("x", 6), ca.SX.sym("target", 3)
    f = ca.Function("e", [x, target], [compiled.error_expression(x, target)])
    rng = np.random.default_rng(3)
    angles = [-np.pi, np.pi, 3 * np.pi, -3 * np.pi, 0.0, -0.0, 1e-17]
    for k in range(200):
        xk, tk = rng.normal(size=6) * 4, rng.normal(size=3) * 3
        if k < len(angles):
            xk[2], tk[2] = angles[k], 0.0
        got = np.asarray(f(xk, tk)).ravel()
        np.testing.assert_allclose(got, error_state(xk, tk), rtol=0, atol=1e-14)


def test_a_law_with_an_integral_term_runs_in_python() -> None:
    scenario = load_scenario(str(CONFIGS / "offset-free.yaml"))
    (pd,) = [c for c in scenario.controllers if c.kind == "pd"][:1]
    controller = make_controller(pd, scenario, vehicle_of(scenario))
    assert controller.integral.active
    assert controller.static_law() is None


def test_the_static_law_gives_the_step_thrusts() -> None:
    import casadi as ca

    scenario = load_scenario(str(CONFIGS / "paper.yaml"), ["limits.u_max=120"])
    controller = make_controller(scenario.controllers[0], scenario, vehicle_of(scenario))
    law = controller.static_law()
    rng = np.random.default_rng(5)
    for _ in range(50):
        e = rng.normal(size=6) * [5, 5, 1, 1, 1, 0.5]
        u, info = controller.step(StepInput.at(e, 4))
        got_u, got_h = (np.asarray(v).ravel() for v in law.function(e, law.parameters))
        np.testing.assert_allclose(got_u, u, rtol=0, atol=1e-12)
        np.testing.assert_allclose(got_h, info.h, rtol=0, atol=1e-12)
        assert isinstance(law.function, ca.Function)


def test_one_state_error_is_the_rows_error() -> None:
    """error_state's one-state path (the loop's) gives the many-state path's numbers."""
    rng = np.random.default_rng(11)
    xs, target = rng.normal(size=(300, 6)) * 7, np.array([1.5, -2.0, 2.7])
    rows = error_state(xs, target)
    for x, row in zip(xs, rows, strict=True):
        np.testing.assert_allclose(error_state(x, target), row, rtol=0, atol=1e-14)
