"""The real-time iteration (`rti`): converged, it finds IPOPT's solution; every applied
input satisfies the exact first-stage constraints, projected onto them when a QP stops at
its cap; the softened rows are exact; the compiled code depends on neither N nor dt. One
QP step against an oracle: tests/test_engine.py. No timing here: timing lives in
``auvdp bench``."""

from __future__ import annotations

import shutil
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from auvdp_cli import cache
from auvdp_cli.api import load_scenario, run_controller
from auvdp_cli.control import make_controller
from auvdp_cli.control.nlp.engine import Engine
from auvdp_cli.control.nlp.ocp import transcription
from auvdp_cli.model.allocation import scenario_box
from auvdp_cli.model.lyapunov import AuxiliaryLaw
from auvdp_cli.model.vehicle import FALCON
from tests.conftest import CONFIGS, STATES, TOL, step, tau_a_hand

B = FALCON.B_matrix
PAPER = str(CONFIGS / "paper.yaml")


def build(name: str, *overrides: str):
    s = load_scenario(PAPER, [f"controllers.{name}.solver=rti", *overrides])
    (spec,) = s.only([name]).controllers
    return make_controller(spec, s), s


@pytest.mark.parametrize("method", ["rk4", "euler"])
@pytest.mark.parametrize("substeps", [1, 3])
def test_prediction_with_dt_as_input_is_the_vehicles(method: str, substeps: int) -> None:
    F = FALCON.sampled(substeps, method)
    rng = np.random.default_rng(1)
    for dt in (0.05, 0.1, 0.3):
        reference = FALCON.discretize(dt, substeps, method)
        for _ in range(5):
            x, tau, w = rng.normal(size=6), 100 * rng.normal(size=3), 10 * rng.normal(size=3)
            ours, theirs = F(x, tau, w, dt).full(), reference(x, tau, w).full()
            assert np.allclose(ours, theirs, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("k", range(len(STATES)))
@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_converged_iterations_find_ipopts_solution(name: str, k: int) -> None:
    """rti with many QPs a sample converges (Gauss-Newton: linearly) to the NLP's solution,
    IPOPT's first force within 0.1 N."""
    ipopt, _ = load_and_build(name, "ipopt")
    rti, _ = build(name, f"controllers.{name}.solver_options.max_iter=80")
    e = STATES[k]
    tau_ref = B @ step(ipopt, e)[0]
    u, info = step(rti, e)
    assert info.success and not info.fallback and info.backend == "rti"
    assert np.allclose(B @ u, tau_ref, atol=0.1)


def load_and_build(name: str, backend: str):
    s = load_scenario(PAPER, [f"controllers.{name}.solver={backend}"])
    (spec,) = s.only([name]).controllers
    return make_controller(spec, s), s


@pytest.mark.parametrize("horizon", [5, 20])
@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_every_applied_input_satisfies_the_exact_stage0_constraints(
    name: str, horizon: int
) -> None:
    """The claim of docs/explanation/theory.md (real-time iteration): one QP a sample, and
    every input rti applies satisfies (4c)-(4d) or (19c)-(19f) at the measured state, checked here
    against the model and the law written out by hand, and no step falls back: where an
    unfinished QP of the transient misses the first stage's rows (at N = 20), the step
    applies the nearest point that holds them (the engine's projection)."""
    s = load_scenario(
        PAPER,
        ["duration=15", f"controllers.{name}.solver=rti", f"controllers.{name}.horizon={horizon}"],
    )
    traj = run_controller(s, name)
    applied = ~traj.fallback
    assert (traj.iterations[applied] == 1).all() and set(traj.backend[applied]) == {"rti"}
    assert applied.all()
    law = AuxiliaryLaw(FALCON, s.auxiliary)
    box = scenario_box(s)
    for e, u in zip(traj.x_meas[applied], traj.u[applied], strict=True):
        tau = B @ u
        assert np.all(u <= box.hi + TOL) and np.all(u >= box.lo - TOL)  # (4c)
        assert law.lyapunov_rate(e, tau) <= law.lyapunov_rate(e, tau_a_hand(e)) + TOL  # (4d)/(19f)
        if name == "inmpc":
            assert np.allclose(u, np.linalg.pinv(B) @ tau)  # (10)
            assert np.max(np.abs(tau)) <= 500 / FALCON.b_plus + TOL  # (19c)
            xdot = np.asarray(FALCON.dynamics(e, tau, np.zeros(3))).ravel()
            assert np.max(np.abs(xdot)) <= 200.0 + TOL  # (19d) at stage 0
            assert np.max(np.abs(tau - tau_a_hand(e))) <= 100 / (2 * FALCON.b_plus) + TOL  # (19e)


def test_softened_rows_are_exact_when_feasible() -> None:
    """The L1 penalty of (19d) beyond stage 0 is exact: on the paper scenario no slack is
    used, so every iterate that a finished QP leaves holds the softened rows of the NLP as
    written within the linearization's error (the QP's rows are the NLP's linearized),
    small once warm: 1e-6. HPIPM may take 50 iterations a QP here, so that the QPs of the
    transient finish."""
    ctrl, s = build(
        "inmpc", "controllers.inmpc.horizon=10", "controllers.inmpc.solver_options.qp_iter_max=50"
    )
    solver = ctrl.solver
    if not isinstance(solver, Engine):
        pytest.skip("no C compiler: no engine")
    assert solver.ocp.soft.all() and solver.ocp.ns == 6  # (19d)'s six rows
    nlp = transcription(solver.ocp, 10)
    rows = ca.Function("g", [nlp.nlp["x"], nlp.nlp["p"]], [nlp.nlp["g"]])
    soft = np.zeros(nlp.lbg.size, dtype=bool)
    per = solver.ocp.nx + solver.ocp.lbg.size
    first = solver.ocp.nx + solver.ocp.lbg0.size
    for k in range(1, 10):
        soft[first + (k - 1) * per + solver.ocp.nx : first + k * per] = True
    e, finished, worst = STATES[0], 0, 0.0
    for sample in range(30):
        p = np.concatenate([e, np.zeros(3)])
        sol = solver.solve(p, None if solver.warm else ctrl._rollout(e, np.zeros(3)))
        assert sol.success
        if solver.statistics.qp_status == 0 and sample >= 5:  # a finished QP, warm
            finished += 1
            g = rows(sol.x, p).full().ravel()
            worst = max(worst, np.max(np.maximum(g - nlp.ubg, nlp.lbg - g)[soft]))
        u = ctrl._thrusts(sol.x[:3] * ctrl.unit)
        e = FALCON.discretize(s.dt)(e, B @ u, np.zeros(3)).full().ravel()
    assert finished >= 20 and worst <= 1e-6


def _qp_iterations(ctrl, s, samples: int) -> list[int]:
    """HPIPM's iterations of each of ``samples`` samples of a closed loop from STATES[0]."""
    solver, e, out = ctrl.solver, STATES[0], []
    for _ in range(samples):
        p = np.concatenate([e, np.zeros(3)])
        sol = solver.solve(p, None if solver.warm else ctrl._rollout(e, np.zeros(3)))
        assert sol.success
        out.append(solver.statistics.qp_iterations)
        u = ctrl._thrusts(sol.x[:3] * ctrl.unit)
        e = FALCON.discretize(s.dt)(e, B @ u, np.zeros(3)).full().ravel()
    return out


@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_warm_started_qps_take_fewer_iterations_within_the_cap(name: str, monkeypatch) -> None:
    """rti starts each warm QP's interior-point iteration from the last QP's multipliers
    and slacks (RTIOptions.qp_warm_start): within the cap on every sample, and fewer in
    all than HPIPM's cold start on the same samples (sqp keeps the cold start)."""
    from auvdp_cli.control.nlp import engine

    assert engine.RTIOptions.qp_warm_start == 1 and engine.SQPOptions.qp_warm_start == 0
    ctrl, s = build(name)
    if not isinstance(ctrl.solver, Engine):
        pytest.skip("no C compiler: no engine")
    cap = ctrl.solver.options.qp_iter_max
    warm = _qp_iterations(ctrl, s, 80)
    monkeypatch.setattr(engine.RTIOptions, "qp_warm_start", 0)
    cold = _qp_iterations(*build(name), 80)
    assert max(warm) <= cap and max(cold) <= cap
    assert sum(warm) < sum(cold)


@pytest.mark.parametrize("option", ["finite_boxes", "scale_rows"])
def test_the_qps_form_leaves_its_steps_as_they_were(option: str, monkeypatch) -> None:
    """rti's QP boxes only the decisions with a finite bound (RTIOptions.finite_boxes; none
    of nmpc's forces) and divides each hard row by its largest bound (scale_rows): the
    closed loop's steps are those of the QP as written, every decision boxed and the
    infinite bounds masked, within 1e-6 at HPIPM's tolerance 1e-9 (at the default 1e-5 the
    scaled and the unscaled rows stop HPIPM at different points, up to 4e-3 apart)."""
    from auvdp_cli.control.nlp import engine

    assert getattr(engine.RTIOptions, option) == 1 and getattr(engine.SQPOptions, option) == 0
    steps = []
    for value in (1, 0):
        monkeypatch.setattr(engine.RTIOptions, option, value)
        options = "controllers.nmpc.solver_options"
        ctrl, s = build("nmpc", f"{options}.qp_tol=1e-9", f"{options}.qp_iter_max=100")
        if not isinstance(ctrl.solver, Engine):
            pytest.skip("no C compiler: no engine")
        assert not np.isfinite(ctrl.solver.ocp.lbz).any()
        solver, e, out = ctrl.solver, STATES[0], []
        for _ in range(10):
            p = np.concatenate([e, np.zeros(3)])
            sol = solver.solve(p, None if solver.warm else ctrl._rollout(e, np.zeros(3)))
            out.append((sol.x, solver.statistics.qp_iterations))
            u = ctrl._thrusts(sol.x[:3] * ctrl.unit)
            e = FALCON.discretize(s.dt)(e, B @ u, np.zeros(3)).full().ravel()
        steps.append(out)
    for (x, iterations), (x_written, iterations_written) in zip(*steps, strict=True):
        assert option == "scale_rows" or iterations == iterations_written
        assert np.allclose(x, x_written, rtol=1e-6, atol=1e-6)


def test_stage_code_is_compiled_once_for_every_horizon_and_dt(tmp_path: Path, monkeypatch) -> None:
    """Issue 17: the stage code's cache key holds neither N nor dt. The first build
    compiles one library; other horizons, another dt, other weights and limits compile
    nothing and load that same file."""
    if not shutil.which(cache.COMPILER):
        pytest.skip("no C compiler")
    monkeypatch.setenv("AUVDP_CACHE_DIR", str(tmp_path))
    before = len(cache.compiled_libraries())
    first, _ = build("inmpc", "controllers.inmpc.horizon=2")
    built = cache.compiled_libraries()[before:]
    # the stage code, the C engine that loops over the stages (engine.c) and the roll-out
    # of the candidate (auvdp-native: model/native.py)
    assert isinstance(first.solver, Engine)
    assert sorted(p.name.split("-")[0] for p in built) == ["auvdp", "engine", "stages"]
    assert sorted(tmp_path.glob("*.so")) == sorted(built)
    stamp = built[0].stat().st_mtime_ns
    for overrides in (
        ["controllers.inmpc.horizon=7"],
        ["controllers.inmpc.horizon=3", "dt=0.05", "duration=1"],
        [
            "controllers.inmpc.horizon=4",
            "limits.u_max=400",
            "controllers.inmpc.Q=[1, 1, 1, 1, 1, 1]",
        ],
    ):
        ctrl, _ = build("inmpc", *overrides)
        assert cache.compiled_libraries()[before:] == built
        assert step(ctrl, STATES[1])[1].success
    assert built[0].stat().st_mtime_ns == stamp and sorted(tmp_path.glob("*.so")) == sorted(built)


def test_rated_cost_and_options() -> None:
    """The rate term R_delta (the augmented state p) works on rti; an unknown option or
    Hessian is a clear error."""
    ctrl, _ = build("inmpc", "controllers.inmpc.R_delta=[1e-3, 1e-3, 1e-2]")
    assert ctrl.solver.ocp.nx == 9
    _, info = step(ctrl, STATES[1])
    assert info.success
    from auvdp_cli.errors import ConfigError

    with pytest.raises(ConfigError, match="unknown rti options"):  # when the scenario loads
        build("inmpc", "controllers.inmpc.solver_options.bogus=1")
    with pytest.raises(ConfigError, match="hessian"):
        build("inmpc", "controllers.inmpc.solver_options.hessian=newton")
    ctrl, _ = build("nmpc", "controllers.nmpc.solver_options.hessian=exact")
    assert step(ctrl, STATES[1])[1].success


def test_convexified_keeps_a_definite_block_and_mends_an_indefinite_one() -> None:
    """The per-stage convexification of the exact-Hessian option: H itself when its
    pivots are positive, a positive definite block when H is indefinite."""
    from auvdp_cli.control.nlp.ocp import convexified

    definite = np.array([[4.0, 1.0], [1.0, 3.0]])
    np.testing.assert_allclose(np.array(ca.evalf(convexified(ca.SX(definite)))), definite)
    indefinite = np.array([[1.0, 2.0], [2.0, -1.0]])  # eigenvalues +-sqrt(5)
    mended = np.array(ca.evalf(convexified(ca.SX(indefinite))))
    np.testing.assert_allclose(mended, mended.T)
    assert np.linalg.eigvalsh(mended).min() > 0


def test_the_projection_holds_a_row_missed_by_less_than_daqps_default_tolerance() -> None:
    """A z_0 that misses a first-stage row by 4e-7 (above tol_stage0, 1e-7, below DAQP's
    default primal tolerance, 1e-6) is moved onto it: the one fallback of nmpc at N = 10
    on the paper scenario came from a projection that left such a z_0 where it was."""
    import dataclasses

    from auvdp_cli.control.nlp.engine import Nearest

    ctrl, _ = build("nmpc")
    step(ctrl, STATES[1])
    eng = ctrl.solver
    w = eng._w.copy()
    g = eng._nearest.rows(eng._x0, w[: eng.ocp.nz], eng._par)[0].full().ravel()
    room = np.where(np.isfinite(eng.ocp.ubg0), g - eng.ocp.lbg0, -np.inf)
    i = int(np.argmax(room))  # a row with an upper bound, far from its lower one
    ubg0 = eng.ocp.ubg0.copy()
    ubg0[i] = g[i] - 4e-7  # z_0 now misses row i by 4e-7
    ocp = dataclasses.replace(eng.ocp, ubg0=ubg0)
    nearest = Nearest(ocp)
    assert nearest(eng._x0, eng._par, w)
    after = nearest.rows(eng._x0, w[: eng.ocp.nz], eng._par)[0].full().ravel()
    assert np.max(np.maximum(after - ubg0, ocp.lbg0 - after)) <= 1e-8
