"""Vehicles from the scenario: presets, overrides, thruster geometry, any number of
thrusters, asymmetric limits; the BlueROV2 Heavy preset against its published model."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from auvdp_cli.analysis.conditions import check_scenario
from auvdp_cli.errors import ConfigError
from auvdp_cli.experiment.run import run_controller
from auvdp_cli.model.allocation import (
    ThrustBox,
    attainable_set,
    least_norm_thrusts,
    null_basis,
    scenario_box,
)
from auvdp_cli.model.lyapunov import AuxiliaryLaw
from auvdp_cli.model.vehicle import FALCON, Vehicle, rotation, vehicle_of
from auvdp_cli.scenario.load import load_scenario, scenario_from_dict
from auvdp_cli.scenario.schema import Auxiliary
from auvdp_cli.scenario.vehicle import VehicleSpec
from auvdp_cli.store.runs import read_run, write_run

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
SMOKE = CONFIGS / "smoke.yaml"

# von Benzon et al. 2022, Table A1 (docs/reference/vehicles/bluerov2-heavy.md), written out here
m, I_z = 13.5, 0.37
X_udot, Y_vdot, N_rdot = -6.36, -7.12, -0.222
ROV_M = np.array([m - X_udot, m - Y_vdot, I_z - N_rdot])
ROV_LIN = np.array([13.7, 0.0, 0.0])
ROV_QUAD = np.array([141.0, 217.0, 1.5])
ROV_B = np.array(
    [
        [-0.7071, -0.7071, 0.7071, 0.7071],
        [0.7071, -0.7071, 0.7071, -0.7071],
        [0.1888, -0.1888, -0.1888, 0.1888],
    ]
)
ROV = Vehicle.from_spec(VehicleSpec(preset="bluerov2-heavy"))

# a vehicle of six thrusters: four vectored as on the BlueROV2, two lateral tunnel thrusters
SIX = [
    {"x": 0.156, "y": 0.111, "angle": 135},
    {"x": 0.156, "y": -0.111, "angle": -135},
    {"x": -0.156, "y": 0.111, "angle": 45},
    {"x": -0.156, "y": -0.111, "angle": -45},
    {"x": 0.3, "y": 0.0, "angle": 90},
    {"x": -0.3, "y": 0.0, "angle": 90},
]


def f_hand(x: np.ndarray, tau: np.ndarray, M, lin, quad) -> np.ndarray:
    """(3) written out: eta_dot = R(psi) v, M v_dot = tau - C(v) v - D(v) v."""
    psi, (u, v, r) = x[2], x[3:]
    c, s = np.cos(psi), np.sin(psi)
    Mu, Mv, _ = M  # the yaw inertia enters only through the division below
    coriolis = np.array([-Mv * v * r, Mu * u * r, (Mv - Mu) * u * v])
    damping = (lin + quad * np.abs(x[3:])) * x[3:]
    eta_dot = [c * u - s * v, s * u + c * v, r]
    return np.concatenate([eta_dot, (tau - coriolis - damping) / M])


def rk4_hand(x, tau, dt, n, *params):
    h = dt / n
    for _ in range(n):
        k1 = f_hand(x, tau, *params)
        k2 = f_hand(x + h / 2 * k1, tau, *params)
        k3 = f_hand(x + h / 2 * k2, tau, *params)
        k4 = f_hand(x + h * k3, tau, *params)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


states = st.lists(st.floats(-2.0, 2.0), min_size=6, max_size=6).map(np.array)
forces = st.lists(st.floats(-40.0, 40.0), min_size=3, max_size=3).map(np.array)


# --- the section -----------------------------------------------------------------------


def test_the_default_vehicle_is_the_falcon_of_the_paper() -> None:
    s = load_scenario(SMOKE)
    assert s.vehicle.preset == "falcon"
    assert vehicle_of(s) == FALCON
    assert np.allclose(np.diag(FALCON.M), [283.6, 593.2, 29.0])
    assert (FALCON.X_u, FALCON.Y_v, FALCON.N_r) == (26.9, 35.8, 3.5)
    assert (FALCON.D_u, FALCON.D_v, FALCON.D_r) == (241.3, 503.8, 76.9)


def test_bluerov2_preset_is_von_benzon_table_a1() -> None:
    assert np.allclose(np.diag(ROV.M), ROV_M, rtol=1e-12)
    assert np.allclose([ROV.X_u, ROV.Y_v, ROV.N_r], ROV_LIN)
    assert np.allclose([ROV.D_u, ROV.D_v, ROV.D_r], ROV_QUAD)
    assert np.array_equal(ROV.B_matrix, ROV_B)
    assert np.allclose(ROV_B @ np.ones(4), 0.0, atol=1e-12)  # one redundant direction
    assert ROV.b_plus == pytest.approx(np.abs(np.linalg.pinv(ROV_B)).sum(axis=1).max())
    assert ROV.b_plus == pytest.approx(2.0313, abs=5e-5)


def test_keys_override_the_preset() -> None:
    s = load_scenario(
        SMOKE, ["vehicle.preset=bluerov2-heavy", "vehicle.linear_damping=[4.03, 6.22, 0.07]"]
    )
    v = vehicle_of(s)
    assert (v.X_u, v.Y_v, v.N_r) == (4.03, 6.22, 0.07)
    assert np.allclose(np.diag(v.M), ROV_M)  # the rest is the preset's


def test_thruster_geometry_gives_the_published_b() -> None:
    """Column i = [cos a, sin a, x sin a - y cos a] for the BlueROV2's vectored X."""
    thrusters = [{"x": t["x"], "y": t["y"], "angle": t["angle"]} for t in SIX[:4]]
    spec = VehicleSpec.model_validate({"preset": "bluerov2-heavy", "thrusters": thrusters})
    assert spec.B is None and spec.n_thrusters == 4
    assert np.allclose(spec.B_matrix, ROV_B, atol=1e-4)


