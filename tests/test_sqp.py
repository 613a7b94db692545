"""The `sqp` backend: every input it applies, converged or not, satisfies the exact
first-stage constraints; its options are checked. Converged, it is IPOPT's solution:
tests/test_engine.py. No timing here: timing lives in ``auvdp bench``."""

from __future__ import annotations

import numpy as np
import pytest

from auvdp_cli.api import load_scenario, run_controller
from auvdp_cli.errors import ConfigError
from auvdp_cli.model.allocation import scenario_box
from auvdp_cli.model.lyapunov import AuxiliaryLaw
from auvdp_cli.model.vehicle import FALCON
from tests.conftest import CONFIGS, STATES, TOL, build_controller, step, tau_a_hand

B = FALCON.B_matrix
PAPER = str(CONFIGS / "paper.yaml")


def build(name: str, *overrides: str):
    return build_controller(name, f"controllers.{name}.solver=sqp", *overrides)


@pytest.mark.parametrize(
    ("horizon", "options"),
    [(5, []), (20, []), (5, ["max_iter=1", "max_iter_cold=1"])],
    ids=["N5", "N20", "K1"],
)
@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_every_applied_sqp_input_satisfies_the_exact_stage0_constraints(
    name: str, horizon: int, options: list[str]
) -> None:
    """docs/explanation/theory.md: converged or not (one SQP iteration a sample in the K1 case, the
    first included), every input sqp applies satisfies (4c)-(4d) or (19c)-(19f) at the
    measured state, checked against the model and the law written out by hand; no step
    falls back."""
    s = load_scenario(
        PAPER,
        [
            "duration=15",
            f"controllers.{name}.solver=sqp",
            f"controllers.{name}.horizon={horizon}",
            *(f"controllers.{name}.solver_options.{o}" for o in options),
        ],
    )
    traj = run_controller(s, name)
    assert not traj.fallback.any()
    assert set(traj.backend) == {"sqp"}
    if options:
        assert (traj.iterations <= 1).all()
    law = AuxiliaryLaw(FALCON, s.auxiliary)
    box = scenario_box(s)
    for e, u in zip(traj.x_meas, traj.u, strict=True):
        tau = B @ u
        assert np.all(u <= box.hi + TOL) and np.all(u >= box.lo - TOL)  # (4c)
        assert law.lyapunov_rate(e, tau) <= law.lyapunov_rate(e, tau_a_hand(e)) + TOL  # (4d)/(19f)
        if name == "inmpc":
            assert np.max(np.abs(tau)) <= 500 / FALCON.b_plus + TOL  # (19c)
            xdot = np.asarray(FALCON.dynamics(e, tau, np.zeros(3))).ravel()
            assert np.max(np.abs(xdot)) <= 200.0 + TOL  # (19d) at stage 0
            assert np.max(np.abs(tau - tau_a_hand(e))) <= 100 / (2 * FALCON.b_plus) + TOL  # (19e)


def test_sqp_options_are_checked() -> None:
    """An unknown option or Hessian is refused with the known ones named, when the scenario
    loads."""
    with pytest.raises(ConfigError, match=r"unknown sqp options.*max_iter"):
        build("nmpc", "controllers.nmpc.solver_options.penalty=10")
    with pytest.raises(ConfigError, match="exact, convexified, gauss-newton"):
        build("nmpc", "controllers.nmpc.solver_options.hessian=bfgs")
    for hessian in ("convexified", "gauss-newton"):
        ctrl, _ = build("inmpc", f"controllers.inmpc.solver_options.hessian={hessian}")
        _, info = step(ctrl, STATES[1])
        assert info.success and not info.fallback
