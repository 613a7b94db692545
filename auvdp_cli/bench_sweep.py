"""Benchmark of the sweep executors: the same 8 runs with 1 and with 2 local workers.

``python -m auvdp_cli.bench_sweep`` (part of ``make bench``) prints the wall times and their
ratio; process start-up, solver construction and the sweep client's time bound are
included, as a user sees them.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path
from typing import Any

from auvdp_cli import bound
from auvdp_cli.config import load_scenario
from auvdp_cli.executors import make_executor
from auvdp_cli.sweep import build_axes, expand, run_sweep

_GRID = ["limits.du_max=50,100"]
_ZIP = ["auxiliary.kp=5,10", "auxiliary.kd=5,10"]  # 2 x 2 points x 2 controllers = 8 runs


def parallel_speedup(
    config: str = "configs/paper-sweep.yaml", duration: float = 60.0, workers: int = 2
) -> dict[str, Any]:
    """Wall seconds of 8 sweep runs with ``--workers 1`` and with ``--workers N``."""
    scenario = load_scenario(config, [f"duration={duration}"])
    axes = build_axes(scenario, _GRID, _ZIP)
    points = expand(scenario, axes)
    seconds = {}
    for n in (1, workers):
        bound.clear_cache()  # each measurement computes the time bound once, as a user's would
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            rows = run_sweep(points, axes, Path(tmp), make_executor("local", n, None))
            seconds[n] = time.perf_counter() - start
            assert all(r["status"] == "ok" for r in rows), rows
    return {
        "runs": len(points),
        "duration_s": duration,
        "workers": workers,
        "seconds_1_worker": seconds[1],
        f"seconds_{workers}_workers": seconds[workers],
        "ratio": seconds[workers] / seconds[1],
    }


def format_speedup(result: dict[str, Any]) -> str:
    """One line of text."""
    n = result["workers"]
    return (
        f"sweep: {result['runs']} runs of {result['duration_s']:g} s: "
        f"{result['seconds_1_worker']:.1f} s with 1 worker, "
        f"{result[f'seconds_{n}_workers']:.1f} s with {n}: ratio {result['ratio']:.2f}"
    )


if __name__ == "__main__":
    outcome = parallel_speedup()
    print(format_speedup(outcome))
    print(json.dumps(outcome))
