"""The horizon table of docs/results.md from the JSON of ``auvdp bench --json``.

    auvdp bench paper --backend sqp --backend rti --backend ipopt \\
        --peer acados-rti --peer acados-sqp --horizons 5,10,20,40 --repeat 3 --json > bench.json
    python tools/bench_table.py bench.json

One Markdown row per controller, backend and horizon: the median and p99 step time, p99
over the median, the speed-up of the median and the closed-loop cost against ``ipopt`` at
the same N (as ``auvdp bench`` computed them), the share of applied inputs that held the
exact first-stage constraints, fallbacks, rescues, settling, max |Delta u| and the mean
iterations; then each backend's fitted exponent of the median against N.
"""

from __future__ import annotations

import json
import sys
from typing import Any

HEADER = (
    "| controller | backend | N | median [ms] | p99 | p99 / median | speed-up vs ipopt "
    "| cost vs ipopt | exact stage 0 | fallbacks | rescues | settling [s] | max \\|Δu\\| [N] "
    "| iterations |\n|---|---|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|"
)


def rows(data: dict[str, Any]) -> list[str]:
    out = [HEADER]
    for kind, table in data["scaling"].items():
        for backend, scaling in table.items():
            for n, run in zip(scaling["horizons"], scaling["runs"], strict=True):
                t, speedup, change = run["solve_ms"], run["speedup"], run["cost_change"]
                settle = run["settling_time_s"]
                out.append(
                    f"| {kind} | {backend} | {n} | {t['median']:.3f} | {t['p99']:.2f} "
                    f"| {t['p99'] / t['median']:.1f} "
                    f"| {'-' if speedup is None else f'{speedup:.1f}x'} "
                    f"| {'-' if change is None else f'{100 * change:+.2f}%'} "
                    f"| {100 * run['stage0_share']:.0f}% | {run['fallbacks']} | {run['rescues']} "
                    f"| {'-' if settle is None else f'{settle:.1f}'} | {run['max_du']:.1f} "
                    f"| {run['iterations_mean']:.2f} |"
                )
    out.append("")
    out.append("| controller | backend | fitted exponent of the median |")
    out.append("|---|---|--:|")
    for kind, table in data["scaling"].items():
        for backend, scaling in table.items():
            exponent = scaling["exponent"]
            out.append(f"| {kind} | {backend} | {'-' if exponent is None else f'{exponent:.2f}'} |")
    return out


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print(__doc__, file=sys.stderr)
        return 2
    with open(argv[0], encoding="utf-8") as f:
        data = json.load(f)
    m = data["machine"]
    repeat = int(data["scenario"].get("repeat", 1))
    times = f"; step times the smallest of {repeat} identical closed loops" if repeat > 1 else ""
    print(
        f"machine: {m['cpu_model']}, {m['cpu_count']} CPUs, casadi {m['casadi']}; load average "
        f"{m['load_average_start']} at the start, {m.get('load_average_end')} at the end"
        f"{times}\n"
    )
    print("\n".join(rows(data)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
