"""The C driver of the stage-wise backends (driver.c) against the Python loops it replaces
(``AUVDP_DRIVER=0``, what runs without a C compiler): the same QP steps from the same
starts, the same converged SQP solutions, and a shift that moves every stage one back;
and the driver's SQP against IPOPT in closed loop.
No timing here: timing lives in ``auvdp bench``."""

from __future__ import annotations

import numpy as np
import pytest

from auvdp_cli.api import load_scenario, run_controller
from auvdp_cli.bench.solvers import closed_loop_cost
from auvdp_cli.control.nlp import driver, iteration, sqp
from auvdp_cli.control.nlp.stagewise import compile_stages
from tests.conftest import CONFIGS, STATES, build_controller


def pair(name: str, backend: str, *overrides: str):
    """The controller's solver on the driver and the Python loop's, from the same stage
    code, and a start (the controller's roll-out of the candidate)."""
    ctrl, s = build_controller(name, f"controllers.{name}.solver={backend}", *overrides)
    compiled = ctrl.solver
    if not isinstance(compiled, driver.DriverSolver):
        pytest.skip("no C compiler: no driver")
    (spec,) = s.only([name]).controllers
    kind = sqp.SQPSolver if backend == "sqp" else iteration.StagewiseSolver
    code = compile_stages(compiled.ocp)
    python = kind(compiled.ocp, code, compiled.N, dict(spec.solver_options or {}))
    return ctrl, compiled, python


def cold_steps(ctrl, compiled, python):
    """Both solvers' first step from each of STATES, from the same roll-out of the
    candidate (the step's parameters p: the state, the rest zero)."""
    for e in STATES:
        guess = ctrl._rollout(e, np.zeros(3))
        p = np.concatenate([e, np.zeros(compiled.ocp.initial.size1_in(0) - e.size)])
        compiled.reset(), python.reset()
        yield compiled.solve(p, guess), python.solve(p, guess)


@pytest.mark.parametrize("hessian", ["gauss-newton", "exact"])
@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_one_rti_qp_is_the_python_loops(name: str, hessian: str) -> None:
    """From the same start, one QP step of the driver equals the Python loop's, its
    softened rows HPIPM's own slacks there, slack variables here. To 2e-5 in the scaled
    variables (of order 1): both interior points stop at residuals of 1e-8, and the Python
    loop's QP also boxes every state at +-1e4 (CasADi's HPIPM interface boxes every
    variable), whose barrier moves its solution by some 1e-6."""
    ctrl, compiled, python = pair(
        name,
        "rti",
        f"controllers.{name}.horizon=6",
        f"controllers.{name}.solver_options.hessian={hessian}",
        f"controllers.{name}.solver_options.qp_iter_max=50",  # QPs that finish
    )
    for a, b in cold_steps(ctrl, compiled, python):
        assert a.success and b.success
        assert np.allclose(a.x, b.x, atol=2e-5)


@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_converged_sqp_is_the_python_loops(name: str) -> None:
    """From the same start and with enough iterations, the driver's SQP and sqpmethod
    converge to the same solution of the hard-row NLP."""
    ctrl, compiled, python = pair(
        name,
        "sqp",
        f"controllers.{name}.horizon=5",
        f"controllers.{name}.solver_options.max_iter=30",
    )
    for a, b in cold_steps(ctrl, compiled, python):
        assert a.status == "converged" and b.status == "Solve_Succeeded"
        assert np.allclose(a.x, b.x, atol=1e-5)


@pytest.mark.slow
def test_converged_sqp_applies_ipopts_closed_loop(monkeypatch) -> None:
    """The driver's SQP against the reference backend: with iterations enough to converge
    (max_iter 30), over the paper scenario's first 20 s at N = 20, nmpc's closed-loop cost
    is within 0.5% of the ipopt backend's (+0.01% when written). With HPIPM's square-root
    Riccati recursion (driver.RICCATI), whose QPs stalled there, it is 17% below; with
    the real-time default of 4 iterations a sample, whose transient steps end short of
    convergence, 4% below."""
    monkeypatch.delenv(driver.PORTABLE, raising=False)
    if driver.library()[0] is None:
        pytest.skip("no C compiler: no driver")
    cost = {}
    for backend in ("ipopt", "sqp"):
        options = ["controllers.nmpc.solver_options.max_iter=30"] if backend == "sqp" else []
        s = load_scenario(
            str(CONFIGS / "paper.yaml"),
            [
                "duration=20",
                f"controllers.nmpc.solver={backend}",
                "controllers.nmpc.horizon=20",
                *options,
            ],
        )
        (spec,) = s.only(["nmpc"]).controllers
        cost[backend] = closed_loop_cost(run_controller(s, "nmpc"), spec)
    assert abs(cost["sqp"] / cost["ipopt"] - 1) < 0.005


