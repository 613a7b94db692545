"""The time-optimal bound: below what the controllers achieve, the increments only make it
longer, the manoeuvre respects its constraints, and a 1-D surge case agrees with a
bang-bang computation by hand."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from auvdp_cli.analysis.minimum_time import MinimumTime, minimum_time, solve_minimum_time
from auvdp_cli.errors import SolverError
from auvdp_cli.model.vehicle import FALCON
from auvdp_cli.scenario.load import load_scenario
from tests.conftest import CONFIGS

PAPER = str(CONFIGS / "paper.yaml")
SETTLING = {"pd": 57.5, "nmpc": 28.7, "inmpc": 30.1}  # README, configs/paper.yaml, s
B = np.array(
    [
        [0.7974, 0.8643, 0.8127, 0.8270],
        [0.6032, 0.5029, -0.5824, -0.5610],
        [0.2945, -0.3302, -0.2847, 0.3505],
    ]
)
U_MAX, DU_MAX, DT = 500.0, 100.0, 0.1
M_U, X_U, D_U = 283.6, 26.9, 241.3  # falcon.md: surge inertia, linear and quadratic drag


@pytest.fixture(scope="module")
def free() -> MinimumTime:
    return solve_minimum_time(load_scenario(PAPER))


@pytest.fixture(scope="module")
def stepped() -> MinimumTime:
    return solve_minimum_time(load_scenario(PAPER), with_increments=True)


@pytest.mark.slow
def test_minimum_times_are_below_the_controllers_settling_times(
    free: MinimumTime, stepped: MinimumTime
) -> None:
    assert 0 < free.time <= stepped.time < min(SETTLING.values())
    assert free.time == pytest.approx(3.52, abs=0.01)
    assert stepped.time == pytest.approx(3.9, abs=1e-9)  # 39 samples
    assert len(stepped.u) * DT == pytest.approx(stepped.time)


def replay(sol: MinimumTime, substeps: int = 4) -> np.ndarray:
    """Each interval's end state from its start state under its thrust (the shooting
    gaps), with the model's own RK4."""
    h = float(sol.t[1] - sol.t[0])
    F = FALCON.discretize(h, substeps)
    return np.array(
        [np.asarray(F(x, B @ u, np.zeros(3))).ravel() for x, u in zip(sol.x, sol.u, strict=False)]
    )


# the manoeuvre with increments is the longer minimum-time solve (some 5 s): the slow tier's
@pytest.mark.parametrize("name", ["free", pytest.param("stepped", marks=pytest.mark.slow)])
def test_manoeuvre_reaches_rest_within_the_thrust_limits(
    name: str, request: pytest.FixtureRequest
) -> None:
    sol: MinimumTime = request.getfixturevalue(name)
    assert np.allclose(sol.x[0], [-5, 5, -np.pi / 2, 0, 0, 0])
    assert np.all(sol.x[-1] == 0)
    assert np.max(np.abs(sol.u)) <= U_MAX * (1 + 1e-6)
    assert np.max(np.abs(replay(sol) - sol.x[1:])) < 1e-5
    assert sol.t[-1] == pytest.approx(sol.time)


@pytest.mark.slow
def test_stepped_manoeuvre_respects_the_increments_and_can_hold(stepped: MinimumTime) -> None:
    assert np.max(np.abs(np.diff(stepped.u, axis=0))) <= DU_MAX * (1 + 1e-6)
    # after t_K a command in the null space of B holds the vehicle at rest, reached
    # within du_max from the last command
    null = np.linalg.svd(B)[2][-1]
    s = np.linspace(-2 * U_MAX, 2 * U_MAX, 200001)
    gap = np.abs(stepped.u[-1][None, :] - s[:, None] * null[None, :]).max(axis=1)
    assert gap.min() <= DU_MAX * (1 + 1e-4)


@pytest.mark.slow
def test_increments_from_rest_and_smaller_increments_take_longer(
    free: MinimumTime, stepped: MinimumTime
) -> None:
    scenario = load_scenario(PAPER)
    from_rest = minimum_time(scenario, with_increments=True, u_prev=np.zeros(4))
    assert from_rest >= stepped.time
    loose = minimum_time(load_scenario(PAPER, ["limits.du_max=1000"]), with_increments=True)
    assert free.time <= loose <= stepped.time


def surge_force_without_sway_or_yaw() -> float:
    """max F_u with F_v = F_r = 0 and |u_i| <= u_max: a vertex of the box on the plane,
    two thrusters at +-u_max, the other two solved for."""
    best = -np.inf
    for pair in itertools.combinations(range(4), 2):
        for signs in itertools.product((-1.0, 1.0), repeat=2):
            u = np.zeros(4)
            u[list(pair)] = U_MAX * np.array(signs)
            rest = [i for i in range(4) if i not in pair]
            u[rest] = np.linalg.solve(B[1:, rest], -B[1:] @ u)
            if np.all(np.abs(u) <= U_MAX * (1 + 1e-12)):
                best = max(best, float(B[0] @ u))
    return best


def bang_bang_time(distance: float, force: float, h: float = 5e-4) -> float:
    """Rest-to-rest time along the surge axis under M u' = +-F - X_u u - D_u |u| u: full
    force up to a switching time, full reverse force until the vehicle stops, the switch
    found by bisection on where it stops."""

    def run(switch: float) -> tuple[float, float]:
        x = v = t = 0.0
        while True:
            a = ((force if t < switch else -force) - X_U * v - D_U * abs(v) * v) / M_U
            if t >= switch and v + h * a <= 0:
                return x + v * v / (-2 * a), t + v / -a
            v, t = v + h * a, t + h
            x += h * v

    lo, hi = 0.0, 10.0
    for _ in range(30):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if run(mid)[0] < distance else (lo, mid)
    return run(lo)[1]


def test_pure_surge_agrees_with_a_bang_bang_hand_computation() -> None:
    d = 3.0
    t3 = minimum_time(load_scenario(PAPER, [f"x0=[-{d}, 0, 0, 0, 0, 0]"]))
    feasible = bang_bang_time(d, surge_force_without_sway_or_yaw())  # a 3-DOF manoeuvre
    relaxed = bang_bang_time(d, U_MAX * np.abs(B[0]).sum())  # every thruster pushing
    assert relaxed < feasible
    assert relaxed * 0.995 <= t3 <= feasible * 1.005


def test_at_the_target_the_time_is_zero_and_failures_are_reported() -> None:
    at_rest = load_scenario(PAPER, ["x0=[0, 0, 0, 0, 0, 0]"])
    assert minimum_time(at_rest) == 0.0
    assert minimum_time(at_rest, with_increments=True) == 0.0
    with pytest.raises(SolverError, match="IPOPT"):
        minimum_time(load_scenario(PAPER), intervals=1)  # one constant thrust cannot stop
