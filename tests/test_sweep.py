"""`auvdp sweep`: grids, run ids, resumption, executors (inline, processes, Dask), summary."""

from __future__ import annotations

import json
import os
import shlex
import signal
import subprocess
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import pytest

from auvdp_cli.api import load_scenario, plan_sweep, sweep_notes, sweep_scenario, sweep_warnings
from auvdp_cli.control.incremental import derived_limits
from auvdp_cli.errors import AuvdpError, ConfigError
from auvdp_cli.model.vehicle import FALCON
from auvdp_cli.scenario.load import scenario_from_dict
from auvdp_cli.store.runs import read_run
from auvdp_cli.store.summary import read_summary_csv
from auvdp_cli.study.effects import loop_id
from auvdp_cli.study.executors import inline, local_pool, make_executor
from auvdp_cli.study.grid import Outcome, Point, build_axes, expand, parse_values
from auvdp_cli.study.sweep import load_sweep, run_point, run_sweep
from tests.conftest import CONFIGS, HANG, auvdp_signalled_in_loop, stop, wait_for

SWEEP = str(CONFIGS / "paper-sweep.yaml")
PAPER = str(CONFIGS / "paper.yaml")
SHORT = ["duration=0.3"]  # 3 samples a run: the mechanics, not the science
TIMING = ("solve_time_median", "solve_time_p95", "solve_time_max")
BIN = Path(sys.executable).parent


def comparable(rows: Sequence[dict]) -> list[dict]:
    """Summary rows without wall-clock columns, sorted by run id, NaN as None."""
    rows = [
        {k: None if isinstance(v, float) and np.isnan(v) else v for k, v in r.items()} for r in rows
    ]
    return sorted(
        ({k: v for k, v in r.items() if k not in TIMING} for r in rows), key=lambda r: r["run_id"]
    )


@pytest.mark.parametrize(
    ("spec", "expected"),
    [
        ([5, 10], [5, 10]),
        ("0:1:0.25", [0.0, 0.25, 0.5, 0.75, 1.0]),
        ("0.1:0.35:0.1", [0.1, 0.2, 0.3]),
        ("linspace(50, 200, 4)", [50.0, 100.0, 150.0, 200.0]),
        ("5,10,20", [5, 10, 20]),
        ("[0,1],[2,3]", [[0, 1], [2, 3]]),
    ],
)
def test_values_are_lists_ranges_or_linspace(spec: object, expected: list) -> None:
    assert parse_values("k", spec) == expected


@pytest.mark.parametrize("spec", ["1:0:1", "0:1:0", "linspace(0, 1, 0)", "a:b:c", []])
def test_bad_values_are_config_errors(spec: object) -> None:
    with pytest.raises(ConfigError):
        parse_values("limits.du_max", spec)


def test_the_paper_sweep_has_18_points_with_stable_distinct_ids() -> None:
    scenario = load_scenario(SWEEP)
    axes = build_axes(scenario)
    assert [a.keys for a in axes] == [("limits.du_max",), ("auxiliary.kp", "auxiliary.kd")]
    points = expand(scenario, axes)
    assert len(points) == 18 and len({p.run_id for p in points}) == 18
    assert [p.run_id for p in expand(load_sweep_scenario(), axes)] == [p.run_id for p in points]
    kp_kd = {(p.values["auxiliary.kp"], p.values["auxiliary.kd"]) for p in points}
    assert kp_kd == {(5, 5), (10, 10), (20, 20)}  # zipped: they move together


def load_sweep_scenario():
    return load_scenario(SWEEP)


def test_du_max_moves_the_derived_dtau_max() -> None:
    scenario = load_scenario(SWEEP)
    for p in expand(scenario, build_axes(scenario)):
        if p.kind == "inmpc":
            point = scenario_from_dict(p.config)
            _, dtau = derived_limits(point.controllers[0], point, FALCON)
            assert dtau == pytest.approx(p.values["limits.du_max"] / (2 * FALCON.b_plus))
    paper = load_scenario(PAPER)  # dtau_max follows du_max: the axis takes effect
    _, points = plan_sweep(paper.only(["inmpc"]), grids=["limits.du_max=50,100"])
    assert len({loop_id(p.config) for p in points}) == 2


