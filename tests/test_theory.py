"""The paper's conditions (11)-(32) for configs/paper.yaml, against the formulas worked out
here from falcon.md's numbers; configs made to break each condition; the a-posteriori
checks of runs."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from auvdp_cli.analysis.check import check_runs
from auvdp_cli.analysis.conditions import Report, check_scenario
from auvdp_cli.analysis.fix import FACTOR, Fix, joint_fix
from auvdp_cli.analysis.verdicts import warnings
from auvdp_cli.errors import ConfigError
from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.model.lyapunov import AuxiliaryLaw
from auvdp_cli.model.vehicle import FALCON
from auvdp_cli.scenario.load import load_scenario
from tests.conftest import CONFIGS

PAPER = str(CONFIGS / "paper.yaml")
S2, S3, S6 = math.sqrt(2), math.sqrt(3), math.sqrt(6)

# falcon.md and Section V of the paper
B = np.array(
    [
        [0.7974, 0.8643, 0.8127, 0.8270],
        [0.6032, 0.5029, -0.5824, -0.5610],
        [0.2945, -0.3302, -0.2847, 0.3505],
    ]
)
B_PLUS = float(np.abs(np.linalg.pinv(B)).sum(axis=1).max())
M_UNDERBAR = min(116 + 167.6, 116 + 477.2, 13.1 + 15.9)  # m - X_udot, m - Y_vdot, I_z - N_rdot
LINEAR, QUADRATIC = (26.9, 35.8, 3.5), (241.3, 503.8, 76.9)  # X_u, Y_v, N_r; D_u, D_v, D_r
KP = KD = 10.0
U_MAX, DU_MAX, H, DELTA = 500.0, 100.0, 200.0, 0.1
TAU_MAX, DTAU_MAX = U_MAX / B_PLUS, DU_MAX / (2 * B_PLUS)  # they follow the limits
X0 = np.array([-5.0, 5.0, -np.pi / 2, 0.0, 0.0, 0.0])
X0_NORM = float(np.sqrt(25 + 25 + np.pi**2 / 4))
D0_BAR = max(q + lin / X0_NORM for q, lin in zip(QUADRATIC, LINEAR, strict=True))
D_BAR = S3 * D0_BAR * X0_NORM
RHO = U_MAX / (S2 * B_PLUS * (KP + S2 * KD))
LAMBDA_F = S6 * math.sqrt(3 * KP**2 + 3 * KD**2 + 2 * KP**2 * RHO**2)


def exact_lambda(kp: float, kd: float, rho: float) -> float:
    """Sup of ||grad tau_a||_inf over ||x|| <= rho by hand: the rows 1 and 2 sum to
    kp (|c| + |s|) + kp |(x, y) . (s, -c)| + kd, at best kp (|c| + |s|) + kp sqrt(rho^2 -
    psi^2) + kd; maximized over psi on a fine grid."""
    psi = np.linspace(0.0, rho, 400001)
    rows = kp * (np.abs(np.cos(psi)) + np.abs(np.sin(psi))) + kp * np.sqrt(rho**2 - psi**2)
    return float(max(rows.max() + kd, kp + kd))


@pytest.fixture(scope="module")
def paper() -> Report:
    return check_scenario(load_scenario(PAPER))


def check(*items: str) -> Report:
    return check_scenario(load_scenario(PAPER, list(items)))


def violated(report: Report) -> set[str]:
    return {c.eq for c in report.violated}


# --- the quantities of configs/paper.yaml ---------------------------------------------


def test_quantities_of_the_paper_scenario(paper: Report) -> None:
    q = paper.quantities
    expected = {
        "b_plus": B_PLUS,
        "tau_max_bound": U_MAX / B_PLUS,
        "tau_max": TAU_MAX,
        "dtau_max": DTAU_MAX,
        "H": H,
        "delta": DELTA,
        "kp": KP,
        "kd": KD,
        "u_max": U_MAX,
        "du_max": DU_MAX,
        "x0_norm": X0_NORM,
        "m_underbar": M_UNDERBAR,
        "d0_bar": D0_BAR,
        "d_bar": D_BAR,
        "lambda_F_bound": LAMBDA_F,
        "roa_radius": RHO,
    }
    for key, value in expected.items():
        assert q[key] == pytest.approx(value, rel=1e-9), key
    # falcon.md's rounded numbers
    assert q["b_plus"] == pytest.approx(1.5717, abs=1e-4)
    assert q["tau_max_bound"] == pytest.approx(318.1, abs=0.05)
    assert set(q) == {*expected, "lambda_sampled"}


def test_sampled_lipschitz_constant_is_close_below_the_exact_sup(paper: Report) -> None:
    exact = exact_lambda(KP, KD, RHO)
    sampled = paper.quantities["lambda_sampled"]
    assert exact == pytest.approx(117.01, abs=0.01)
    assert 0.99 * exact <= sampled <= exact * (1 + 1e-9)
    assert sampled <= LAMBDA_F  # (29): Lambda <= sqrt6 Lambda_F


def test_paper_bound_on_the_frobenius_norm_holds() -> None:
    """||grad tau_a||_F^2 = 3kp^2 + 3kd^2 + kp^2 (x^2 + y^2) <= the paper's bound with
    (|x| + |y|)^2, and d tau_2 / d psi = kp x c + kp y s (finite differences of (5))."""
    law = AuxiliaryLaw(FALCON, load_scenario(PAPER).auxiliary)
    rng = np.random.default_rng(1)
    for x in rng.uniform(-3, 3, (20, 6)):
        J = np.column_stack(
            [(law.tau(x + 1e-6 * e) - law.tau(x - 1e-6 * e)) / 2e-6 for e in np.eye(6)]
        )
        c, s = np.cos(x[2]), np.sin(x[2])
        assert J[1, 2] == pytest.approx(KP * (x[0] * c + x[1] * s), rel=1e-6)
        frob2 = 3 * KP**2 + 3 * KD**2 + KP**2 * (x[0] ** 2 + x[1] ** 2)
        assert np.sum(J**2) == pytest.approx(frob2, rel=1e-6)
        assert frob2 <= 3 * KP**2 + 3 * KD**2 + KP**2 * (abs(x[0]) + abs(x[1])) ** 2


def test_conditions_of_the_paper_scenario(paper: Report) -> None:
    lam = paper.quantities["lambda_sampled"]
    expected = {
        "(11)": (TAU_MAX, U_MAX / B_PLUS),
        "(12)": ((KP + S2 * KD) * X0_NORM, U_MAX / (S2 * B_PLUS)),
        "(17)": (X0_NORM, RHO),
        "(21)": (2 * B_PLUS * DTAU_MAX + lam * H * DELTA * B_PLUS, DU_MAX),
        "(21) bound": (2 * B_PLUS * DTAU_MAX + LAMBDA_F * H * DELTA * B_PLUS, DU_MAX),
        "(31)": ((S2 * KP + 2 * KD) * X0_NORM, TAU_MAX),
        "(32)": ((D_BAR + KD + KP + 1) * X0_NORM / M_UNDERBAR, H),
    }
    assert [c.eq for c in paper.conditions] == list(expected)
    for eq, (lhs, rhs) in expected.items():
        c = paper.condition(eq)
        assert (c.lhs, c.rhs) == (pytest.approx(lhs, rel=1e-9), pytest.approx(rhs, rel=1e-9))
        assert c.holds == (lhs <= rhs), eq
        assert c.meaning.endswith(".") and c.meaning
    # Section V's own parameters: (21) and (32) do not hold
    assert violated(paper) == {"(21)", "(21) bound", "(32)"}
    assert paper.condition("(32)").lhs == pytest.approx(1599.47, abs=0.01)
    assert paper.condition("(21)").lhs == pytest.approx(3778.1, abs=0.5)


def test_json_dict_is_plain_data(paper: Report) -> None:
    data = paper.to_json_dict()
    assert set(data) == {"quantities", "conditions", "notes"}
    assert json.loads(json.dumps(data)) == data
    keys = {"eq", "lhs", "rhs", "holds", "meaning"}
    for row in data["conditions"]:
        assert set(row) == keys
        assert isinstance(row["holds"], bool) and isinstance(row["lhs"], float)
    assert all(type(v) is float for v in data["quantities"].values())


def test_warnings_one_line_per_violated_condition(paper: Report) -> None:
    lines = warnings(paper)
    assert len(lines) == 3
    assert lines[0].startswith("(21) does not hold: 3778.1 > 100 (")
    assert lines[2].startswith("(32) does not hold: 1599.5 > 200 (")
    assert warnings(check(*VALID)) == []


# --- configs that break one condition, and the suggested fixes ------------------------

#: every condition holds: H covers (32), du_max covers (21) even with sqrt6 Lambda_F, with
#: tau_max and dtau_max pinned at the paper's rounded values (else dtau_max follows du_max)
VALID = [
    "controllers.inmpc.H=5000",
    "limits.du_max=1000000",
    "controllers.inmpc.tau_max=318",
    "controllers.inmpc.dtau_max=31.8",
]
PSI0 = "-1.5707963267948966"


def test_the_valid_baseline_satisfies_everything() -> None:
    assert violated(check(*VALID)) == set()


def holds_by_hand(
    kp: float,
    kd: float,
    H: float,
    dtau: float,
    tau: float,
    du: float,
    dt: float = DELTA,
    u_max: float = U_MAX,
) -> dict[str, bool]:
    """The conditions of the paper's start, written out from falcon.md's numbers, and the
    physical bounds of the joint fix (not the module's code)."""
    rho = u_max / (S2 * B_PLUS * (kp + S2 * kd))
    lam_f = S6 * math.sqrt(3 * kp**2 + 3 * kd**2 + 2 * kp**2 * rho**2)
    return {
        "(11)": tau <= u_max / B_PLUS,
        "(12)": (kp + S2 * kd) * X0_NORM <= u_max / (S2 * B_PLUS),
        "(21) bound": 2 * B_PLUS * dtau + lam_f * H * dt * B_PLUS <= du,
        "(31)": (S2 * kp + 2 * kd) * X0_NORM <= tau,
        "(32)": (D_BAR + kd + kp + 1) * X0_NORM / M_UNDERBAR <= H,
        "du_max <= 2 u_max": du <= 2 * u_max,
        "dtau_max <= tau_max": 0 < dtau <= tau,
    }


@pytest.mark.parametrize(
    ("items", "expected"),
    [
        (["controllers.inmpc.tau_max=400"], {"(11)"}),
        (["controllers.inmpc.tau_max=200"], {"(31)"}),
        (["auxiliary.kp=20", "auxiliary.kd=20"], {"(12)", "(17)", "(31)"}),
        ([f"x0=[-7, 7, {PSI0}, 0, 0, 0]"], {"(12)", "(17)", "(31)"}),
        # (31) is (12) with tau_max for u_max / b+: (12) alone breaks only with (11)
        (
            ["controllers.inmpc.tau_max=400", f"x0=[-6.7, 6.7, {PSI0}, 0, 0, 0]"],
            {"(11)", "(12)", "(17)"},
        ),
        (["controllers.inmpc.H=1000"], {"(32)"}),
        (["limits.du_max=150000"], {"(21) bound"}),
        (["limits.du_max=50000"], {"(21)", "(21) bound"}),
        (["controllers.inmpc.dtau_max=null"], {"(21)", "(21) bound"}),
    ],
)
def test_breaking_conditions_and_applying_the_joint_fix(
    items: list[str], expected: set[str]
) -> None:
    """One fix for all the violated conditions, its --set items pasted back: every
    condition holds, the conditions that held before too."""
    scenario = load_scenario(PAPER, [*VALID, *items])
    report = check_scenario(scenario)
    assert violated(report) == expected
    fix = joint_fix(scenario, report)
    assert fix.change is not None and fix.change.verified, fix.why
    assert violated(check(*VALID, *items, *fix.change.sets())) == set()


def test_joint_fix_of_the_gains_is_the_closed_form_largest_pair() -> None:
    """kp = kd = 20 breaks (12) and (31): the fix lowers the gains alone, until one of
    them is tight (within the margin and the rounding)."""
    fix = joint_fix(load_scenario(PAPER, [*VALID, "auxiliary.kp=20", "auxiliary.kd=20"]))
    assert fix.change is not None
    assert set(fix.change.overrides) <= {"auxiliary.kp", "auxiliary.kd"}
    kp, kd = (fix.change.after.get(k, 20.0) for k in ("kp", "kd"))
    r12 = (kp + S2 * kd) * X0_NORM / (U_MAX / (S2 * B_PLUS))
    r31 = (S2 * kp + 2 * kd) * X0_NORM / 318.0  # VALID pins tau_max = 318
    assert 1 - 4e-3 <= max(r12, r31) <= 1


def test_the_paper_has_no_joint_fix_and_dt_would_have_to_shrink() -> None:
    """Section V's parameters: (21) and (32) cannot hold together within the bounds; at
    the dt the fix names, its keys satisfy every condition by hand."""
    fix = joint_fix(load_scenario(PAPER))
    assert not fix.holds and fix.change is None
    assert fix.why.startswith("(21) bound and (32) cannot hold together")
    # by hand: (32) needs H >= (d_bar + kp + kd + 1) |x0| / m, and then (21) bound needs
    # Lambda_F H delta b+ <= du_max <= 2 u_max: over every gain within the factor, far off
    grid = np.geomspace(KP / FACTOR, KP * FACTOR, 60)
    worst = min(
        S6
        * math.sqrt(3 * kp**2 + 3 * kd**2 + 2 * (kp * U_MAX / (S2 * B_PLUS * (kp + S2 * kd))) ** 2)
        * (D_BAR + kp + kd + 1)
        * X0_NORM
        / M_UNDERBAR
        * DELTA
        * B_PLUS
        for kp in grid
        for kd in grid
    )
    assert worst > 10 * 2 * U_MAX
    assert fix.dt is not None and fix.dt.verified and fix.dt_limit is not None
    after = fix.dt.after
    assert after["dt"] <= fix.dt_limit < DELTA
    assert all(
        holds_by_hand(
            after.get("kp", KP),
            after.get("kd", KD),
            after["H"],
            after["dtau_max"],
            TAU_MAX,
            after["du_max"],
            dt=after["dt"],
        ).values()
    )
    for key in ("kp", "kd", "dtau_max"):  # within the factor
        assert 1 / FACTOR <= after[key] / fix.dt.before[key] <= FACTOR * (1 + 1e-9)
    assert fix.u_max is None  # with the gains within the factor, no thrust limit helps


def test_a_small_rov_learns_that_21_and_32_cannot_hold_together() -> None:
    """The BlueROV2 with 20 N thrusters and du_max = 6 N at dt = 0.1 s: the H that (32)
    needs raises the left side of (21) past 2 u_max, and the fix says so."""
    scenario = load_scenario(
        str(CONFIGS / "bluerov2.yaml"),
        ["limits.u_max=20", "limits.u_min=null", "limits.du_max=6"],
    )
    fix = joint_fix(scenario)
    assert fix.change is None
    assert fix.why.startswith("(21) bound and (32) cannot hold together")
    assert "du_max <= 40 N" in fix.why
    assert fix.dt is not None and fix.dt.verified and fix.dt.after["dt"] < 0.01
    assert fix.dt.after["du_max"] <= 40.0


def test_a_scenario_that_holds_needs_no_fix() -> None:
    assert joint_fix(load_scenario(PAPER, VALID)) == Fix(holds=True)


def test_diagonal_gains_are_scaled_by_the_fix_keeping_their_shape() -> None:
    fix = joint_fix(load_scenario(PAPER, [*VALID, "auxiliary.kp=[10, 20, 16]"]))
    assert fix.change is not None and fix.change.verified
    kp = fix.change.overrides["auxiliary.kp"]
    assert isinstance(kp, list) and len(kp) == 3
    assert kp[0] / kp[1] == pytest.approx(0.5, rel=1e-3)
    assert max(kp) == fix.change.after["kp"]


def test_without_an_inmpc_entry_the_defaults_are_used() -> None:
    report = check("controllers=[{kind: pd}]")
    q = report.quantities
    assert q["tau_max"] == pytest.approx(U_MAX / B_PLUS, rel=1e-12)
    assert q["dtau_max"] == pytest.approx(DU_MAX / (2 * B_PLUS), rel=1e-12)
    assert q["H"] == 200.0
    assert any("no inmpc entry" in n for n in report.notes)
    assert not any("no inmpc entry" in c.meaning for c in report.conditions)
    # no entry to --set: the fix names the entry to add, and its keys are no overrides
    fix = joint_fix(load_scenario(PAPER, ["controllers=[{kind: pd}]"]), report)
    assert fix.dt is not None and fix.dt.entry is not None and "dtau_max" in fix.dt.entry
    assert not any(key.startswith("controllers") for key in fix.dt.overrides)
    assert fix.dt.verified


def test_diagonal_gains_use_their_largest_entry() -> None:
    report = check("auxiliary.kp=[5, 10, 8]", "auxiliary.kd=[10, 2, 3]")
    assert (report.quantities["kp"], report.quantities["kd"]) == (10.0, 10.0)
    assert [n for n in report.notes if "largest entries" in n]
    assert not any("largest entries" in c.meaning for c in report.conditions)
    assert report.quantities["roa_radius"] == pytest.approx(RHO, rel=1e-12)


def test_a_named_controller_must_be_an_inmpc_entry() -> None:
    scenario = load_scenario(PAPER)
    assert check_scenario(scenario, controller="inmpc").quantities["H"] == H
    with pytest.raises(ConfigError, match="no inmpc entry 'nmpc'"):
        check_scenario(scenario, controller="nmpc")


# --- a-posteriori checks of runs -------------------------------------------------------


def synthetic_run() -> Trajectory:
    """Five samples at the target: known increments, residuals, V and fallbacks."""
    K = 5
    u = np.zeros((K, 4))
    u[1, 0], u[2, 0], u[2, 1] = 50.0, 50.0, 120.0  # largest increment 120 N
    tau = np.column_stack([283.6 * np.arange(K), np.zeros(K), np.full(K, 58.0)])
    return Trajectory(
        name="synthetic",
        controller="inmpc",
        t=0.1 * np.arange(K + 1),
        x=np.zeros((K + 1, 6)),
        u=u,
        tau=tau,
        w=np.zeros((K, 3)),
        fallback=np.array([False, False, True, False, False]),
        solve_time=np.zeros(K),
        iterations=np.zeros(K, dtype=int),
        success=np.ones(K, dtype=bool),
        V=np.array([10.0, 9.0, 9.5, 8.0, 7.0, 6.0]),
        lyapunov_rate=np.array([-1.0, -2.0, 5.0, -0.5, 0.0]),
        lyapunov_rate_aux=np.zeros(K),
        target=np.zeros(3),
        config=load_scenario(PAPER).to_dict(),
    )


def test_check_runs_measures_increments_contraction_v_and_fallbacks() -> None:
    (row,) = check_runs([synthetic_run()])
    assert row.name == "synthetic" and row.kind == "inmpc"
    assert row.max_abs_du == 120.0 and row.du_max == 100.0 and not row.du_holds
    assert row.max_contraction_residual == 0.0  # the fallback step's 5 W is ignored
    assert row.contraction_holds
    assert not row.V_monotone and row.V_max_rise == pytest.approx(0.5)
    assert row.fallback_fraction == pytest.approx(0.2)
    # at x = 0: f = M^-1 tau, tau_a = 0
    assert row.max_f_inf == pytest.approx(4.0)
    assert row.max_tau_deviation == pytest.approx(4 * 283.6)


def test_check_runs_passes_a_clean_run() -> None:
    run = synthetic_run()
    clean = Trajectory(
        **{
            **run.__dict__,
            "u": np.zeros_like(run.u),
            "V": np.array([10.0, 9.0, 9.0 + 1e-10, 8.0, 7.0, 6.0]),
            "fallback": np.zeros(5, dtype=bool),
            "lyapunov_rate": np.full(5, -1.0),
        }
    )
    (row,) = check_runs([clean])
    assert row.du_holds and row.contraction_holds and row.V_monotone
    assert row.fallback_fraction == 0.0 and row.max_contraction_residual == -1.0
