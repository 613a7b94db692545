"""Benchmark of the NMPC backends: per-step solve times side by side, the closed loops they
give, and how the step time grows with the horizon.

>>> from auvdp_cli.bench.solvers import run_bench, format_bench
>>> print(format_bench(run_bench("configs/paper.yaml")))

The result is a :class:`BenchResult` of typed records; ``auvdp bench --json`` prints its
:meth:`BenchResult.to_json_dict`.

Every (controller, backend) pair runs the scenario's closed loop in this one process, one
after the other; the solvers are built (and their code compiled, or loaded from the cache)
before the clock starts. Step times are the controllers' own ``solve_time`` (the NLP solve,
warm start included), the first step reported apart. The closed-loop cost is (4a) over the
run, J = delta sum_k (e_k^T Q e_k + tau_k^T R tau_k), with the controller's Q and R and
without a terminal term (the run has no terminal state: its end is an arbitrary cut).
"""

from __future__ import annotations

import math
import os
import platform
import re
import tempfile
import textwrap
import time
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np

from auvdp_cli.bench.columns import LAW, REFERENCE, legend, scenario_line
from auvdp_cli.control import kind_of, make_controller
from auvdp_cli.control.base import Controller
from auvdp_cli.control.nlp.backends import BACKENDS
from auvdp_cli.errors import AuvdpWarning
from auvdp_cli.experiment.metrics import compute_metrics
from auvdp_cli.experiment.simulate import simulate
from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.model.vehicle import vehicle_of
from auvdp_cli.scenario.load import load_scenario
from auvdp_cli.scenario.schema import Scenario, as_matrix


@dataclass(frozen=True)
class StepTimes:
    """Step times of a run, ms: the first step, and statistics over the others."""

    first: float
    median: float
    p95: float
    p99: float
    max: float
    mean: float


@dataclass
class BenchRun:
    """One closed loop of one controller on one backend.

    Attributes
    ----------
    solve_ms : StepTimes
        The controller's own step times: the NLP solve, with the roll-out of its initial
        guess when it has no warm start (each the smallest of ``repeats`` identical loops).
    iterations_mean : float
        Mean solver iterations per step.
    fallbacks : int
        Steps that applied the auxiliary law (as the steps reported them).
    closed_loop_cost : float
        (4a) over the run, without a terminal term (:func:`closed_loop_cost`).
    settling_time_s : float or None
        None when the run does not settle.
    real_time_factor, controller_real_time_factor : float
        Simulated time over the wall time of the whole loop, and of the controller calls.
    residuals : dict
        Largest violation of each constraint (:func:`residuals`; <= 0: held).
    status : str
    speedup, speedup_mean, cost_change : float or None
        Median and mean step time of the reference over this one's, and the relative change
        of the cost against the reference (None without a reference run).
    build_s : float
        Seconds to build the controller (its solver; compiling its code unless cached).
    stage0_share : float
        Share of the steps whose applied input satisfied the exact first-stage constraints
        at the measured state (:func:`stage0_held`).
    max_du : float
        Largest |Delta u_i| between consecutive commands, N.
    peer : dict
        What a peer (:mod:`auvdp_cli.bench.peer`) reported besides its closed loop: its
        solver statuses, its own time measurement, its first-stage misses (empty for
        auvdp's backends).
    repeats : int
        How many identical closed loops each step's time is the smallest of
        (:func:`closed_loops`).
    horizon : int or None
        The entry's horizon N (None for a control law, which has none).
    loop_ms, steps_ms : float or None
        The closed loop's wall time, and the sum of its controller's step times, per step
        (None in a row recorded before they were).
    overhead_share : float or None
        The loop's overhead (``loop_ms - steps_ms``: the plant, the logging, the Python
        around the steps) over ``steps_ms``.
    """

    solve_ms: StepTimes
    iterations_mean: float
    fallbacks: int
    closed_loop_cost: float
    settling_time_s: float | None
    real_time_factor: float
    controller_real_time_factor: float
    residuals: dict[str, float]
    status: str
    speedup: float | None = None
    speedup_mean: float | None = None
    cost_change: float | None = None
    build_s: float = 0.0
    stage0_share: float = 1.0
    max_du: float = 0.0
    peer: dict[str, Any] = field(default_factory=dict)
    repeats: int = 1
    horizon: int | None = None
    loop_ms: float | None = None
    steps_ms: float | None = None
    overhead_share: float | None = None

    @classmethod
    def from_json_dict(cls, data: dict[str, Any]) -> BenchRun:
        """The row back from its JSON (null for a NaN cost; keys it does not know ignored)."""
        known = {k: v for k, v in data.items() if k in cls.__dataclass_fields__}
        cost = known.get("closed_loop_cost")
        known["closed_loop_cost"] = math.nan if cost is None else cost
        return cls(**{**known, "solve_ms": StepTimes(**data["solve_ms"])})


