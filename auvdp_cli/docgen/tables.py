"""The renderers of the generated blocks: Markdown from the JSON of ``auvdp run``,
``auvdp sweep``, ``auvdp bench`` (each ``--json``) and of the smoothness study.

Each renderer takes the file's data and the block's arguments and returns Markdown. The run
and sweep tables have the columns and the cell format of the command line's own tables
(:data:`auvdp_cli.cli.tables.SUMMARY_COLUMNS`, :func:`auvdp_cli.cli.tables.cell`), so that
a table in the docs reads as ``make run`` prints it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from auvdp_cli.cli.tables import SUMMARY_COLUMNS, SWEEP_COLUMNS, cell
from auvdp_cli.docgen.data import lookup
from auvdp_cli.docgen.markdown import markdown_table
from auvdp_cli.docgen.speed import speed

Renderer = Callable[[Any, list[str]], str]


def _number(value: Any) -> str:
    """A cell of the command line's format; ``-`` for a missing or non-finite value (JSON
    writes those as null)."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return cell(value)


def value(data: Any, args: list[str]) -> str:
    """``value PATH [FORMAT]``: one number (or text) in prose, by a Python format spec;
    ``%`` formats a share as a percentage, ``cell`` as the command line does."""
    path, spec = args[0], (args[1] if len(args) > 1 else "cell")
    v = lookup(data, path)
    return _number(v) if spec == "cell" else format(v, spec)


def runs(data: Any, args: list[str]) -> str:
    """``runs [PATH]``: the runs of ``auvdp run --json`` in the columns of its own table,
    and the legend with the units."""
    rows = lookup(data, args[0] if args else "runs")
    header = ["run", "status", *(h for h, _, _ in SUMMARY_COLUMNS)]
    body = []
    for r in rows:
        cells = [r["name"], r["status"].split(":")[0]]
        for _, key, _ in SUMMARY_COLUMNS:
            v = r.get(key)
            cells.append(_number(1e3 * v if key == "solve_time_median" and v is not None else v))
        body.append(cells)
    legend = "; ".join(f"{h}: {meaning}" for h, _, meaning in SUMMARY_COLUMNS)
    return markdown_table(header, body, left=2) + "\n\n" + legend.replace("|", "\\|") + "."


def sweep(data: Any, args: list[str]) -> str:
    """``sweep``: the rows of ``auvdp sweep --json``, the swept values and the columns of the
    command line's sweep table."""
    rows = data["runs"]
    keys = list(rows[0])
    swept = keys[keys.index("kind") + 1 : keys.index("status")]
    header = ["name", *swept, "status", *SWEEP_COLUMNS.values()]
    body = []
    for r in sorted(rows, key=lambda r: [r["name"], *(r[k] for k in swept)]):
        cells = [r["name"], *(_number(r[k]) for k in swept), r["status"].split(":")[0]]
        for k in SWEEP_COLUMNS:
            v = r.get(k)
            cells.append(_number(1e3 * v if k == "solve_time_median" and v is not None else v))
        body.append(cells)
    return markdown_table(header, body, left=1)


def machine(data: Any, args: list[str]) -> str:
    """``machine``: where and when the file's numbers were measured, in one sentence (the
    ``machine`` of ``auvdp bench --json``, or the ``recorded`` stamp of
    ``python -m auvdp_cli.docgen stamp``)."""
    stamp = data.get("recorded", {})
    m = data.get("machine") or stamp.get("machine", {})
    load, end = m.get("load_average_start"), m.get("load_average_end")
    if not load:
        load_text = ""
    elif "date" in stamp and "machine" not in data:  # stamped after the command ended
        load_text = f", load average {load[0]:.2f} (1 min) as the command ended"
    else:
        load_text = f", load average {load[0]:.2f} (1 min) at the start"
        load_text += f", {end[0]:.2f} at the end" if end else ""
    when = f" on {stamp['date']}" if "date" in stamp else ""
    return (
        f"Measured{when} on {m.get('cpu_model', 'an unrecorded machine')}, "
        f"{m.get('cpu_count', '?')} CPUs, {m.get('platform', '?')}, casadi "
        f"{m.get('casadi', '?')}{load_text}. Wall-clock times vary with the machine's load."
    )