@pytest.mark.parametrize(
    ("overrides", "words"),
    [
        (
            [
                "vehicle.B=[[1, 0, 0], [0, 1, 0], [0, 0, 1]]",
                "vehicle.thrusters=[{x: 0, y: 0, angle: 0}, {x: 0, y: 0, angle: 90}, "
                "{x: 1, y: 0, angle: 90}]",
            ],
            "either B or thrusters",
        ),
        (["vehicle.B=[[1, 0, 1, 0], [0, 1, 0, 1], [0, 0, 0, 0]]"], "rank 2 < 3"),
        (
            [
                "vehicle.B=null",
                "vehicle.thrusters=[{x: 0, y: 0, angle: 0}, {x: 1, y: 0, angle: 0}, "
                "{x: 2, y: 0, angle: 90}]",
            ],
            "rank 2 < 3",
        ),
        (["vehicle.B=[[1, 0, 1], [0, 1, 0]]"], "3 rows"),
        (["vehicle.B=[[1, 0], [0, 1], [0, 1]]"], "at least 3"),
        (["vehicle.mass=[1, -1, 1]"], "vehicle.mass.1"),
        (["vehicle.quadratic_damping=[1, 1, -0.1]"], "vehicle.quadratic_damping.2"),
        (["vehicle.mass=[1, .inf, 1]"], "vehicle.mass.1"),
        (["vehicle.preset=bluerov2"], "bluerov2-heavy"),
        (["vehicle.preset=[]"], "vehicle.preset"),  # found by tests/test_cli_fuzz.py
        (["limits.u_max=[500, 500]"], "one value per thruster (4"),
        (["limits.u_min=[-1, -1, -1, 1]"], "negative"),
        (["limits.u_min=[-1, -1, -1]"], "one value per thruster (4"),
        (["plant.mismatch.B=[1, 1, 1, 1, 1]"], "plant.mismatch.B"),
        (["faults=[{thruster: 5, start: 1, capacity: 0}]"], "has 4 thrusters"),
    ],
)
def test_bad_vehicle_sections_are_named(overrides: list[str], words: str) -> None:
    with pytest.raises(ConfigError) as err:
        load_scenario(SMOKE, overrides)
    assert words in str(err.value)


def test_run_files_store_the_resolved_vehicle(tmp_path: Path) -> None:
    s = load_scenario(SMOKE, ["duration=0.3", "vehicle.preset=bluerov2-heavy", "limits.u_max=40"])
    traj = run_controller(s, "pd")
    back = read_run(write_run(traj, tmp_path / "pd.h5"))
    stored = back.config["vehicle"]
    assert stored["preset"] == "bluerov2-heavy" and stored["mass"] == list(ROV_M.round(3))
    again = run_controller(scenario_from_dict(back.config), "pd")
    np.testing.assert_array_equal(again.x, traj.x)


