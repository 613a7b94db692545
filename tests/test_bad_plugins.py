"""Bad plug-ins get a clear message and lose nothing (issue 26).

A kind that names no controller, or an entry its spec refuses, stops ``auvdp run`` at load
with one line and exit 2. A controller whose step raises, returns the wrong shape, NaN or
inf, or never returns, ends its own run there with a status that names the controller, the
step and the problem; the samples up to that step are kept and written as a diverged run's
are, the traceback goes into the run's log file, and the other runs complete.

:class:`Flaky` is the plug-in, named ``tests.test_bad_plugins:Flaky`` in the scenarios.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pytest
import yaml
from pydantic import Field
from typer.testing import CliRunner, Result

from auvdp_cli.api import run_scenario
from auvdp_cli.cli.app import app
from auvdp_cli.control import Controller, StepInfo, StepInput
from auvdp_cli.model.vehicle import Vehicle
from auvdp_cli.scenario.controllers import ControllerSpec
from auvdp_cli.scenario.load import scenario_from_dict
from auvdp_cli.scenario.schema import Scenario
from auvdp_cli.scenario.values import NonNegative, Positive
from auvdp_cli.store.runs import read_runs

KIND = "tests.test_bad_plugins:Flaky"
DT, K = 0.1, 10  # 1 s of the smoke scenario's start


class FlakySpec(ControllerSpec):
    """A P law that fails its run from the sample time ``at`` on, as ``fault`` says."""

    kind: str = Field(description=f"`{KIND}`")
    gain: Positive = Field(20.0, description="thrust per metre and per m/s of error, N")
    fault: Literal["none", "build", "raise", "reset", "shape", "nan", "inf", "hang"] = Field(
        "none", description="how it fails"
    )
    at: NonNegative = Field(0.3, description="sample time from which it fails, s")


class Flaky(Controller):
    """u = -gain B+ (e_pose + e_velocity), until its fault."""

    Spec = FlakySpec

    def __init__(self, spec: FlakySpec, scenario: Scenario, vehicle: Vehicle) -> None:
        super().__init__(spec, scenario, vehicle)
        self.spec: FlakySpec = spec
        self.B_plus = np.linalg.pinv(vehicle.B_matrix)
        if spec.fault == "build":
            raise RuntimeError("no model to linearize")

    def reset(self) -> None:
        if self.spec.fault == "reset":
            raise RuntimeError("no warm start to forget")

    def step(self, inp: StepInput) -> tuple[np.ndarray, StepInfo]:
        u = -self.spec.gain * self.B_plus @ (inp.e[:3] + inp.e[3:])
        fault = self.spec.fault if inp.t >= self.spec.at - 1e-9 else "none"
        if fault == "raise":
            u = u * (1.0 / (inp.t - inp.t))  # ZeroDivisionError
        elif fault == "shape":
            u = u[:3]
        elif fault in ("nan", "inf"):
            u[1] = float(fault)
        elif fault == "hang":
            threading.Event().wait()  # never set: a step that never returns
        return u, StepInfo(solve_time=0.0, h=np.zeros(3))


def scenario_data(*entries: dict[str, Any], **keys: Any) -> dict[str, Any]:
    """The smoke scenario's start for 1 s, with pd and the given entries."""
    return {
        "name": "flaky",
        "duration": K * DT,
        "dt": DT,
        "x0": [-5.0, 5.0, -1.5708, 0.0, 0.0, 0.0],
        "controllers": [{"kind": "pd"}, *entries],
        **keys,
    }


def flaky(fault: str, name: str = "flaky", **keys: Any) -> dict[str, Any]:
    return {"kind": KIND, "name": name, "fault": fault, **keys}


def run(tmp_path: Path, *entries: dict[str, Any], **keys: Any) -> dict[str, Any]:
    """Run the scenario into tmp_path/out; the runs read back from their files, by name."""
    scenario = scenario_from_dict(scenario_data(*entries, **keys))
    run_scenario(scenario, tmp_path / "out", plots=False, force=True)
    return {r.name: r for r in read_runs(tmp_path / "out")}


