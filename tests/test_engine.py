"""The C engine of the ``rti`` and ``sqp`` backends against independent oracles built from
the same stage-wise OCP: one rti step is the QP of the NLP (linearized here from the whole
transcription and solved by DAQP, a dual active-set method), converged sqp is IPOPT's
solution, on states replayed from the paper scenario's closed loop; and the engine's parts
(the violation it tests, its shift, its projection, its failed QPs, its cold start).
No timing here: timing lives in ``auvdp bench``."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from auvdp_cli.api import load_scenario, run_controller
from auvdp_cli.bench.solvers import closed_loop_cost
from auvdp_cli.control.nlp import engine
from auvdp_cli.control.nlp.engine import Engine
from auvdp_cli.control.nlp.ocp import SLACK_REGULARIZATION, StageOCP, transcription
from tests.conftest import CONFIGS, STATES, build_controller

PAPER = str(CONFIGS / "paper.yaml")


def engine_of(name: str, backend: str, *overrides: str):
    """The paper scenario's controller on the engine, and the engine."""
    ctrl, _ = build_controller(name, f"controllers.{name}.solver={backend}", *overrides)
    if not isinstance(ctrl.solver, Engine):
        pytest.skip("no C compiler: no engine")
    return ctrl, ctrl.solver


def replayed(name: str, horizon: int, steps: int = 60) -> np.ndarray:
    """The measured states of the paper scenario's closed loop under rti (its transient)."""
    s = load_scenario(
        PAPER,
        [
            f"duration={steps * 0.1}",
            f"controllers.{name}.solver=rti",
            f"controllers.{name}.horizon={horizon}",
        ],
    )
    return run_controller(s, name, bound=False).x_meas


def params(ocp: StageOCP, e: np.ndarray) -> np.ndarray:
    """A step's parameters p: the state, the rest (force estimate, previous force) zero."""
    return np.concatenate([e, np.zeros(ocp.initial.size1_in(0) - e.size)])


class QPOracle:
    """The QP of one rti step written from the whole NLP of :func:`transcription`: the
    Hessian of its cost (Gauss-Newton: the paper's residuals are linear), its gradient, its
    rows linearized, the bounds relative to the iterate; the soft rows of stages 1..N-1
    with lower and upper slacks of weight penalty (L1) and SLACK_REGULARIZATION
    (quadratic), as the engine gives them to HPIPM. Solved by DAQP, a dual active-set
    method (exact where it succeeds; on some degenerate QPs of nmpc, whose attainable-set
    rows are many, it does not)."""

    def __init__(self, ocp: StageOCP, N: int, penalty: float) -> None:
        nlp = transcription(ocp, N)
        w, p = nlp.nlp["x"], nlp.nlp["p"]
        f, g = nlp.nlp["f"], nlp.nlp["g"]
        self.nlp, self.n, self.penalty = nlp, w.numel(), penalty
        self.functions = ca.Function(
            "qp_data", [w, p], [ca.hessian(f, w)[0], ca.gradient(f, w), g, ca.jacobian(g, w)]
        )
        rows0, per = ocp.nx + ocp.lbg0.size, ocp.nx + ocp.lbg.size
        soft = [
            rows0 + (k - 1) * per + ocp.nx + i
            for k in range(1, N)
            for i in np.flatnonzero(ocp.soft)
        ]
        self.ns, rows = len(soft), nlp.lbg.size
        self.E = np.zeros((rows, 2 * self.ns))  # g_lin + sl - su within the bounds
        self.E[soft, np.arange(self.ns)] = 1.0  # sl, on the lower side
        self.E[soft, self.ns + np.arange(self.ns)] = -1.0  # su, on the upper side
        n = self.n + 2 * self.ns
        structure = {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity.dense(rows, n)}
        self.qp = ca.conic("oracle", "daqp", structure, {"error_on_fail": False})

    def step(self, w: np.ndarray, p: np.ndarray) -> np.ndarray | None:
        """The QP's step dw at the iterate w, None when DAQP fails."""
        H, q, g, J = (np.array(m) for m in self.functions(w, p))
        ns, g = self.ns, g.ravel()
        Hs = np.zeros((self.n + 2 * ns,) * 2)
        Hs[: self.n, : self.n] = H
        Hs[self.n :, self.n :] = np.eye(2 * ns) * SLACK_REGULARIZATION
        data = {
            "h": Hs,
            "g": np.concatenate([q.ravel(), np.full(2 * ns, self.penalty)]),
            "a": np.hstack([J, self.E]),
            "lba": self.nlp.lbg - g,
            "uba": self.nlp.ubg - g,
            "lbx": np.concatenate([self.nlp.lbw - w, np.zeros(2 * ns)]),
            "ubx": np.concatenate([self.nlp.ubw - w, np.full(2 * ns, np.inf)]),
        }
        out = self.qp(**data)
        if not self.qp.stats()["success"]:
            return None
        return polished(data, out)[: self.n]


