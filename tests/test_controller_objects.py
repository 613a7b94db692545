"""Controller objects beside a scenario's entries (issue 26), as from a notebook:
``run_scenario(scenario, controllers=[obj])`` runs a controller its caller built, with no
entry of its own in the scenario; its run logs the scenario with the object's own entry,
which loads (and reruns) again, and its files read back.

:class:`Drift` is the caller's controller; its spec's kind, ``drift``, names no installed
kind, so the run logs the kind as ``tests.test_controller_objects:Drift``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pydantic import Field

from auvdp_cli.api import load_scenario, read_run, run_controller, run_scenario
from auvdp_cli.control import Controller, StepInfo, StepInput
from auvdp_cli.errors import ConfigError
from auvdp_cli.model.vehicle import Vehicle, vehicle_of
from auvdp_cli.scenario.controllers import ControllerSpec
from auvdp_cli.scenario.load import scenario_from_dict
from auvdp_cli.scenario.schema import Scenario
from auvdp_cli.store.runs import folder_order
from tests.conftest import CONFIGS

HERE = "tests.test_controller_objects:Drift"


class DriftSpec(ControllerSpec):
    """A proportional law on the pose error alone."""

    kind: str = Field(description="`drift`, or `tests.test_controller_objects:Drift`")
    kp: float = Field(5.0, description="thrust per metre of error, N")


class Drift(Controller):
    """u = -kp B+ e_pose: it drifts towards the target, and overshoots."""

    Spec = DriftSpec

    def __init__(self, spec: DriftSpec, scenario: Scenario, vehicle: Vehicle) -> None:
        super().__init__(spec, scenario, vehicle)
        self.gain = -spec.kp * np.linalg.pinv(vehicle.B_matrix)

    def step(self, inp: StepInput) -> tuple[np.ndarray, StepInfo]:
        return self.gain @ inp.e[:3], StepInfo(solve_time=0.0, h=np.zeros(3))


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return load_scenario(CONFIGS / "smoke.yaml", ["duration=1.0"]).only(["pd"])


def drift(scenario: Scenario, name: str = "mine", kind: str = "drift") -> Drift:
    return Drift(DriftSpec(kind=kind, name=name, kp=7.0), scenario, vehicle_of(scenario))


def test_an_object_runs_beside_the_entries_and_its_files_read_back(
    scenario: Scenario, tmp_path: Path
) -> None:
    runs = run_scenario(scenario, tmp_path, controllers=[drift(scenario)], plots=False)
    assert [(r.name, r.status) for r in runs] == [("pd", "ok"), ("mine", "ok")]
    assert folder_order(tmp_path) == ["pd", "mine"]  # summary.csv, as drawn
    stored = read_run(tmp_path / "mine.h5")
    assert stored.controller == HERE and np.array_equal(stored.u, runs[1].u)
    assert stored.config["controllers"] == [{"kind": HERE, "name": "mine", "kp": 7.0}]
    rest = {k: v for k, v in stored.config.items() if k != "controllers"}
    assert rest == {k: v for k, v in scenario.to_dict().items() if k != "controllers"}
    again = run_controller(scenario_from_dict(stored.config), "mine", bound=False)
    assert np.array_equal(again.x, stored.x)  # the logged scenario runs it again
    pytest.importorskip("xarray")
    assert stored.to_pandas().attrs["controller"] == HERE
    assert stored.to_xarray().sizes["t_input"] == len(stored.u)


def test_an_object_whose_kind_finds_its_class_logs_that_kind(scenario: Scenario) -> None:
    run = run_controller(scenario, drift(scenario, kind=HERE))
    assert run.config["controllers"][0]["kind"] == HERE and "time_bound" in run.metrics


def test_an_object_runs_as_often_as_asked(scenario: Scenario) -> None:
    obj = drift(scenario)
    first, second = (run_controller(scenario, obj, bound=False) for _ in range(2))
    assert np.array_equal(first.x, second.x)


def test_names_stay_unique_among_entries_and_objects(scenario: Scenario, tmp_path: Path) -> None:
    objects = [drift(scenario, "pd"), drift(scenario), drift(scenario), "mine"]
    with pytest.raises(ConfigError) as refused:
        run_scenario(scenario, tmp_path / "out", controllers=objects)  # type: ignore[list-item]
    assert str(refused.value).splitlines() == [
        "run_scenario: controllers[0]: the name 'pd' is taken by an entry of the scenario "
        "(give its spec another name)",
        "run_scenario: controllers[2]: the name 'mine' is taken by another object (give its "
        "spec another name)",
        "run_scenario: controllers[3]: expected a Controller with a ControllerSpec, got str",
    ]
    assert not (tmp_path / "out").exists()  # refused before anything ran


def test_an_object_whose_class_cannot_be_found_again_is_refused_before_it_runs(
    scenario: Scenario,
) -> None:
    Hidden = type("Hidden", (Drift,), {"__qualname__": "nowhere.Hidden"})
    obj = Hidden(DriftSpec(kind="drift", name="hidden"), scenario, vehicle_of(scenario))
    with pytest.raises(ConfigError) as refused:
        run_scenario(scenario, controllers=[obj])
    assert str(refused.value) == (
        "run_scenario: controllers.1: kind 'tests.test_controller_objects:nowhere.Hidden': "
        "module 'tests.test_controller_objects' has no 'nowhere.Hidden'"
    )
