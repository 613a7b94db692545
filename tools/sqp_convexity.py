"""Where ``sqp``'s exact Hessian is not convex, and what the transient's steps cost.

    python tools/sqp_convexity.py            # nmpc and inmpc, N = 10, 20, 40

The C driver tests each exact Hessian with the Riccati recursion of its QP (``convex`` in
``driver.c``) and convexifies the QPs that fail; the step records the stage and the input
whose pivot failed in the last such QP (statistics 10 and 11 of ``auvdp_solve``). This
runs the paper scenario's closed loop on ``sqp`` and prints, per controller and N: the
steps, how many QPs and HPIPM iterations a step took (median and p99), the steps that
ended unconverged (at their iteration limit), the steps with a convexified QP, and which
input's pivot failed. The counts are deterministic: they do not depend on the machine's
load.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from auvdp_cli.api import load_scenario, run_controller
from auvdp_cli.control.nlp import driver

#: the decision of a stage in the scaled form that every backend but ipopt solves: the
#: body-frame force (surge, sway, yaw)
INPUTS = ("surge force X", "sway force Y", "yaw moment N")


def main() -> int:
    print(
        "| controller | N | QPs a step, median / p99 | HPIPM iterations a step, median / p99 "
        "| steps not converged | steps with a convexified QP | failing pivot, by input |"
    )
    print("|---|--:|--:|--:|--:|--:|---|")
    solve = driver.DriverSolver.solve
    for name in ("nmpc", "inmpc"):
        for N in (10, 20, 40):
            stats: list[np.ndarray] = []

            def recorded(self, p, guess=None, stats=stats):  # type: ignore[no-untyped-def]
                solution = solve(self, p, guess)
                stats.append(self._stats.copy())
                return solution

            driver.DriverSolver.solve = recorded  # type: ignore[method-assign]
            entry = f"controllers.{name}"
            overrides = [f"{entry}.solver=sqp", f"{entry}.horizon={N}"]
            try:
                run_controller(load_scenario("configs/paper.yaml", overrides), name)
            finally:
                driver.DriverSolver.solve = solve  # type: ignore[method-assign]
            if not stats:
                print(f"| {name} | {N} | the C driver did not run (no compiler?) |")
                continue
            s = np.array(stats)
            qps, its = s[:, 0], s[:, 2]
            pivots = Counter(int(i) for i in s[:, 11] if i >= 0)
            names = ", ".join(
                f"{INPUTS[i] if i < len(INPUTS) else i}: {n}" for i, n in sorted(pivots.items())
            )
            print(
                f"| {name} | {N} | {np.median(qps):.0f} / {np.percentile(qps, 99):.0f} "
                f"| {np.median(its):.0f} / {np.percentile(its, 99):.0f} "
                f"| {int((s[:, 3] == 0).sum())} of {len(s)} | {int((s[:, 8] > 0).sum())} "
                f"| {names or '-'} |"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