@pytest.mark.parametrize("loop", ["C", "Python"])
def test_sqp_from_a_cold_start_applies_ipopts_first_input(loop: str, monkeypatch) -> None:
    """The paper scenario's first step at N = 20 starts from the roll-out of the candidate,
    far from the solution: there the SQP takes max_iter_cold iterations with a line search
    (the driver's filter, sqpmethod's merit line search of sqp.COLD_LINE_SEARCH steps), and
    nmpc applies IPOPT's first thrusts to within 1 N. With full steps the driver diverged and
    applied thrusts 752 N away; with sqpmethod's default line search, 683 N."""
    monkeypatch.delenv(driver.PORTABLE, raising=False)
    if loop == "Python":
        monkeypatch.setenv(driver.PORTABLE, "0")
    elif driver.library()[0] is None:
        pytest.skip("no C compiler: no driver")
    first = {}
    for backend in ("ipopt", "sqp"):
        s = load_scenario(
            str(CONFIGS / "paper.yaml"),
            ["duration=0.1", f"controllers.nmpc.solver={backend}", "controllers.nmpc.horizon=20"],
        )
        first[backend] = run_controller(s, "nmpc").u[0]
    assert np.abs(first["sqp"] - first["ipopt"]).max() < 1.0


@pytest.mark.parametrize("backend", ["sqp", "rti"])
def test_a_failed_qp_leaves_the_next_solve_as_it_was(backend: str) -> None:
    """A QP that fails (HPIPM status 3, NaN: here from a start scrambled by 1e3) leaves NaN
    in HPIPM's solution and workspace; the driver makes them anew, so that the next solve
    from a good start is what it was before the failure (it failed too, at its first
    iteration, and so did every later one, before the fix)."""
    ctrl, _ = build_controller(
        "nmpc", f"controllers.nmpc.solver={backend}", "controllers.nmpc.horizon=6"
    )
    solver = ctrl.solver
    if not isinstance(solver, driver.DriverSolver):
        pytest.skip("no C compiler: no driver")
    e = STATES[1]
    good = ctrl._rollout(e, np.zeros(3))
    p = np.concatenate([e, np.zeros(solver.ocp.initial.size1_in(0) - e.size)])
    solver.reset()
    before = solver.solve(p, good)
    bad = good + 1e3 * np.random.default_rng(0).normal(size=good.size)
    solver.reset()
    assert solver.solve(p, bad).status.startswith("QP failed: HPIPM 3")
    solver.reset()
    after = solver.solve(p, good)
    assert after.status == before.status and not after.status.startswith("QP failed")
    assert np.array_equal(after.x, before.x)


@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_sqp_tests_the_largest_violation(name: str) -> None:
    """The driver's convergence test takes the inf-norm of the constraint violation, as
    CasADi's sqpmethod does (the Python loop): at a start off the dynamics and the bounds,
    the violation the driver reports is the largest of the dynamics defects, the rows'
    excess and the bounds' excess, computed here from the Python NLP (Horizon.values),
    and is not their sum."""
    ctrl, compiled, python = pair(
        name,
        "sqp",
        f"controllers.{name}.horizon=5",
        f"controllers.{name}.solver_options.max_iter=1",
        f"controllers.{name}.solver_options.max_iter_cold=1",  # the violation at the start
    )
    e = STATES[1]
    start = ctrl._rollout(e, np.zeros(3))
    start = start + 0.05 * np.random.default_rng(1).normal(size=start.size)
    p = np.concatenate([e, np.zeros(compiled.ocp.initial.size1_in(0) - e.size)])
    compiled.reset()
    compiled.solve(p, start)
    horizon = python.horizon
    x0, par = compiled.ocp.initial(p, compiled._theta)
    _, g = horizon.values(start, x0, par)
    g = g.full().ravel()
    excess = np.concatenate(
        [g - horizon.ubg, horizon.lbg - g, start - horizon.ubw, horizon.lbw - start, [0.0]]
    )
    assert compiled._stats[4] == pytest.approx(excess.max(), rel=1e-9, abs=1e-12)
    assert np.clip(excess, 0, None).sum() > 1.01 * excess.max()  # the L1 norm differs


