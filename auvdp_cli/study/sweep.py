"""Parameter studies: grid expansion, stable run ids, resumable execution, the summary table.

A sweep folder holds ``sweep.yaml`` (what was swept), ``runs/<run id>.h5`` (one file per
point and controller, the format of :mod:`auvdp_cli.store.runs`), ``summary.csv`` and
``summary.h5`` (a row per run, :mod:`auvdp_cli.store.summary`) and the figures. The run
id is a hash of the run's resolved config, so the same point always has the same id and a
rerun skips every finished file.
"""

from __future__ import annotations

import itertools
import json
import math
import re
import threading
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from auvdp_cli.analysis.conditions import condition_flags
from auvdp_cli.analysis.minimum_time import with_time_bound
from auvdp_cli.analysis.quantities import roa_radius
from auvdp_cli.atomic import write_text
from auvdp_cli.errors import AuvdpError, ConfigError
from auvdp_cli.experiment.metrics import compute_metrics
from auvdp_cli.experiment.run import run_controller
from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.model.allocation import scenario_box
from auvdp_cli.model.vehicle import rotation, vehicle_of
from auvdp_cli.scenario.load import scenario_from_dict, set_path
from auvdp_cli.scenario.schema import Scenario
from auvdp_cli.scenario.yamlio import dump_yaml, parse_yaml
from auvdp_cli.store.runs import read_run, write_run
from auvdp_cli.store.summary import run_id, summary_row, write_summary
from auvdp_cli.study import effects, folder


@dataclass(frozen=True)
class Axis:
    """One dimension of the sweep: a single key, or the keys of a zip group moving together.

    ``values[i]`` holds the values of every key at position i.
    """

    keys: tuple[str, ...]
    values: tuple[tuple[Any, ...], ...]

    @property
    def label(self) -> str:
        """The axis name in figures: the keys joined by ' = '."""
        return " = ".join(self.keys)


@dataclass(frozen=True)
class Point:
    """One run of the sweep: a controller at one combination of the axes' values."""

    run_id: str
    name: str
    kind: str
    values: dict[str, Any]
    config: dict[str, Any]


@dataclass(frozen=True)
class Outcome:
    """What a worker sends back: the run, or why there is none."""

    run_id: str
    trajectory: Trajectory | None
    error: str = ""


# --- the grid --------------------------------------------------------------------------

_RANGE = re.compile(r"^\s*([^:]+):([^:]+):([^:]+)\s*$")
_LINSPACE = re.compile(r"^\s*linspace\(\s*([^,]+),([^,]+),([^,)]+)\)\s*$")


def parse_values(key: str, spec: Any, source: str = "sweep") -> list[Any]:
    """The values of one swept key.

    ``spec`` is a list, ``"start:stop:step"`` (stop included when it falls on a step),
    ``"linspace(a, b, n)"``, or comma-separated YAML values (``"5,10,20"``,
    ``"[0,1],[2,3]"``).
    """
    if isinstance(spec, list):
        values = spec
    elif isinstance(spec, str) and (m := _RANGE.match(spec)):
        start, stop, step = (_number(key, s, source) for s in m.groups())
        if step == 0 or (stop - start) / step < 0:
            raise ConfigError([(key, f"empty range {spec!r}")], source)
        n = math.floor((stop - start) / step + 1e-9) + 1
        values = [_tidy(start + i * step) for i in range(n)]
    elif isinstance(spec, str) and (m := _LINSPACE.match(spec)):
        a, b, count = (_number(key, s, source) for s in m.groups())
        if count != int(count) or count < 1:
            raise ConfigError([(key, f"linspace needs a whole n >= 1, got {count:g}")], source)
        values = [_tidy(float(v)) for v in np.linspace(a, b, int(count))]
    elif isinstance(spec, str):
        try:
            values = parse_yaml(f"[{spec}]")
        except yaml.YAMLError as exc:
            raise ConfigError([(key, f"cannot read the values {spec!r}: {exc}")], source) from None
    else:
        values = [spec]
    if not values:
        raise ConfigError([(key, "no values to sweep")], source)
    return list(values)


