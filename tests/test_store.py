"""Tests of :mod:`auvdp_cli.store.runs`: the ``auvdp-run/3`` HDF5 format written today
(``tests/test_golden_run_file.py`` reads ``auvdp-run/1``, ``tests/test_run_format_v2.py``
the dimensions and attributes of ``auvdp-run/2``, and what ``/3`` changed)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from auvdp_cli import __version__
from auvdp_cli.api import run_controller
from auvdp_cli.errors import StoreError
from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.model.lyapunov import AuxiliaryLaw
from auvdp_cli.model.vehicle import FALCON
from auvdp_cli.scenario.load import load_scenario, scenario_from_dict
from auvdp_cli.scenario.schema import Scenario
from auvdp_cli.store.runs import FORMAT, read_run, read_runs, run_files, write_run
from tests.conftest import CONFIGS

SMOKE = CONFIGS / "smoke.yaml"
K = 10  # duration 1.0 s at dt 0.1 s


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return load_scenario(SMOKE, ["duration=1.0"])


@pytest.fixture(scope="module")
def traj(scenario: Scenario) -> Trajectory:
    """A real closed-loop run of the PD law."""
    return run_controller(scenario, "pd")


@pytest.fixture(scope="module")
def inmpc(scenario: Scenario) -> Trajectory:
    return run_controller(scenario, "inmpc")


def same_metrics(a: dict[str, float], b: dict[str, float]) -> None:
    assert sorted(a) == sorted(b)
    for key in a:
        assert type(a[key]) is type(b[key]), key
        if isinstance(a[key], float) and math.isnan(a[key]):
            assert math.isnan(b[key]), key
        else:
            assert a[key] == b[key], key


def assert_same_run(a: Trajectory, b: Trajectory) -> None:
    for field in dataclasses.fields(Trajectory):
        x, y = getattr(a, field.name), getattr(b, field.name)
        if isinstance(x, np.ndarray):
            assert isinstance(y, np.ndarray), field.name
            assert x.dtype == y.dtype, field.name
            assert x.shape == y.shape, field.name
            np.testing.assert_array_equal(x, y, err_msg=field.name)
        elif field.name == "metrics":
            same_metrics(x, y)
        else:
            assert x == y, field.name


def test_fixture_is_a_real_run(traj: Trajectory) -> None:
    assert traj.status == "ok"
    assert traj.t.shape == (K + 1,)
    assert np.ptp(traj.x[:, 0]) > 0  # the vehicle moved
    assert traj.metrics["fallbacks"] == 0
    assert math.isnan(traj.metrics["settling_time"])  # 1 s is not enough to settle


def test_round_trip_is_exact(traj: Trajectory, tmp_path: Path) -> None:
    path = write_run(traj, tmp_path / "pd.h5")
    assert path == tmp_path / "pd.h5"
    assert_same_run(traj, read_run(path))


def test_round_trip_of_an_nmpc_run(inmpc: Trajectory, tmp_path: Path) -> None:
    back = read_run(write_run(inmpc, tmp_path / "inmpc.h5"))
    assert_same_run(inmpc, back)
    assert back.iterations.dtype.kind == "i" and back.iterations.max() > 0
    assert back.solve_time.max() > 0


def test_file_layout(traj: Trajectory, scenario: Scenario, tmp_path: Path) -> None:
    path = write_run(traj, tmp_path / "pd.h5")
    with h5py.File(path, "r") as f:
        assert f.attrs["format"] == FORMAT == "auvdp-run/3"
        # u is the thrusts alone: the state's velocities by name (auvdp-run/2: u v r)
        assert f["state"].asstr()[()].tolist() == ["x", "y", "psi", "surge", "sway", "yaw_rate"]
        assert f["x"].attrs["columns"] == "x, y, psi, surge, sway, yaw_rate"
        assert f.attrs["controller"] == "pd"
        assert f.attrs["name"] == "pd"
        assert f.attrs["status"] == "ok"
        assert f.attrs["auvdp_version"] == __version__
        config = yaml.safe_load(f.attrs["config"])
        assert scenario_from_dict(config) == scenario.only(["pd"])
        assert config == traj.config

        for key in ("t", "V"):  # along t: K+1
            assert f[key].shape == (K + 1,), key
        per_step = ("fallback", "solve_time", "iterations", "success", "backend")
        for key in (*per_step, "lyapunov_rate", "lyapunov_rate_aux"):  # along t_input: K
            assert f[key].shape == (K,), key
        assert f["x"].shape == (K + 1, 6) and f["target"].shape == (3,)
        assert f["u"].shape == (K, 4) and f["du"].shape == (K - 1, 4)
        assert f["tau"].shape == f["w"].shape == (K, 3)
        np.testing.assert_allclose(f["t"][()], 0.1 * np.arange(K + 1), rtol=0, atol=1e-12)
        np.testing.assert_array_equal(f["x"][0], scenario.x0)
        u = f["u"][()]
        np.testing.assert_allclose(f["tau"][()], u @ FALCON.B_matrix.T, rtol=1e-12, atol=1e-9)
        np.testing.assert_array_equal(f["w"][()], np.zeros((K, 3)))
        assert f["fallback"].dtype == np.uint8  # flags as 0/1, for MATLAB's h5read
        assert f["success"].dtype == np.uint8
        assert not f["fallback"][()].any()
        assert f["success"][()].all()
        np.testing.assert_array_equal(f["du"][()], np.diff(u, axis=0))
        np.testing.assert_array_equal(f["iterations"][()], np.zeros(K))  # PD law
        np.testing.assert_array_equal(f["target"][()], [0.0, 0.0, 0.0])

        assert isinstance(f["metrics"], h5py.Group)
        stored = dict(f["metrics"].attrs)
        assert sorted(stored) == sorted(traj.metrics)
        assert stored["max_abs_u"] == traj.metrics["max_abs_u"]
        assert stored["fallbacks"] == 0


def test_config_in_file_is_the_run_scenario(inmpc: Trajectory, tmp_path: Path) -> None:
    path = write_run(inmpc, tmp_path / "x.h5")
    with h5py.File(path, "r") as f:
        config = yaml.safe_load(f.attrs["config"])
    restored = scenario_from_dict(config)
    assert [c.name for c in restored.controllers] == ["inmpc"]
    assert restored.duration == 1.0
    assert restored.limits.du_max == 100.0


def test_no_temporary_file_is_left(traj: Trajectory, tmp_path: Path) -> None:
    write_run(traj, tmp_path / "a" / "pd.h5")  # creates the folder
    write_run(traj, tmp_path / "a" / "pd.h5")  # and replaces the file
    assert [p.name for p in (tmp_path / "a").iterdir()] == ["pd.h5"]


def test_failed_write_leaves_nothing(traj: Trajectory, tmp_path: Path) -> None:
    bad = dataclasses.replace(traj, metrics={"broken": {"not": "a scalar"}})  # type: ignore[dict-item]
    with pytest.raises(TypeError):
        write_run(bad, tmp_path / "pd.h5")
    assert list(tmp_path.iterdir()) == []


def test_failed_write_keeps_the_previous_file(traj: Trajectory, tmp_path: Path) -> None:
    path = write_run(traj, tmp_path / "pd.h5")
    before = path.read_bytes()
    bad = dataclasses.replace(traj, metrics={"broken": {"not": "a scalar"}})  # type: ignore[dict-item]
    with pytest.raises(TypeError):
        write_run(bad, path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["pd.h5"]


def test_read_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope.h5"
    with pytest.raises(StoreError) as info:
        read_run(path)
    assert str(info.value) == f"{path}: no such file"


def test_read_non_hdf5_file(tmp_path: Path) -> None:
    path = tmp_path / "text.h5"
    path.write_text("not hdf5\n", encoding="utf-8")
    with pytest.raises(StoreError) as info:
        read_run(path)
    assert str(info.value).startswith(f"{path}: cannot read the run file")


def test_read_truncated_file(traj: Trajectory, tmp_path: Path) -> None:
    path = write_run(traj, tmp_path / "pd.h5")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(StoreError):
        read_run(path)


@pytest.mark.parametrize("attrs", [{}, {"format": "auvdp-run/0"}, {"format": "other"}])
def test_read_hdf5_of_another_format(tmp_path: Path, attrs: dict[str, str]) -> None:
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as f:
        f.create_dataset("t", data=np.arange(3.0))
        f.attrs.update(attrs)
    with pytest.raises(StoreError) as info:
        read_run(path)
    if attrs.get("format", "").startswith("auvdp-run/"):
        assert str(info.value) == (
            f"{path}: run file format 'auvdp-run/0': this auvdp {__version__} reads "
            "'auvdp-run/1', 'auvdp-run/2' or 'auvdp-run/3'"
        )
    else:
        assert str(info.value) == (
            f"{path}: not an auvdp run file (format 'auvdp-run/1', 'auvdp-run/2' or "
            "'auvdp-run/3' expected)"
        )


def test_read_run_file_missing_a_dataset(traj: Trajectory, tmp_path: Path) -> None:
    path = write_run(traj, tmp_path / "pd.h5")
    with h5py.File(path, "a") as f:
        del f["solve_time"]
    with pytest.raises(StoreError) as info:
        read_run(path)
    assert str(info.value).startswith(f"{path}: cannot read the run file")


def test_run_files_and_read_runs(traj: Trajectory, inmpc: Trajectory, tmp_path: Path) -> None:
    write_run(inmpc, tmp_path / "inmpc.h5")
    write_run(traj, tmp_path / "pd.h5")
    (tmp_path / ".pd.h5.123.tmp").write_bytes(b"")
    (tmp_path / ".hidden.h5").write_bytes(b"")
    (tmp_path / "notes.txt").write_text("x", encoding="utf-8")
    (tmp_path / "sub").mkdir()
    write_run(traj, tmp_path / "sub" / "deep.h5")
    assert [p.name for p in run_files(tmp_path)] == ["inmpc.h5", "pd.h5"]
    runs = read_runs(tmp_path)
    assert [r.name for r in runs] == ["inmpc", "pd"]
    assert_same_run(runs[0], inmpc)
    assert run_files(tmp_path / "empty-does-not-exist") == []


def test_each_step_logs_its_h_and_backend(
    traj: Trajectory, inmpc: Trajectory, tmp_path: Path
) -> None:
    """The per-step record of what produced the command, written and read back."""
    K = len(inmpc.u)
    write_run(inmpc, tmp_path / "inmpc.h5")
    with h5py.File(tmp_path / "inmpc.h5") as f:
        assert f["h"].shape == (K, 3)
        assert list(f["backend"].asstr()[()]) == list(inmpc.backend)
        assert "rescue" not in f  # retired: no rescue solver
    back = read_run(tmp_path / "inmpc.h5")
    np.testing.assert_array_equal(back.h, inmpc.h)
    np.testing.assert_array_equal(back.backend, inmpc.backend)
    assert set(inmpc.backend) <= {"sqp", "fallback"}
    assert np.all((inmpc.backend == "fallback") == inmpc.fallback)
    assert set(traj.backend) == {"closed-form"}
    # the contraction's right-hand side is the rate under the h(x) the step reported
    law = AuxiliaryLaw(FALCON, load_scenario(SMOKE).auxiliary)
    e = inmpc.error[:-1]
    np.testing.assert_allclose(inmpc.h, [law.tau(x) for x in e], rtol=1e-12, atol=1e-9)
    expected = [law.lyapunov_rate(x, h) for x, h in zip(e, inmpc.h, strict=True)]
    np.testing.assert_allclose(inmpc.lyapunov_rate_aux, expected, rtol=1e-12, atol=1e-9)
