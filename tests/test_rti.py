"""The real-time iteration (`rti`) and its stage-wise QPs: the QP is the NLP's, stage by
stage; converged, the iteration finds IPOPT's solution; every applied input satisfies the
exact first-stage constraints; the compiled code depends on neither N nor dt. No timing
here: timing lives in ``auvdp bench``."""

from __future__ import annotations

import shutil
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from auvdp_cli.api import load_scenario, run_controller
from auvdp_cli.control import make_controller
from auvdp_cli.control.nlp import backends
from auvdp_cli.control.nlp.driver import DriverSolver
from auvdp_cli.model.allocation import scenario_box
from auvdp_cli.model.lyapunov import AuxiliaryLaw
from auvdp_cli.model.vehicle import FALCON
from tests.conftest import CONFIGS, STATES, TOL, tau_a_hand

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


@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_qp_is_the_transcribed_nlps_linearization(name: str, portable) -> None:
    """At a random iterate, the assembled QP's gradient and Jacobian are those of the whole
    transcribed NLP (dynamics rows with the opposite sign: F - x_next), and its
    Gauss-Newton Hessian is the exact Hessian of the NLP's cost (quadratic in (x, tau)
    without a force estimate), on the variables and rows without slacks."""
    ctrl, _ = build(name, f"controllers.{name}.horizon=4")
    solver, problem = ctrl.solver, ctrl._problem
    horizon = solver.horizon
    rng = np.random.default_rng(2)
    e = STATES[1]
    w = horizon.from_problem(
        ctrl._rollout(e, np.zeros(3)) + 0.05 * rng.normal(size=problem.lbx.size)
    )
    x0, par = solver.ocp.initial(np.concatenate([e, np.zeros(3)]), ca.DM(solver.ocp.theta))
    H, g, A, *_ = horizon.assemble(w, np.zeros(horizon.rows), x0, par)
    X, P = problem.nlp["x"], problem.nlp["p"]
    full = ca.Function(
        "full",
        [X, P],
        [
            ca.hessian(problem.nlp["f"], X)[0],
            ca.gradient(problem.nlp["f"], X),
            ca.jacobian(problem.nlp["g"], X),
        ],
    )
    He, ge, Je = (
        np.asarray(ca.densify(v))
        for v in full(w[horizon.keep], np.r_[e, np.zeros(3), problem.theta])
    )
    keep = horizon.keep
    assert np.allclose(np.asarray(ca.densify(H))[np.ix_(keep, keep)], He, atol=1e-12)
    assert np.allclose(np.asarray(g).ravel()[keep], ge.ravel(), atol=1e-12)
    # rows: per stage, dynamics then the path rows in the transcription's order when no
    # row is soft (nmpc); with soft rows the QP doubles them, checked on the dynamics only
    A = np.asarray(ca.densify(A))[:, keep]
    nx, n0, nk = solver.ocp.nx, horizon.rows0, horizon.rows_k
    dyn_qp = [np.arange(nx)] + [n0 + k * nk + np.arange(nx) for k in range(horizon.N - 1)]
    per = problem.stages.ng
    starts = np.cumsum([0] + [nx + per[k] for k in range(horizon.N)])
    dyn_nlp = [starts[k] + np.arange(nx) for k in range(horizon.N)]
    for q, r in zip(dyn_qp, dyn_nlp, strict=True):
        assert np.allclose(A[q], -Je[r], atol=1e-12)
    if not solver.ocp.soft.any():
        assert np.allclose(A[:n0][nx:], Je[nx : nx + per[0]], atol=1e-12)


@pytest.mark.parametrize("k", range(len(STATES)))
@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_converged_iterations_find_ipopts_solution(name: str, k: int) -> None:
    """rti with many QPs a sample converges (Gauss-Newton: linearly) to the NLP's solution,
    IPOPT's first force within 0.1 N."""
    ipopt, _ = load_and_build(name, "ipopt")
    rti, _ = build(name, f"controllers.{name}.solver_options.max_iter=80")
    e = STATES[k]
    tau_ref = B @ ipopt.step(e)[0]
    u, info = rti.step(e)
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
    """The claim of docs/theory.md (real-time iteration): one QP a sample, and every input
    rti applies satisfies (4c)-(4d) or (19c)-(19f) at the measured state, checked here
    against the model and the law written out by hand, and no step falls back: where an
    unfinished QP of the transient misses the first stage's rows (at N = 20), the step
    applies the nearest point that holds them (StagewiseSolver.nearest_stage0)."""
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


def test_softened_rows_are_exact_when_feasible(portable) -> None:
    """The L1 penalty of (19d) beyond stage 0 is exact: on the paper scenario no slack is
    used (the softened NLP's solution is the hard one's). HPIPM may take 50 iterations a
    QP here: the QPs of the transient finish, so that their slacks can be read."""
    ctrl, s = build(
        "inmpc", "controllers.inmpc.horizon=10", "controllers.inmpc.solver_options.qp_iter_max=50"
    )
    horizon = ctrl.solver.horizon
    assert ctrl.solver.ocp.soft.all() and ctrl.solver.ocp.ns == 6  # (19d)'s six rows
    e, finished = STATES[0], 0
    for _ in range(30):
        u, info = ctrl.step(e)
        assert info.success
        e = FALCON.discretize(s.dt)(e, B @ u, np.zeros(3)).full().ravel()
        if ctrl.solver.warm:  # the QP finished: its iterate is kept, slacks included
            finished += 1
            slacks = ctrl.solver._w[~horizon.keep]
            assert slacks.size == 6 * (horizon.N - 1) and np.max(slacks) <= 1e-6
    assert finished >= 25


