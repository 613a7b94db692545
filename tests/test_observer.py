"""Offset-free NMPC: the force estimate, its use in the NLP, and the closed loop."""

from __future__ import annotations

import numpy as np
import pytest

from auvdp_cli.api import load_scenario, run_controller
from auvdp_cli.control import make_controller
from auvdp_cli.control.observer import DisturbanceEstimate, DisturbanceObserver, body_force
from auvdp_cli.experiment.metrics import TOLERANCE
from auvdp_cli.model.vehicle import FALCON, rotation
from auvdp_cli.scenario.schema import ConfigError
from tests.conftest import CONFIGS, step

CURRENT = str(CONFIGS / "current.yaml")
PAPER = str(CONFIGS / "paper.yaml")
DT = 0.1


def estimating(names: tuple[str, ...] = ("nmpc", "inmpc"), gain: float = 0.2) -> list[str]:
    return [f"controllers.{n}.disturbance_estimate.gain={gain}" for n in names]


def test_one_correction_by_hand() -> None:
    """w_hat += L R(psi_k) M (v_k - v_hat_k) / delta, with v_hat from the prediction model
    under the previous estimate."""
    predict = FALCON.discretize(DT)
    obs = DisturbanceObserver(DisturbanceEstimate(gain=0.5), FALCON, predict, DT)
    e0 = np.array([1.0, -2.0, 0.4, 0.3, -0.1, 0.05])
    tau0 = np.array([20.0, -10.0, 3.0])
    obs.update(e0)  # nothing to compare with yet
    assert np.all(obs.w_hat == 0.0)
    obs.applied(e0, tau0)
    e1 = np.array([1.03, -2.01, 0.41, 0.35, -0.12, 0.06])  # a measured state
    v_hat = np.asarray(predict(e0, tau0, np.zeros(3))).ravel()[3:]
    expected = (
        0.5
        * rotation(0.41)
        @ np.diag([FALCON.M_udot, FALCON.M_vdot, FALCON.M_rdot])
        @ (e1[3:] - v_hat)
        / DT
    )
    assert np.allclose(obs.update(e1), expected)


def test_the_estimate_converges_to_a_constant_force_on_an_exact_model() -> None:
    """Plant = prediction model with a constant target-frame force: the fixed point of the
    update is that force (L = 1 and L = 0.2 alike)."""
    predict = FALCON.discretize(DT)
    w_true = np.array([50.0, -30.0, 4.0])
    for gain in (1.0, 0.2):
        obs = DisturbanceObserver(DisturbanceEstimate(gain=gain), FALCON, predict, DT)
        e = np.array([0.5, 0.2, 0.7, 0.0, 0.0, 0.0])
        tau = np.array([5.0, 5.0, 0.5])
        for _ in range(200):
            obs.update(e)
            obs.applied(e, tau)
            e = np.asarray(predict(e, tau, body_force(w_true, e[2]))).ravel()
        obs.update(e)
        assert np.allclose(obs.w_hat, w_true, atol=1e-6), gain


def test_the_clamp_bounds_the_estimate() -> None:
    predict = FALCON.discretize(DT)
    obs = DisturbanceObserver(DisturbanceEstimate(gain=1.0, limit=10.0), FALCON, predict, DT)
    e = np.zeros(6)
    obs.update(e)
    obs.applied(e, np.zeros(3))
    obs.update(np.array([0, 0, 0, 1.0, -1.0, 0.5]))  # a large velocity error
    assert np.all(np.abs(obs.w_hat) <= 10.0) and np.allclose(np.abs(obs.w_hat), 10.0)


@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_off_by_default_and_the_nlp_is_the_papers_at_zero_estimate(name: str) -> None:
    """Without the key no observer; with it, the NLP at w_hat = 0 is the same NLP: the same
    first solve from the same start."""
    plain = load_scenario(PAPER).only([name])
    est = load_scenario(PAPER, estimating((name,))).only([name])
    a = make_controller(plain.controllers[0], plain)
    assert a.observer is None  # type: ignore[attr-defined]
    b = make_controller(est.controllers[0], est)
    e0 = np.asarray(plain.x0)
    ua, _ = step(a, e0)
    ub, info = step(b, e0)  # the first step: the estimate is still zero
    assert np.all(info.w_hat == 0.0)
    assert np.allclose(ua, ub, atol=1e-9)


def test_a_known_force_shifts_the_rest_the_nlp_predicts() -> None:
    """At the target at rest with w_hat known, the optimal force holds the vehicle there:
    tau(0) = -w_hat (the rest of the prediction model; body = target frame at e = 0)."""
    s = load_scenario(PAPER, estimating(("inmpc",))).only(["inmpc"])
    ctrl = make_controller(s.controllers[0], s)
    w_hat = np.array([40.0, -20.0, 0.0])
    e = np.zeros(6)
    guess = ctrl._rollout(e, w_hat)  # type: ignore[attr-defined]
    sol = ctrl.solver.solve(np.concatenate([e, w_hat]), guess)  # type: ignore[attr-defined]
    assert sol.success
    tau0 = sol.x[:3] * ctrl.unit  # type: ignore[attr-defined]
    assert np.allclose(tau0, -w_hat, atol=1e-3)


@pytest.fixture(scope="module")
def offset_free() -> dict:
    plain = load_scenario(CURRENT)
    est = load_scenario(CURRENT, estimating())
    return {
        (name, on): run_controller(s, name)
        for name in ("nmpc", "inmpc")
        for on, s in ((False, plain), (True, est))
    }


@pytest.mark.slow
@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_under_a_current_the_estimate_removes_the_offset_within_the_limits(
    offset_free: dict, name: str
) -> None:
    without, with_ = offset_free[(name, False)], offset_free[(name, True)]
    assert without.metrics["steady_state_error"] > 0.1  # 0.17 m (nmpc), 3.06 m (inmpc)
    m = with_.metrics
    assert m["steady_state_error"] < 1e-3
    assert with_.status == "ok" and m["fallbacks"] == 0 and m["contraction_violations"] == 0
    assert np.max(np.abs(with_.u)) <= 500.0 * (1 + TOLERANCE)
    if name == "inmpc":
        assert m["du_violations"] == 0
    # the estimate is the current, seen in the target frame (the target heading is 0)
    assert np.allclose(with_.w_hat[-1], [50.0, 50.0, 0.0], atol=0.5)


def test_the_gain_must_be_in_0_1() -> None:
    for gain in (0.0, 1.5):
        with pytest.raises(ConfigError, match=r"disturbance_estimate\.gain"):
            load_scenario(CURRENT, estimating(("nmpc",), gain))


@pytest.mark.slow
def test_the_ipopt_backend_takes_the_estimate_too() -> None:
    """The NLP as written (MX, unscaled) carries w_hat as the scaled one does."""
    sets = [*estimating(("inmpc",)), "controllers.inmpc.solver=ipopt", "duration=50"]
    r = run_controller(load_scenario(CURRENT, sets), "inmpc")
    assert r.metrics["fallbacks"] == 0 and r.metrics["contraction_violations"] == 0
    assert r.metrics["steady_state_error"] < 1e-2