def polished(qp: dict, out: dict) -> np.ndarray:
    """The solution of the QP's KKT system on the active set that DAQP found (its nonzero
    multipliers, with the equality rows): exact to rounding where DAQP's own solution is
    within its tolerances (some 1e-8 on these QPs, whose rows are of order 100)."""
    A = np.vstack([qp["a"], np.eye(qp["h"].shape[0])])
    lo, up = (np.concatenate([qp[f"{s}a"], qp[f"{s}x"]]) for s in ("lb", "ub"))
    lam = np.concatenate([out["lam_a"].full().ravel(), out["lam_x"].full().ravel()])
    active = (lam != 0) | (lo == up)
    target = np.where(lam > 0, up, lo)[active]
    C, n = A[active], qp["h"].shape[0]
    K = np.block([[qp["h"], C.T], [C, np.zeros((C.shape[0],) * 2)]])
    rhs = np.concatenate([-qp["g"], target])
    return np.linalg.lstsq(K, rhs, rcond=None)[0][:n]


@pytest.mark.parametrize("horizon", [5, pytest.param(20, marks=pytest.mark.slow)])
@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_one_rti_step_is_the_qp_of_the_nlp(name: str, horizon: int) -> None:
    """Replaying the paper scenario's transient, each step of the engine's rti (its warm
    start as it is: the previous step shifted) takes the step of the oracle's QP within
    1e-8 (relative to 1 + |dw|), and applies the oracle's thrusts within 1e-6 N. HPIPM's
    tolerance is 1e-12 here (at its default 1e-8 the steps differ by up to 6e-5: HPIPM's
    own accuracy, not the QP's), and only the QPs it finishes at that tolerance (status 0;
    the cold first one stops at its cap of 200 iterations) and the oracle solves are
    compared: most of them. DAQP's own step is polished on its active set (:func:`polished`):
    unpolished, it broke a dynamics row of step 7 of nmpc at N=20 by 4e-8, where HPIPM's
    broke it by 1e-13 at a lower cost; polished, the two agree within 1e-9 on every step.
    The first 6 s of the transient at N=5, its first 2 s at N=20. Which QPs HPIPM finishes
    at 1e-12 depends on its start: from the warm start of rti (the last QP's multipliers
    and slacks, shifted) 15 of the 20 at N=20, from its cold start 16."""
    ctrl, solver = engine_of(
        name,
        "rti",
        f"controllers.{name}.horizon={horizon}",
        f"controllers.{name}.solver_options.qp_iter_max=200",
        f"controllers.{name}.solver_options.qp_tol=1e-12",
    )
    oracle = QPOracle(solver.ocp, horizon, solver.options.penalty)
    states = replayed(name, horizon, steps=60 if horizon == 5 else 20)  # N=20: 2 s
    compared = 0
    for e in states:
        p = params(solver.ocp, e)
        start = solver.start if solver.warm else ctrl._rollout(e, np.zeros(3))
        sol = solver.solve(p, start)
        assert sol.success, sol.status
        dw = oracle.step(start, p)
        if solver.statistics.qp_status != 0 or dw is None:
            continue
        compared += 1
        assert np.abs(sol.x - start - dw).max() < 1e-8 * (1 + np.abs(dw).max())
        u, u_oracle = (ctrl._thrusts(z[:3] * ctrl.unit) for z in (sol.x, start + dw))
        assert np.abs(u - u_oracle).max() < 1e-6
    assert compared >= 0.75 * len(states)


