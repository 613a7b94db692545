"""Parameter studies: grid expansion, stable run ids, resumable execution, the summary table.

A sweep folder holds ``sweep.yaml`` (what was swept), ``runs/<run id>.h5`` (one file per
point and controller, the format of :mod:`auvdp_cli.store.runs`), ``summary.csv`` and
``summary.h5`` (a row per run, :mod:`auvdp_cli.store.summary`) and the figures. The run
id is a hash of the run's resolved config, so the same point always has the same id and a
rerun skips every finished file.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import yaml

from auvdp_cli.analysis.time_bound import with_time_bound
from auvdp_cli.analysis.verdicts import condition_flags
from auvdp_cli.atomic import write_text
from auvdp_cli.errors import AuvdpError
from auvdp_cli.experiment.metrics import compute_metrics
from auvdp_cli.experiment.run import run_controller
from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.scenario.load import scenario_from_dict
from auvdp_cli.scenario.yamlio import dump_yaml, parse_yaml
from auvdp_cli.store.runs import read_run, write_run
from auvdp_cli.store.summary import summary_row, write_summary
from auvdp_cli.study import effects, folder
from auvdp_cli.study.grid import Axis, Outcome, Point

#: executes points, yielding outcomes as they finish
Executor = Callable[[Sequence[Point]], Iterator[Outcome]]
#: progress(done, total, failed)
SweepProgress = Callable[[int, int, int], None]


_ONE_SOLVE_AT_A_TIME = threading.Lock()  # IPOPT's linear solver is not thread-safe


def run_point(run_id: str, config: dict[str, Any]) -> Outcome:
    """Run one point in whatever process this is; never raises (the error is the outcome).

    Runs are serialized within a process, so a Dask worker with several threads is safe
    (but only a worker per core gives parallelism: start workers with ``--nthreads 1``).
    """
    with _ONE_SOLVE_AT_A_TIME:
        try:
            scenario = scenario_from_dict(config, source=f"run {run_id}")
            name = scenario.controllers[0].name
            return Outcome(run_id, run_controller(scenario, name))  # its own CasADi solvers
        except Exception as exc:  # one failing point never stops the sweep
            return Outcome(run_id, None, f"error: {type(exc).__name__}: {exc}")


def run_sweep(
    points: Sequence[Point],
    axes: Sequence[Axis],
    out_dir: Path,
    executor: Executor,
    progress: SweepProgress | None = None,
    *,
    study: str | None = None,
    force: bool = False,
    notify: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """Run the points whose files are missing, write each file as it arrives, then the
    summary. Returns the summary rows (a row per point).

    ``study`` (:func:`auvdp_cli.study.folder.study_id`) makes the folder this study's: a
    different study there is refused unless ``force`` (:func:`auvdp_cli.study.folder.prepare`).
    Points that share a closed loop (:mod:`auvdp_cli.study.effects`) run once and are
    measured per point. ``notify`` receives one line on what is left to do, after one per
    run file that is there but not complete (truncated by a crash, say): it is removed and
    its point runs again.
    """
    if study is not None:
        folder.prepare(out_dir, study, [p.run_id for p in points], force)
    runs_dir = out_dir / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    flags = {p.run_id: point_conditions(p) for p in points}
    write_text(out_dir / "sweep.yaml", dump_yaml(manifest(axes, points, study, flags)))

    def damaged(path: Path) -> None:  # a crash's leftover: its point runs again
        if path.is_file():  # removed: not left unreadable should the rerun fail
            path.unlink(missing_ok=True)
        if notify:
            notify(f"runs/{path.name} was not a complete run file: run again")

    done = {p.run_id: t for p in points if (t := _finished(runs_dir / f"{p.run_id}.h5", damaged))}
    errors: dict[str, str] = {}
    todo = [p for p in points if p.run_id not in done]
    known = {effects.loop_id(p.config): done[p.run_id] for p in points if p.run_id in done}
    groups = effects.shared_loops(todo)
    to_run = [group[0] for loop, group in groups.items() if loop not in known]
    loop_of = {group[0].run_id: loop for loop, group in groups.items()}
    if notify:
        notify(_plan(len(points), len(done), len(todo), len(to_run)))

    def measured(traj: Trajectory, group: Sequence[Point], retries: int = 0) -> None:
        for p in group:
            run = _measured(traj, p)
            if retries:  # said in its row (the metric worker_retries) and here
                run = Trajectory(**{**run.__dict__, "metrics": {**run.metrics, RETRIES: retries}})
                if notify:
                    times = "once" if retries == 1 else f"{retries} times"
                    notify(f"runs/{p.run_id}.h5: its worker died {times}; run again, complete")
            write_run(run, runs_dir / f"{p.run_id}.h5")
            done[p.run_id] = run

    if progress:
        progress(len(done), len(points), 0)
    for loop, group in groups.items():
        if loop in known:
            measured(known[loop], group)
    for outcome in executor(to_run):
        group = groups[loop_of[outcome.run_id]]
        if outcome.trajectory is not None:
            measured(outcome.trajectory, group, outcome.retries)
        else:
            errors |= {p.run_id: outcome.error for p in group}
        if progress:
            progress(len(done) + len(errors), len(points), len(errors))
    rows = summary_rows(points, done, errors, flags)
    write_summary(rows, out_dir, hdf5=True)
    return rows


#: the metric of a run whose point was run again after its worker died under it: how often
RETRIES = "worker_retries"


def _measured(traj: Trajectory, point: Point) -> Trajectory:
    """A closed loop as the run of ``point``: its config, its metrics, its time bound."""
    run = Trajectory(**{**traj.__dict__, "config": point.config})
    run = Trajectory(**{**run.__dict__, "metrics": compute_metrics(run)})
    return with_time_bound(run, scenario_from_dict(point.config))  # it ran: it is valid


def _plan(total: int, done: int, todo: int, loops: int) -> str:
    """What a (re)run of the sweep has left to do, in one line."""
    if not todo:
        return f"{done} of {total} runs already done, nothing to run"
    shared = f" ({loops} closed loops)" if loops != todo else ""
    return f"{todo} to run{shared}, {done} done" if done else f"{todo} to run{shared}"


def point_conditions(point: Point) -> dict[str, int]:
    """Which of the paper's conditions hold at the point, for its controller (none for a
    point that is not a valid run: it will fail and say why)."""
    try:
        scenario = scenario_from_dict(point.config, source=f"run {point.run_id}")
        return condition_flags(scenario, point.name)
    except AuvdpError:
        return {}


def _finished(path: Path, damaged: Callable[[Path], None] | None = None) -> Trajectory | None:
    """The stored run, or None if its file is not there.

    Files are only ever renamed into place whole, so a file that is there but cannot be
    read (truncated or empty after a crash, a full disk or a cut copy; damaged) is an
    error: raised, naming the file, or handed to ``damaged`` (then None: no run).

    Raises
    ------
    StoreError
        If the file is there but is not a complete run file, and no ``damaged`` is given.
    """
    try:
        return read_run(path)
    except AuvdpError:  # read_run's StoreError
        if not path.exists():
            return None
        if damaged is None:
            raise
        damaged(path)
        return None


def manifest(
    axes: Sequence[Axis],
    points: Sequence[Point],
    study: str | None = None,
    flags: dict[str, dict[str, int]] | None = None,
) -> dict[str, Any]:
    """What ``sweep.yaml`` records: the study's id, the axes, and each run id with its
    point and the conditions that hold there."""
    flags = flags or {}
    data: dict[str, Any] = {} if study is None else {"study_id": study}
    data["base"] = _base(points)
    data["axes"] = [{"keys": list(a.keys), "values": [list(v) for v in a.values]} for a in axes]
    data["runs"] = [
        {"run_id": p.run_id, "name": p.name, "kind": p.kind, "values": p.values}
        | ({"conditions": flags[p.run_id]} if p.run_id in flags else {})
        for p in points
    ]
    return data


def _base(points: Sequence[Point]) -> dict[str, Any]:
    """The scenario's name and its controller entries, for the reader of sweep.yaml."""
    first = points[0].config if points else {}
    names = list(dict.fromkeys(p.name for p in points))
    return {"name": first.get("name", ""), "controllers": names}


