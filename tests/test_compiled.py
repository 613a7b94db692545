"""What a step of the engine's NMPCs evaluates as compiled C outside CasADi's Python calls:
the auxiliary law tau_a(x) a step reports (:class:`auvdp_cli.model.native.Native`, tested in
tests/test_native.py) and the step's parameters, computed in the engine's one C call. Each
gives CasADi's values, bit for bit. No timing here: timing lives in ``auvdp bench``."""

from __future__ import annotations

import numpy as np
import pytest

from auvdp_cli.control.base import StepInput
from auvdp_cli.control.nlp.engine import Engine
from auvdp_cli.model.allocation import (
    LeastNormThrusts,
    least_norm_thrusts,
    null_basis,
    scenario_box,
)
from auvdp_cli.model.lyapunov import AuxiliaryLaw
from auvdp_cli.model.vehicle import vehicle_of
from tests.conftest import STATES, build_controller, paper_scenario


def law() -> AuxiliaryLaw:
    s = paper_scenario()
    return AuxiliaryLaw(vehicle_of(s), s.auxiliary)


@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_a_step_reports_h_of_the_law(name: str) -> None:
    """The h(x) a step reports is tau_a(x) of the law (CasADi's values), with no force
    estimate."""
    ctrl, s = build_controller(name, f"controllers.{name}.solver=rti")
    for e in STATES[:3]:
        _, info = ctrl.step(StepInput.at(e, vehicle_of(s).n_thrusters))
        assert np.array_equal(info.h, ctrl.law.tau(e))


def test_the_engine_computes_the_steps_parameters_as_the_ocp_says() -> None:
    """The engine's one C call computes x0 and the stage functions' parameters from p as
    StageOCP.initial does, bit for bit: with the rate term (x0 carries the previous force
    over the input scale) and a force estimate in p."""
    ctrl, _ = build_controller(
        "inmpc", "controllers.inmpc.solver=rti", "controllers.inmpc.R_delta=[1, 1, 1]"
    )
    solver = ctrl.solver
    if not isinstance(solver, Engine):
        pytest.skip("no C compiler: no engine")
    ocp, rng = solver.ocp, np.random.default_rng(5)
    for e in STATES[:3]:
        p = np.concatenate([e, rng.normal(size=3) * 10, rng.normal(size=3) * 50])
        solver.reset()
        assert solver.solve(p, ctrl._rollout(e, p[6:9])).success
        x0, par = (m.full().ravel() for m in ocp.initial(p, ocp.theta))
        assert np.array_equal(solver._x0, x0) and np.array_equal(solver._par, par)


def test_least_norm_thrusts_made_once_hold_the_force_and_the_box() -> None:
    """The least-norm thrusts of a controller (made once) give B u = tau within the box,
    and u is the least-norm one: no step along the null space of B that stays within the
    box shortens it."""
    s = paper_scenario()
    v, box = vehicle_of(s), scenario_box(s)
    thrusts, rng = LeastNormThrusts(v, box), np.random.default_rng(1)
    n = null_basis(v)[:, 0]
    for _ in range(20):
        tau = v.B_matrix @ rng.uniform(box.lo, box.hi)
        u = thrusts(tau)
        assert np.array_equal(u, least_norm_thrusts(v, tau, box))
        assert np.allclose(v.B_matrix @ u, tau, atol=1e-9)
        assert np.all(u >= box.lo) and np.all(u <= box.hi)
        for step in (-1e-3, 1e-3):
            other = u + step * n
            inside = np.all(other >= box.lo) and np.all(other <= box.hi)
            assert not inside or np.linalg.norm(other) >= np.linalg.norm(u) - 1e-12


def _least_norm_in_numpy(vehicle, box, tau):
    """The one-null-direction least-norm thrusts as numpy elementwise operations (the
    formulation before it was compiled)."""
    a = vehicle.B_pinv @ tau
    n = null_basis(vehicle)[:, 0]
    moving = np.abs(n) > 1e-12
    first = (box.lo[moving] - a[moving]) / n[moving]
    second = (box.hi[moving] - a[moving]) / n[moving]
    lo, hi = float(np.minimum(first, second).max()), float(np.maximum(first, second).min())
    s = min(max(0.0, lo), hi) if lo <= hi else 0.5 * (lo + hi)
    return box.clip(a + s * n)


@pytest.mark.parametrize("overrides", [[], ["limits.u_max=[100, 200, 300, 400]"]])
def test_the_compiled_least_norm_thrusts_are_numpys_bit_for_bit(overrides: list[str]) -> None:
    s = paper_scenario(*overrides)
    vehicle, box = vehicle_of(s), scenario_box(s)
    thrusts = LeastNormThrusts(vehicle, box)
    rng = np.random.default_rng(30)
    for tau in rng.normal(size=(2000, 3)) * [300, 300, 100]:
        assert np.array_equal(thrusts(tau), _least_norm_in_numpy(vehicle, box, tau))