@pytest.mark.parametrize(
    ("sets", "only", "words"),
    [
        (["controllers.inmpc.dtau_max=31.8"], ["inmpc"], "inmpc pins dtau_max = 31.8"),
        (["controllers.inmpc.dtau_max=31.8"], ["inmpc"], "--set controllers.inmpc.dtau_max=null"),
        ([], ["nmpc"], "nmpc (nmpc) only measures its increments against it"),
        ([], ["pd", "nmpc"], "sweep it for inmpc entries (--only inmpc)"),
    ],
)
def test_an_axis_that_changes_no_closed_loop_is_refused(
    sets: list[str], only: list[str], words: str
) -> None:
    scenario = load_scenario(PAPER, sets).only(only)
    with pytest.raises(ConfigError) as err:
        plan_sweep(scenario, grids=["limits.du_max=50,100"])
    message = str(err.value)
    assert "limits.du_max: changes nothing" in message and words in message


def test_points_sharing_a_closed_loop_run_once_and_are_measured_each(tmp_path: Path) -> None:
    """nmpc beside inmpc under a du_max axis: nmpc's two points are one closed loop, run
    once, each measured against its own du_max."""
    scenario = load_scenario(PAPER, ["duration=0.5"]).only(["nmpc", "inmpc"])
    assert any(
        "nmpc: 2 points from 1 closed loops" in n
        for n in sweep_notes(scenario, grids=["limits.du_max=5,1000"])
    )
    ran: list[str] = []

    def counting(points):
        ran.extend(p.name for p in points)
        yield from inline(points)

    axes, points = plan_sweep(scenario, grids=["limits.du_max=5,1000"])
    rows = run_sweep(points, axes, tmp_path, counting)
    assert sorted(ran) == ["inmpc", "inmpc", "nmpc"]
    nmpc = {r["limits.du_max"]: r for r in rows if r["name"] == "nmpc"}
    assert nmpc[5]["max_abs_du"] == nmpc[1000]["max_abs_du"] > 5  # the same closed loop
    assert nmpc[5]["du_violations"] > 0 and nmpc[1000]["du_violations"] == 0
    stored = {
        p.values["limits.du_max"]: read_run(tmp_path / "runs" / f"{p.run_id}.h5")
        for p in points
        if p.name == "nmpc"
    }
    assert stored[5].du_max == 5 and stored[1000].du_max == 1000


def test_command_line_grids_replace_yaml_keys_and_zip_needs_equal_lengths() -> None:
    scenario = load_scenario(SWEEP)
    axes = build_axes(scenario, grids=["limits.du_max=10,20"], zips=[])
    assert axes[0].values == ((10,), (20,))
    assert build_axes(scenario, zips=["auxiliary.kp=1,2"])[-1].keys == ("auxiliary.kp",)
    with pytest.raises(ConfigError, match="as many values"):
        build_axes(scenario, zips=["auxiliary.kp=1,2", "auxiliary.kd=1,2,3"])
    with pytest.raises(ConfigError, match="both a grid axis and in the zip group"):
        build_axes(scenario, grids=["auxiliary.kp=1"])


def test_an_invalid_point_is_reported_before_anything_runs() -> None:
    scenario = load_scenario(SWEEP)
    with pytest.raises(ConfigError) as info:
        expand(scenario, build_axes(scenario, grids=["limits.du_max=50,-1"]))
    assert "limits.du_max=-1" in str(info.value) and "greater than 0" in str(info.value)
    with pytest.raises(ConfigError, match="did you mean 'du_max'"):
        expand(scenario, build_axes(scenario, grids=["limits.dumax=1"]))


class Counting:
    """An executor that runs inline and remembers which points it was given."""

    def __init__(self) -> None:
        self.given: list[str] = []

    def __call__(self, points: Sequence[Point]) -> Iterator[Outcome]:
        self.given += [p.run_id for p in points]
        yield from inline(points)