@pytest.fixture(scope="module")
def healthy(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """Flaky without a fault, for the samples a failed run keeps."""
    return run(tmp_path_factory.mktemp("healthy"), flaky("none"))["flaky"]


CASES = {
    "raise": "failed: flaky.step raised ZeroDivisionError (float division by zero) at t=0.3 s",
    "shape": "failed: flaky.step returned shape (3,), expected (4,) at t=0.3 s",
    "nan": "failed: flaky.step returned NaN at t=0.3 s",
    "inf": "failed: flaky.step returned inf at t=0.3 s",
}


@pytest.mark.parametrize("fault", CASES)
def test_a_step_that_fails_ends_its_run_there_and_says_so(
    fault: str, tmp_path: Path, healthy: Any
) -> None:
    runs = run(tmp_path, flaky(fault))
    failed = runs["flaky"]
    assert failed.status == CASES[fault]
    assert len(failed.u) == 3 and len(failed.t) == 4  # the steps at t = 0, 0.1, 0.2
    assert np.array_equal(failed.x, healthy.x[:4]) and np.array_equal(failed.u, healthy.u[:3])
    assert failed.metrics["iae"] > 0  # measured over its samples, as a diverged run is
    assert runs["pd"].status == "ok" and len(runs["pd"].u) == K
    rows = (tmp_path / "out" / "summary.csv").read_text(encoding="utf-8")
    assert CASES[fault] in rows
    assert not (tmp_path / "out" / "pd.log").exists()


def test_the_log_holds_the_traceback_or_the_value_returned(tmp_path: Path) -> None:
    run(tmp_path, flaky("raise"), flaky("shape", "short"))
    raised = (tmp_path / "out" / "flaky.log").read_text(encoding="utf-8")
    assert raised.startswith(CASES["raise"] + "\n")
    assert "Traceback (most recent call last)" in raised
    assert "u = u * (1.0 / (inp.t - inp.t))" in raised and raised.rstrip().endswith("by zero")
    short = (tmp_path / "out" / "short.log").read_text(encoding="utf-8")
    assert short.startswith("failed: short.step returned shape (3,), expected (4,)")
    assert "short.step returned:\n(array([" in short


def test_a_rerun_that_ends_ok_removes_the_old_log(tmp_path: Path) -> None:
    run(tmp_path, flaky("raise"))
    assert (tmp_path / "out" / "flaky.log").exists()
    run(tmp_path, flaky("none"))
    assert not (tmp_path / "out" / "flaky.log").exists()


def test_a_reset_that_raises_fails_the_run_before_its_first_step(tmp_path: Path) -> None:
    failed = run(tmp_path, flaky("reset"))["flaky"]
    status = "failed: flaky.reset raised RuntimeError (no warm start to forget) at t=0 s"
    assert failed.status == status
    assert len(failed.t) == 1 and failed.u.shape == (0, 4)
    assert np.array_equal(failed.x, [scenario_data()["x0"]])


def test_a_run_without_a_step_is_measured_written_and_read_back(tmp_path: Path) -> None:
    failed = run(tmp_path, flaky("nan", at=0.0))["flaky"]
    assert failed.status == "failed: flaky.step returned NaN at t=0 s"
    assert failed.u.shape == (0, 4) and failed.du.shape == (0, 4)
    assert np.isnan(failed.metrics["solve_time_median"]) and failed.metrics["iae"] == 0.0
    pytest.importorskip("xarray")
    assert len(failed.to_pandas()) == 1 and failed.to_xarray().sizes["t_input"] == 0


def test_a_step_that_never_returns_times_out_and_the_others_complete(tmp_path: Path) -> None:
    runs = run(tmp_path, flaky("hang"), flaky("none", "after"), run_timeout=0.5)
    status = "timed out: the run of flaky reached run_timeout = 0.5 s at t=0.3 s, in flaky.step"
    assert runs["flaky"].status == status and len(runs["flaky"].u) == 3
    assert runs["pd"].status == runs["after"].status == "ok"
    assert len(runs["after"].u) == K
    log = (tmp_path / "out" / "flaky.log").read_text(encoding="utf-8")
    assert log.startswith(status) and "threading.Event().wait()" in log


def invoke(tmp_path: Path, *entries: dict[str, Any], plots: bool = False) -> Result:
    """``auvdp run`` of the scenario with the entries, into tmp_path/out."""
    path = tmp_path / "flaky.yaml"
    path.write_text(yaml.safe_dump(scenario_data(*entries)), encoding="utf-8")
    args = ["run", str(path), "--out", str(tmp_path / "out")]
    wide = {"COLUMNS": "400"}  # a status line is one line, however long
    return CliRunner().invoke(app, [*args, *([] if plots else ["--no-plots"])], env=wide)


def test_the_cli_prints_a_line_per_failed_run_and_no_traceback(tmp_path: Path) -> None:
    """A failed run ends the command as a diverged run does: exit 0, its status in a line
    under the table (here with its log file); no traceback anywhere."""
    result = invoke(tmp_path, flaky("raise"), flaky("nan", "early", at=0.0))
    assert result.exit_code == 0, result.output
    assert "Traceback" not in result.output and "ZeroDivisionError: " not in result.output
    out = tmp_path / "out"
    lines = [line for line in result.output.splitlines() if ": failed: " in line]
    assert lines == [
        f"flaky: {CASES['raise']}; log: {out / 'flaky.log'}",
        f"early: failed: early.step returned NaN at t=0 s; log: {out / 'early.log'}",
    ]
    assert {"pd.h5", "flaky.h5", "early.h5"} <= {p.name for p in out.iterdir()}


@pytest.mark.slow
def test_the_figures_draw_a_run_that_ended_before_its_first_step(tmp_path: Path) -> None:
    result = invoke(tmp_path, flaky("nan", at=0.0), plots=True)
    assert result.exit_code == 0, result.output
    written = {p.name for p in (tmp_path / "out").iterdir()}
    assert {"fig1_footprints.png", "fig2_states.png"} <= written


@pytest.mark.parametrize(
    ("kind", "problem"),
    [
        ("no_such_module_xyz:Thing", "no module 'no_such_module_xyz'"),
        ("tests.test_bad_plugins:Missing", "module 'tests.test_bad_plugins' has no 'Missing'"),
        ("subprocess:Popen", "subprocess:Popen is not an auvdp controller"),
        ("os:system", "os:system is not an auvdp controller"),
    ],
)
def test_a_kind_that_names_no_controller_stops_the_run_at_load(
    kind: str, problem: str, tmp_path: Path
) -> None:
    result = invoke(tmp_path, {"kind": kind, "name": "bad"})
    assert_refused_at_load(result, tmp_path, f"controllers.1: kind {kind!r}", problem)


def test_a_controller_that_cannot_be_built_stops_the_command_in_one_line(tmp_path: Path) -> None:
    """Its __init__ raises: exit 2, one error line naming the entry and the exception, no
    traceback; the runs before it (pd's) are written and stay."""
    result = invoke(tmp_path, flaky("build"))
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output
    (line,) = [line for line in result.output.splitlines() if line.startswith("error:")]
    assert line == (
        f"error: controllers.flaky: {KIND} could not be built: RuntimeError: no model to linearize"
    )
    assert (tmp_path / "out" / "pd.h5").exists()


def test_an_entry_its_spec_refuses_stops_the_run_at_load(tmp_path: Path) -> None:
    result = invoke(tmp_path, flaky("none", gain=-1.0))
    assert_refused_at_load(result, tmp_path, "controllers.1.gain", "greater than 0")


def assert_refused_at_load(result: Result, tmp_path: Path, *messages: str) -> None:
    """Exit 2, one error line naming the entry and the problem, no traceback, no run."""
    assert result.exit_code == 2, result.output
    (line,) = result.output.strip().splitlines()
    assert line.startswith(f"error: {tmp_path / 'flaky.yaml'}: ")
    assert all(m in line for m in messages), line
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())