def test_a_config_without_a_vehicle_section_is_the_falcon() -> None:
    data = load_scenario(SMOKE).to_dict()
    del data["vehicle"]  # as in run files written before the section existed
    assert vehicle_of(scenario_from_dict(data)) == FALCON


# --- the model's properties, for the preset ----------------------------------------------


@given(states)
def test_bluerov2_coriolis_is_skew_symmetric(x: np.ndarray) -> None:
    C = ROV.C(x[3:])
    assert np.allclose(C, -C.T)  # P-2
    assert abs(x[3:] @ C @ x[3:]) < 1e-12


@given(states)
def test_bluerov2_damping_is_passive(x: np.ndarray) -> None:
    """v^T D(v) v >= 0 (P-4 holds only semi-definitely: Y_v = N_r = 0 at rest)."""
    nu = x[3:]
    assert nu @ ROV.D(nu) @ nu >= 0
    assert np.linalg.eigvalsh(ROV.D(np.zeros(3))).min() == 0.0  # no linear sway, yaw damping


@settings(max_examples=50)
@given(states, st.floats(0.5, 10.0), st.floats(0.5, 10.0))
def test_bluerov2_lyapunov_rate_under_the_pd_law_is_eq_9(
    x: np.ndarray, kp: float, kd: float
) -> None:
    """dV/dt = -v^T (D(v) + R^T K_d R) v <= 0 under tau = tau_a(x), with this vehicle's M."""
    law = AuxiliaryLaw(ROV, Auxiliary(kp=kp, kd=kd))
    nu = x[3:]
    R = rotation(x[2])
    D = np.diag(ROV_LIN + ROV_QUAD * np.abs(nu))
    expected = -nu @ (D + R.T @ (kd * np.eye(3)) @ R) @ nu
    got = law.lyapunov_rate(x, law.tau(x))
    assert got == pytest.approx(expected, rel=1e-9, abs=1e-9)
    assert got <= 1e-12


@pytest.mark.slow
@settings(max_examples=25)
@given(states, forces)
def test_bluerov2_plant_step_matches_the_published_model(x: np.ndarray, tau: np.ndarray) -> None:
    """One plant step (20 RK4 substeps) within 1e-4 of a fine integration of the model as
    published, written out by hand above."""
    got = np.asarray(ROV.discretize(0.1, 20)(x, tau, np.zeros(3))).ravel()
    exact = rk4_hand(x, tau, 0.1, 2000, ROV_M, ROV_LIN, ROV_QUAD)
    assert np.max(np.abs(got - exact)) < 1e-4


# --- allocation for any box and any number of thrusters ----------------------------------


def test_attainable_set_of_the_falcon_is_the_null_space_elimination() -> None:
    """m = 4: the facets are the rows Fourier-Motzkin elimination of the null direction s
    gives (u = B+ tau + s n, |u_i| <= u_max: lo_i <= hi_j for every pair i < j)."""
    n, bp = null_basis(FALCON)[:, 0], FALCON.B_pinv
    rows = [
        (bp[j] / n[j] - bp[i] / n[i]) / (1 / abs(n[i]) + 1 / abs(n[j]))
        for i, j in itertools.combinations(range(4), 2)
    ]
    G, lo, hi = attainable_set(FALCON, ThrustBox(np.full(4, -500.0), np.full(4, 500.0)))
    assert np.allclose(lo, -500) and np.allclose(hi, 500)
    for g, r in zip(G, rows, strict=True):
        assert np.allclose(g, r, atol=1e-14) or np.allclose(g, -r, atol=1e-14)


@pytest.mark.parametrize("vehicle", ["falcon", "bluerov2-heavy", "six"])
def test_attainable_set_holds_every_attainable_force_and_no_other(vehicle: str) -> None:
    v = _vehicle(vehicle)
    mth = v.n_thrusters
    box = ThrustBox(np.full(mth, -39.9), np.full(mth, 51.5))
    G, lo, hi = attainable_set(v, box)
    rng = np.random.default_rng(0)
    inside = rng.uniform(box.lo, box.hi, size=(500, mth)) @ v.B_matrix.T
    assert np.all(hi[:, None] + 1e-9 >= G @ inside.T)
    assert np.all(lo[:, None] - 1e-9 <= G @ inside.T)
    corners = np.array(list(itertools.product(*zip(box.lo, box.hi, strict=True)))) @ v.B_matrix.T
    k = np.argmax(corners @ G[0])  # a vertex on the first facet: just beyond it is outside
    beyond = corners[k] * 1.01
    assert np.any((G @ beyond > hi + 1e-9) | (G @ beyond < lo - 1e-9))


