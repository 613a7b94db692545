"""The example plug-in of examples/auvdp-lqr (installed into the venv by `make install`):
a kind found by its entry point, run beside the built-in kinds through `auvdp run`,
`sweep` over its own key and `plot`, its run files read back with the plug-in's module and
version, and `check` saying that no theory speaks of it. Skipped where the plug-in is not
installed: no other test depends on it."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from auvdp_cli.api import read_runs
from auvdp_cli.cli.app import app
from auvdp_cli.scenario import kinds

pytest.importorskip("auvdp_lqr", reason="the example plug-in is not installed (make install)")

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "auvdp-lqr" / "compare.yaml"
runner = CliRunner()


def test_the_plug_in_is_an_installed_kind() -> None:
    assert "lqr" in kinds.names()
    assert kinds.resolve("lqr") is kinds.resolve("auvdp_lqr:LQR")


def test_run_plot_and_check_with_the_plug_in(tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    args = ["run", str(EXAMPLE), "--out", str(out), "--set", "duration=2", "--no-plots"]
    done = runner.invoke(app, [*args, "--only", "pd", "--only", "lqr"])
    assert done.exit_code == 0, done.output
    runs = {r.name: r for r in read_runs(out)}
    assert set(runs) == {"pd", "lqr"} and runs["lqr"].controller == "lqr"
    assert runs["lqr"].status == "ok" and np.all(np.isfinite(runs["lqr"].u))
    frame, data = runs["lqr"].to_pandas(), runs["lqr"].to_xarray()
    assert len(frame) == len(runs["lqr"].t) and data.attrs["controller"] == "lqr"
    with h5py.File(out / "lqr.h5") as f:
        assert f.attrs["controller_module"] == "auvdp_lqr"
        assert f.attrs["controller_version"] == "0.1.0"
    done = runner.invoke(app, ["plot", str(out)])
    assert done.exit_code == 0, done.output
    assert (out / "fig1_footprints.png").stat().st_size > 0
    done = runner.invoke(app, ["check", str(out)])
    assert done.exit_code == 0, done.output
    assert "lqr: no theory conditions known for kind 'lqr'" in done.output
    assert "pd: no theory" not in done.output


def test_sweep_over_the_plug_ins_own_key(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    args = ["sweep", str(EXAMPLE), "--only", "lqr", "--grid", "controllers.lqr.rho=1,10"]
    done = runner.invoke(app, [*args, "--set", "duration=2", "--out", str(out), "--no-plots"])
    assert done.exit_code == 0, done.output
    runs = read_runs(out / "runs")
    assert sorted(r.config["controllers"][0]["rho"] for r in runs) == [1.0, 10.0]
    assert not np.array_equal(runs[0].u, runs[1].u)  # rho moves the loop


def test_configs_keys_documents_the_plug_ins_keys() -> None:
    done = runner.invoke(app, ["configs", "keys", "lqr"])
    assert done.exit_code == 0
    assert "| `controllers.<name>.rho` | number > 0 | `1` |" in done.output
    assert "auvdp_lqr:LQR 0.1.0" in runner.invoke(app, ["configs", "keys"]).output
