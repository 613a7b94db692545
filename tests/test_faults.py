"""Faults during work: a sweep worker process that dies, a run file cut short by a crash.

The pool's workers are spawned: they run the stand-in :func:`dying` by importing this
module. Which point dies, and how, is told them through the environment (inherited at
spawn), so the stand-in keeps run_point's signature.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, TypeVar

import pytest
from typer.testing import CliRunner

from auvdp_cli.api import load_scenario
from auvdp_cli.cli.app import app
from auvdp_cli.errors import StoreError
from auvdp_cli.store.runs import read_run, write_run
from auvdp_cli.study.executors import inline, local_pool
from auvdp_cli.study.grid import Axis, Outcome, Point, build_axes, expand
from auvdp_cli.study.sweep import run_point, run_sweep
from tests.conftest import CONFIGS, HANG

PAPER = CONFIGS / "paper.yaml"
SHORT = ["duration=0.3"]  # 3 samples a run: the mechanics, not the science

#: ``RUN_ID HOW LOG``: the worker running RUN_ID notes its pid in LOG, then dies: by
#: SIGKILL (HOW ``kill``), by os._exit(3) (``exit``), by os._exit(3) on its first try only
#: (``exit-once``), or sleeps for HANG s instead of running it (``sleep``)
DIE = "AUVDP_TEST_DIE"


def dying(run_id: str, config: dict[str, Any]) -> Outcome:
    """run_point, but for the run id named in the environment (see DIE)."""
    spec = os.environ.get(DIE, "")
    target, how, log = spec.split(" ", 2) if spec.count(" ") >= 2 else ("", "", "")
    if run_id == target:
        first = not Path(log).exists()
        with Path(log).open("a", encoding="utf-8") as f:
            f.write(f"{os.getpid()}\n")
        if how == "kill":
            os.kill(os.getpid(), signal.SIGKILL)
        if how == "exit" or (how == "exit-once" and first):
            os._exit(3)
        if how == "sleep":
            time.sleep(HANG)
    return run_point(run_id, config)


def study(n: int = 4) -> tuple[list[Axis], list[Point]]:
    """n short inmpc points of the paper's scenario, each its own closed loop."""
    scenario = load_scenario(PAPER, SHORT).only(["inmpc"])
    axes = build_axes(
        scenario, grids=["auxiliary.kp=" + ",".join(str(5 * (k + 1)) for k in range(n))]
    )
    points = expand(scenario, axes)
    assert len({p.run_id for p in points}) == n
    return axes, points


T = TypeVar("T")


def unless_hung(work: Callable[[], T]) -> T:
    """``work()``, failing the test if it has not returned after HANG s (a hang detector
    only: far beyond any real duration, it decides no outcome)."""
    result: dict[str, Any] = {}

    def target() -> None:
        try:
            result["value"] = work()
        except BaseException as exc:  # handed to the test's thread
            result["error"] = exc

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    thread.join(HANG)
    if thread.is_alive():
        pytest.fail(f"not done after {HANG:g} s: hung")
    if "error" in result:
        raise result["error"]
    return result["value"]


def workers_left() -> dict[int, str]:
    """This process's children that are pool workers (spawned interpreters) or zombies,
    by pid."""
    proc = Path("/proc")
    if not (proc / "self" / "stat").exists():
        pytest.skip("needs /proc to see child processes")
    me, found = os.getpid(), {}
    for stat in proc.glob("[0-9]*/stat"):
        try:
            text = stat.read_text()
            cmdline = (stat.parent / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, UnicodeDecodeError):
            continue  # ended meanwhile
        state, ppid = text[text.rindex(")") + 2 :].split()[:2]
        if int(ppid) == me and (state == "Z" or "spawn_main" in cmdline):
            found[int(stat.parent.name)] = f"({state}) {cmdline.strip() or 'zombie'}"
    return found


# --- a worker process that dies ---------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize(("how", "why"), [("kill", "signal 9, SIGKILL"), ("exit", "exit code 3")])
def test_a_dying_worker_fails_its_point_and_the_others_finish(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, how: str, why: str
) -> None:
    """A point whose worker dies on each try is tried twice, each time in a fresh worker,
    and fails saying why; the three others (one in the dead worker's slot) are ok."""
    axes, points = study(4)
    victim, log = points[1].run_id, tmp_path / "deaths.log"
    monkeypatch.setenv(DIE, f"{victim} {how} {log}")
    before = workers_left()
    rows = unless_hung(lambda: run_sweep(points, axes, tmp_path, local_pool(2, dying)))
    by_id = {r["run_id"]: r for r in rows}
    assert by_id[victim]["status"] == (
        f"error: the worker process died ({why}) while running this point, "
        "on each of its 2 tries (each in a fresh worker)"
    )
    assert not (tmp_path / "runs" / f"{victim}.h5").exists()
    pids = log.read_text().split()
    assert len(pids) == 2 and len(set(pids)) == 2  # tried again, in another process
    for p in points:
        if p.run_id != victim:
            assert by_id[p.run_id]["status"] == "ok"
            assert read_run(tmp_path / "runs" / f"{p.run_id}.h5").status == "ok"
    assert workers_left().keys() <= before.keys()  # all reaped: none running, no zombie


