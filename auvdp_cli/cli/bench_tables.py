"""The report of ``auvdp bench`` (rich), within 80 columns: where it ran, the step times
of each controller and backend, the median step time against the horizon, the sweep's
timing, and under each table the legend of its headers (:mod:`auvdp_cli.bench.columns`).
``auvdp bench -v`` prints :func:`auvdp_cli.bench.solvers.format_bench` instead: every
column."""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from rich.console import Group, RenderableType
from rich.table import Table
from rich.text import Text

from auvdp_cli.bench.columns import LAW, REFERENCE, legend, scenario_line
from auvdp_cli.cli.tables import _narrow as narrow  # the look of every metrics table

if TYPE_CHECKING:  # drawn after the work: no need to import it (and CasADi) sooner
    from auvdp_cli.bench.solvers import BenchResult


#: the columns of the bench's default table, by their headers (the legend explains each:
#: :data:`auvdp_cli.bench.columns.MEANING`); ``-v`` prints every column
BENCH_COLUMNS = ("controller", "backend", "N", "median", "max", "speed-up", "cost", "fb", "held")
#: horizons side by side in one table of the scaling: within 80 columns
HORIZONS_PER_TABLE = 5


def bench_tables(result: BenchResult) -> Group:
    """``auvdp bench``'s report within 80 columns: where it ran, the step times of each
    controller and backend at the entry's horizon (:data:`BENCH_COLUMNS`), the median step
    time against the horizon, the sweep's timing when measured, and below each table the
    legend of its headers and cells."""
    compared = any(REFERENCE in runs for runs in result.runs.values())
    rows = [(b, r) for runs in result.runs.values() for b, r in runs.items()]
    known = any(r.horizon is not None for b, r in rows if b != LAW)  # older JSON files: none
    left_out = {"speed-up", "cost"} if not compared else set()
    shown = [h for h in BENCH_COLUMNS if h not in left_out and (known or h != "N")]
    parts: list[RenderableType] = [*_wrapped(_bench_header(result)), Text("")]
    parts += [Text("step times [ms] at each entry's horizon"), _steps_table(result, shown)]
    parts += _wrapped(_steps_legend(result, shown, compared))
    ended = [
        f"{kind} {backend}: {r.status}"
        for kind, runs in result.runs.items()
        for backend, r in runs.items()
        if r.status != "ok"
    ]
    parts += [Text(line, overflow="fold") for line in ended]
    if any(result.scaling.values()):
        parts += [Text(""), *_horizon_tables(result)]
    if result.sweep is not None:
        parts += [Text(""), *_sweep_timing(result.sweep)]
    return Group(*parts)


def _bench_header(result: BenchResult) -> str:
    """Where and how the bench ran: the scenario, the machine, the step times' repeats."""
    m = result.machine
    load = [v[0] if v else None for v in (m.get("load_average_start"), m.get("load_average_end"))]
    loads = (
        ""
        if None in load
        else f"; load average {load[0]:.2f} at the start, {load[1]:.2f} at the end"
    )
    repeat = int(result.scenario.get("repeat", 1))
    times = (
        f"step times: each the smallest of {repeat} identical closed loops"
        if repeat > 1
        else "step times: of one closed loop (--repeat R: the smallest of R)"
    )
    return "\n".join(
        [
            f"scenario: {scenario_line(result.scenario)}",
            f"machine: {m.get('cpu_model', '?')}, {m.get('cpu_count', '?')} CPUs, casadi "
            f"{m.get('casadi', '?')}{loads}",
            times,
        ]
    )


def _steps_table(result: BenchResult, shown: Sequence[str]) -> Table:
    """One row per controller and backend, at the entry's own horizon."""
    table = narrow("")
    for header in shown:
        justify = "left" if header in ("controller", "backend") else "right"
        table.add_column(Text(header), justify=justify)  # type: ignore[arg-type]
    for kind, runs in result.runs.items():
        for backend, r in runs.items():
            law, ref = backend == LAW, backend == REFERENCE
            cells = {
                "controller": kind,
                "backend": backend,
                "N": "-" if law or r.horizon is None else str(r.horizon),
                "median": f"{r.solve_ms.median:.3f}",
                "max": f"{r.solve_ms.max:.2f}",
                "speed-up": "ref" if ref else "-" if r.speedup is None else f"{r.speedup:.1f}x",
                "cost": "ref" if ref else "-" if r.cost_change is None else f"{r.cost_change:+.2%}",
                "fb": str(r.fallbacks),
                "held": f"{r.stage0_share:.1%}",
            }
            table.add_row(*(cells[h] for h in shown))
    return table


