"""The NLP backends: each solves (4) and (19) as IPOPT does, failures are detected, and the
compiled code is cached. No timing here: timing lives in ``auvdp bench``."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from auvdp_cli import cache
from auvdp_cli.api import load_scenario, run_controller
from auvdp_cli.control import make_controller
from auvdp_cli.control.nlp.backends import BACKENDS, DEFAULT_BACKEND
from auvdp_cli.control.nlp.engine import Engine
from auvdp_cli.control.nlp.ipopt import IpoptSolver
from auvdp_cli.model.allocation import (
    ThrustBox,
    attainable_set,
    least_norm_thrusts,
    null_basis,
    scenario_box,
)
from auvdp_cli.model.lyapunov import AuxiliaryLaw
from auvdp_cli.model.vehicle import FALCON
from tests.conftest import CONFIGS, STATES, TOL, step, tau_a_hand

FAST = [b for b in BACKENDS if b != "ipopt"]
CONVERGED = ["sqp"]  # iterate to convergence; rti's one QP a sample: tests/test_rti.py
B = FALCON.B_matrix
PAPER = str(CONFIGS / "paper.yaml")


def build(name: str, backend: str, *overrides: str):
    s = load_scenario(PAPER, [f"controllers.{name}.solver={backend}", *overrides])
    (spec,) = s.only([name]).controllers
    return make_controller(spec, s), s


@pytest.fixture(scope="module")
def ipopt_steps() -> dict[str, list[np.ndarray]]:
    """IPOPT's first-step force tau*(0) at each state, for both NMPCs."""
    out = {}
    for name in ("nmpc", "inmpc"):
        ctrl, _ = build(name, "ipopt")
        out[name] = []
        for e in STATES:
            ctrl.reset()
            u, info = step(ctrl, e)
            assert info.success
            out[name].append(B @ u)
    return out


@pytest.fixture(scope="module")
def fresh():
    """``fresh(name, backend)``: the paper scenario's controller, built once for the module
    and reset at each call, so that a test gets it as if just built (that a reset controller
    repeats a new one's steps: test_fast_backends_are_deterministic_after_reset)."""
    built: dict = {}

    def get(name: str, backend: str):
        if (name, backend) not in built:
            built[(name, backend)] = build(name, backend)
        ctrl, s = built[(name, backend)]
        ctrl.reset()
        return ctrl, s

    return get


def test_default_backend_is_a_fast_one() -> None:
    s = load_scenario(PAPER)
    assert {c.solver for c in s.controllers if c.kind != "pd"} == {DEFAULT_BACKEND}
    assert DEFAULT_BACKEND in FAST


@pytest.mark.parametrize("backend", CONVERGED)
@pytest.mark.parametrize("k", range(len(STATES)))
def test_nmpc_step_holds_4c_4d_and_agrees_with_ipopt(
    backend: str, k: int, ipopt_steps: dict[str, list[np.ndarray]], fresh
) -> None:
    e = STATES[k]
    ctrl, s = fresh("nmpc", backend)
    u, info = step(ctrl, e)
    assert info.success and not info.fallback and info.iterations > 0
    assert np.max(np.abs(u)) <= s.limits.u_max + TOL  # (4c)
    law = AuxiliaryLaw(FALCON, s.auxiliary)
    tau = B @ u
    assert law.lyapunov_rate(e, tau) <= law.lyapunov_rate(e, law.tau(e)) + TOL  # (4d)
    # (4) fixes tau = B u only; the thrusts are the least-norm ones producing it
    assert np.allclose(tau, ipopt_steps["nmpc"][k], atol=0.1)
    assert np.allclose(u, least_norm_thrusts(FALCON, tau, scenario_box(s)), atol=1e-9)


@pytest.mark.parametrize("backend", CONVERGED)
@pytest.mark.parametrize("k", range(len(STATES)))
def test_inmpc_step_holds_19c_to_19f_and_agrees_with_ipopt(
    backend: str, k: int, ipopt_steps: dict[str, list[np.ndarray]], fresh
) -> None:
    e = STATES[k]
    ctrl, s = fresh("inmpc", backend)
    u, info = step(ctrl, e)
    assert info.success and not info.fallback
    tau = B @ u
    assert np.allclose(u, np.linalg.pinv(B) @ tau)  # (10)
    assert np.max(np.abs(tau)) <= 500 / FALCON.b_plus + TOL  # (19c), tau_max of (11)
    xdot = np.asarray(FALCON.dynamics(e, tau, np.zeros(3))).ravel()
    assert np.max(np.abs(xdot)) <= 200.0 + TOL  # (19d) at s = 0
    assert np.max(np.abs(tau - tau_a_hand(e))) <= 100 / (2 * FALCON.b_plus) + TOL  # (19e)
    law = AuxiliaryLaw(FALCON, s.auxiliary)
    assert law.lyapunov_rate(e, tau) <= law.lyapunov_rate(e, law.tau(e)) + TOL  # (19f)
    assert np.allclose(tau, ipopt_steps["inmpc"][k], atol=0.1)