# --- the summary -----------------------------------------------------------------------


def summary_rows(
    points: Sequence[Point],
    runs: dict[str, Trajectory],
    errors: dict[str, str],
    flags: dict[str, dict[str, int]] | None = None,
) -> list[dict[str, Any]]:
    """A row per point (:func:`auvdp_cli.store.summary.summary_row`, with its swept values
    and the conditions that hold there)."""
    flags = flags or {}
    return [
        summary_row(
            runs.get(p.run_id),
            run_id=p.run_id,
            name=p.name,
            kind=p.kind,
            values=p.values,
            status=errors.get(p.run_id, "not run"),
            conditions=flags.get(p.run_id),
        )
        for p in points
    ]


def load_sweep(folder: Path) -> tuple[list[Axis], list[dict[str, Any]]]:
    """The axes and summary rows of a sweep folder, from ``sweep.yaml`` and the run files."""
    try:
        data = parse_yaml((folder / "sweep.yaml").read_text(encoding="utf-8"))
        axes = [Axis(tuple(a["keys"]), tuple(tuple(v) for v in a["values"])) for a in data["axes"]]
        points = [
            # "controller": the key of manifests written before it was called "name"
            Point(r["run_id"], r.get("name", r.get("controller")), r["kind"], r["values"], {})
            for r in data["runs"]
        ]
        flags = {r["run_id"]: r["conditions"] for r in data["runs"] if "conditions" in r}
    except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise AuvdpError(f"{folder}/sweep.yaml: not a sweep manifest: {exc}") from None
    runs = {p.run_id: t for p in points if (t := _finished(folder / "runs" / f"{p.run_id}.h5"))}
    return axes, summary_rows(points, runs, {}, flags)
