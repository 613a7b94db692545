"""The run format ``auvdp-run/2``: named dimensions for xarray, units and descriptions on
every dataset, flags as uint8, the config also as JSON, the reference in
docs/reference/run-format.md generated from the writer's own table; and its golden files,
``tests/data/smoke-{pd,inmpc}.auvdp-run-2.h5``, written by ``auvdp run configs/smoke.yaml
--only pd --only inmpc`` (3 s, K = 30 samples), before ``rescue`` was retired: they also
show that such files still read. Do not regenerate them: a change that needs that is a
change of the format. ``auvdp-run/3``, written today, is ``/2`` with the body velocities
labelled ``surge sway yaw_rate`` instead of ``u v r`` along ``state`` (the last tests).
"""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
import xarray as xr
import yaml

from auvdp_cli.errors import StoreError
from auvdp_cli.experiment.arrays import ARRAYS, DIMS
from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.store import reference
from auvdp_cli.store.runs import FORMAT, READ_FORMATS, RETIRED, read_run, write_run
from tests.conftest import DATA, ROOT

NAMES = ("pd", "inmpc")
K, M = 30, 4
DOC = ROOT / "docs" / "reference" / "run-format.md"
DIM_SIZES = {"t": K + 1, "t_input": K, "t_increment": K - 1, "state": 6, "thruster": M}
DIM_SIZES |= {"force": 3, "pose": 3}


def golden(name: str, version: int = 2) -> Path:
    return DATA / f"smoke-{name}.auvdp-run-{version}.h5"


def datasets(path: Path) -> dict[str, dict[str, Any]]:
    """The attributes of every dataset of a file, by its path in the file."""
    found: dict[str, dict[str, Any]] = {}

    def note(key: str, obj: object) -> None:  # visititems stops at a value that is not None
        if isinstance(obj, h5py.Dataset):
            found[key] = dict(obj.attrs)

    with h5py.File(path, "r") as f:
        f.visititems(note)
    return found


@pytest.fixture(scope="module", params=NAMES)
def stored(request: pytest.FixtureRequest) -> tuple[Path, Trajectory]:
    return golden(request.param), read_run(golden(request.param))


def test_the_golden_files_are_of_the_format_and_read(stored: tuple[Path, Trajectory]) -> None:
    path, run = stored
    with h5py.File(path, "r") as f:
        assert f.attrs["format"] == "auvdp-run/2" != FORMAT and "auvdp-run/2" in READ_FORMATS
    assert run.status == "ok" and run.config["name"] == "smoke"
    assert run.t.shape == (K + 1,) and run.x.shape == (K + 1, 6) and run.u.shape == (K, M)
    assert run.du.shape == (K - 1, M)
    assert run.fallback.dtype == np.bool_ and run.success.all()
    with h5py.File(path, "r") as f:  # written before the rescue went: still read
        assert not f["rescue"][()].any()


