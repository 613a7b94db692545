"""A Trajectory as one table: ``to_pandas`` (a row per t_k, the three lengths aligned),
``to_xarray`` (named dimensions), both without making pandas or xarray a dependency; and its
one-line ``repr``. On the golden inmpc run of ``tests/test_run_format_v2.py``."""

from __future__ import annotations

import math
import sys

import numpy as np
import pandas as pd
import pytest

from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.store.runs import read_run
from tests.conftest import DATA

K, M = 30, 4


@pytest.fixture(scope="module")
def run() -> Trajectory:
    return read_run(DATA / "smoke-inmpc.auvdp-run-2.h5")


@pytest.fixture(scope="module")
def frame(run: Trajectory) -> pd.DataFrame:
    return run.to_pandas()


def test_repr_is_one_short_line(run: Trajectory) -> None:
    text = repr(run)
    assert text == "Trajectory('inmpc', kind 'inmpc', 31 samples t = 0..3 s, dt 0.1 s, ok)"
    assert "\n" not in text and len(text) < 100
    assert str([run]) == f"[{text}]"


def test_the_frame_is_indexed_by_t_with_named_columns(run: Trajectory, frame: pd.DataFrame) -> None:
    assert frame.index.name == "t" and len(frame) == K + 1
    np.testing.assert_array_equal(frame.index.to_numpy(), run.t)
    states = ["x", "y", "psi", "surge", "sway", "yaw_rate"]
    thrusts = [f"u{i}" for i in range(1, M + 1)]
    wanted = [*states, *thrusts, "tau_X", "tau_Y", "tau_N", "V", "solve_time", "iterations"]
    wanted += ["success", "fallback", "backend", "h_X", "w_hat_N", "x_meas"]
    wanted += [f"du{i}" for i in range(1, M + 1)]
    assert set(wanted) <= set(frame.columns)
    assert frame.columns.is_unique
    for j, name in enumerate(states):
        np.testing.assert_array_equal(frame[name].to_numpy(), run.x[:, j])
    assert frame.attrs["units"]["psi"] == "rad" and frame.attrs["units"]["tau_N"] == "N m"
    assert frame.attrs["name"] == "inmpc" and frame.attrs["metrics"]["iae"] == run.metrics["iae"]


def test_inputs_fill_rows_0_to_K_minus_1_and_increments_rows_1_to_K_minus_1(
    run: Trajectory, frame: pd.DataFrame
) -> None:
    """u_k holds over [t_k, t_k+1): at the row of t_k; du_k = u_k - u_(k-1): at t_k."""
    for i in range(M):
        np.testing.assert_array_equal(frame[f"u{i + 1}"].to_numpy()[:K], run.u[:, i])
        assert math.isnan(frame[f"u{i + 1}"].iloc[K])
        du = frame[f"du{i + 1}"].to_numpy()
        assert math.isnan(du[0]) and math.isnan(du[K])
        np.testing.assert_array_equal(du[1:K], run.u[1:, i] - run.u[:-1, i])
    # each increment is its row's thrust less the previous row's
    np.testing.assert_allclose(frame["du1"].iloc[5], frame["u1"].iloc[5] - frame["u1"].iloc[4])


def test_flags_counts_and_text_stay_typed_with_missing_last_rows(frame: pd.DataFrame) -> None:
    assert str(frame["success"].dtype) == "boolean" and frame["success"].iloc[:K].all()
    assert frame["success"].isna().tolist() == [False] * K + [True]
    assert str(frame["iterations"].dtype) == "Int64" and frame["iterations"].iloc[:K].min() > 0
    assert set(frame["backend"].iloc[:K]) <= {"sqp", "ipopt", "fallback"}
    assert pd.isna(frame["backend"].iloc[K])


def test_to_xarray_names_the_dimensions(run: Trajectory) -> None:
    ds = run.to_xarray()
    assert dict(ds.sizes) == {
        "t": K + 1,
        "t_input": K,
        "t_increment": K - 1,
        "state": 6,
        "thruster": M,
        "force": 3,
        "pose": 3,
    }
    np.testing.assert_array_equal(ds.u.sel(thruster=3).values, run.u[:, 2])
    np.testing.assert_array_equal(ds.t_increment.values, run.t[1:K])
    assert ds.tau.attrs["units"] == "N, N, N m" and ds.attrs["controller"] == "inmpc"


def test_u_is_the_thrusts_alone_in_both_tables(run: Trajectory, frame: pd.DataFrame) -> None:
    """The paper's u (surge velocity) and bold u (thrusts) share a letter; the tables do not:
    the velocities are named, ``u`` is the thrusts (this run's file is an auvdp-run/2 one,
    whose own labels are u v r: the tables take the labels of today)."""
    assert "u" not in frame.columns
    assert [c for c in frame.columns if c.startswith("u")] == [
        *(f"u{i}" for i in range(1, M + 1)),
        *(f"u{i}_delivered" for i in range(1, M + 1)),
    ]
    np.testing.assert_array_equal(frame["surge"].to_numpy(), run.x[:, 3])
    np.testing.assert_array_equal(frame["yaw_rate_meas"].to_numpy()[:K], run.x_meas[:, 5])
    assert frame.attrs["units"]["sway"] == "m/s" and frame.attrs["units"]["yaw_rate"] == "rad/s"
    ds = run.to_xarray()
    assert list(ds.state.values) == ["x", "y", "psi", "surge", "sway", "yaw_rate"]
    assert ds.u.dims == ("t_input", "thruster") and ds.u.attrs["units"] == "N"
    assert not {"u", "v", "r"} & {str(label) for c in ds.coords.values() for label in c.values}


@pytest.mark.parametrize(("module", "method"), [("pandas", "to_pandas"), ("xarray", "to_xarray")])
def test_without_the_extra_the_error_names_it(
    run: Trajectory, monkeypatch: pytest.MonkeyPatch, module: str, method: str
) -> None:
    monkeypatch.setitem(sys.modules, module, None)  # import fails as if not installed
    with pytest.raises(ImportError) as info:
        getattr(run, method)()
    message = str(info.value)
    assert f"Trajectory.{method}() needs {module}" in message
    assert "pip install -e '.[xarray]' in auvdp's clone" in message  # not on PyPI