@pytest.mark.parametrize("vehicle", ["falcon", "bluerov2-heavy", "six"])
def test_least_norm_thrusts_produce_the_force_within_the_box(vehicle: str) -> None:
    v = _vehicle(vehicle)
    mth = v.n_thrusters
    box = ThrustBox(np.full(mth, -39.9), np.full(mth, 51.5))
    rng = np.random.default_rng(1)
    N = null_basis(v)
    for _ in range(20):
        tau = rng.uniform(box.lo, box.hi) @ v.B_matrix.T  # attainable
        u = least_norm_thrusts(v, tau, box)
        assert np.allclose(v.B_matrix @ u, tau, atol=1e-6)
        assert np.all(u >= box.lo - 1e-9) and np.all(u <= box.hi + 1e-9)
        for _ in range(50):  # no feasible u + N s is shorter
            other = u + N @ rng.normal(scale=2.0, size=N.shape[1])
            if np.all(other >= box.lo) and np.all(other <= box.hi):
                assert np.linalg.norm(other) >= np.linalg.norm(u) - 1e-6


def _vehicle(name: str) -> Vehicle:
    if name == "six":
        return Vehicle.from_spec(VehicleSpec.model_validate({"thrusters": SIX}))
    return Vehicle.from_spec(VehicleSpec(preset=name))  # type: ignore[arg-type]


# --- closed loops --------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_six_thrusters_by_geometry(name: str) -> None:
    s = load_scenario(
        SMOKE,
        [
            "duration=2.0",
            "x0=[-1.0, 0.5, 0.3, 0, 0, 0]",
            f"vehicle={{preset: bluerov2-heavy, thrusters: {SIX}}}".replace("'", ""),
            "limits.u_max=40",
            "limits.du_max=10",
        ],
    )
    traj = run_controller(s, name)
    B = vehicle_of(s).B_matrix
    assert traj.status == "ok" and traj.u.shape == (20, 6)
    np.testing.assert_allclose(traj.tau, traj.u @ B.T, rtol=1e-12, atol=1e-12)
    assert np.abs(traj.u).max() <= 40 * (1 + 1e-9)
    assert traj.metrics["u_violations"] == 0 and traj.metrics["contraction_violations"] == 0


def test_check_uses_the_vehicles_own_numbers() -> None:
    s = load_scenario(CONFIGS / "bluerov2.yaml")
    report = check_scenario(s, samples=2000)
    q = report.quantities
    assert q["b_plus"] == pytest.approx(ROV.b_plus, rel=1e-12)
    assert q["m_underbar"] == pytest.approx(I_z - N_rdot)
    assert q["u_max"] == 39.9  # the inner symmetric box of the asymmetric T200 limits
    assert q["tau_max_bound"] == pytest.approx(39.9 / ROV.b_plus)
    assert [n for n in report.notes if "inner symmetric box" in n]  # once, not per row
    assert scenario_box(s).lo.tolist() == [-39.9] * 4


@pytest.mark.slow
def test_bluerov2_scenario_reaches_the_target_within_its_limits() -> None:
    """`auvdp run configs/bluerov2.yaml`: all three settle; thrusts within the T200 box
    at every step, and inmpc's increments within du_max."""
    s = load_scenario(CONFIGS / "bluerov2.yaml")
    for name in ("pd", "nmpc", "inmpc"):
        traj = run_controller(s, name)
        assert traj.status == "ok", name
        assert np.isfinite(traj.metrics["settling_time"]), name
        assert traj.u.min() >= -39.9 * (1 + 1e-9) and traj.u.max() <= 51.5 * (1 + 1e-9), name
        assert traj.metrics["u_violations"] == 0, name
        if name == "inmpc":
            assert np.abs(traj.du).max() <= 10.0 * (1 + 1e-6)