@pytest.mark.parametrize(("name", "horizon"), [("nmpc", 5), ("inmpc", 5), ("nmpc", 20)])
def test_converged_sqp_is_ipopts_solution(name: str, horizon: int) -> None:
    """At states of the paper scenario's transient, from the roll-out of the candidate, sqp
    iterated to a tight tolerance (HPIPM's too) applies the thrusts of IPOPT on the same NLP
    within 1e-6 N wherever it converges: at every state at N = 5, at 8 of 10 for nmpc at
    N = 20. (inmpc at N = 20 reaches none of them within 50 iterations: its stationarity
    stalls near 1e-2 while its first stage agrees with IPOPT's in 7 of 10.)"""
    ctrl, solver = engine_of(
        name,
        "sqp",
        f"controllers.{name}.horizon={horizon}",
        f"controllers.{name}.solver_options.max_iter=50",
        f"controllers.{name}.solver_options.max_iter_cold=50",
        f"controllers.{name}.solver_options.tol=1e-9",
        f"controllers.{name}.solver_options.qp_tol=1e-12",
    )
    reference, _ = build_controller(
        name,
        f"controllers.{name}.solver=ipopt",
        f"controllers.{name}.horizon={horizon}",
        f"controllers.{name}.solver_options.tol=1e-13",
    )
    states, converged = replayed(name, horizon)[::6], 0
    for e in states:
        p, guess = params(solver.ocp, e), ctrl._rollout(e, np.zeros(3))
        solver.reset(), reference.solver.reset()
        ours, theirs = solver.solve(p, guess), reference.solver.solve(p, guess)
        assert ours.success and theirs.success
        if ours.status != "converged":
            continue
        converged += 1
        u_ours, u_theirs = (ctrl._thrusts(s.x[:3] * ctrl.unit) for s in (ours, theirs))
        assert np.abs(u_ours - u_theirs).max() < 1e-6
    assert converged >= (len(states) if horizon == 5 else 0.7 * len(states))


@pytest.mark.slow
def test_converged_sqp_applies_ipopts_closed_loop() -> None:
    """With iterations enough to converge (max_iter 30), over the paper scenario's first
    20 s at N = 20, nmpc's closed-loop cost on sqp is within 0.5% of the ipopt backend's.
    With HPIPM's square-root Riccati recursion, whose QPs stalled there, it was 17% below;
    with the real-time default of 4 iterations a sample, 4% below."""
    cost = {}
    for backend in ("ipopt", "sqp"):
        options = ["controllers.nmpc.solver_options.max_iter=30"] if backend == "sqp" else []
        s = load_scenario(
            PAPER,
            [
                "duration=20",
                f"controllers.nmpc.solver={backend}",
                "controllers.nmpc.horizon=20",
                *options,
            ],
        )
        (spec,) = s.only(["nmpc"]).controllers
        traj = run_controller(s, "nmpc")
        assert set(traj.backend) == {backend}
        cost[backend] = closed_loop_cost(traj, spec)
    assert abs(cost["sqp"] / cost["ipopt"] - 1) < 0.005