@pytest.mark.slow
def test_a_worker_that_dies_once_costs_its_point_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A worker that dies on the point's first try only: the retry runs the point, and its
    row (the metric worker_retries) and the terminal say that it was run again."""
    axes, points = study(2)
    victim, log = points[0].run_id, tmp_path / "deaths.log"
    monkeypatch.setenv(DIE, f"{victim} exit-once {log}")
    said: list[str] = []
    pool = local_pool(2, dying)
    rows = unless_hung(lambda: run_sweep(points, axes, tmp_path, pool, notify=said.append))
    assert [r["status"] for r in rows] == ["ok", "ok"]
    assert [r.get("worker_retries") for r in rows] == [1, None]
    assert read_run(tmp_path / "runs" / f"{victim}.h5").metrics["worker_retries"] == 1
    assert f"runs/{victim}.h5: its worker died once; run again, complete" in said
    assert len(log.read_text().split()) == 2  # it did die once


@pytest.mark.slow
def test_stopping_a_sweep_early_stops_every_worker(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """What Ctrl-C (or an error while writing) does to the pool: the outcomes are left
    while a worker is busy; that worker is stopped and reaped, not waited for."""
    _, points = study(2)
    log = tmp_path / "sleeps.log"
    monkeypatch.setenv(DIE, f"{points[1].run_id} sleep {log}")
    before = workers_left()

    def first_then_stop() -> Outcome:
        outcomes = local_pool(2, dying)(points)
        first = next(outcomes)
        while not log.exists():  # the other worker is in its point for sure
            time.sleep(0.01)
        outcomes.close()  # as a KeyboardInterrupt in the consumer would
        return first

    assert unless_hung(first_then_stop).run_id == points[0].run_id
    assert workers_left().keys() <= before.keys()


# --- a run file cut short -------------------------------------------------------------


def cut(path: Path, size: int) -> Path:
    """The first ``size`` bytes of a run file in its place: what a crash can leave."""
    path.write_bytes(path.read_bytes()[:size])
    return path


@pytest.fixture(scope="module")
def run_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real run file (a short inmpc run)."""
    _, [point] = study(1)
    outcome = run_point(point.run_id, point.config)
    assert outcome.trajectory is not None, outcome.error
    return write_run(outcome.trajectory, tmp_path_factory.mktemp("run") / "inmpc.h5")


SIZES = pytest.mark.parametrize(
    ("size", "detail"),
    [(1000, "truncated file"), (0, "the file is empty")],
    ids=["1000 bytes", "empty"],
)


@SIZES
def test_a_cut_run_file_is_not_a_complete_run_file(
    run_file: Path, tmp_path: Path, size: int, detail: str
) -> None:
    path = tmp_path / "inmpc.h5"
    path.write_bytes(run_file.read_bytes())
    assert read_run(path).status == "ok"
    with pytest.raises(StoreError) as err:
        read_run(cut(path, size))
    message = str(err.value)
    assert message.startswith(f"{path}: ")
    assert "not a complete run file (truncated or damaged)" in message and detail in message


class Counting:
    """An executor that runs inline and remembers which points it was given."""

    def __init__(self) -> None:
        self.given: list[str] = []

    def __call__(self, points: Sequence[Point]) -> Iterator[Outcome]:
        self.given += [p.run_id for p in points]
        yield from inline(points)


@SIZES
def test_a_sweep_runs_a_cut_files_point_again_and_says_so(
    tmp_path: Path, size: int, detail: str
) -> None:
    axes, points = study(2)
    run_sweep(points, axes, tmp_path, inline)
    cut(tmp_path / "runs" / f"{points[0].run_id}.h5", size)
    notes: list[str] = []
    again = Counting()
    rows = run_sweep(points, axes, tmp_path, again, notify=notes.append)
    assert again.given == [points[0].run_id]
    assert notes == [f"runs/{points[0].run_id}.h5 was not a complete run file: run again",
                     "1 to run, 1 done"]  # fmt: skip
    assert [r["status"] for r in rows] == ["ok", "ok"]
    assert read_run(tmp_path / "runs" / f"{points[0].run_id}.h5").status == "ok"


def flat(text: str) -> str:
    """The output with the console's line wrapping undone."""
    return " ".join(text.split())


def test_the_sweep_command_says_it_runs_a_cut_files_point_again(tmp_path: Path) -> None:
    runner = CliRunner()
    args = ["sweep", str(PAPER), "--set", "duration=0.3", "--only", "inmpc", "--workers", "1"]
    args += ["--grid", "auxiliary.kp=5,10", "--out", str(tmp_path), "--no-plots"]
    first = runner.invoke(app, args)
    assert first.exit_code == 0, first.output
    victim = sorted((tmp_path / "runs").glob("*.h5"))[0]
    cut(victim, 1000)
    again = runner.invoke(app, args)
    assert again.exit_code == 0, again.output
    assert f"runs/{victim.name} was not a complete run file: run again" in flat(again.output)
    assert "1 to run, 1 done" in flat(again.output)
    assert read_run(victim).status == "ok"


@pytest.fixture(params=["run folder", "sweep folder"])
def cut_folder(request: pytest.FixtureRequest, run_file: Path, tmp_path: Path) -> tuple[Path, Path]:
    """A run folder (a whole file beside a cut one) or a sweep folder (one of its runs/
    cut), and the cut file."""
    if request.param == "run folder":
        (tmp_path / "inmpc.h5").write_bytes(run_file.read_bytes())
        bad = tmp_path / "pd.h5"
        bad.write_bytes(run_file.read_bytes())
        return tmp_path, cut(bad, 1000)
    axes, points = study(2)
    run_sweep(points, axes, tmp_path, inline)
    return tmp_path, cut(tmp_path / "runs" / f"{points[1].run_id}.h5", 0)


@pytest.mark.parametrize("command", ["plot", "check"])
def test_plot_and_check_stop_at_a_cut_file_and_name_it(
    cut_folder: tuple[Path, Path], command: str
) -> None:
    folder, bad = cut_folder
    result = CliRunner().invoke(app, [command, str(folder)])
    assert result.exit_code == 2, result.output
    assert f"error: {bad}: " in flat(result.output)
    assert "not a complete run file (truncated or damaged)" in flat(result.output)
    assert "Traceback" not in result.output
