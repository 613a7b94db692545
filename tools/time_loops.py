"""Whole closed loops and whole ``auvdp run`` commands of this checkout against another
checkout (e.g. a worktree of an earlier revision), each side in its own processes.

    python tools/time_loops.py /work/wt-a372496                    # pd, rti inmpc N = 5
    python tools/time_loops.py /work/wt-a372496 --rounds 8 --run   # and `auvdp run paper`

``loops``: per round and side, one process builds the paper scenario's controllers, runs
each closed loop once to warm up, then times one more: the loop's wall time (the whole
``simulate``) and the sum of the wall times of its ``controller.step`` calls; the overhead
is their difference (the PD law's closed loop runs compiled and calls no ``step`` on a
revision that has :mod:`auvdp_cli.experiment.compiled`: its step time is 0 there).
``run``: per round and side, ``auvdp run paper --no-plots`` in a fresh
process, its wall time and that of its closed loops (``simulate``), the rest being the work
outside them. The sides alternate round by round; the medians over the rounds are printed
as JSON, with ``uptime``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
LOOPS = {"pd": [], "inmpc": ["controllers.inmpc.solver=rti", "controllers.inmpc.horizon=5"]}


def _loops_worker() -> None:
    """In the side's process: time one warm closed loop of each controller."""
    from auvdp_cli import api
    from auvdp_cli.control import make_controller
    from auvdp_cli.experiment import simulate as sim

    result = {}
    for kind, overrides in LOOPS.items():
        scenario = api.load_scenario(str(ROOT / "configs" / "paper.yaml"), overrides)
        (spec,) = scenario.only([kind]).controllers
        controller = make_controller(spec, scenario)
        step, spent = controller.step, list[float]()

        def timed(inp, step=step, spent=spent):
            start = time.perf_counter()
            try:
                return step(inp)
            finally:
                spent.append(time.perf_counter() - start)

        controller.step = timed  # type: ignore[method-assign]
        sim.simulate(scenario, controller)
        spent.clear()
        start = time.perf_counter()
        traj = sim.simulate(scenario, controller)
        wall = time.perf_counter() - start
        steps = len(traj.u)
        result[kind] = {
            "loop_ms_per_step": 1e3 * wall / steps,
            "step_ms_per_step": 1e3 * sum(spent) / steps,
            "overhead_ms_per_step": 1e3 * (wall - sum(spent)) / steps,
        }
    print(json.dumps(result))


def _run_worker(out: str) -> None:
    """In the side's process: ``auvdp run paper --no-plots``, its closed loops timed."""
    start = time.perf_counter()
    from auvdp_cli.cli.app import app
    from auvdp_cli.experiment import run

    loops = [0.0]
    simulate = run.simulate

    def timed(*args, **kwargs):
        begin = time.perf_counter()
        try:
            return simulate(*args, **kwargs)
        finally:
            loops[0] += time.perf_counter() - begin

    run.simulate = timed
    code = 0
    try:
        app(["run", "configs/paper.yaml", "--no-plots", "-q", "--out", out], prog_name="auvdp")
    except SystemExit as exc:
        code = int(exc.code or 0)
    wall = time.perf_counter() - start
    print(json.dumps({"code": code, "in_process_s": wall, "loops_s": loops[0]}))


def _side(checkout: Path, args: list[str]) -> dict:
    env = {**os.environ, "PYTHONPATH": str(checkout), "MPLBACKEND": "Agg"}
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), *args],
        cwd=checkout,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    wall = time.perf_counter() - start
    return json.loads(done.stdout.strip().splitlines()[-1]) | {"process_s": wall}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("other", type=Path, nargs="?", help="the other checkout (a worktree)")
    parser.add_argument("--rounds", type=int, default=6)
    parser.add_argument("--run", action="store_true", help="also time `auvdp run paper`")
    parser.add_argument("--worker", choices=["loops", "run"], help=argparse.SUPPRESS)
    parser.add_argument("--out", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker == "loops":
        _loops_worker()
        return 0
    if args.worker == "run":
        _run_worker(args.out)
        return 0
    sides = {"other": args.other.resolve(), "this": ROOT}
    rows: dict[str, list[dict]] = {"other": [], "this": []}
    runs: dict[str, list[dict]] = {"other": [], "this": []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            order = list(sides.items()) if r % 2 == 0 else list(sides.items())[::-1]
            for name, checkout in order:
                rows[name].append(_side(checkout, ["--worker", "loops"]))
                if args.run:
                    out = str(Path(tmp) / f"{name}-{r}")
                    runs[name].append(_side(checkout, ["--worker", "run", "--out", out]))
            print(f"round {r}: " + json.dumps({k: v[-1] for k, v in rows.items()}), file=sys.stderr)
    report: dict = {
        "uptime": subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    }
    for name in sides:
        report[name] = {
            kind: {
                key: float(np.median([row[kind][key] for row in rows[name]]))
                for key in rows[name][0][kind]
            }
            for kind in LOOPS
        }
        if args.run:
            report[name]["run"] = {
                "process_s": float(np.median([x["process_s"] for x in runs[name]])),
                "loops_s": float(np.median([x["loops_s"] for x in runs[name]])),
                "outside_loops_s": float(
                    np.median([x["process_s"] - x["loops_s"] for x in runs[name]])
                ),
            }
    ratios = {
        "pd_loop_speedup": report["other"]["pd"]["loop_ms_per_step"]
        / report["this"]["pd"]["loop_ms_per_step"],
        "inmpc_overhead_share_of_step": report["this"]["inmpc"]["overhead_ms_per_step"]
        / report["this"]["inmpc"]["step_ms_per_step"],
    }
    if args.run:
        ratios["outside_loops_ratio"] = (
            report["this"]["run"]["outside_loops_s"] / report["other"]["run"]["outside_loops_s"]
        )
    report["ratios"] = ratios
    print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