@pytest.mark.slow
def test_sweep_writes_a_file_and_a_row_per_point_and_resumes(tmp_path: Path) -> None:
    scenario = load_scenario(SWEEP, SHORT)
    axes = build_axes(scenario)
    points = expand(scenario, axes)
    first = Counting()
    rows = run_sweep(points, axes, tmp_path, first)
    files = sorted((tmp_path / "runs").glob("*.h5"))
    assert len(files) == 18 and len(rows) == 18
    # nmpc only measures du_max: its 9 points are 3 closed loops (one per kp = kd)
    assert len(first.given) == 9 + 3
    for row in rows:
        stored = read_run(tmp_path / "runs" / f"{row['run_id']}.h5")
        assert row["status"] == "ok" and stored.name == row["name"]
        for key in ("iae", "max_abs_u", "max_abs_du", "fallbacks", "solve_time_median"):
            assert row[key] == stored.metrics[key]
        assert stored.config["limits"]["du_max"] == row["limits.du_max"]
    csv_rows = read_summary_csv(tmp_path / "summary.csv")
    assert [r["run_id"] for r in csv_rows] == [r["run_id"] for r in rows]
    assert csv_rows[0]["max_abs_du"] == pytest.approx(rows[0]["max_abs_du"])
    mtimes = [f.stat().st_mtime_ns for f in files]
    again = Counting()
    assert comparable(run_sweep(points, axes, tmp_path, again)) == comparable(rows)
    assert again.given == []  # nothing run twice
    assert [f.stat().st_mtime_ns for f in files] == mtimes
    by_name = {n: [p.run_id for p in points if p.name == n] for n in ("nmpc", "inmpc")}
    for name in ("inmpc", "nmpc"):
        missing = tmp_path / "runs" / f"{by_name[name][0]}.h5"
        missing.unlink()
        third = Counting()
        run_sweep(points, axes, tmp_path, third)
        assert missing.exists()
        # inmpc's point runs again alone; nmpc's is measured from a sibling's closed loop
        assert third.given == ([missing.stem] if name == "inmpc" else [])


def test_a_failing_point_gets_a_row_that_says_why(tmp_path: Path) -> None:
    scenario = load_scenario(SWEEP, SHORT)
    axes = build_axes(scenario, grids=["limits.du_max=100"], zips=["auxiliary.kp=10"])
    points = expand(scenario, axes)
    broken = [Point(points[0].run_id, "nmpc", "nmpc", points[0].values, {"name": "x"}), points[1]]
    rows = run_sweep(broken, axes, tmp_path, inline)
    assert rows[0]["status"].startswith("error: ConfigError") and np.isnan(rows[0]["iae"])
    assert rows[1]["status"] == "ok"
    outcome = run_point("abc", {"nonsense": 1})
    assert outcome.trajectory is None and "ConfigError" in outcome.error


@pytest.mark.slow
def test_process_pool_gives_the_inline_summary(tmp_path: Path) -> None:
    scenario = load_scenario(SWEEP, SHORT)
    axes = build_axes(scenario, grids=["limits.du_max=50,100"], zips=["auxiliary.kp=5,10"])
    points = expand(scenario, axes)
    serial = run_sweep(points, axes, tmp_path / "serial", inline)
    parallel = run_sweep(points, axes, tmp_path / "pool", local_pool(2))
    assert comparable(parallel) == comparable(serial)
    assert make_executor("local", 1, None) is inline


def scheduler_address(path: Path) -> str | None:
    """The address a Dask scheduler wrote to its ``--scheduler-file``, once it is complete."""
    try:
        return str(json.loads(path.read_text(encoding="utf-8"))["address"])
    except (OSError, ValueError, KeyError):  # not there yet, or not all written
        return None


@pytest.fixture
def dask_cluster(tmp_path: Path) -> Iterator[str]:
    """A real Dask scheduler and one single-threaded worker on 127.0.0.1.

    Nothing here depends on how fast they start: the scheduler picks a free port itself
    (``--port 0``: no port chosen here that another process could take first) and writes
    its address to a file once it listens; the worker starts then; the fixture waits until
    the scheduler knows the worker. Each wait fails at once if the process exits."""
    pytest.importorskip("distributed")
    from dask.distributed import Client

    info = tmp_path / "scheduler.json"
    log = (tmp_path / "dask.log").open("w")
    common = {"stdout": log, "stderr": subprocess.STDOUT, "cwd": tmp_path}
    procs: list[subprocess.Popen] = []
    try:
        scheduler = subprocess.Popen(
            [BIN / "dask", "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
             "--scheduler-file", info],
            start_new_session=True,
            **common,  # type: ignore[arg-type]
        )  # fmt: skip
        procs.append(scheduler)
        wait_for(lambda: scheduler_address(info) is not None, scheduler, what="the scheduler")
        address = scheduler_address(info)
        assert address is not None
        worker = subprocess.Popen(
            [BIN / "dask", "worker", address, "--nthreads", "1", "--nworkers", "1",
             "--no-dashboard", "--host", "127.0.0.1"],
            start_new_session=True,
            **common,  # type: ignore[arg-type]
        )  # fmt: skip
        procs.append(worker)
        with Client(address, timeout=f"{HANG}s") as client:
            wait_for(
                lambda: len(client.scheduler_info()["workers"]) >= 1,
                scheduler,
                worker,
                what="the Dask worker",
            )
        yield address
    finally:
        for proc in reversed(procs):  # the worker, then the scheduler
            stop(proc)
        log.close()