@pytest.mark.slow
@pytest.mark.parametrize("gains", [[], ["auxiliary.kp=[5, 6, 7]", "auxiliary.kd=4"]])
@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_default_backend_closed_loop_follows_ipopt(name: str, gains: list[str]) -> None:
    """5 s of the paper scenario: the same states and forces as IPOPT's closed loop (also
    with other gains, parameters of the compiled NLP, constants of IPOPT's)."""
    runs = {}
    for backend in ("ipopt", DEFAULT_BACKEND):
        s = load_scenario(PAPER, ["duration=5", f"controllers.{name}.solver={backend}", *gains])
        runs[backend] = run_controller(s, name)
    ref, fast = runs["ipopt"], runs[DEFAULT_BACKEND]
    assert fast.metrics["fallbacks"] == 0 and fast.metrics["contraction_violations"] == 0
    assert np.max(np.abs(fast.x - ref.x)) < 1e-3
    assert np.max(np.abs(fast.tau - ref.tau)) < 0.5  # N, against forces up to 318 N


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_failed_solve_is_detected_and_falls_back(backend: str, name: str) -> None:
    ctrl, _ = build(name, backend, f"controllers.{name}.solver_options.max_iter=0")
    e = STATES[1]
    u, info = step(ctrl, e)
    assert info.fallback and not info.success
    assert "Solve_Succeeded" not in info.status  # sqpmethod keeps a stale status on failure
    assert np.allclose(u, np.linalg.pinv(B) @ tau_a_hand(e))
    assert not ctrl.solver.warm  # the next step starts again from the candidate


@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
@pytest.mark.parametrize("backend", FAST)
def test_fast_backends_are_deterministic_after_reset(backend: str, name: str) -> None:
    ctrl, _ = build(name, backend)  # a new controller, not the fixture's
    first = [step(ctrl, e)[0] for e in STATES]
    ctrl.reset()
    again = [step(ctrl, e)[0] for e in STATES]
    assert all(np.array_equal(a, b) for a, b in zip(first, again, strict=True))


def test_compiled_code_is_cached_and_reused(tmp_path: Path, monkeypatch) -> None:
    """The first build compiles into the cache, the second (another horizon and sampling
    period, other limits, weights and gains: a sweep's next point) only loads: no new
    compilation, the library files untouched."""
    if not shutil.which(cache.COMPILER):
        pytest.skip("no C compiler")
    monkeypatch.setenv("AUVDP_CACHE_DIR", str(tmp_path))
    before = len(cache.compiled_libraries())
    first, _ = build("inmpc", "sqp", "controllers.inmpc.horizon=1")
    built = cache.compiled_libraries()[before:]
    # the stage code, whatever the horizon, the C engine that loops over the stages and
    # the roll-out of the candidate (auvdp-native: model/native.py)
    assert isinstance(first.solver, Engine)
    assert sorted(p.name.split("-")[0] for p in built) == ["auvdp", "engine", "stages"]
    assert sorted(tmp_path.glob("*.so")) == sorted(built)
    stamps = {p: p.stat().st_mtime_ns for p in built}
    ctrl, _ = build(
        "inmpc",
        "sqp",
        "controllers.inmpc.horizon=7",
        "dt=0.05",
        "limits.u_max=400",
        "limits.du_max=50",
        "controllers.inmpc.Q=[1, 1, 1, 1, 1, 1]",
        "auxiliary.kp=[5, 6, 7]",
        "auxiliary.kd=3",
    )
    assert cache.compiled_libraries()[before:] == built
    assert {p: p.stat().st_mtime_ns for p in built} == stamps
    assert step(ctrl, STATES[1])[1].success


@pytest.mark.parametrize("backend", FAST)
def test_without_a_compiler_the_fast_backends_say_they_run_ipopt(
    backend: str, tmp_path: Path, monkeypatch
) -> None:
    """No C compiler (and nothing cached): no sqp or rti, but IPOPT on the same NLP, with
    one warning that says so, and steps that report the backend they ran."""
    monkeypatch.setenv("AUVDP_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(cache, "COMPILER", "no-such-compiler")
    with pytest.warns(UserWarning, match=f"no C compiler.*runs ipopt, not {backend}"):
        ctrl, _ = build("inmpc", backend)
    assert isinstance(ctrl.solver, IpoptSolver)
    _, info = step(ctrl, STATES[1])
    assert info.success and info.backend == "ipopt"


def test_attainable_rows_describe_the_thrust_box() -> None:
    """|G B u|_inf <= u_max for thrusts in the box, and a force with |G tau| <= u_max has
    least-norm thrusts in the box producing it."""
    rng = np.random.default_rng(0)
    u_max = 500.0
    box = ThrustBox(np.full(4, -u_max), np.full(4, u_max))
    G, lo, hi = attainable_set(FALCON, box)
    assert np.allclose(lo, -u_max) and np.allclose(hi, u_max)
    assert np.allclose(B @ null_basis(FALCON), 0.0)
    for _ in range(200):
        u = rng.uniform(-u_max, u_max, 4)
        assert np.max(np.abs(G @ B @ u)) <= u_max * (1 + 1e-12)
        u_min = least_norm_thrusts(FALCON, B @ u, box)
        assert np.allclose(B @ u_min, B @ u) and np.max(np.abs(u_min)) <= u_max
        assert np.linalg.norm(u_min) <= np.linalg.norm(u) + 1e-9
    tau = rng.normal(size=(200, 3)) * 800.0
    inside = np.max(np.abs(tau @ G.T), axis=1) <= u_max
    assert 0 < inside.sum() < len(tau)
    for t in tau[inside]:
        assert np.allclose(B @ least_norm_thrusts(FALCON, t, box), t)
    for t in tau[~inside]:  # outside: no thrusts in the box produce it
        assert not np.allclose(B @ least_norm_thrusts(FALCON, t, box), t, atol=1e-6)
