"""Each controller's law and constraints, one step at a time, and the factory."""

from __future__ import annotations

import numpy as np
import pytest

from auvdp_cli.control import make_controller
from auvdp_cli.control.incremental import IncrementalNMPC, derived_limits
from auvdp_cli.control.nmpc import NMPC
from auvdp_cli.control.pd import PD
from auvdp_cli.model.lyapunov import AuxiliaryLaw
from auvdp_cli.model.vehicle import FALCON
from auvdp_cli.scenario import kinds
from auvdp_cli.scenario.load import load_scenario
from tests.conftest import CONFIGS, STATES, TOL, build_controller, paper_scenario, step, tau_a_hand


@pytest.fixture(scope="module")
def fresh():
    """``fresh(name)``: the paper scenario's controller, built once for the module and reset
    at each call, so that a test gets it as if just built (that a reset controller repeats a
    new one's steps: test_nmpc_is_deterministic_after_reset)."""
    built: dict = {}

    def get(name: str):
        if name not in built:
            built[name] = build_controller(name)
        ctrl, s = built[name]
        ctrl.reset()
        return ctrl, s

    return get


def test_factory_builds_each_kind() -> None:
    s = paper_scenario()
    built = {spec.kind: make_controller(spec, s) for spec in s.controllers}
    assert isinstance(built["pd"], PD)
    assert type(built["nmpc"]) is NMPC
    assert isinstance(built["inmpc"], IncrementalNMPC)
    assert set(kinds.names()) >= {"pd", "nmpc", "inmpc"}
    assert all(c.name == k for k, c in built.items())


@pytest.mark.parametrize("e", STATES)
def test_pd_is_pseudo_inverse_of_eq_5(e: np.ndarray) -> None:
    pd, _ = build_controller("pd")
    u, info = step(pd, e)
    assert np.allclose(u, np.linalg.pinv(FALCON.B_matrix) @ tau_a_hand(e))
    assert not info.fallback and info.iterations == 0


def test_pd_saturates_at_u_max() -> None:
    pd, _ = build_controller("pd")
    u, _ = step(pd, np.array([-500.0, 300.0, 0.0, 0.0, 0.0, 0.0]))
    assert np.max(np.abs(u)) == pytest.approx(500.0)


def test_derived_limits_follow_eq_11_and_21() -> None:
    s = paper_scenario("controllers.inmpc.tau_max=null", "controllers.inmpc.dtau_max=null")
    (spec,) = s.only(["inmpc"]).controllers
    tau_max, dtau_max = derived_limits(spec, s, FALCON)
    b_plus = np.abs(np.linalg.pinv(FALCON.B_matrix)).sum(axis=1).max()
    assert tau_max == pytest.approx(500 / b_plus)
    assert dtau_max == pytest.approx(100 / (2 * b_plus))
    s2 = paper_scenario("controllers.inmpc.tau_max=318", "controllers.inmpc.dtau_max=31.8")
    (spec2,) = s2.only(["inmpc"]).controllers
    assert derived_limits(spec2, s2, FALCON) == (318.0, 31.8)  # the paper's rounded, as set


@pytest.mark.parametrize("e", STATES)
def test_nmpc_step_holds_4c_and_4d(e: np.ndarray, fresh) -> None:
    nmpc, s = fresh("nmpc")
    u, info = step(nmpc, e)
    assert info.success and not info.fallback and info.iterations > 0
    assert np.max(np.abs(u)) <= s.limits.u_max + TOL  # (4c)
    law = AuxiliaryLaw(FALCON, s.auxiliary)
    tau = FALCON.B_matrix @ u
    assert law.lyapunov_rate(e, tau) <= law.lyapunov_rate(e, law.tau(e)) + TOL  # (4d)


@pytest.mark.parametrize("e", STATES)
def test_inmpc_step_holds_19c_to_19f(e: np.ndarray, fresh) -> None:
    inmpc, s = fresh("inmpc")
    u, info = step(inmpc, e)
    assert info.success and not info.fallback
    tau = FALCON.B_matrix @ u  # = B B+ tau*(0) = tau*(0)
    assert np.allclose(u, np.linalg.pinv(FALCON.B_matrix) @ tau)  # u = B+ tau, (10)
    assert np.max(np.abs(tau)) <= 500 / FALCON.b_plus + TOL  # (19c), tau_max of (11)
    xdot = np.asarray(FALCON.dynamics(e, tau, np.zeros(3))).ravel()
    assert np.max(np.abs(xdot)) <= 200.0 + TOL  # (19d) at s = 0
    assert np.max(np.abs(tau - tau_a_hand(e))) <= 100 / (2 * FALCON.b_plus) + TOL  # (19e)
    law = AuxiliaryLaw(FALCON, s.auxiliary)
    assert law.lyapunov_rate(e, tau) <= law.lyapunov_rate(e, law.tau(e)) + TOL  # (19f)


