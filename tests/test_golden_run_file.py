"""Golden run files guard the ``auvdp-run/1`` format: ``tests/data`` holds the run files
``auvdp run configs/smoke.yaml`` wrote for ``pd`` and ``inmpc`` (3 s, K = 30 samples) with
the writer of the time. Today's reader must read them as they are; the numbers in them must
agree with today's metrics and with a fresh run of the same scenario.

Do not regenerate these files: a change that needs that is a change of the format.
"""

from __future__ import annotations

import math
from pathlib import Path

import h5py
import numpy as np
import pytest

from auvdp_cli.experiment.metrics import compute_metrics
from auvdp_cli.experiment.run import run_controller
from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.model.vehicle import FALCON
from auvdp_cli.store.runs import read_run
from tests.conftest import CONFIGS, DATA

try:
    from auvdp_cli.scenario.load import load_scenario
except ImportError:  # before the scenario package split its loader out
    from auvdp_cli.scenario.schema import load_scenario  # type: ignore[attr-defined,no-redef]

NAMES = ("pd", "inmpc")
K = 30  # smoke.yaml: 3 s at 0.1 s
#: metrics that are not a function of the run alone: the minimum-time bound of the scenario
NOT_FROM_THE_RUN = {"time_bound", "settling_ratio"}
#: values of the files, printed once with repr: a regenerated file fails here
GOLDEN = {
    "pd": {
        "x_end": [-4.541620002427833, 4.394883749956843, -0.9618812067462699,
                  0.41156621175617114, 0.06596179187064534, 0.1279592810344924],
        "u_0": [51.115098948178336, 22.780720929176457, -20.035432196375, 7.054702231716248],
        "iae": 20.41475240288477,
    },
    "inmpc": {
        "x_end": [-4.535118446585681, 4.256524921476396, -1.1946444838717671,
                  0.42681552265355577, 0.1078156147460785, 0.10012355029827288],
        "u_0": [100.10425244143833, 19.51769458122948, -48.94219501323727, 30.104694248691597],
        "iae": 20.244238571302233,
    },
}  # fmt: skip


def path_of(name: str) -> Path:
    return DATA / f"smoke-{name}.auvdp-run-1.h5"


@pytest.fixture(scope="module", params=NAMES)
def golden(request: pytest.FixtureRequest) -> tuple[str, Trajectory]:
    return request.param, read_run(path_of(request.param))


def test_format_names_and_shapes(golden: tuple[str, Trajectory]) -> None:
    name, run = golden
    with h5py.File(path_of(name), "r") as f:
        assert f.attrs["format"] == "auvdp-run/1"
    assert run.name == run.controller == name
    assert run.status == "ok"
    assert run.config["name"] == "smoke"
    assert [c["name"] for c in run.config["controllers"]] == [name]
    shapes = {
        "t": (K + 1,),
        "x": (K + 1, 6),
        "u": (K, 4),
        "tau": (K, 3),
        "w": (K, 3),
        "fallback": (K,),
        "solve_time": (K,),
        "iterations": (K,),
        "success": (K,),
        "V": (K + 1,),
        "lyapunov_rate": (K,),
        "lyapunov_rate_aux": (K,),
        "target": (3,),
    }
    for field, shape in shapes.items():
        assert getattr(run, field).shape == shape, field
    np.testing.assert_allclose(run.t, 0.1 * np.arange(K + 1), rtol=0, atol=1e-12)


def test_stored_metrics_are_todays_metrics_of_the_run(golden: tuple[str, Trajectory]) -> None:
    """Each stored metric that today's compute_metrics also computes, recomputed from the
    read arrays (metrics the file lacks, or that need the scenario, are left out)."""
    _, run = golden
    again = compute_metrics(run)
    common = (set(run.metrics) & set(again)) - NOT_FROM_THE_RUN
    assert {"settling_time", "iae", "max_abs_u", "max_abs_du", "fallbacks"} <= common
    for key in sorted(common):
        stored, fresh = run.metrics[key], again[key]
        if isinstance(stored, float) and math.isnan(stored):
            assert math.isnan(fresh), key
        else:
            assert fresh == pytest.approx(stored, rel=1e-12, abs=1e-12), key


def test_forces_and_limits(golden: tuple[str, Trajectory]) -> None:
    name, run = golden
    np.testing.assert_allclose(run.tau, run.u @ FALCON.B_matrix.T, rtol=1e-12, atol=1e-9)
    assert np.max(np.abs(run.u)) <= 500.0
    assert not run.fallback.any() and run.success.all()
    if name == "inmpc":
        assert np.max(np.abs(np.diff(run.u, axis=0))) <= 100.0  # (18), in N
        assert run.iterations.min() > 0
    else:
        assert np.all(run.iterations == 0)


def test_values_read_with_h5py_are_what_read_run_returns(golden: tuple[str, Trajectory]) -> None:
    name, run = golden
    with h5py.File(path_of(name), "r") as f:
        x, u = f["x"][()], f["u"][()]
        np.testing.assert_array_equal(x[-1], run.x[-1])
        np.testing.assert_array_equal(u[0], run.u[0])
        np.testing.assert_array_equal(f["solver/time"][()], run.solve_time)
        np.testing.assert_array_equal(f["lyapunov/rate"][()], run.lyapunov_rate)
        assert f["metrics"].attrs["iae"] == run.metrics["iae"]
    expected = GOLDEN[name]
    np.testing.assert_array_equal(run.x[-1], expected["x_end"])
    np.testing.assert_array_equal(run.u[0], expected["u_0"])
    assert run.metrics["iae"] == expected["iae"]


@pytest.mark.parametrize("name", NAMES)
def test_a_fresh_run_of_the_smoke_scenario_reproduces_the_file(name: str) -> None:
    """A golden short run, with a tolerance for another platform or solver build. The NLP
    is solved to a KKT residual of 1e-6, and its cost is flat enough in some directions
    that two correct QP factorizations stop apart: HPIPM's classical and square-root
    Riccati recursions (driver.RICCATI) end 2e-6 apart in the scaled inputs (6e-4 N) at the
    run's step 14 even at a residual of 1e-10, and the closed loop carries that to 4e-3 N of
    thrust and 9e-6 in the states over the 30 steps. So thrusts agree to 1e-2 N (u_max =
    500 N) and the states they drive to 5e-5."""
    run = read_run(path_of(name))
    fresh = run_controller(load_scenario(str(CONFIGS / "smoke.yaml")), name)
    np.testing.assert_allclose(fresh.x, run.x, rtol=0, atol=5e-5)
    np.testing.assert_allclose(fresh.u, run.u, rtol=0, atol=1e-2)