def test_shift_moves_every_stage_one_back() -> None:
    """The warm start one stage later: z_0 <- z_1, (x_k, z_k) <- (x_{k+1}, z_{k+1}), the
    last stage's input repeated and x_N kept (as Horizon.shift, without slacks)."""
    _, compiled, _ = pair("inmpc", "rti", "controllers.inmpc.horizon=4")
    nx, nz = compiled.ocp.nx, compiled.ocp.nz
    w = np.arange(compiled.size, dtype=float)
    shifted = w.copy()
    compiled._lib.auvdp_shift(compiled._handle.pointer, shifted.ctypes.data)
    blocks = [w[:nz]] + [w[nz + k * (nx + nz) : nz + (k + 1) * (nx + nz)] for k in range(3)]
    xN = w[-nx:]
    expected = np.concatenate(
        [blocks[1][nx:], blocks[2], blocks[3], np.concatenate([xN, blocks[3][nx:]]), xN]
    )
    assert np.array_equal(shifted, expected)


@pytest.mark.parametrize("backend", ["sqp", "rti"])
def test_auvdp_driver_0_runs_the_python_loops(backend: str, monkeypatch) -> None:
    """AUVDP_DRIVER=0 builds the Python loop of the backend (what runs without a C compiler),
    which steps as well."""
    monkeypatch.delenv(driver.PORTABLE, raising=False)
    ctrl, _ = build_controller("inmpc", f"controllers.inmpc.solver={backend}")
    if driver.library()[0] is not None:  # a compiler and HPIPM's headers: the C loop
        assert isinstance(ctrl.solver, driver.DriverSolver)
    monkeypatch.setenv(driver.PORTABLE, "0")
    ctrl, _ = build_controller("inmpc", f"controllers.inmpc.solver={backend}")
    kind = sqp.SQPSolver if backend == "sqp" else iteration.StagewiseSolver
    assert type(ctrl.solver) is kind
    _, info = ctrl.step(STATES[1])
    assert info.success and not info.fallback


def test_nearest_point_of_a_polyhedron_is_the_qp_solvers() -> None:
    """The projection of the C loop (Goldfarb and Idnani's dual method, min |x|^2 / 2 s.t.
    A x >= b) against IPOPT on random polyhedra that hold a known point (rows of norms 1 and
    100, as the first stage's bounds and rows are), and an infeasible pair of rows reported
    as such."""
    import casadi as ca

    lib, _ = driver.library()
    if lib is None:
        pytest.skip("no C compiler: no driver")
    rng = np.random.default_rng(7)
    for _ in range(40):
        n, m = int(rng.integers(1, 7)), int(rng.integers(1, 16))
        A = rng.normal(size=(m, n)) * rng.choice([1.0, 100.0], size=(m, 1))
        inside = rng.normal(size=n)
        b = A @ inside - rng.uniform(0.0, 1.0, size=m)  # inside holds every row
        x = np.zeros(n)
        A_c, b_c = np.ascontiguousarray(A), np.ascontiguousarray(b)
        assert lib.auvdp_nearest(n, m, A_c.ctypes.data, b_c.ctypes.data, x.ctypes.data) == 0
        v = ca.MX.sym("v", n)
        opts = {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-12}}
        qp = ca.nlpsol("qp", "ipopt", {"x": v, "f": 0.5 * ca.dot(v, v), "g": ca.mtimes(A, v)}, opts)
        ref = qp(x0=0, lbg=b, ubg=np.inf)["x"].full().ravel()
        assert np.all(A @ x >= b - 1e-9 * (1 + np.abs(b)))
        assert np.allclose(x, ref, atol=1e-7 * (1 + np.abs(ref).max()))
    A = np.array([[1.0], [-1.0]])  # x >= 1 and x <= -1
    b = np.array([1.0, 1.0])
    x = np.zeros(1)
    assert lib.auvdp_nearest(1, 2, A.ctypes.data, b.ctypes.data, x.ctypes.data) == 1