def test_shift_moves_every_stage_one_back(portable) -> None:
    ctrl, _ = build("inmpc", "controllers.inmpc.horizon=4")
    horizon = ctrl.solver.horizon
    nz, block = ctrl.solver.ocp.nz, horizon.block
    w = np.arange(horizon.size, dtype=float)
    shifted = horizon.shift(w)
    mid = w[nz:-6].reshape(3, block)
    assert np.array_equal(shifted[:nz], mid[0, 6 : 6 + nz])  # z_1 becomes z_0
    assert np.array_equal(shifted[nz : nz + 2 * block], mid[1:].ravel())
    assert np.array_equal(shifted[nz + 2 * block : nz + 2 * block + 6], w[-6:])  # x_N
    assert np.array_equal(shifted[-6:], w[-6:])


def test_stage_code_is_compiled_once_for_every_horizon_and_dt(tmp_path: Path, monkeypatch) -> None:
    """Issue 17: the stage code's cache key holds neither N nor dt. The first build
    compiles one library; other horizons, another dt, other weights and limits compile
    nothing and load that same file."""
    if not shutil.which(backends.COMPILER):
        pytest.skip("no C compiler")
    monkeypatch.setenv("AUVDP_CACHE_DIR", str(tmp_path))
    before = len(backends.compiled_libraries())
    first, _ = build("inmpc", "controllers.inmpc.horizon=2")
    built = backends.compiled_libraries()[before:]
    # the stage code, and the C driver that loops over the stages (driver.c), unless a
    # casadi without HPIPM's headers leaves the Python loop
    names = sorted(p.name.split("-")[0] for p in built)
    assert names == (["driver", "stages"] if isinstance(first.solver, DriverSolver) else ["stages"])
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
        assert backends.compiled_libraries()[before:] == built
        assert ctrl.step(STATES[1])[1].success
    assert built[0].stat().st_mtime_ns == stamp and sorted(tmp_path.glob("*.so")) == sorted(built)


def test_rated_cost_and_options() -> None:
    """The rate term R_delta (the augmented state p) works on rti; an unknown option or
    Hessian is a clear error."""
    ctrl, _ = build("inmpc", "controllers.inmpc.R_delta=[1e-3, 1e-3, 1e-2]")
    assert ctrl.solver.ocp.nx == 9
    _, info = ctrl.step(STATES[1])
    assert info.success
    from auvdp_cli.errors import SolverError

    with pytest.raises(SolverError, match="unknown rti options"):
        build("inmpc", "controllers.inmpc.solver_options.bogus=1")
    with pytest.raises(SolverError, match="hessian"):
        build("inmpc", "controllers.inmpc.solver_options.hessian=newton")
    ctrl, _ = build("nmpc", "controllers.nmpc.solver_options.hessian=exact")
    assert ctrl.step(STATES[1])[1].success


def test_nearest_stage0_point_holds_the_rows_and_keeps_a_feasible_one() -> None:
    """The projection onto the first stage's constraints: a point far outside comes back
    inside, (19c)-(19f) checked by hand; a point inside stays where it is."""
    ctrl, s = build("inmpc")
    solver = ctrl.solver
    e = STATES[1]
    x0, par = solver.ocp.initial(np.concatenate([e, np.zeros(3)]), solver._theta)
    unit = ctrl._problem.scale[:3]
    outside = np.array([3.0, -3.0, 2.0])  # 3 tau_max and more: outside (19c) and (19e)
    assert not solver.stage0_holds(outside, x0, par)
    z0 = solver.nearest_stage0(outside, x0, par)
    assert z0 is not None
    tau = z0 * unit
    law = AuxiliaryLaw(FALCON, s.auxiliary)
    assert np.max(np.abs(tau)) <= 500 / FALCON.b_plus + TOL  # (19c)
    assert np.max(np.abs(tau - tau_a_hand(e))) <= 100 / (2 * FALCON.b_plus) + TOL  # (19e)
    assert law.lyapunov_rate(e, tau) <= law.lyapunov_rate(e, tau_a_hand(e)) + TOL  # (19f)
    inside = tau_a_hand(e) / unit  # h(x) holds them all at this state
    assert solver.stage0_holds(inside, x0, par)
    np.testing.assert_allclose(solver.nearest_stage0(inside, x0, par), inside, atol=1e-9)


def test_convexified_keeps_a_definite_block_and_mends_an_indefinite_one() -> None:
    """The per-stage convexification of the exact-Hessian option: H itself when its
    pivots are positive, a positive definite block when H is indefinite."""
    from auvdp_cli.control.nlp.stagewise import convexified

    definite = np.array([[4.0, 1.0], [1.0, 3.0]])
    np.testing.assert_allclose(np.array(ca.evalf(convexified(ca.SX(definite)))), definite)
    indefinite = np.array([[1.0, 2.0], [2.0, -1.0]])  # eigenvalues +-sqrt(5)
    mended = np.array(ca.evalf(convexified(ca.SX(indefinite))))
    np.testing.assert_allclose(mended, mended.T)
    assert np.linalg.eigvalsh(mended).min() > 0