@dataclass(frozen=True)
class HorizonScaling:
    """Median step time at each horizon N, ms, and the exponent p of median ~ N^p;
    ``runs``: the whole bench row at each N (speed-up and cost change against the
    reference at the same N)."""

    horizons: list[int]
    median_ms: list[float]
    fallbacks: list[int]
    exponent: float | None
    build_s: list[float] = field(default_factory=list)
    runs: list[BenchRun] = field(default_factory=list)

    @classmethod
    def from_json_dict(cls, data: dict[str, Any]) -> HorizonScaling:
        """The scaling back from its JSON."""
        runs = [BenchRun.from_json_dict(r) for r in data.get("runs", [])]
        return cls(**{**data, "runs": runs})


@dataclass
class BenchResult:
    """The whole benchmark: ``runs[kind][backend]`` and ``scaling[kind][backend]``.

    ``sweep`` holds the sweep executors' timing of :mod:`auvdp_cli.bench.sweep` when it
    was asked for. :meth:`to_json_dict` gives the JSON of ``auvdp bench --json``.
    """

    machine: dict[str, Any]
    scenario: dict[str, Any]
    backends: list[str]
    runs: dict[str, dict[str, BenchRun]] = field(default_factory=dict)
    scaling: dict[str, dict[str, HorizonScaling]] = field(default_factory=dict)
    sweep: dict[str, Any] | None = None

    def to_json_dict(self) -> dict[str, Any]:
        """Plain dicts and lists (``sweep`` left out when not measured)."""
        data = asdict(self)
        if data["sweep"] is None:
            del data["sweep"]
        return data

    @classmethod
    def from_json_dict(cls, data: dict[str, Any]) -> BenchResult:
        """The result back from the JSON of ``auvdp bench --json`` (docs/data/bench.json)."""
        return cls(
            machine=dict(data["machine"]),
            scenario=dict(data["scenario"]),
            backends=list(data["backends"]),
            runs={
                kind: {b: BenchRun.from_json_dict(r) for b, r in table.items()}
                for kind, table in data["runs"].items()
            },
            scaling={
                kind: {b: HorizonScaling.from_json_dict(s) for b, s in table.items()}
                for kind, table in data.get("scaling", {}).items()
            },
            sweep=data.get("sweep"),
        )