@pytest.mark.parametrize("name", NAMES)
def test_the_golden_files_hold_the_same_run_as_the_version_1_files(name: str) -> None:
    """Written by the same closed loop with the writers of two versions: the same numbers."""
    old, new = read_run(golden(name, 1)), read_run(golden(name, 2))
    for field in ("t", "x", "u", "tau", "w", "V", "lyapunov_rate", "lyapunov_rate_aux"):
        np.testing.assert_allclose(getattr(new, field), getattr(old, field), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(new.iterations, old.iterations)
    assert new.metrics["iae"] == pytest.approx(old.metrics["iae"], rel=1e-12)


def test_xarray_opens_a_run_with_named_dimensions(stored: tuple[Path, Trajectory]) -> None:
    path, run = stored
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        assert dict(ds.sizes) == DIM_SIZES
        assert not [d for d in ds.sizes if str(d).startswith("phony_dim")]
        assert ds.x.dims == ("t", "state") and ds.u.dims == ("t_input", "thruster")
        assert ds.du.dims == ("t_increment", "thruster")
        np.testing.assert_array_equal(ds.t.values, run.t)
        np.testing.assert_array_equal(ds.t_input.values, run.t[:K])
        np.testing.assert_array_equal(ds.t_increment.values, run.t[1:K])
        assert list(ds.state.values) == ["x", "y", "psi", "u", "v", "r"]  # the labels of /2
        np.testing.assert_array_equal(ds.x.sel(state="psi").values, run.x[:, 2])
        np.testing.assert_array_equal(ds.u.sel(thruster=2, t_input=0.1).values, run.u[1, 1])
        np.testing.assert_array_equal(ds.du.values, np.diff(run.u, axis=0))
        assert ds.success.dtype == np.bool_  # uint8 in the file, marked dtype = "bool"
        assert ds.t.attrs["units"] == "s" and ds.t.dtype == np.float64  # not a timedelta
        assert ds.attrs["format"] == "auvdp-run/2" and ds.attrs["status"] == "ok"
        # the record's own Dataset is what xarray reads from the file, but for the labels
        mine = run.to_xarray()
        theirs = ds[list(mine.data_vars)].reset_coords(drop=True)
        xr.testing.assert_equal(theirs.assign_coords(state=mine.state), mine)


def test_every_dataset_has_units_and_a_description(stored: tuple[Path, Trajectory]) -> None:
    path, _ = stored
    found = datasets(path)
    expected = {a.name for a in ARRAYS} | set(DIMS)
    assert set(found) == expected | {"rescue"}  # the golden files hold a retired dataset
    for key, attrs in found.items():
        assert attrs.get("long_name"), key
        if key not in {"state", "force", "pose"}:  # labels: text without units
            assert "units" in attrs, key
    assert found["x"]["units"] == "m, m, rad, m/s, m/s, rad/s"
    assert found["x"]["columns"] == "x, y, psi, u, v, r"  # the labels of /2
    assert found["tau"]["units"] == "N, N, N m" and found["u"]["units"] == "N"
    assert found["solve_time"]["units"] == "s" and found["V"]["units"] == "J"


def test_flags_are_uint8_and_the_config_is_also_json(stored: tuple[Path, Trajectory]) -> None:
    path, run = stored
    with h5py.File(path, "r") as f:
        for key in ("success", "fallback"):
            assert f[key].dtype == np.uint8, key
            assert set(np.unique(f[key][()])) <= {0, 1}
        assert f["iterations"].dtype.kind == "i"
        config = json.loads(f.attrs["config_json"])
        assert config == yaml.safe_load(f.attrs["config"]) == run.config


def test_a_round_trip_of_a_one_step_run(tmp_path: Path) -> None:
    """K = 1: no increment at all, an empty time dimension, still named."""
    base = read_run(golden("pd"))
    one = dataclasses.replace(
        base,
        **{f: getattr(base, f)[:1] for f in ("u", "tau", "w", "fallback", "solve_time")},
        **{f: getattr(base, f)[:1] for f in ("iterations", "success", "lyapunov_rate")},
        **{f: getattr(base, f)[:1] for f in ("lyapunov_rate_aux", "x_meas", "u_delivered")},
        **{f: getattr(base, f)[:1] for f in ("w_hat", "h", "backend")},
        t=base.t[:2],
        x=base.x[:2],
        V=base.V[:2],
    )
    path = write_run(one, tmp_path / "one.h5")
    assert set(datasets(path)) == {a.name for a in ARRAYS} | set(DIMS)  # nothing retired
    assert not set(RETIRED) & set(datasets(path))
    back = read_run(path)
    assert back.du.shape == (0, M)
    np.testing.assert_array_equal(back.x, one.x)
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        assert ds.sizes["t_increment"] == 0 and ds.sizes["t"] == 2


def test_a_v2_file_missing_an_array_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "pd.h5"
    path.write_bytes(golden("pd").read_bytes())
    with h5py.File(path, "a") as f:
        del f["backend"]
    with pytest.raises(StoreError, match="not a complete run file"):
        read_run(path)


def test_the_derived_increments_are_not_needed_to_read(tmp_path: Path) -> None:
    path = tmp_path / "pd.h5"
    path.write_bytes(golden("pd").read_bytes())
    with h5py.File(path, "a") as f:
        del f["du"]
    np.testing.assert_array_equal(read_run(path).du, read_run(golden("pd")).du)


# --- the reference ------------------------------------------------------------------------


def test_the_reference_table_is_current() -> None:
    text = DOC.read_text(encoding="utf-8")
    assert reference.updated(text) == text, "run `python -m auvdp_cli.store.reference`"


def test_every_dataset_written_is_documented(stored: tuple[Path, Trajectory]) -> None:
    """The documented names are the first cells of the doc's rows between the markers (the
    golden files also hold the retired ``rescue``, which the reader ignores)."""
    text = DOC.read_text(encoding="utf-8")
    part = text[text.index(reference.BEGIN) : text.index(reference.END)]
    documented = set(re.findall(r"^\| `([^`]+)` \|", part, flags=re.MULTILINE))
    path, _ = stored
    written = set(datasets(path)) - set(RETIRED)
    assert written == documented  # and nothing documented that is not written


def test_the_reference_check_flags_a_stale_file(tmp_path: Path) -> None:
    stale = tmp_path / "run-format.md"
    text = DOC.read_text(encoding="utf-8")
    stale.write_text(text.replace("| `du` |", "| `increments` |"), encoding="utf-8")
    assert reference.main(["--check", "--path", str(stale)]) == 1
    assert reference.main(["--path", str(stale)]) == 0
    assert stale.read_text(encoding="utf-8") == text
    assert reference.main(["--check", "--path", str(stale)]) == 0
    with pytest.raises(ValueError, match="markers"):
        reference.updated("no markers here")


# --- auvdp-run/3: the state's velocities by name --------------------------------------


@pytest.fixture(scope="module")
def rewritten(
    stored: tuple[Path, Trajectory], tmp_path_factory: pytest.TempPathFactory
) -> tuple[Path, Trajectory]:
    """The golden run read from its auvdp-run/2 file and written again, as auvdp-run/3."""
    _, run = stored
    return write_run(run, tmp_path_factory.mktemp("v3") / f"{run.name}.h5"), run


def test_a_v3_file_is_what_the_record_gives_to_xarray(rewritten: tuple[Path, Trajectory]) -> None:
    path, run = rewritten
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        assert ds.attrs["format"] == FORMAT == "auvdp-run/3"
        mine = run.to_xarray()
        xr.testing.assert_equal(ds[list(mine.data_vars)].reset_coords(drop=True), mine)
        for name, variable in mine.variables.items():
            assert ds[name].attrs.items() >= variable.attrs.items(), name
        assert list(ds.state.values) == ["x", "y", "psi", "surge", "sway", "yaw_rate"]
        assert ds.x.attrs["columns"] == "x, y, psi, surge, sway, yaw_rate"
        np.testing.assert_array_equal(ds.x.sel(state="surge").values, run.x[:, 3])


def test_v2_and_v3_files_of_one_run_read_the_same(rewritten: tuple[Path, Trajectory]) -> None:
    """Only the labels differ, and the reader takes none from a file."""
    path, run = rewritten
    again = read_run(path)
    for field in dataclasses.fields(Trajectory):
        a, b = getattr(again, field.name), getattr(run, field.name)
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b, err_msg=field.name)
        else:  # the metrics hold NaN: compared as JSON text
            assert json.dumps(a) == json.dumps(b), field.name
    old, new = datasets(golden(run.name)), datasets(path)
    assert set(old) - set(RETIRED) == set(new)

    def described(attrs: dict[str, Any]) -> dict[str, Any]:  # not HDF5's references
        return {k: v for k, v in attrs.items() if k in ("long_name", "units", "columns")}

    reworded = {"solve_time"}  # says what a compiled loop logs (issue 29)
    for key, attrs in new.items():  # the same descriptions but those of the labels
        if key in reworded:
            assert described(old[key])["units"] == described(attrs)["units"], key
        elif key not in ("x", "x_meas", "state"):
            assert described(old[key]) == described(attrs), key
        else:
            assert described(old[key]) != described(attrs), key
