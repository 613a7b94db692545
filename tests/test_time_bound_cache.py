"""The minimum-time reference of the run metrics is solved once per distinct problem and
kept on disk: every input of the solve changes the key, nothing else does, and a value from
the cache is the value the solve gives."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from auvdp_cli.analysis import disk_cache, time_bound
from auvdp_cli.analysis.minimum_time import minimum_time
from auvdp_cli.errors import AuvdpWarning
from auvdp_cli.model.plant import plant_vehicle
from auvdp_cli.scenario.load import load_scenario
from tests.conftest import CONFIGS

SMOKE = CONFIGS / "smoke.yaml"


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty cache folder, and no value in this process's memory."""
    monkeypatch.setenv("AUVDP_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(disk_cache, "_MEMORY", {})
    return tmp_path


def key(*overrides: str) -> str:
    return time_bound.time_bound_key(load_scenario(SMOKE, list(overrides)))


@pytest.mark.parametrize(
    "override",
    [
        "x0.0=-4",
        "x0.5=0.1",
        "target=[0, 0, 0.5]",
        "dt=0.05",
        "auxiliary.kp=5",
        "auxiliary.kd=[10, 10, 5]",
        "limits.u_max=400",
        "limits.u_min=[-300, -300, -300, -300]",
        "plant.substeps=10",
        "plant.mismatch.M=1.2",
        "plant.mismatch.B=[1, 0.5, 1, 1]",
        "vehicle.mass=[300, 600, 30]",
        "vehicle.quadratic_damping=[200, 500, 70]",
        "vehicle.preset=bluerov2-heavy",
    ],
)
def test_every_input_of_the_solve_changes_the_key(override: str) -> None:
    assert key(override) != key()


@pytest.mark.parametrize(
    "override",
    [
        "name=other",
        "duration=10",
        "limits.du_max=50",
        "auxiliary.ki=0.5",
        "controllers.inmpc.H=150",
        "controllers.nmpc.horizon=10",
        "disturbance.constant=[10, 0, 0]",
        "measurement.noise_std=[0.1, 0, 0, 0, 0, 0]",
        "faults=[{thruster: 1, start: 1.0, capacity: 0.5}]",
        "metrics.settle_position=0.2",
    ],
)
def test_what_the_solve_does_not_read_leaves_the_key(override: str) -> None:
    assert key(override) == key()


def test_the_code_and_the_casadi_version_are_in_the_key(monkeypatch: pytest.MonkeyPatch) -> None:
    before = key()
    monkeypatch.setattr(disk_cache, "source_hash", lambda *modules: "edited")
    assert key() != before
    inputs = time_bound._bound_inputs(time_bound.bound_problem(load_scenario(SMOKE)))
    assert set(inputs) == {"problem", "casadi", "code"}


def test_a_value_is_computed_once_then_read_back(cache: Path) -> None:
    calls: list[int] = []

    def compute() -> float:
        calls.append(1)
        return 0.1 + 0.2  # not a round number: the file must keep every bit

    inputs = {"a": 1}
    assert disk_cache.number("kind", inputs, compute) == 0.1 + 0.2
    (file,) = (cache / "kind").glob("*.json")
    assert json.loads(file.read_text())["value"] == 0.1 + 0.2
    disk_cache._MEMORY.clear()  # a new process
    assert disk_cache.number("kind", inputs, compute) == 0.1 + 0.2
    assert len(calls) == 1
    assert disk_cache.number("kind", {"a": 2}, lambda: 7.0) == 7.0  # other inputs, other file
    assert len(list((cache / "kind").glob("*.json"))) == 2


def test_nan_is_kept_and_a_damaged_file_is_computed_again(cache: Path) -> None:
    assert math.isnan(disk_cache.number("kind", {"a": 1}, lambda: float("nan")))
    disk_cache._MEMORY.clear()
    assert math.isnan(disk_cache.number("kind", {"a": 1}, lambda: 1.0))  # from the file
    disk_cache.path("kind", {"a": 1}).write_text("{not json", encoding="utf-8")
    disk_cache._MEMORY.clear()
    assert disk_cache.number("kind", {"a": 1}, lambda: 2.0) == 2.0
    disk_cache._MEMORY.clear()
    assert disk_cache.number("kind", {"a": 1}, lambda: 3.0) == 2.0  # and written again


def test_a_cache_folder_that_cannot_be_used_still_gives_the_value(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """AUVDP_CACHE_DIR below a file: one warning, and the value is kept for the rest of the
    process in its temporary cache folder (tests/test_cache.py tests that folder)."""
    blocked = tmp_path / "file"
    blocked.write_text("", encoding="utf-8")
    monkeypatch.setenv("AUVDP_CACHE_DIR", str(blocked / "below-a-file"))
    monkeypatch.setattr(disk_cache, "_MEMORY", {})
    inputs = {"a": str(tmp_path)}  # the temporary folder is the process's: inputs of its own
    with pytest.warns(AuvdpWarning, match="below-a-file cannot be used"):
        assert disk_cache.number("kind", inputs, lambda: 4.0) == 4.0
    assert disk_cache.path("kind", inputs).is_file()
    disk_cache._MEMORY.clear()
    assert disk_cache.number("kind", inputs, lambda: 5.0) == 4.0  # read back from it


def test_a_value_that_cannot_be_written_is_still_given(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A folder in the way of the file (as a full disk would refuse it): not kept, given."""
    monkeypatch.setenv("AUVDP_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(disk_cache, "_MEMORY", {})
    disk_cache.path("kind", {"a": 1}).mkdir(parents=True)
    (disk_cache.path("kind", {"a": 1}) / "kept").write_text("", encoding="utf-8")
    assert disk_cache.number("kind", {"a": 1}, lambda: 4.0) == 4.0


@pytest.mark.slow
def test_the_cached_bound_is_the_solved_bound_bit_for_bit(
    cache: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    scenario = load_scenario(SMOKE, ["limits.du_max=50", "controllers.inmpc.H=150"])
    solved = minimum_time(scenario, plant_vehicle(scenario))  # the full scenario, no cache
    first = time_bound.time_bound(scenario)
    assert first == solved and 3 < first < 4
    disk_cache._MEMORY.clear()

    def unsolvable(*args: object, **kwargs: object) -> float:
        raise AssertionError("solved again")

    monkeypatch.setattr("auvdp_cli.analysis.minimum_time.minimum_time", unsolvable)
    assert time_bound.time_bound(scenario) == solved  # from the file
    assert time_bound.time_bound(load_scenario(SMOKE)) == solved  # du_max and H: same problem