def run_bench(
    config_path: str = "configs/paper.yaml",
    backends: Sequence[str] | None = None,
    horizons: Sequence[int] = (5, 10, 20, 40),
    cold_cache: bool = False,
    repeat: int = 1,
    overrides: Sequence[str] = (),
) -> BenchResult:
    """Run every NMPC of the scenario with every backend.

    Parameters
    ----------
    config_path : str
        Scenario YAML; its ``nmpc`` and ``inmpc`` entries (by kind) are benchmarked.
    backends : sequence of str, optional
        Default: all, the reference ``ipopt`` included (speed-ups are against it).
    horizons : sequence of int
        Horizons N of the scaling table (full runs of the scenario each).
    cold_cache : bool
        Build every controller on an empty compiled-code cache of its own, so that
        ``build_s`` is the cold build time (compiling ``sqp`` at N = 40 takes minutes).
    repeat : int
        Closed loops of each run; each step's time is the smallest of them
        (:func:`closed_loops`).
    overrides : sequence of str
        ``KEY=VALUE`` overrides of the scenario, as ``auvdp run --set`` applies them
        (:func:`~auvdp_cli.scenario.load.load_scenario`); the backend and the horizons of
        the bench replace an entry's ``solver`` and, in the scaling, its ``horizon``.
    """
    chosen = list(backends or BACKENDS)
    scenario = load_scenario(config_path, list(overrides))
    result = new_result(config_path, scenario, chosen, repeat, overrides)
    for kind, name in controller_names(scenario).items():
        result.runs[kind] = {
            b: run_summary(with_backend(scenario, name, b), name, cold_cache, repeat)
            for b in chosen
        }
        result.scaling[kind] = {
            b: horizon_scaling(scenario, name, b, horizons, cold_cache, repeat) for b in chosen
        }
    for kind, name in law_names(scenario).items():  # control laws: timed as they are
        result.runs[kind] = {LAW: run_summary(scenario.only([name]), name, cold_cache, repeat)}
    compare_to_reference(result)
    result.machine["load_average_end"] = load_average()
    return result


def new_result(
    config: str,
    scenario: Scenario,
    backends: Sequence[str],
    repeat: int,
    overrides: Sequence[str] = (),
) -> BenchResult:
    """An empty :class:`BenchResult`: the machine now, the scenario's file, duration, dt,
    the bench's ``repeat`` and the ``--set`` overrides applied (when any)."""
    described: dict[str, Any] = {
        "config": config,
        "duration_s": scenario.duration,
        "dt_s": scenario.dt,
        "repeat": repeat,
    }
    if overrides:
        described["overrides"] = list(overrides)
    return BenchResult(
        machine=machine(),
        scenario=described,
        backends=list(backends),
    )


def machine() -> dict[str, Any]:
    """Platform, CPU model and count, versions, and the load average when called."""
    return {
        "platform": platform.platform(),
        "cpu_model": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "casadi": ca.CasadiMeta.version(),
        "load_average_start": load_average(),
    }


def run_summary(
    scenario: Scenario, name: str, cold_cache: bool = False, repeat: int = 1
) -> BenchRun:
    """The closed loop of the named controller: build time, step times, iterations, cost,
    residuals (``cold_cache``: built on an empty compiled-code cache of its own; ``repeat``:
    see :func:`closed_loops`)."""
    (spec,) = scenario.only([name]).controllers
    start = time.perf_counter()
    with _cache(cold_cache):
        controller = make_controller(spec, scenario, vehicle_of(scenario))
    build = time.perf_counter() - start
    traj, wall, repeats = closed_loops(scenario, controller, repeat)
    return summarize(traj, scenario, spec, build_s=build, wall_s=wall, repeats=repeats)


def closed_loops(
    scenario: Scenario, controller: Controller, repeat: int = 1
) -> tuple[Trajectory, float, int]:
    """The closed loop ``repeat`` times with one controller (``simulate`` resets it): the
    first loop's trajectory with each step's solve time the smallest of the loops', the
    first loop's wall time, and how many loops the times are the smallest of.

    The loops are one computation done again (the backends are deterministic): the
    smallest time keeps what a step costs, the transient's slow steps included, and drops
    what the machine added to one loop (another process, the virtual machine). A loop that
    applies other inputs than the first (a time budget that cut a solve) is not the same
    computation: the first loop's own times are kept, with a warning, and 1 returned.
    """
    vehicle = vehicle_of(scenario)
    start = time.perf_counter()
    first = simulate(scenario, controller, vehicle)
    wall = time.perf_counter() - start
    times = [first.solve_time]
    for _ in range(repeat - 1):
        again = simulate(scenario, controller, vehicle)
        if not np.array_equal(again.u, first.u):
            warnings.warn(
                "a repeated closed loop applied other inputs than the first: its step times "
                "are the first loop's",
                AuvdpWarning,
                stacklevel=2,
            )
            return first, wall, 1
        times.append(again.solve_time)
    return replace(first, solve_time=np.min(times, axis=0)), wall, len(times)