@pytest.mark.slow
def test_dask_executor_gives_the_local_summary(tmp_path: Path, dask_cluster: str) -> None:
    scenario = load_scenario(SWEEP, SHORT)
    grids, zips = ["limits.du_max=50,100"], ["auxiliary.kp=5,10", "auxiliary.kd=5,10"]
    local = sweep_scenario(
        scenario, tmp_path / "local", grids=grids, zips=zips, workers=1, plots=False
    )
    remote = sweep_scenario(
        scenario,
        tmp_path / "dask",
        grids=grids,
        zips=zips,
        executor="dask",
        scheduler=dask_cluster,
        plots=False,
    )
    assert comparable(remote) == comparable(local) and len(remote) == 8
    assert len(list((tmp_path / "dask" / "runs").glob("*.h5"))) == 8


@pytest.mark.slow
def test_sweep_figures_are_drawn_and_redrawn_from_the_files(tmp_path: Path) -> None:
    scenario = load_scenario(SWEEP, SHORT)
    sweep_scenario(scenario, tmp_path, grids=["limits.du_max=50,100"], workers=1)
    figures = {"sweep_settling_time.png", "sweep_max_abs_du.png"}
    assert figures <= {p.name for p in tmp_path.iterdir()}
    _, rows = load_sweep(tmp_path)
    assert len(rows) == 12 and {r["status"] for r in rows} == {"ok"}
    for name in figures:
        (tmp_path / name).unlink()
    result = subprocess.run([BIN / "auvdp", "plot", tmp_path], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert figures <= {p.name for p in tmp_path.iterdir()}
    assert not list((tmp_path / "runs").glob("*.png"))  # runs/ is not drawn as a run folder


@pytest.mark.slow
def test_ctrl_c_keeps_finished_runs_and_a_rerun_completes_them(tmp_path: Path) -> None:
    args = [
        BIN / "auvdp",
        "sweep",
        SWEEP,
        "--set",
        "duration=0.5",  # the interruption does not need a long run to fall into (see below)
        "--workers",
        "1",
        "--no-plots",
        "--only",
        "inmpc",  # 4 runs: enough to cut between the first and the last
        "--grid",
        "limits.du_max=50,100",
        "--zip",
        "auxiliary.kp=5,10",
        "--zip",
        "auxiliary.kd=5,10",
    ]
    # Ctrl-C inside the closed loop of the run after the first finished one, for sure: the
    # command waits at that loop's first step until the signal is there (SIGNAL_IN_LOOP in
    # tests/conftest.py). Sent as soon as a file appeared, it fell between two runs, into
    # the building of the next controller, where it can be lost (the sweep then finished).
    runs, marker = tmp_path / "cut" / "runs", tmp_path / "in-loop"
    command = auvdp_signalled_in_loop(
        runs / "*.h5", marker, signal.SIGINT, *args[1:], "--out", tmp_path / "cut"
    )
    proc = subprocess.Popen(
        command,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        wait_for(marker.exists, proc, what="the second run's closed loop")
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=HANG)
    finally:
        stop(proc)
    assert proc.returncode == 130, f"stderr:\n{err}\nstdout:\n{out}"
    assert "Traceback" not in err + out and "interrupted" in err
    kept = list(runs.glob("*.h5"))
    assert 1 <= len(kept) < 4 and not list(runs.glob(".*.tmp"))
    assert all(read_run(p).status == "ok" for p in kept)
    rerun = subprocess.run([*args, "--out", tmp_path / "cut"], capture_output=True, text=True)
    whole = subprocess.run([*args, "--out", tmp_path / "whole"], capture_output=True, text=True)
    assert rerun.returncode == 0 and whole.returncode == 0, rerun.stderr + whole.stderr
    cut = read_summary_csv(tmp_path / "cut" / "summary.csv")
    assert comparable(cut) == comparable(read_summary_csv(tmp_path / "whole" / "summary.csv"))
    assert os.path.getsize(tmp_path / "cut" / "summary.h5") > 0


# --- one study per folder, what a rerun says, conditions per point ------------------------


def short_study(tmp_path: Path, grid: str, force: bool = False, notes=None):
    scenario = load_scenario(PAPER, SHORT).only(["inmpc"])
    return sweep_scenario(
        scenario, tmp_path, grids=[grid], workers=1, plots=False, force=force, notify=notes
    )


def test_a_different_study_is_refused_and_the_folder_untouched(tmp_path: Path) -> None:
    short_study(tmp_path, "limits.du_max=50,100")
    before = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*") if p.is_file()}
    with pytest.raises(AuvdpError) as err:
        short_study(tmp_path, "auxiliary.kp=5,10")
    assert "holds another study" in str(err.value) and "--force" in str(err.value)
    assert {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*") if p.is_file()} == before
    rows = short_study(tmp_path, "auxiliary.kp=5,10", force=True)  # afresh
    assert len(list((tmp_path / "runs").glob("*.h5"))) == len(rows) == 2
    assert all("auxiliary.kp" in r and "limits.du_max" not in r for r in rows)


def test_a_folder_that_holds_no_sweep_is_refused(tmp_path: Path) -> None:
    (tmp_path / "pd.h5").write_text("a run folder's file")
    with pytest.raises(AuvdpError, match="holds no sweep"):
        short_study(tmp_path, "limits.du_max=50,100")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pd.h5"]


def test_a_rerun_says_what_is_left(tmp_path: Path) -> None:
    lines: list[str] = []
    short_study(tmp_path, "limits.du_max=50,100", notes=lines.append)
    short_study(tmp_path, "limits.du_max=50,100", notes=lines.append)  # the same study
    assert lines == ["2 to run", "2 of 2 runs already done, nothing to run"]
    next(iter((tmp_path / "runs").glob("*.h5"))).unlink()
    short_study(tmp_path, "limits.du_max=50,100", notes=lines.append)
    assert lines[-1] == "1 to run, 1 done"


def test_each_row_says_which_conditions_hold(tmp_path: Path) -> None:
    rows = short_study(tmp_path, "controllers.inmpc.H=200,5000")
    by_h = {r["controllers.inmpc.H"]: r for r in rows}
    assert by_h[200]["holds_32"] == 0 and by_h[5000]["holds_32"] == 1  # (32): H >= 1600
    assert all(r["holds_11"] == 1 and r["holds_21"] == 0 for r in rows)
    header = next(iter(read_summary_csv(tmp_path / "summary.csv")))
    assert [k for k in header if k.startswith("holds_")] == [
        "holds_11", "holds_12", "holds_17", "holds_21", "holds_31", "holds_32"
    ]  # fmt: skip
    lines = sweep_warnings(
        load_scenario(PAPER, SHORT).only(["inmpc"]), grids=["controllers.inmpc.H=200,5000"]
    )
    assert any(line.startswith("(21) fails at 2 of 2 runs") for line in lines)
    assert any(line.startswith("(32) fails at 1 of 2 runs") for line in lines)


def test_a_du_max_sweep_of_inmpc_keeps_each_points_own_limit(tmp_path: Path) -> None:
    """The issue's example: configs/paper.yaml, --grid limits.du_max=50,100 --only inmpc."""
    scenario = load_scenario(PAPER, ["duration=8"]).only(["inmpc"])
    rows = sweep_scenario(
        scenario, tmp_path, grids=["limits.du_max=50,100"], workers=1, plots=False
    )
    for r in rows:
        assert r["status"] == "ok" and r["du_violations"] == 0
        assert r["max_abs_du"] <= r["limits.du_max"] * (1 + 1e-6)
    assert rows[0]["max_abs_du"] < 50 < rows[1]["max_abs_du"]  # the limit took effect


def test_the_sweep_command_reports_plan_conditions_and_violations(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from auvdp_cli.cli.app import app

    runner = CliRunner()
    args = ["sweep", PAPER, "--set", "duration=0.3", "--only", "inmpc", "--workers", "1"]
    args += ["--grid", "limits.du_max=50,100", "--out", str(tmp_path), "--no-plots"]
    first = runner.invoke(app, args)
    assert first.exit_code == 0, first.output
    (warning,) = [line for line in first.stderr.splitlines() if line.startswith("warning:")]
    assert "(21) at 2 of 2 runs" in warning and "auvdp check" in warning  # one line
    check = shlex.split(warning.split("at the first point where they fail: ")[1])
    assert check[-4:] == ["--set", "duration=0.3", "--set", "limits.du_max=50"]  # not the base
    assert "2 to run" in first.output
    assert "Δu>max" in first.output and "status" in first.output
    again = runner.invoke(app, args)
    assert "2 of 2 runs already done, nothing to run" in again.output
    other = runner.invoke(app, [*args[:-5], "--grid", "auxiliary.kp=5,10", "--out", str(tmp_path)])
    assert other.exit_code == 2 and "holds another study" in other.output
    idle = runner.invoke(app, [*args[:5], "nmpc", *args[6:]])
    assert idle.exit_code == 2 and "changes nothing" in idle.output
