"""Parameter studies, the grid: axes (a key, or a zip group of keys moving together),
their values (lists, ``start:stop:step``, ``linspace(a, b, n)``, Monte Carlo starts) and the
validated single-run points of every combination, with stable run ids."""

from __future__ import annotations

import itertools
import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import yaml

from auvdp_cli.analysis.quantities import roa_radius
from auvdp_cli.errors import ConfigError
from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.model.allocation import scenario_box
from auvdp_cli.model.vehicle import rotation, vehicle_of
from auvdp_cli.scenario import ceilings
from auvdp_cli.scenario.load import scenario_from_dict, set_path
from auvdp_cli.scenario.schema import Scenario
from auvdp_cli.scenario.yamlio import parse_yaml
from auvdp_cli.store.summary import run_id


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
    """What a worker sends back: the run, or why there is none; ``retries``: how many
    workers died under the point before this one ran it (a pool's, see
    :func:`auvdp_cli.study.executors.local_pool`)."""

    run_id: str
    trajectory: Trajectory | None
    error: str = ""
    retries: int = 0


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
        _check_count(key, n, source)
        values = [_tidy(start + i * step) for i in range(n)]
    elif isinstance(spec, str) and (m := _LINSPACE.match(spec)):
        a, b, count = (_number(key, s, source) for s in m.groups())
        if count != int(count) or count < 1:
            raise ConfigError([(key, f"linspace needs a whole n >= 1, got {count:g}")], source)
        _check_count(key, count, source)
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


def _check_count(key: str, count: float, source: str) -> None:
    """One axis alone past the ceiling on a sweep's runs: refused before it is built."""
    if count > ceilings.POINTS.value:
        raise ConfigError(
            [("", ceilings.POINTS.exceeded(key, count, "values of one axis"))], source
        )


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
    mc = scenario.sweep.montecarlo if scenario.sweep else None
    if mc is not None:
        _check_count("sweep.montecarlo.samples", mc.samples, "sweep")
    montecarlo = [monte_carlo_axis(scenario)] if mc is not None else []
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
    runs = math.prod(len(axis.values) for axis in axes) * len(scenario.controllers)
    if runs > ceilings.POINTS.value:
        sizes = " x ".join(str(len(a.values)) for a in axes)
        cost = f"{sizes} points x {len(scenario.controllers)} controllers"
        raise ConfigError([("", ceilings.POINTS.exceeded("the sweep", runs, cost))], "sweep")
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