def bench_steps(data: Any, args: list[str]) -> str:
    """``bench-steps``: each controller and backend of ``auvdp bench --json`` at the
    scenario's horizon: step times, the speed-up and cost change against the reference
    (a control law's row has neither: it runs on no NLP backend)."""
    header = [
        "controller",
        "backend",
        "median [ms]",
        "p95 [ms]",
        "max [ms]",
        "speed-up",
        "iterations",
        "fallbacks",
        "cost vs ipopt",
        "exact stage 0",
        "max|Δu| [N]",
        "settle [s]",
        "build [s]",
    ]
    body = []
    for kind, table in data["runs"].items():
        for backend, r in table.items():
            t = r["solve_ms"]
            speedup = "-" if r.get("speedup") is None else f"{r['speedup']:.1f}x"
            change = "-" if r.get("cost_change") is None else f"{r['cost_change']:+.2%}"
            body.append(
                [
                    kind,
                    backend,
                    f"{t['median']:.3f}",
                    f"{t['p95']:.3f}",
                    f"{t['max']:.2f}",
                    speedup,
                    f"{r['iterations_mean']:.2f}",
                    str(r["fallbacks"]),
                    change,
                    f"{r['stage0_share']:.1%}",
                    f"{r['max_du']:.1f}",
                    _number(r.get("settling_time_s")),
                    f"{r['build_s']:.2f}",
                ]
            )
    return markdown_table(header, body, left=2)


def bench_horizons(data: Any, args: list[str]) -> str:
    """``bench-horizons``: the median step time at each horizon N of ``auvdp bench --json``
    and the fitted exponent p of median ~ N^p."""
    horizons = sorted(
        {n for t in data["scaling"].values() for s in t.values() for n in s["horizons"]}
    )
    header = ["NMPC", "backend", *(f"N = {n} [ms]" for n in horizons), "exponent p"]
    body = []
    for kind, table in data["scaling"].items():
        for backend, s in table.items():
            at = dict(zip(s["horizons"], s["median_ms"], strict=True))
            cells = [f"{at[n]:.3f}" if n in at else "-" for n in horizons]
            exponent = "-" if s.get("exponent") is None else f"{s['exponent']:.2f}"
            body.append([kind, backend, *cells, exponent])
    return markdown_table(header, body, left=2)


def bench_sweep(data: Any, args: list[str]) -> str:
    """``bench-sweep``: the sweep's 1- and n-worker timing of ``auvdp bench --sweep`` (the
    run phase and the whole command, each the median of its repeats, and their ratio), or a
    line saying that the file has none."""
    sweep_data = data.get("sweep")
    if not sweep_data:
        return "(not measured in this file: `make results-bench` with `BENCH_ARGS=--sweep`)"
    n = sweep_data["workers"]
    header = ["timed", "1 worker [s]", f"{n} workers [s]", f"ratio ({n} over 1)"]
    body = [
        [
            what,
            f"{r['seconds_1_worker']:.1f}",
            f"{r[f'seconds_{n}_workers']:.1f}",
            f"{r['ratio']:.2f}",
        ]
        for way, what in (("run_phase", "run phase"), ("command", "whole `auvdp sweep`"))
        if (r := sweep_data.get(way))
    ]
    setting = (
        f"{sweep_data['runs']} runs of {_number(sweep_data['duration_s'])} s of "
        f"`paper-sweep`, each time the median of {sweep_data['repeats']}."
    )
    return markdown_table(header, body, left=1) + "\n\n" + setting


def rows(data: Any, args: list[str]) -> str:
    """``rows PATH``: a list of records whose values are already text (the smoothness
    study's tables), its keys the header."""
    records = lookup(data, args[0])
    header = list(records[0])
    return markdown_table(header, [[str(r[k]) for k in header] for r in records], left=2)


RENDERERS: dict[str, Renderer] = {
    "value": value,
    "runs": runs,
    "sweep": sweep,
    "machine": machine,
    "bench-steps": bench_steps,
    "bench-horizons": bench_horizons,
    "bench-sweep": bench_sweep,
    "rows": rows,
    "speed": speed,
}
