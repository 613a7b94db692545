"""`auvdp check`: the report on the terminal and as JSON, and the warnings of `run`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from auvdp_cli.analysis.conditions import check_scenario
from auvdp_cli.cli.app import app
from auvdp_cli.scenario.load import load_scenario
from tests.conftest import CONFIGS

runner = CliRunner()
PAPER = str(CONFIGS / "paper.yaml")
SMOKE = str(CONFIGS / "smoke.yaml")


def test_check_json_names_every_condition_and_exits_zero_when_some_fail() -> None:
    result = runner.invoke(app, ["check", PAPER, "--json"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    eqs = {c["eq"]: c for c in report["conditions"]}
    assert {"(11)", "(12)", "(17)", "(21)", "(31)", "(32)"} <= set(eqs)
    assert eqs["(11)"]["holds"] and eqs["(12)"]["holds"] and eqs["(31)"]["holds"]
    assert not eqs["(21)"]["holds"] and not eqs["(32)"]["holds"]
    fix = report["fix"]  # the joint fix: none for the tuned keys; dt would have to shrink
    assert fix["change"] is None and 0 < fix["dt_limit"] < 0.1
    assert fix["dt"]["verified"] and "dt=" + str(fix["dt"]["after"]["dt"]) in fix["dt"]["sets"]
    assert fix["dt"]["after"]["du_max"] <= 2 * report["quantities"]["u_max"]
    for c in report["conditions"]:
        assert c["holds"] == (c["lhs"] <= c["rhs"] * (1 + 1e-9))
    b_plus = (
        np.abs(
            np.linalg.pinv(
                np.array(
                    [
                        [0.7974, 0.8643, 0.8127, 0.8270],
                        [0.6032, 0.5029, -0.5824, -0.5610],
                        [0.2945, -0.3302, -0.2847, 0.3505],
                    ]
                )
            )
        )
        .sum(axis=1)
        .max()
    )
    assert (
        report["quantities"]["b_plus"] == np.float64(b_plus).item()
        or abs(report["quantities"]["b_plus"] - b_plus) < 1e-12
    )


@pytest.mark.slow
def test_check_applies_overrides_and_bound_adds_minimum_times() -> None:
    result = runner.invoke(
        app, ["check", PAPER, "--json", "--bound", "--set", "controllers.inmpc.H=1600"]
    )
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert {c["eq"]: c for c in report["conditions"]}["(32)"]["holds"]
    bound = report["bound"]
    assert 0 < bound["minimum_time"] <= bound["minimum_time_with_increments"] < 28.7


def test_check_table_and_bad_input() -> None:
    result = runner.invoke(app, ["check", PAPER])
    assert result.exit_code == 0 and "(21)" in result.output and "NO" in result.output
    # one joint fix below the table, not a suggestion per row
    assert result.output.count("no joint fix") == 1 and "→" not in result.output
    assert "(21) bound and (32) cannot hold together" in result.output
    (line,) = [ln for ln in result.output.splitlines() if "--set dt=" in ln]  # one line to paste
    assert {"--set auxiliary.kp=1", "--set limits.du_max=998"} <= set(
        " ".join(p) for p in zip(line.split()[::2], line.split()[1::2], strict=True)
    )
    assert "the weights Q, R, P and R_delta enter no condition" in result.output
    bad = runner.invoke(app, ["check", PAPER, "--set", "auxiliary.kpp=1"])
    assert bad.exit_code == 2 and "did you mean 'kp'" in bad.output


def test_check_of_a_run_folder_measures_the_runs(tmp_path: Path) -> None:
    short = ["--set", "duration=0.5"]  # 5 steps: nmpc's first increment already breaks du_max
    ran = runner.invoke(app, ["run", SMOKE, "--out", str(tmp_path), "--no-plots", *short])
    assert ran.exit_code == 0, ran.output
    warnings = [line for line in ran.stderr.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and "(21)" in warnings[0]  # run warns before running, once
    result = runner.invoke(app, ["check", str(tmp_path), "--json"])
    listed = json.loads(result.stdout)
    assert [r["name"] for r in listed] == ["pd", "nmpc", "inmpc"]  # the scenario's order
    rows = {r["name"]: r for r in listed}
    assert rows["inmpc"]["du_holds"] and not rows["nmpc"]["du_holds"]
    assert all(r["contraction_holds"] for r in rows.values())
    assert rows["pd"]["V_monotone"] and rows["pd"]["fallback_fraction"] == 0.0
    # the table: the same order, and the measured sides of (19d), (19e) and V's rise
    table = runner.invoke(app, ["check", str(tmp_path)], env={"COLUMNS": "80"}).stdout
    lines = table.splitlines()
    header = next(ln for ln in lines if ln.startswith("run"))
    assert header.split() == [
        "run",
        "max|Δu|",
        "(18)",
        "resid",
        "(4d)",
        "V↓",
        "V",
        "rise",
        "max|f|",
        "|τ-h|",
        "rows",
        "fb",
    ]
    names = [ln.split()[0] for ln in lines if ln.split() and ln.split()[0] in rows]
    assert names == ["pd", "nmpc", "inmpc"]
    inmpc = next(ln for ln in lines if ln.startswith("inmpc")).split()
    assert float(inmpc[7]) == pytest.approx(rows["inmpc"]["max_f_inf"], rel=0.01)
    assert float(inmpc[8]) == pytest.approx(rows["inmpc"]["max_tau_deviation"], rel=0.01)
    assert all(len(ln) <= 80 for ln in lines)
    legend = " ".join(table.split())
    assert "the measured side of (19d)" in legend and "du_max = 100 N" in legend


def test_the_asymmetric_limits_note_is_printed_once() -> None:
    """bluerov2.yaml's T200 box is asymmetric: one note below the table, in no meaning."""
    result = runner.invoke(app, ["check", str(CONFIGS / "bluerov2.yaml")])
    assert result.exit_code == 0, result.output
    assert result.output.count("not one symmetric box") == 1
    report = check_scenario(load_scenario(CONFIGS / "bluerov2.yaml"))
    assert [n for n in report.notes if "inner symmetric box" in n]
    assert not any("symmetric box" in c.meaning for c in report.conditions)