def summarize(
    traj: Trajectory,
    scenario: Scenario,
    spec: Any,
    build_s: float,
    wall_s: float,
    repeats: int = 1,
) -> BenchRun:
    """The bench row of one closed loop, whichever process ran it (a peer's too, see
    :mod:`auvdp_cli.bench.peer`): step times, iterations, and fallbacks as the
    steps reported them, and the cost, settling, residuals, stage-0 share and max |du|
    computed from the logged states and inputs.

    Parameters
    ----------
    traj : Trajectory
    scenario : Scenario
        The run's scenario (its one controller entry ``spec``).
    build_s, wall_s : float
        Seconds to build the controller, and of the whole closed loop.
    repeats : int
        How many identical closed loops the step times are the smallest of.
    """
    metrics = compute_metrics(traj)
    times = 1e3 * traj.solve_time
    rest = times[1:] if times.size > 1 else times
    steps, loop = times.sum(), 1e3 * wall_s
    return BenchRun(
        solve_ms=StepTimes(
            first=float(times[0]),
            median=float(np.median(rest)),
            p95=float(np.percentile(rest, 95)),
            p99=float(np.percentile(rest, 99)),
            max=float(rest.max()),
            mean=float(rest.mean()),
        ),
        iterations_mean=float(traj.iterations.mean()),
        fallbacks=int(traj.fallback.sum()),
        closed_loop_cost=closed_loop_cost(traj, spec),
        settling_time_s=_number(metrics["settling_time"]),
        real_time_factor=float(scenario.duration / wall_s),
        controller_real_time_factor=float(scenario.duration / traj.solve_time.sum()),
        residuals=residuals(traj, scenario, spec),
        status=traj.status,
        build_s=build_s,
        stage0_share=float(stage0_held(traj, scenario, spec).mean()),
        max_du=float(np.abs(traj.du).max(initial=0.0)),
        repeats=repeats,
        horizon=getattr(spec, "horizon", None),
        loop_ms=float(loop / max(times.size, 1)),
        steps_ms=float(steps / max(times.size, 1)),
        overhead_share=float((loop - steps) / steps) if steps > 0 else math.nan,
    )


def stage0_held(traj: Trajectory, scenario: Scenario, spec: Any, tol: float = 1e-6) -> np.ndarray:
    """Per step, whether the applied input satisfied the exact first-stage constraints at
    the measured state (within ``tol`` in each constraint's units): the kind's own
    (``Controller.residuals``: the thrust box (4c) and the contraction (4d)/(19f) against
    the h(x) the step reported, and for ``inmpc`` (19c), (19d) at stage 0 and (19e)).
    Shape (K,)."""
    ok = np.ones(traj.u.shape[0], dtype=bool)
    for excess in kind_of(spec).residuals(traj, scenario, spec).values():
        ok &= ~(excess > tol)  # NaN: the row does not apply at that step
    return ok


@contextmanager
def _cache(cold: bool) -> Iterator[None]:
    """An empty compiled-code cache of its own while building, when ``cold``."""
    if not cold:
        yield
        return
    previous = os.environ.get("AUVDP_CACHE_DIR")
    with tempfile.TemporaryDirectory(prefix="auvdp-bench-cache-") as folder:
        os.environ["AUVDP_CACHE_DIR"] = folder
        try:
            yield
        finally:
            if previous is None:
                del os.environ["AUVDP_CACHE_DIR"]
            else:
                os.environ["AUVDP_CACHE_DIR"] = previous


def closed_loop_cost(traj: Trajectory, spec: Any) -> float:
    """(4a) over the run: delta sum_k e_k^T Q e_k + tau_k^T R tau_k, no terminal term, with
    the entry's Q and R (NaN for an entry without them, as a PD law's)."""
    if not (hasattr(spec, "Q") and hasattr(spec, "R")):
        return math.nan
    Q, R = as_matrix(spec.Q, 6), as_matrix(spec.R, 3)
    e, tau = traj.error[:-1], traj.tau
    stage = np.einsum("ki,ij,kj->k", e, Q, e) + np.einsum("ki,ij,kj->k", tau, R, tau)
    return float(traj.dt * stage.sum())


