"""Benchmark of the sweep executors: the same 8 runs with 1 and with 2 local workers.

``python -m auvdp_cli.bench.sweep`` (part of ``make bench``) prints the wall times and their
ratios, two ways, each measurement in a fresh process so that no warm state of this one
favours either side:

``run_phase``
    The sweep's run phase as :func:`auvdp_cli.study.sweep.run_sweep` does it: worker start-up,
    solver construction (the compiled code comes from the cache), the 8 closed loops, the
    time bound, the run files and the summary.
``command``
    The whole ``auvdp sweep`` command as a user types it: the run phase plus interpreter
    start-up, imports and the figures, which do not run in parallel.

The two worker counts alternate, ``repeats`` times each; medians are compared.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

CONFIG = "configs/paper-sweep.yaml"
_GRID = ["limits.du_max=50,100"]
_ZIP = ["auxiliary.kp=5,10", "auxiliary.kd=5,10"]  # 2 x 2 points x 2 controllers = 8 runs
RUNS = 8


def time_runs(config: str, duration: float, workers: int) -> float:
    """Wall seconds of the run phase of the 8-run sweep, in this process."""
    from auvdp_cli.scenario.load import load_scenario
    from auvdp_cli.study.executors import make_executor
    from auvdp_cli.study.grid import build_axes, expand
    from auvdp_cli.study.sweep import run_sweep

    scenario = load_scenario(config, [f"duration={duration}"])
    axes = build_axes(scenario, _GRID, _ZIP)
    points = expand(scenario, axes)
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        rows = run_sweep(points, axes, Path(tmp), make_executor("local", workers, None))
        seconds = time.perf_counter() - start
    failed = [r for r in rows if r["status"] != "ok"]
    if len(rows) != RUNS or failed:
        raise RuntimeError(f"the benchmark sweep did not run cleanly: {failed or rows}")
    return seconds


def _runs_command(config: str, duration: float, workers: int) -> list[str]:
    return [sys.executable, "-m", "auvdp_cli.bench.sweep", "--runs", config, str(duration),
            str(workers)]  # fmt: skip


def _sweep_command(config: str, duration: float, workers: int, out: str) -> list[str]:
    axes = [a for g in _GRID for a in ("--grid", g)] + [a for z in _ZIP for a in ("--zip", z)]
    return [
        sys.executable, "-m", "auvdp_cli", "sweep", config, *axes,
        "--set", f"duration={duration}", "--workers", str(workers), "--out", out,
    ]  # fmt: skip


def _run(command: list[str]) -> str:
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed:\n{done.stdout}\n{done.stderr}")
    return done.stdout


def _measure(config: str, duration: float, workers: int, way: str) -> float:
    if way == "run_phase":
        return float(_run(_runs_command(config, duration, workers)).split()[-1])
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        _run(_sweep_command(config, duration, workers, tmp))
        return time.perf_counter() - start


def parallel_speedup(
    config: str = CONFIG, duration: float = 60.0, workers: int = 2, repeats: int = 5
) -> dict[str, Any]:
    """Median wall seconds of the 8-run sweep with 1 and with ``workers`` workers, for the
    run phase and for the whole command, and their ratios."""
    result: dict[str, Any] = {
        "runs": RUNS,
        "duration_s": duration,
        "workers": workers,
        "repeats": repeats,
    }
    for way in ("run_phase", "command"):
        seconds: dict[int, list[float]] = {1: [], workers: []}
        for _ in range(repeats):
            for n in seconds:
                seconds[n].append(_measure(config, duration, n, way))
        median = {n: statistics.median(s) for n, s in seconds.items()}
        result[way] = {
            "seconds_1_worker": median[1],
            f"seconds_{workers}_workers": median[workers],
            "all_seconds": {str(n): s for n, s in seconds.items()},
            "ratio": median[workers] / median[1],
        }
    return result


def format_speedup(result: dict[str, Any]) -> str:
    """Two lines of text."""
    n = result["workers"]
    lines = []
    for way, what in (("run_phase", "run phase"), ("command", "whole `auvdp sweep` command")):
        r = result[way]
        lines.append(
            f"sweep, {result['runs']} runs of {result['duration_s']:g} s, {what} (median of "
            f"{result['repeats']}): {r['seconds_1_worker']:.1f} s with 1 worker, "
            f"{r[f'seconds_{n}_workers']:.1f} s with {n}: ratio {r['ratio']:.2f}"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    if sys.argv[1:2] == ["--runs"]:  # one measurement, for parallel_speedup
        print(time_runs(sys.argv[2], float(sys.argv[3]), int(sys.argv[4])))
    else:
        outcome = parallel_speedup()
        print(format_speedup(outcome))
        print(json.dumps(outcome))