def _steps_legend(result: BenchResult, shown: Sequence[str], compared: bool) -> str:
    """The legend of the step table: each header, then what ``ref`` and ``-`` stand for
    where they appear; without a reference run, why speed-up and cost are left out."""
    cells = {c for runs in result.runs.values() for c in _marks(runs, compared, shown)}
    text = legend([*shown, *(m for m in ("ref", "-") if m in cells)])
    if not compared and any(b != LAW for runs in result.runs.values() for b in runs):
        text += (
            f". Speed-up and cost against {REFERENCE} are not shown: no {REFERENCE} run to "
            f"compare with (add --backend {REFERENCE})"
        )
    return text + "."


def _marks(runs: dict[str, Any], compared: bool, shown: Sequence[str]) -> set[str]:
    """Which of the marks ``ref`` and ``-`` the rows of one controller show."""
    marks = {"ref"} if compared and REFERENCE in runs else set()
    if LAW in runs and (compared or "N" in shown):
        marks.add("-")
    return marks


def _horizon_tables(result: BenchResult) -> list[RenderableType]:
    """The median step time at each horizon, :data:`HORIZONS_PER_TABLE` horizons a table,
    the exponent p in the last; a line for each row with fallbacks; the legend."""
    horizons = sorted({n for t in result.scaling.values() for s in t.values() for n in s.horizons})
    chunks = [
        horizons[i : i + HORIZONS_PER_TABLE] for i in range(0, len(horizons), HORIZONS_PER_TABLE)
    ]
    parts: list[RenderableType] = []
    for i, chunk in enumerate(chunks):
        last = i == len(chunks) - 1
        if i == 0:
            parts.append(Text("median step time [ms] against the horizon N"))
        table = narrow("")
        table.add_column("controller")
        table.add_column("backend")
        for n in chunk:
            table.add_column(f"N={n}", justify="right")
        if last:
            table.add_column("p", justify="right")
        for kind, scalings in result.scaling.items():
            for backend, s in scalings.items():
                at = dict(zip(s.horizons, s.median_ms, strict=True))
                cells = [f"{at[n]:.3f}" if n in at else "" for n in chunk]
                if last:
                    cells.append("-" if s.exponent is None else f"{s.exponent:.2f}")
                table.add_row(kind, backend, *cells)
        parts.append(table)
    for kind, scalings in result.scaling.items():
        for backend, s in scalings.items():
            if any(s.fallbacks):
                where = ", ".join(
                    f"{f} at N={n}" for n, f in zip(s.horizons, s.fallbacks, strict=True)
                )
                parts += _wrapped(f"{kind} {backend}: steps that fell back to the PD law: {where}")
    return [*parts, *_wrapped(legend(["N=n", "p"]) + ".")]


def _sweep_timing(sweep: dict[str, Any]) -> list[RenderableType]:
    """The sweep's 1- and n-worker times, run phase and whole command, and their ratio."""
    n = sweep["workers"]
    title = (
        f"the sweep's timing: {sweep['runs']} runs of {sweep['duration_s']:g} s, the median "
        f"of {sweep['repeats']} [s]"
    )
    table = narrow("")
    for header in ("timed", "1 worker", f"{n} workers", "ratio"):
        table.add_column(Text(header), justify="left" if header == "timed" else "right")
    for way, what in (("run_phase", "run phase"), ("command", "whole auvdp sweep")):
        r = sweep[way]
        table.add_row(
            what, f"{r['seconds_1_worker']:.1f}", f"{r[f'seconds_{n}_workers']:.1f}",
            f"{r['ratio']:.2f}",
        )  # fmt: skip
    meaning = (
        f"ratio: the time on {n} workers over the time on 1 (1/{n}: {n} times as fast); "
        "run phase: the closed loops alone; whole auvdp sweep: the command, start-up included."
    )
    return [Text(title), table, *_wrapped(meaning)]


def _wrapped(text: str, width: int = 80) -> list[Text]:
    """Lines of at most ``width`` columns (also in a log or a pipe, whose console is wider),
    each line of ``text`` wrapped at spaces."""
    return [
        Text(line)
        for paragraph in text.splitlines()
        for line in (textwrap.wrap(paragraph, width, break_on_hyphens=False) or [""])
    ]
