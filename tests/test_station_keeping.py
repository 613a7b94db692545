"""Station keeping, the most basic DP task: every shipped scenario family started at rest
at its target (pushed, where the family has one, by its own disturbance) runs to the end,
is written, summarised and checked; the minimum-time bound is 0 and the metrics that divide
by it are not defined (NaN), never a ZeroDivisionError (issue 27)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from auvdp_cli.api import check_folder, read_runs, run_scenario
from auvdp_cli.cli.app import app
from auvdp_cli.cli.shipped import shipped
from auvdp_cli.scenario.load import load_scenario

SAMPLES = 5  # a few samples each: the fast tier


def at_target(path: Path, *overrides: str):
    """The shipped scenario started at rest at its target, for SAMPLES samples."""
    s = load_scenario(str(path), list(overrides))
    start = [*s.target, 0.0, 0.0, 0.0]
    return load_scenario(str(path), [*overrides, f"x0={start}", f"duration={SAMPLES * s.dt}"])


@pytest.mark.parametrize("name", sorted(shipped()))
def test_every_family_keeps_station_from_its_target(name: str) -> None:
    scenario = at_target(shipped()[name])
    runs = run_scenario(scenario)  # in memory; the files, the summary and check: below
    assert [r.name for r in runs] == [c.name for c in scenario.controllers]
    for r in runs:
        assert r.status == "ok", (name, r.name, r.status)
        assert r.metrics["time_bound"] == 0.0
        assert math.isnan(r.metrics["settling_ratio"])
        assert np.all(np.isfinite(r.u))


@pytest.mark.parametrize("name", ["paper", "current"])  # at rest, and pushed by a current
def test_station_keeping_runs_are_written_summarised_and_checked(name: str, tmp_path: Path) -> None:
    runs = run_scenario(at_target(shipped()[name]), tmp_path, plots=False)
    assert len(read_runs(tmp_path)) == len(runs) and (tmp_path / "summary.csv").exists()
    assert len(check_folder(tmp_path)) == len(runs)


@pytest.mark.parametrize("plots", [False, pytest.param(True, marks=pytest.mark.slow)])
def test_the_cli_runs_station_keeping(plots: bool, tmp_path: Path) -> None:
    """Through `auvdp run` (and its figures, in the slow tier): exit 0, no traceback."""
    path = shipped()["current"]
    args = ["run", str(path), "--out", str(tmp_path), "--set", "x0=[0, 0, 0, 0, 0, 0]"]
    done = CliRunner().invoke(
        app, [*args, "--set", "duration=0.5", *([] if plots else ["--no-plots"])]
    )
    assert done.exit_code == 0, done.output
    assert "Traceback" not in done.output
    assert "settling_ratio is not defined (NaN): the vehicle starts at rest" in done.output
    assert (tmp_path / "fig1_footprints.png").exists() == plots