def residuals(traj: Trajectory, scenario: Scenario, spec: Any) -> dict[str, float]:
    """Largest violation of each constraint over the run (<= 0: held), in its units: the
    kind's own (``Controller.residuals``: ``u`` the thrust box (N), ``contraction`` (W) over
    the non-fallback steps, for ``inmpc`` ``tau`` (19c), ``f`` (19d) and ``dtau`` (19e)),
    and ``du``, max |Delta u_i| - du_max (N), for a kind whose closed loop follows
    ``limits.du_max`` (one that imposes it)."""
    kind = kind_of(spec)
    out = {
        name: float(np.nanmax(excess, initial=-np.inf))
        for name, excess in kind.residuals(traj, scenario, spec).items()
    }
    if "limits.du_max" not in kind.unused_keys(spec.model_dump()):
        out["du"] = float(np.abs(traj.du).max(initial=0.0) - scenario.limits.du_max)
    return out


def horizon_scaling(
    scenario: Scenario,
    name: str,
    backend: str,
    horizons: Sequence[int],
    cold_cache: bool = False,
    repeat: int = 1,
) -> HorizonScaling:
    """Median step time and build time at each horizon, and the exponent p of median ~ N^p
    (least squares in log-log)."""
    runs = [
        run_summary(with_backend(scenario, name, backend, horizon=N), name, cold_cache, repeat)
        for N in horizons
    ]
    return scaling_of(horizons, runs)


def scaling_of(horizons: Sequence[int], runs: Sequence[BenchRun]) -> HorizonScaling:
    """The :class:`HorizonScaling` of one run per horizon."""
    medians = [r.solve_ms.median for r in runs]
    fit = np.polyfit(np.log(horizons), np.log(medians), 1) if len(horizons) > 1 else None
    return HorizonScaling(
        horizons=list(horizons),
        median_ms=medians,
        fallbacks=[r.fallbacks for r in runs],
        exponent=None if fit is None else float(fit[0]),
        build_s=[r.build_s for r in runs],
        runs=list(runs),
    )


def compare_to_reference(result: BenchResult) -> None:
    """Speed-ups and cost changes against the reference backend: in ``runs`` and, at each
    horizon, in ``scaling``."""
    for kind, runs in result.runs.items():
        _add_speedups(runs)
        table = result.scaling.get(kind, {})
        ref = table.get(REFERENCE)
        if ref is None:
            continue
        for s in table.values():
            for n, r in zip(s.horizons, s.runs, strict=True):
                if n in ref.horizons:
                    _add_speedups({REFERENCE: ref.runs[ref.horizons.index(n)], "run": r})


def format_bench(result: BenchResult) -> str:
    """The whole report as plain-text tables, every column (``auvdp bench -v``; wide), each
    table followed by the legend of its headers (:mod:`auvdp_cli.bench.columns`)."""
    m = result.machine
    header = [
        f"machine: {m['cpu_model']}, {m['cpu_count']} CPUs, {m['platform']}, casadi {m['casadi']}",
        f"load average at start/end: {_fmt_load(m['load_average_start'])} / "
        f"{_fmt_load(m.get('load_average_end'))}",
        f"scenario: {scenario_line(result.scenario)}",
    ]
    repeat = int(result.scenario.get("repeat", 1))
    if repeat > 1:
        header.append(f"step times: each the smallest of {repeat} identical closed loops")
    blocks = [_time_lines(result), _residual_lines(result)]
    if any(result.scaling.values()):
        blocks += [_scaling_lines(result), _horizon_lines(result)]
    peers = _peer_lines(result)
    if len(peers) > 1:
        blocks.append(peers)
    return "\n\n".join("\n".join(b) for b in [header, *blocks])


def _legend(headers: Sequence[str]) -> list[str]:
    """The legend of a table's headers, wrapped at 80 columns."""
    return textwrap.wrap(legend(headers), 80, break_on_hyphens=False)


#: the headers of -v's first table, in its order
_TIME_HEADERS = ("controller", "backend", "N", "median", "p95", "p99", "max", "first",
                 "speed-up", "iter", "fb", "cost J", "cost", "realtime", "held", "max|Δu|",
                 "settle", "build")  # fmt: skip