def test_inmpc_with_tight_H_keeps_predicted_rates_bounded() -> None:
    """(19d) binds when H is small: the force is limited so that |f| <= H."""
    e = np.array([-3.0, 2.0, -0.8, 0.4, 0.1, 0.2])
    inmpc, _ = build_controller("inmpc", "controllers.inmpc.H=2.0")
    u, info = step(inmpc, e)
    assert info.success
    xdot = np.asarray(FALCON.dynamics(e, FALCON.B_matrix @ u, np.zeros(3))).ravel()
    assert np.max(np.abs(xdot)) <= 2.0 + TOL


@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_failed_solve_falls_back_to_the_auxiliary_law(name: str) -> None:
    ctrl, _ = build_controller(name, f"controllers.{name}.solver_options.max_iter=0")
    e = STATES[1]
    u, info = step(ctrl, e)
    assert info.fallback and not info.success
    assert np.allclose(u, np.linalg.pinv(FALCON.B_matrix) @ tau_a_hand(e))


@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_nmpc_is_deterministic_after_reset(name: str) -> None:
    ctrl, _ = build_controller(name)  # a new controller, not the fixture's
    first = [step(ctrl, e)[0] for e in STATES]
    ctrl.reset()
    again = [step(ctrl, e)[0] for e in STATES]
    assert all(np.array_equal(a, b) for a, b in zip(first, again, strict=True))


def test_euler_prediction_is_selectable(fresh) -> None:
    """At the paper's horizon: the RK4 reference is then the NLP the other tests compile
    too (on a cold cache of compiled code, one NLP fewer to compile)."""
    ctrl, _ = build_controller("nmpc", "controllers.nmpc.prediction.method=euler")
    rk4, _ = fresh("nmpc")
    u, info = step(ctrl, STATES[1])
    assert info.success and ctrl.horizon == rk4.horizon == 5
    assert not np.allclose(u, step(rk4, STATES[1])[0], atol=1e-3)


@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_a_step_over_its_time_budget_falls_back(name: str) -> None:
    """max_solve_time: a solve slower than the budget is not applied; the candidate is."""
    ctrl, _ = build_controller(
        name, f"controllers.{name}.max_solve_time=1e-12"
    )  # any solve is slower
    e = STATES[1]
    u, info = step(ctrl, e)
    assert info.fallback and "time budget" in info.status
    assert np.allclose(u, np.linalg.pinv(FALCON.B_matrix) @ tau_a_hand(e))
    roomy, _ = build_controller(
        name, f"controllers.{name}.max_solve_time=1e9"
    )  # no solve is slower
    assert not step(roomy, e)[1].fallback


@pytest.mark.parametrize("config", ["paper.yaml", "smooth.yaml"])
@pytest.mark.parametrize("solver", ["sqp", "ipopt"])
@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_the_rollout_is_the_candidate_stepped_through_the_model(
    name: str, solver: str, config: str
) -> None:
    """The initial guess (one CasADi evaluation over the horizon) is the candidate h(x)
    of (13)/(33) applied stage by stage through the prediction model, written out here as
    a loop: tau_a by hand, B+ allocation clipped into the box (nmpc) or the clip to
    tau_max (inmpc), a known force estimate turned into the body frame at each stage, in
    the NLP's layout [z_k, x_(k+1)] (and tau_k with the rate term of smooth.yaml), forces
    in input-scale units; the same for every backend (one NLP)."""
    s = load_scenario(
        str(CONFIGS / config),
        [f"controllers.{name}.solver={solver}", f"controllers.{name}.horizon=7"],
    )
    (spec,) = s.only([name]).controllers
    ctrl = make_controller(spec, s)
    w_hat = np.array([30.0, -15.0, 4.0])
    for e in STATES:
        x, blocks = e.copy(), []
        for _ in range(7):
            c, s_ = np.cos(x[2]), np.sin(x[2])
            w = np.array([[c, s_, 0.0], [-s_, c, 0.0], [0.0, 0.0, 1.0]]) @ w_hat  # R(psi)^T
            h = tau_a_hand(x) - w
            if name == "inmpc":
                tau = np.clip(h, -ctrl.tau_max, ctrl.tau_max)
            else:
                u = np.clip(np.linalg.pinv(FALCON.B_matrix) @ h, ctrl.box.lo, ctrl.box.hi)
                tau = FALCON.B_matrix @ u
            x = np.asarray(ctrl.predict(x, tau, w)).ravel()
            z = tau / ctrl.unit
            blocks += [z, x] + ([z] if ctrl.rated else [])
        expected = np.concatenate(blocks)
        assert np.allclose(ctrl._rollout(e, w_hat), expected, rtol=1e-10, atol=1e-10)
