"""What `auvdp run` says of the increment bound: the cost of the failing conditions before
the runs, and after them what each run of (19) did with du_max against what (21) guarantees
(a warning when it exceeded du_max, a note when it kept it unguaranteed)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from typer.testing import CliRunner

from auvdp_cli.analysis import verdicts
from auvdp_cli.api import load_scenario, run_controller
from auvdp_cli.cli.app import app

SMOKE = Path(__file__).resolve().parents[1] / "configs" / "smoke.yaml"


@pytest.fixture(scope="module")
def smoke():
    """The smoke scenario, 1 s, and its inmpc and pd runs (no du_max exceeded)."""
    scenario = load_scenario(SMOKE, ["duration=1"])
    return scenario, [run_controller(scenario, name, bound=False) for name in ("pd", "inmpc")]


def exceeding(run, over: int, largest: float):
    return dataclasses.replace(
        run, metrics={**run.metrics, "du_violations": over, "max_abs_du": largest}
    )


def test_an_inmpc_run_that_kept_du_max_without_21_gets_a_note(smoke) -> None:
    scenario, runs = smoke
    assert verdicts.condition_flags(scenario, "inmpc")["holds_21"] == 0  # Section V's (21)
    inmpc = runs[1]
    assert inmpc.metrics["du_violations"] == 0
    ((warning, line),) = verdicts.increment_verdicts(scenario, runs)  # none for pd
    assert not warning
    assert line.startswith("inmpc kept every increment within du_max = 100 N (largest ")
    assert "(21) does not hold for this scenario: nothing guaranteed it" in line


def test_an_inmpc_run_that_exceeded_du_max_gets_a_warning_with_counts(smoke) -> None:
    scenario, (pd, inmpc) = smoke
    over = exceeding(inmpc, 104, 127.4)
    ((warning, line),) = verdicts.increment_verdicts(scenario, [pd, over])
    assert warning
    assert line == (
        f"inmpc exceeded du_max = 100 N at 104 of {len(inmpc.du)} increments (largest 127 N): "
        "(21) does not hold for this scenario, so (19) does not guarantee it"
    )


def test_with_21_holding_a_kept_bound_is_silent_and_a_broken_one_says_why(
    smoke, monkeypatch: pytest.MonkeyPatch
) -> None:
    scenario, (pd, inmpc) = smoke
    monkeypatch.setattr(verdicts, "condition_flags", lambda s, name: {"holds_21": 1})
    assert verdicts.increment_verdicts(scenario, [pd, inmpc]) == []
    ((warning, line),) = verdicts.increment_verdicts(scenario, [exceeding(inmpc, 3, 101)])
    assert warning and "(21) holds, but Theorem 2 assumes the nominal model" in line


def test_a_failed_run_and_other_kinds_get_no_verdict(smoke) -> None:
    scenario, (pd, inmpc) = smoke
    failed = dataclasses.replace(exceeding(inmpc, 5, 200.0), status="failed")
    assert verdicts.increment_verdicts(scenario, [pd, failed]) == []
    assert verdicts.increment_verdicts(scenario.only(["pd"]), [pd]) == []


def test_consequences_name_each_cost_once() -> None:
    text = verdicts.consequences(["(21)", "(21) bound", "(31)", "(32)"])
    assert text == (
        "the increment bound of Theorem 2 is not guaranteed; "
        "the feasibility of (19) and Theorem 4 are not guaranteed"
    )
    assert verdicts.consequences(["(21) bound"]) == verdicts.CONSEQUENCE["(21) bound"]


def test_run_says_what_the_conditions_cost_and_what_inmpc_did(tmp_path: Path) -> None:
    args = [str(SMOKE), "--set", "duration=0.3", "--no-plots", "--out", str(tmp_path)]
    result = CliRunner().invoke(app, ["run", *args])
    assert result.exit_code == 0, result.output
    lines = result.stderr.splitlines()
    (warning,) = [line for line in lines if line.startswith("warning:")]
    assert "do not hold, so the increment bound of Theorem 2 is not guaranteed" in warning
    (note,) = [line for line in lines if line.startswith("note: inmpc kept")]
    assert "du_max = 100 N" in note


def test_without_an_inmpc_entry_the_conditions_of_19_are_not_warned_of(tmp_path: Path) -> None:
    args = [str(SMOKE), "--set", "duration=0.3", "--only", "nmpc", "--no-plots"]
    result = CliRunner().invoke(app, ["run", *args, "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert "warning" not in result.stderr  # (12), (17) hold; (21), (32) concern (19) alone
    assert "note: " not in result.stderr


def test_a_sweeps_warning_checks_a_point_where_the_conditions_fail() -> None:
    """Not the base scenario: the point's own axis values, after the user's --set."""
    from auvdp_cli import api

    scenario = load_scenario(SMOKE, ["duration=0.3"]).only(["inmpc"])
    assert api.first_failing_point(scenario, ["controllers.inmpc.H=150,5000"]) == [
        "controllers.inmpc.H=150"
    ]