def _time_lines(result: BenchResult) -> list[str]:
    h = _TIME_HEADERS
    lines = [
        "solve time per step [ms] (first step apart), closed loop at each entry's horizon",
        f"{h[0]:10} {h[1]:11} {h[2]:>3} {h[3]:>7} {h[4]:>7} {h[5]:>7} {h[6]:>7} {h[7]:>7}"
        f" {h[8]:>8} {h[9]:>5} {h[10]:>3} {h[11]:>13} {h[12]:>9} {h[13]:>8} {h[14]:>7}"
        f" {h[15]:>8} {h[16]:>7} {h[17]:>7}",
    ]
    for kind, runs in result.runs.items():
        for backend, r in runs.items():
            t = r.solve_ms
            cost = "-" if math.isnan(r.closed_loop_cost) else f"{r.closed_loop_cost:.1f}"
            lines.append(
                f"{kind:10} {backend:11} {_fmt(r.horizon, '3d')} {t.median:7.3f} {t.p95:7.3f}"
                f" {t.p99:7.3f} {t.max:7.2f} {t.first:7.2f} {_fmt(r.speedup, '7.1f', 'x')}"
                f" {r.iterations_mean:5.2f} {r.fallbacks:3d}"
                f" {cost:>13} {_fmt(r.cost_change, '+9.2%')}"
                f" {r.real_time_factor:8.0f} {100 * r.stage0_share:6.1f}% {r.max_du:8.1f}"
                f" {_fmt(r.settling_time_s, '7.1f')} {r.build_s:6.2f}s"
            )
    return [*lines, *_legend([*h, "-"]), *_no_reference(result)]


def _no_reference(result: BenchResult) -> list[str]:
    """Why speed-up and cost show ``-`` on every row: no run of the reference."""
    if any(REFERENCE in runs for runs in result.runs.values()) or not result.scaling:
        return []
    return [f"speed-up and cost: - on every row, no {REFERENCE} run to compare with "
            f"(add --backend {REFERENCE})"]  # fmt: skip


def _residual_lines(result: BenchResult) -> list[str]:
    lines = ["largest constraint residual over the run (<= 0: held)"]
    for kind, runs in result.runs.items():
        for backend, r in runs.items():
            cells = "  ".join(f"{k} {v:+.3g}" for k, v in r.residuals.items())
            lines.append(f"{kind:10} {backend:11} {cells}")
    meaning = (
        "u: thrust box (4c), N; contraction: (4d)/(19f) against the h(x) of the step, W, "
        "over the steps that did not fall back; tau: (19c), N; f: (19d); dtau: (19e) at "
        "stage 0, N; du: max|Δu_i| - du_max, N (for a kind that imposes du_max)"
    )
    return [*lines, *textwrap.wrap(meaning, 80, break_on_hyphens=False)]


def _scaling_lines(result: BenchResult) -> list[str]:
    lines = ["median solve time [ms] against the horizon N, the fitted exponent, build times"]
    for kind, table in result.scaling.items():
        for backend, s in table.items():
            cells = " ".join(
                f"N={n}: {t:7.3f}" for n, t in zip(s.horizons, s.median_ms, strict=True)
            )
            notes = [f"fallbacks {s.fallbacks}"] if any(s.fallbacks) else []
            notes.append("build [s] " + ", ".join(f"{b:.2f}" for b in s.build_s))
            tail = f"  ({'; '.join(notes)})" if notes else ""
            lines.append(f"{kind:10} {backend:11} {cells}  p {_fmt(s.exponent, '.2f')}{tail}")
    return [*lines, *_legend(["N=n", "p", "build"])]


#: the headers of -v's per-horizon table, in its order
_HORIZON_HEADERS = ("controller", "backend", "N", "median", "p99", "held", "cost", "settle",
                    "max|Δu|", "fb", "iter")  # fmt: skip