def _number(key: str, text: str, source: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ConfigError([(key, f"{text.strip()!r} is not a number")], source) from None


def _tidy(x: float) -> float | int:
    """12 significant digits, so that 0.1 steps give 0.3 and not 0.30000000000000004."""
    return float(f"{x:.12g}")


def build_axes(
    scenario: Scenario, grids: Sequence[str] = (), zips: Sequence[str] = ()
) -> list[Axis]:
    """The sweep's axes: the YAML ``sweep:`` section, where ``--grid KEY=VALUES`` replaces
    the same key and any ``--zip`` replaces the whole zip group."""
    grid = dict(scenario.sweep.grid) if scenario.sweep else {}
    zipped = dict(scenario.sweep.zip) if scenario.sweep and not zips else {}
    for target, items, flag in ((grid, grids, "--grid"), (zipped, zips, "--zip")):
        for item in items:
            key, sep, text = item.partition("=")
            if not sep or not key.strip():
                raise ConfigError([(item, "expected KEY=V1,V2,...")], flag)
            target[key.strip()] = text
    for key in set(grid) & set(zipped):
        raise ConfigError([(key, "is both a grid axis and in the zip group")], "sweep")
    montecarlo = (
        [monte_carlo_axis(scenario)] if scenario.sweep and scenario.sweep.montecarlo else []
    )
    axes = [
        Axis((k,), tuple((v,) for v in parse_values(k, s, "sweep.grid"))) for k, s in grid.items()
    ]
    if zipped:
        columns = {k: parse_values(k, s, "sweep.zip") for k, s in zipped.items()}
        lengths = {len(v) for v in columns.values()}
        if len(lengths) > 1:
            sizes = ", ".join(f"{k}: {len(v)}" for k, v in columns.items())
            raise ConfigError([("sweep.zip", f"zipped keys need as many values each ({sizes})")])
        axes.append(Axis(tuple(columns), tuple(zip(*columns.values(), strict=True))))
    return axes + montecarlo


def monte_carlo_axis(scenario: Scenario) -> Axis:
    """``sweep.montecarlo``: x0 uniform in a ball around the target (the region of
    attraction (17) unless a radius is given), and a disturbance and a measurement seed."""
    mc = scenario.sweep.montecarlo if scenario.sweep else None
    if mc is None:
        raise ConfigError([("sweep.montecarlo", "not set")])
    kp, kd = (float(np.max(g)) for g in (scenario.auxiliary.kp, scenario.auxiliary.kd))
    b_plus = vehicle_of(scenario).b_plus
    radius = mc.radius or roa_radius(kp, kd, scenario_box(scenario).inner, b_plus)
    rng = np.random.default_rng(mc.seed)
    dims = 3 if mc.state == "pose" else 6
    values = []
    for _ in range(mc.samples):
        direction = rng.standard_normal(dims)
        e = np.zeros(6)
        e[:dims] = radius * rng.random() ** (1 / dims) * direction / np.linalg.norm(direction)
        x0 = _from_error(e, np.asarray(scenario.target, dtype=float))
        values.append(([_tidy(v) for v in x0], int(rng.integers(2**31)), int(rng.integers(2**31))))
    return Axis(("x0", "disturbance.seed", "measurement.seed"), tuple(values))


def _from_error(e: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The inertial state whose error from the target is e (the inverse of error_state)."""
    x = np.array(e, dtype=float)
    x[:2] = target[:2] + rotation(float(target[2]))[:2, :2] @ e[:2]
    x[2] = target[2] + e[2]
    return x


def expand(scenario: Scenario, axes: Sequence[Axis]) -> list[Point]:
    """Every (combination of axis values) x (controller) as a validated single-run config.

    Raises
    ------
    ConfigError
        For the first combination that is not a valid scenario, naming the point.
    """
    base = scenario.to_dict()
    points = []
    for combo in itertools.product(*(axis.values for axis in axes)):
        values = {
            k: v
            for axis, vs in zip(axes, combo, strict=True)
            for k, v in zip(axis.keys, vs, strict=True)
        }
        data = json.loads(json.dumps(base))
        for key, value in values.items():
            set_path(data, key, value, source="sweep")
        where = ", ".join(f"{k}={v}" for k, v in values.items()) or "the base point"
        point = scenario_from_dict(data, source=f"sweep point {where}")
        for spec in point.controllers:
            config = point.only([spec.name]).to_dict()
            points.append(Point(run_id(config), spec.name, spec.kind, values, config))
    return points


# --- running ---------------------------------------------------------------------------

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
    measured per point. ``notify`` receives one line on what is left to do.
    """
    if study is not None:
        folder.prepare(out_dir, study, [p.run_id for p in points], force)
    runs_dir = out_dir / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    flags = {p.run_id: point_conditions(p) for p in points}
    write_text(out_dir / "sweep.yaml", dump_yaml(manifest(axes, points, study, flags)))
    done = {p.run_id: t for p in points if (t := _finished(runs_dir / f"{p.run_id}.h5"))}
    errors: dict[str, str] = {}
    todo = [p for p in points if p.run_id not in done]
    known = {effects.loop_id(p.config): done[p.run_id] for p in points if p.run_id in done}
    groups = effects.shared_loops(todo)
    to_run = [group[0] for loop, group in groups.items() if loop not in known]
    if notify:
        notify(_plan(len(points), len(done), len(todo), len(to_run)))

    def measured(traj: Trajectory, group: Sequence[Point]) -> None:
        for p in group:
            run = _measured(traj, p)
            write_run(run, runs_dir / f"{p.run_id}.h5")
            done[p.run_id] = run

    if progress:
        progress(len(done), len(points), 0)
    for loop, group in groups.items():
        if loop in known:
            measured(known[loop], group)
    for outcome in executor(to_run):
        group = groups[effects.loop_id(_config_of(outcome.run_id, to_run))]
        if outcome.trajectory is not None:
            measured(outcome.trajectory, group)
        else:
            errors |= {p.run_id: outcome.error for p in group}
        if progress:
            progress(len(done) + len(errors), len(points), len(errors))
    rows = summary_rows(points, done, errors, flags)
    write_summary(rows, out_dir, hdf5=True)
    return rows


def _config_of(run_id: str, points: Sequence[Point]) -> dict[str, Any]:
    return next(p.config for p in points if p.run_id == run_id)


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
        return condition_flags(scenario, point.name if point.kind == "inmpc" else None)
    except AuvdpError:
        return {}


def _finished(path: Path) -> Trajectory | None:
    """The stored run, if its file is complete (files are only ever renamed into place)."""
    if not path.exists():
        return None
    try:
        return read_run(path)
    except AuvdpError:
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