def test_sqp_from_a_cold_start_applies_ipopts_first_input() -> None:
    """The paper scenario's first step at N = 20 starts from the roll-out of the candidate,
    far from the solution: there the SQP takes max_iter_cold iterations with the filter
    line search, and nmpc applies IPOPT's first thrusts to within 1 N. With full steps the
    engine diverged and applied thrusts 752 N away."""
    engine_of("nmpc", "sqp")  # skips without the engine
    first = {}
    for backend in ("ipopt", "sqp"):
        s = load_scenario(
            PAPER,
            ["duration=0.1", f"controllers.nmpc.solver={backend}", "controllers.nmpc.horizon=20"],
        )
        first[backend] = run_controller(s, "nmpc", bound=False).u[0]
    assert np.abs(first["sqp"] - first["ipopt"]).max() < 1.0


@pytest.mark.parametrize("backend", ["sqp", "rti"])
def test_a_failed_qp_leaves_the_next_solve_as_it_was(backend: str) -> None:
    """A QP that fails (HPIPM status 3, NaN: here from a start scrambled by 1e3) leaves NaN
    in HPIPM's solution and workspace; the engine makes them anew, so that the next solve
    from a good start is what it was before the failure (it failed too, at its first
    iteration, and so did every later one, before the fix)."""
    ctrl, solver = engine_of("nmpc", backend, "controllers.nmpc.horizon=6")
    e = STATES[1]
    good = ctrl._rollout(e, np.zeros(3))
    p = params(solver.ocp, e)
    solver.reset()
    before = solver.solve(p, good)
    bad = good + 1e3 * np.random.default_rng(0).normal(size=good.size)
    solver.reset()
    assert solver.solve(p, bad).status.startswith("QP failed: HPIPM 3")
    assert solver.statistics.qp_status == 3 and not solver.warm
    solver.reset()
    after = solver.solve(p, good)
    assert after.status == before.status and not after.status.startswith("QP failed")
    assert np.array_equal(after.x, before.x)


@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_sqp_tests_the_largest_violation(name: str) -> None:
    """The convergence test takes the inf-norm of the constraint violation, as CasADi's
    sqpmethod does: at a start off the dynamics and the bounds, the violation the engine
    reports is the largest of the dynamics defects, the rows' excess and the bounds'
    excess, computed here from the whole NLP of :func:`transcription`, and not their sum."""
    ctrl, solver = engine_of(
        name,
        "sqp",
        f"controllers.{name}.horizon=5",
        f"controllers.{name}.solver_options.max_iter=1",
        f"controllers.{name}.solver_options.max_iter_cold=1",  # the violation at the start
    )
    e = STATES[1]
    start = ctrl._rollout(e, np.zeros(3))
    start = start + 0.05 * np.random.default_rng(1).normal(size=start.size)
    p = params(solver.ocp, e)
    solver.reset()
    solver.solve(p, start)
    nlp = transcription(solver.ocp, 5)
    g = ca.Function("g", [nlp.nlp["x"], nlp.nlp["p"]], [nlp.nlp["g"]])(start, p).full().ravel()
    excess = np.concatenate([g - nlp.ubg, nlp.lbg - g, start - nlp.ubw, nlp.lbw - start, [0.0]])
    assert solver.statistics.violation == pytest.approx(excess.max(), rel=1e-9, abs=1e-12)
    assert np.clip(excess, 0, None).sum() > 1.01 * excess.max()  # the L1 norm differs


def test_the_warm_start_is_the_iterate_one_stage_later() -> None:
    """After a step, the next one starts from the iterate shifted: z_0 <- z_1, (x_k, z_k) <-
    (x_{k+1}, z_{k+1}), the last stage's input repeated and x_N kept."""
    ctrl, solver = engine_of("inmpc", "sqp", "controllers.inmpc.horizon=4")
    e = STATES[1]
    sol = solver.solve(params(solver.ocp, e), ctrl._rollout(e, np.zeros(3)))
    nx, nz, w = solver.ocp.nx, solver.ocp.nz, sol.x
    blocks = [w[:nz]] + [w[nz + k * (nx + nz) : nz + (k + 1) * (nx + nz)] for k in range(3)]
    xN = w[-nx:]
    expected = np.concatenate(
        [blocks[1][nx:], blocks[2], blocks[3], np.concatenate([xN, blocks[3][nx:]]), xN]
    )
    assert np.array_equal(solver.start, expected)