def _horizon_lines(result: BenchResult) -> list[str]:
    h = _HORIZON_HEADERS
    lines = [
        "per horizon: step time [ms], exact stage 0, cost against the reference at the same N",
        f"{h[0]:10} {h[1]:11} {h[2]:>3} {h[3]:>7} {h[4]:>7} {h[5]:>7} {h[6]:>9} {h[7]:>7}"
        f" {h[8]:>8} {h[9]:>3} {h[10]:>5}",
    ]
    for kind, table in result.scaling.items():
        for backend, s in table.items():
            for n, r in zip(s.horizons, s.runs, strict=True):
                lines.append(
                    f"{kind:10} {backend:11} {n:3d} {r.solve_ms.median:7.3f}"
                    f" {r.solve_ms.p99:7.3f} {100 * r.stage0_share:6.1f}%"
                    f" {_fmt(r.cost_change, '+9.2%')} {_fmt(r.settling_time_s, '7.1f')}"
                    f" {r.max_du:8.1f} {r.fallbacks:3d} {r.iterations_mean:5.2f}"
                )
    return [*lines, *_legend(h)]


def _peer_lines(result: BenchResult) -> list[str]:
    """What the peers reported besides their closed loops, at each horizon."""
    lines = ["peers: solver statuses (count), own time per step [ms], first-stage misses"]
    for kind, table in result.scaling.items():
        for backend, s in table.items():
            for n, r in zip(s.horizons, s.runs, strict=True):
                if not r.peer:
                    continue
                own = r.peer.get("acados_time_tot_ms", {})
                statuses = " ".join(f"{k}:{v}" for k, v in r.peer.get("statuses", {}).items())
                lines.append(
                    f"{kind:6} {backend:11} {n:3d}  status {statuses}  time_tot median"
                    f" {own.get('median', float('nan')):.3f} p99 {own.get('p99', float('nan')):.3f}"
                    f"  misses {r.peer.get('stage0_misses', 0)}"
                )
    return lines


# --- helpers -------------------------------------------------------------------------


def law_names(scenario: Scenario) -> dict[str, str]:
    """The entry name of the first entry of each kind that runs on no NLP backend (a
    control law: ``pd``, a plug-in's), by kind."""
    names: dict[str, str] = {}
    for spec in scenario.controllers:
        if not kind_of(spec).backends and spec.kind not in names:
            names[spec.kind] = spec.name
    return names


def controller_names(scenario: Scenario) -> dict[str, str]:
    """The entry name of the first entry of each kind that runs on NLP backends
    (``Controller.backends``), by kind."""
    names: dict[str, str] = {}
    for spec in scenario.controllers:
        if kind_of(spec).backends and spec.kind not in names:
            names[spec.kind] = spec.name
    return names


def with_backend(
    scenario: Scenario, name: str, backend: str, horizon: int | None = None
) -> Scenario:
    """The scenario with only the named controller, on the given backend (and horizon)."""
    (spec,) = scenario.only([name]).controllers
    update: dict[str, Any] = {"solver": backend}
    if horizon is not None:
        update["horizon"] = horizon
    return scenario.model_copy(update={"controllers": [spec.model_copy(update=update)]})


def _add_speedups(runs: dict[str, BenchRun]) -> None:
    """Speed-up of the median step time and change of the cost against the reference."""
    ref = runs.get(REFERENCE)
    if ref is None:
        return
    for r in runs.values():
        r.speedup = ref.solve_ms.median / r.solve_ms.median
        r.speedup_mean = ref.solve_ms.mean / r.solve_ms.mean
        r.cost_change = r.closed_loop_cost / ref.closed_loop_cost - 1


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def load_average() -> list[float] | None:
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:
        return None


def _number(value: float) -> float | None:
    return None if not np.isfinite(value) else float(value)


def _fmt(value: float | None, spec: str, suffix: str = "") -> str:
    width = int(re.match(r"\+?(\d*)", spec).group(1) or 0)  # type: ignore[union-attr]
    return f"{value:{spec}}{suffix}" if value is not None else "-".rjust(width + len(suffix))


def _fmt_load(load: list[float] | None) -> str:
    return "n/a" if load is None else " ".join(f"{v:.2f}" for v in load)
