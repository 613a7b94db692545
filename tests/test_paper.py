"""`auvdp run configs/paper.yaml`: what Section V of the paper shows, checked on a full run.

The three closed loops (60 s each) are run once for the module (about 8 s in all).
"""

from __future__ import annotations

import numpy as np
import pytest

from auvdp_cli.api import load_scenario, run_scenario
from auvdp_cli.experiment.metrics import TOLERANCE
from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.model.lyapunov import AuxiliaryLaw
from auvdp_cli.model.vehicle import FALCON
from tests.conftest import CONFIGS

pytestmark = pytest.mark.slow
PAPER = str(CONFIGS / "paper.yaml")


@pytest.fixture(scope="module")
def runs() -> dict[str, Trajectory]:
    scenario = load_scenario(PAPER)
    return {r.name: r for r in run_scenario(scenario)}


def test_all_three_reach_the_target(runs: dict[str, Trajectory]) -> None:
    for r in runs.values():
        assert r.status == "ok"
        assert np.isfinite(r.metrics["settling_time"]), r.name
        assert r.metrics["final_position_error"] < 0.1
        assert abs(r.error[-1, 2]) < 0.05


def test_thrusts_within_u_max_at_every_step(runs: dict[str, Trajectory]) -> None:
    for r in runs.values():
        assert np.max(np.abs(r.u)) <= 500.0 * (1 + TOLERANCE), r.name
        assert r.metrics["u_violations"] == 0


def test_inmpc_respects_every_increment_nmpc_does_not(runs: dict[str, Trajectory]) -> None:
    assert np.max(np.abs(runs["inmpc"].du)) <= 100.0
    assert runs["inmpc"].metrics["du_violations"] == 0
    # Fig. 3 of the paper: without (19) the increments reach several hundred newtons
    assert np.max(np.abs(runs["nmpc"].du)) > 300.0
    assert runs["nmpc"].metrics["du_violations"] > 0


def test_both_nmpcs_settle_at_least_25_percent_sooner_than_pd(
    runs: dict[str, Trajectory],
) -> None:
    pd = runs["pd"].metrics["settling_time"]
    for name in ("nmpc", "inmpc"):
        assert runs[name].metrics["settling_time"] <= 0.75 * pd, name


def test_contraction_holds_at_every_solved_nmpc_step(runs: dict[str, Trajectory]) -> None:
    law = AuxiliaryLaw(FALCON, load_scenario(PAPER).auxiliary)
    for name in ("nmpc", "inmpc"):
        r = runs[name]
        assert r.metrics["fallbacks"] == 0 and r.metrics["contraction_violations"] == 0
        # recompute the logged rates independently of the simulator's bookkeeping
        for k in range(0, len(r.u), 37):
            e = r.error[k]
            lhs = law.lyapunov_rate(e, r.tau[k])
            rhs = law.lyapunov_rate(e, law.tau(e))
            assert lhs == pytest.approx(r.lyapunov_rate[k], abs=1e-9)
            assert lhs <= rhs + TOLERANCE * max(1.0, abs(rhs))


def test_inmpc_stays_within_dtau_max_of_the_auxiliary_law(runs: dict[str, Trajectory]) -> None:
    """(19e) at every step: the applied force tau = B B+ tau* = tau*."""
    r = runs["inmpc"]
    law = AuxiliaryLaw(FALCON, load_scenario(PAPER).auxiliary)
    gap = [np.max(np.abs(r.tau[k] - law.tau(r.error[k]))) for k in range(len(r.u))]
    assert max(gap) <= 100 / (2 * FALCON.b_plus) + 1e-6  # Delta tau_max of (21)


def test_lyapunov_function_decreases_under_pd(runs: dict[str, Trajectory]) -> None:
    """(9): V is non-increasing along the PD closed loop (up to the integration error)."""
    V = runs["pd"].V
    assert np.all(np.diff(V) <= 1e-6 * V[0])


def test_golden_settling_times(runs: dict[str, Trajectory]) -> None:
    """Regression against the values of the first implementation (IPOPT, RK4 plant)."""
    golden = {"pd": 57.5, "nmpc": 28.7, "inmpc": 30.1}
    for name, value in golden.items():
        assert runs[name].metrics["settling_time"] == pytest.approx(value, abs=1.0), name