@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_the_projection_is_the_nearest_point_of_the_first_stage(name: str) -> None:
    """z_0 moved by the engine's projection (DAQP) from random points outside the first
    stage's bounds and rows, at states of the paper scenario's transient, holds them and is
    IPOPT's nearest point (at tol 1e-12) within 1e-7; with bounds that no point holds, the
    projection says so and leaves z_0 as it was."""
    _, solver = engine_of(name, "rti")
    ocp, rng = solver.ocp, np.random.default_rng(7)
    v, z = ca.SX.sym("v", ocp.nz), ca.SX.sym("z", ocp.nz)
    for e in replayed(name, 5, steps=20)[::4]:
        x0, par = (m.full().ravel() for m in ocp.initial(params(ocp, e), ocp.theta))
        w = np.zeros(solver.size)
        w[: ocp.nz] = start = 3.0 * rng.normal(size=ocp.nz)
        assert engine.Nearest(ocp)(x0, par, w)
        g = ocp.first(x0, v, par)[3]
        nlp = {"x": v, "p": z, "f": 0.5 * ca.sumsqr(v - z), "g": g}
        opts = {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-12}}
        ref = (
            ca.nlpsol("nearest", "ipopt", nlp, opts)(
                x0=start, p=start, lbx=ocp.lbz, ubx=ocp.ubz, lbg=ocp.lbg0, ubg=ocp.ubg0
            )["x"]
            .full()
            .ravel()
        )
        moved = w[: ocp.nz]
        assert np.abs(moved - ref).max() < 1e-7 * (1 + np.abs(ref).max())
        rows = np.array(ocp.first(x0, moved, par)[3]).ravel()
        assert np.all(rows >= ocp.lbg0 - 1e-9) and np.all(rows <= ocp.ubg0 + 1e-9)
        assert np.all(moved >= ocp.lbz - 1e-12) and np.all(moved <= ocp.ubz + 1e-12)
    x, p = ca.SX.sym("x", ocp.nx), ca.SX.sym("p", par.size)
    xn, r, W, _ = ocp.first(x, v, p)
    rows = ca.vertcat(v[0], v[0])  # z_1 >= 1 and z_1 <= -1: no point holds both
    first = ca.Function("first", [x, v, p], [xn, r, W, rows])
    lbg0, ubg0 = np.array([1.0, -np.inf]), np.array([np.inf, -1.0])
    empty = dataclasses.replace(ocp, first=first, lbg0=lbg0, ubg0=ubg0)
    w[: ocp.nz] = start
    assert not engine.Nearest(empty)(x0, par, w)
    assert np.array_equal(w[: ocp.nz], start)


def test_options_are_typed_and_checked() -> None:
    """A scenario's solver_options become the backend's options record; an unknown option,
    a value of the wrong type and an unknown Hessian are refused with what is known."""
    options = engine.options_of("sqp", {"max_iter": 7.0, "hessian": "convexified"})
    assert options == engine.SQPOptions(max_iter=7, hessian="convexified")
    assert type(options.max_iter) is int
    assert engine.options_of("rti", {}) == engine.RTIOptions()
    with pytest.raises(ValueError, match=r"unknown sqp options \['penalty'\]; known: max_iter"):
        engine.options_of("sqp", {"penalty": 10})
    with pytest.raises(ValueError, match="rti option max_iter: a number"):
        engine.options_of("rti", {"max_iter": "two"})
    with pytest.raises(ValueError, match="exact, convexified, gauss-newton"):
        engine.options_of("sqp", {"hessian": "bfgs"})
