"""The `sqp` backend on the stage-wise NLP: its functions are the transcribed NLP's (the
cost, the rows, their derivatives and the exact Hessian of the Lagrangian, gathered from
the stage code); every input it applies, converged or not, satisfies the exact
first-stage constraints; and nothing of it is compiled per horizon. No timing here:
timing lives in ``auvdp bench``."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from auvdp_cli.api import load_scenario, run_controller
from auvdp_cli.control import make_controller
from auvdp_cli.errors import SolverError
from auvdp_cli.model.allocation import scenario_box
from auvdp_cli.model.lyapunov import AuxiliaryLaw
from auvdp_cli.model.vehicle import FALCON
from tests.conftest import CONFIGS, STATES, TOL, build_controller, tau_a_hand

B = FALCON.B_matrix
PAPER = str(CONFIGS / "paper.yaml")


def build(name: str, *overrides: str):
    return build_controller(name, f"controllers.{name}.solver=sqp", *overrides)


@pytest.mark.parametrize("config", ["paper.yaml", "smooth.yaml"])
@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_sqp_functions_are_the_transcribed_nlps(name: str, config: str, portable) -> None:
    """At a random iterate and random multipliers, the functions sqpmethod evaluates (cost,
    gradient, rows, Jacobian, exact Hessian of the Lagrangian, all gathered from the
    stage code) equal those of the whole NLP as transcribed and differentiated by CasADi
    over the horizon; the dynamics rows are F - x_next there, x_next - F here."""
    s = load_scenario(str(CONFIGS / config), [f"controllers.{name}.horizon=4"])
    (spec,) = s.only([name]).controllers
    spec = spec.model_copy(update={"solver": "sqp"})
    ctrl = make_controller(spec, s.model_copy(update={"controllers": [spec]}))
    solver, problem, horizon = ctrl.solver, ctrl._problem, ctrl.solver.horizon
    assert horizon.keep.all()  # no slack: the rows are hard
    rng = np.random.default_rng(3)
    e = STATES[2]
    w = ctrl._rollout(e, np.zeros(3)) + 0.05 * rng.normal(size=problem.lbx.size)
    p = np.concatenate([e, np.zeros(solver.ocp.initial.size1_in(0) - e.size)])
    lam = rng.normal(size=horizon.rows)
    jac_fg = solver.sqp.get_function("nlp_jac_fg")
    hess = solver.sqp.get_function("nlp_hess_l")
    f, q, g, A = (np.asarray(ca.densify(v)) for v in jac_fg(w, p))
    H = np.asarray(ca.densify(hess(w, p, 1.0, lam)))
    # the transcription: rows per stage [x_next - F, path], the same path rows in order
    sign = np.ones(horizon.rows)
    nx, ng0, ng = solver.ocp.nx, horizon.ng0, horizon.ng
    starts = [0] + [nx + ng0 + k * (nx + ng) for k in range(horizon.N - 1)]
    for start in starts:
        sign[start : start + nx] = -1.0
    X, P = problem.nlp["x"], problem.nlp["p"]
    lam_nlp = ca.DM(sign * lam)
    lagrangian = problem.nlp["f"] + ca.dot(lam_nlp, problem.nlp["g"])
    reference = ca.Function(
        "reference",
        [X, P],
        [
            problem.nlp["f"],
            ca.gradient(problem.nlp["f"], X),
            problem.nlp["g"],
            ca.jacobian(problem.nlp["g"], X),
            ca.hessian(lagrangian, X)[0],
        ],
    )
    fe, qe, ge, Je, He = (np.asarray(ca.densify(v)) for v in reference(w, np.r_[p, problem.theta]))
    assert np.isclose(f.item(), fe.item(), rtol=1e-12, atol=1e-12)
    assert np.allclose(q.ravel(), qe.ravel(), atol=1e-9)
    assert np.allclose(g.ravel(), sign * ge.ravel(), atol=1e-9)
    assert np.allclose(A, sign[:, None] * Je, atol=1e-9)
    assert np.allclose(H, He, rtol=1e-9, atol=1e-8)
    assert np.allclose(horizon.lbg[sign > 0], problem.lbg[sign > 0])
    assert np.allclose(horizon.ubg[sign > 0], problem.ubg[sign > 0])


@pytest.mark.parametrize(
    ("horizon", "options"),
    [(5, []), (20, []), (5, ["max_iter=1", "max_iter_cold=1"])],
    ids=["N5", "N20", "K1"],
)
@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_every_applied_sqp_input_satisfies_the_exact_stage0_constraints(
    name: str, horizon: int, options: list[str]
) -> None:
    """docs/theory.md: converged or not (one SQP iteration a sample in the K1 case, the
    first included), every input sqp applies satisfies (4c)-(4d) or (19c)-(19f) at the
    measured state, checked against the model and the law written out by hand; no step
    falls back, none is rescued by another solver."""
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
    assert not traj.fallback.any() and not traj.rescue.any()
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
    """An unknown option or Hessian is refused with the known ones named."""
    with pytest.raises(SolverError, match=r"unknown sqp options.*max_iter"):
        build("nmpc", "controllers.nmpc.solver_options.penalty=10")
    with pytest.raises(SolverError, match="exact, convexified, gauss-newton"):
        build("nmpc", "controllers.nmpc.solver_options.hessian=bfgs")
    for hessian in ("convexified", "gauss-newton"):
        ctrl, _ = build("inmpc", f"controllers.inmpc.solver_options.hessian={hessian}")
        _, info = ctrl.step(STATES[1])
        assert info.success and not info.fallback
