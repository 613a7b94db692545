"""How often a step starts from the rolled-out candidate, and what the roll-out costs.

    python tools/rollout_time.py            # rti and sqp, nmpc and inmpc, N = 5, 20, 40

A step without a warm start (the first, and for ``rti`` every step after a QP that stopped
at its cap) computes its initial guess, the candidate h(x) of (13)/(33) rolled out through
the model (``NMPC._rollout``); since 2026-12-17 the bench's step time includes it. This
times each roll-out call in the paper scenario's closed loop (the first call, which can
include a one-time build, is left out of the median).
"""

from __future__ import annotations

import time

import numpy as np

from auvdp_cli.api import load_scenario, run_controller
from auvdp_cli.control.nmpc import NMPC


def main() -> int:
    print("| backend | controller | N | roll-outs (of 600 steps) | median roll-out [ms] |")
    print("|---|---|--:|--:|--:|")
    rollout = NMPC._rollout
    for backend in ("rti", "sqp"):
        for name in ("nmpc", "inmpc"):
            for N in (5, 20, 40):
                calls: list[float] = []

                def timed(self, x, w_hat, calls=calls):  # type: ignore[no-untyped-def]
                    start = time.perf_counter()
                    guess = rollout(self, x, w_hat)
                    calls.append(time.perf_counter() - start)
                    return guess

                NMPC._rollout = timed  # type: ignore[method-assign]
                entry = f"controllers.{name}"
                overrides = [f"{entry}.solver={backend}", f"{entry}.horizon={N}"]
                try:
                    run_controller(load_scenario("configs/paper.yaml", overrides), name)
                finally:
                    NMPC._rollout = rollout  # type: ignore[method-assign]
                later = calls[1:] or calls
                print(f"| {backend} | {name} | {N} | {len(calls)} | {1e3 * np.median(later):.3f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
