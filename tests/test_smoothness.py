"""Smoothness metrics against hand computations, and the rate term R_delta of both NMPCs:
its cost written out by hand, zero weight = the paper's controller, the previously applied
force as the parameter of Delta tau_0, a parameter of the compiled code, and every
constraint of (4)/(19) held with it on."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from auvdp_cli import cache
from auvdp_cli.experiment.run import run_controller
from auvdp_cli.experiment.smoothness import (
    high_frequency_share,
    sign_flips,
    smoothness_metrics,
    total_variation,
)
from auvdp_cli.model.vehicle import vehicle_of
from auvdp_cli.scenario.load import load_scenario
from tests.conftest import CONFIGS, STATES, build_controller, paper_scenario, step

DT = 0.1


def hand_share(s: np.ndarray, dt: float) -> float:
    """The same share from the DFT written as a sum: X_j = sum_k s_k exp(-2 pi i j k / K)
    over j = 0..K-1, with both halves of the spectrum (f_j = min(j, K - j) / (K dt))."""
    K = len(s)
    s = s - s.mean()
    k = np.arange(K)
    total = high = 0.0
    for j in range(K):
        power = abs(np.sum(s * np.exp(-2j * np.pi * j * k / K))) ** 2
        total += power
        if min(j, K - j) / (K * dt) > 0.25 / dt:
            high += power
    return high / total


def test_alternating_signal_is_all_high_frequency() -> None:
    s = 50.0 * (-1.0) ** np.arange(40)  # +-50 N every sample: the Nyquist frequency
    assert high_frequency_share(s, DT) == pytest.approx(1.0)
    assert sign_flips(s, 1.0).tolist() == [38]  # 39 increments of +-100 N, 38 pairs
    assert total_variation(s).tolist() == [39 * 100.0]


def test_slow_sine_has_no_high_frequency_power() -> None:
    t = DT * np.arange(200)
    s = 100.0 * np.sin(2 * np.pi * 0.2 * t)  # 0.2 Hz, far below 1/(4 dt) = 2.5 Hz
    assert high_frequency_share(s, DT) < 1e-20
    assert sign_flips(s, 1.0).tolist() == [0]  # increments turn sign where they are ~0 N


def test_sine_above_half_nyquist_counts_and_below_does_not() -> None:
    t = DT * np.arange(100)
    above = np.sin(2 * np.pi * 3.0 * t)  # 3 Hz > 2.5 Hz, an integer number of periods
    below = np.sin(2 * np.pi * 2.0 * t)
    assert high_frequency_share(above, DT) == pytest.approx(1.0)
    assert high_frequency_share(below, DT) == pytest.approx(0.0, abs=1e-20)


def test_constant_signal_has_no_share() -> None:
    assert np.isnan(high_frequency_share(np.full(20, 70.7), DT))


def test_flips_below_the_threshold_are_not_counted() -> None:
    s = 0.4 * (-1.0) ** np.arange(30)  # increments of 0.8 N < 1 N
    assert sign_flips(s, 1.0).tolist() == [0]
    assert sign_flips(s, 0.5).tolist() == [28]


@given(arrays(np.float64, st.integers(8, 64), elements=st.floats(-500, 500)))
def test_share_matches_the_dft_by_hand(s: np.ndarray) -> None:
    assume(np.ptp(s) > 1e-6)  # a constant signal has no share (NaN, tested below)
    assert high_frequency_share(s, DT) == pytest.approx(hand_share(s, DT), abs=1e-9)


@given(
    arrays(
        np.float64, st.tuples(st.integers(2, 50), st.integers(1, 4)), elements=st.floats(-500, 500)
    )
)
def test_total_variation_bounds_the_net_change_and_flips_the_steps(u: np.ndarray) -> None:
    tv = total_variation(u)
    assert np.all(tv >= np.abs(u[-1] - u[0]) - 1e-9)
    assert np.all(sign_flips(u, 1.0) <= max(len(u) - 2, 0))


def test_metrics_take_the_worst_thruster_and_pool_the_power() -> None:
    K = 50
    u = np.zeros((K, 2))
    u[:, 1] = 20.0 * (-1.0) ** np.arange(K)
    r = np.linspace(0.0, 0.1, K + 1)
    m = smoothness_metrics(u, r, DT)
    assert m["du_sign_flips"] == K - 2 and m["du_sign_flips_1"] == 0
    assert m["du_sign_flip_rate"] == pytest.approx((K - 2) / (K * DT))
    assert m["u_total_variation"] == pytest.approx((K - 1) * 40.0)
    assert m["u_total_variation_1"] == 0.0
    assert m["u_hf_share"] == pytest.approx(1.0)  # all of the pooled power is thruster 2's
    assert m["r_sign_flips"] == 0 and m["r_total_variation"] == pytest.approx(0.1)


# --- the rate term ----------------------------------------------------------------------


RATE = [0.005, 0.005, 0.3]


@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_rate_cost_is_the_paper_cost_plus_the_weighted_increments(name: str) -> None:
    """The NLP's objective (the one every backend solves) at a random point, against the
    cost written out by hand from its own predicted states: J = dt sum (|x_k|_Q^2 +
    |tau_k|_R^2 + |tau_k - tau_k-1|_Rd^2) + |x_N|_P^2 with tau_-1 the parameter, times the
    objective scale; forces in input-scale units."""
    import casadi as ca

    from auvdp_cli.control.nlp.ocp import transcription

    ctrl, s = build_controller(name, f"controllers.{name}.R_delta={RATE}")
    nlp = transcription(ctrl.ocp, ctrl.horizon)
    rng = np.random.default_rng(1)
    z = rng.uniform(-0.5, 0.5, nlp.lbw.size)
    e, tau_prev = STATES[1], np.array([30.0, -20.0, 5.0])
    p = np.concatenate([e, np.zeros(3), tau_prev])
    f = float(ca.Function("f", [nlp.nlp["x"], nlp.nlp["p"]], [nlp.nlp["f"]])(z, p))
    spec = s.only([name]).controllers[0]
    Q, R, P, Rd = (np.diag(np.asarray(w, float)) for w in (spec.Q, spec.R, spec.P, RATE))
    stage = 3 + 6 + 3  # [z_k, x_k+1, p_k+1]
    x, prev, J = e, tau_prev, 0.0
    for k in range(ctrl.horizon):
        block = z[k * stage : (k + 1) * stage]
        tau = block[:3] * ctrl.unit
        J += DT * (x @ Q @ x + tau @ R @ tau + (tau - prev) @ Rd @ (tau - prev))
        x, prev = block[3:9], block[9:] * ctrl.unit  # the NLP's own states x_k+1, p_k+1
    J += x @ P @ x
    assert f == pytest.approx(ctrl.ocp.theta[0] * J, rel=1e-10)


@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_zero_rate_weight_is_the_paper_controller(name: str) -> None:
    paper, _ = build_controller(name)
    zero, _ = build_controller(name, f"controllers.{name}.R_delta=[0, 0, 0]")
    for e in STATES:
        u_paper, u_zero = step(paper, e)[0], step(zero, e)[0]
        np.testing.assert_allclose(u_zero, u_paper, atol=1e-5 * 500)


def test_previous_force_is_the_applied_one_and_a_reset_idles_it() -> None:
    ctrl, s = build_controller("inmpc", f"controllers.inmpc.R_delta={RATE}")
    u, _ = step(ctrl, STATES[0])
    np.testing.assert_allclose(ctrl._tau_prev, vehicle_of(s).B_matrix @ u)
    ctrl.reset()
    assert ctrl._tau_prev.tolist() == [0.0, 0.0, 0.0]


def test_a_larger_rate_weight_moves_the_first_force_towards_the_previous() -> None:
    """With tau_-1 pinned, |tau_0 - tau_-1| shrinks as R_delta grows (the weight acts on
    Delta tau_0, not only within the horizon)."""
    tau_prev, gaps = np.array([40.0, 40.0, 0.0]), []
    for w in (0.0, 0.1, 10.0):
        ctrl, s = build_controller("inmpc", f"controllers.inmpc.R_delta=[{w}, {w}, {w}]")
        ctrl._tau_prev = tau_prev
        u, _ = step(ctrl, STATES[1])
        gaps.append(np.linalg.norm(vehicle_of(s).B_matrix @ u - tau_prev))
    assert gaps[0] > gaps[1] > gaps[2]


@pytest.mark.slow  # compiles the stage code afresh in an empty cache
def test_a_sweep_over_the_rate_weight_compiles_nothing_new(tmp_path, monkeypatch) -> None:
    if not shutil.which(cache.COMPILER):
        pytest.skip("no C compiler")
    monkeypatch.setenv("AUVDP_CACHE_DIR", str(tmp_path))
    build_controller("inmpc", "controllers.inmpc.horizon=1", "controllers.inmpc.R_delta=[0, 0, 0]")
    before = cache.compiled_libraries()
    ctrl, _ = build_controller(
        "inmpc", "controllers.inmpc.horizon=1", "controllers.inmpc.R_delta=[1, 2, 3]"
    )
    assert cache.compiled_libraries() == before
    assert step(ctrl, STATES[1])[1].success


#: the keys of an NMPC entry that are its cost (4a)/(19a); every other key, the constraints
#: among them, must be the paper's in configs/smooth.yaml
COST_KEYS = {"Q", "R", "P", "R_delta"}


def test_smooth_scenario_changes_only_the_cost() -> None:
    """configs/smooth.yaml is configs/paper.yaml with other cost weights, and nothing else:
    the same scenario, limits and gains, and in each NMPC entry every key beyond Q, R, P and
    R_delta (horizon, H, tau_max, dtau_max, the prediction, the solver) the paper's."""
    smooth = load_scenario(str(CONFIGS / "smooth.yaml"))
    paper = paper_scenario()
    assert smooth.model_dump(exclude={"name", "controllers"}) == paper.model_dump(
        exclude={"name", "controllers"}
    )
    assert [c.kind for c in smooth.controllers] == [c.kind for c in paper.controllers]
    for a, b in zip(smooth.controllers, paper.controllers, strict=True):
        assert a.model_dump(exclude=COST_KEYS) == b.model_dump(exclude=COST_KEYS)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_smooth_scenario_meets_the_targets_of_the_issue(name: str) -> None:
    """configs/smooth.yaml against configs/paper.yaml, 60 s each: at least 10x fewer
    increment sign flips, at most 5% of the power above half Nyquist, at most 30% of the
    total variation, settling within 10%, |u_i| <= u_max, |Delta u_i| <= du_max (inmpc), the
    contraction at every solved step, no fallback (docs/explanation/smoothness.md)."""
    smooth = load_scenario(str(CONFIGS / "smooth.yaml"))
    a, b = run_controller(smooth, name).metrics, run_controller(paper_scenario(), name).metrics
    assert a["fallbacks"] == 0 and a["u_violations"] == 0 and a["contraction_violations"] == 0
    if name == "inmpc":
        assert a["du_violations"] == 0
    assert a["du_sign_flips"] * 10 <= b["du_sign_flips"]
    assert a["u_hf_share"] <= 0.05
    assert a["u_total_variation"] <= 0.3 * b["u_total_variation"]
    assert a["settling_time"] <= 1.1 * b["settling_time"]
