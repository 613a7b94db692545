"""``rti`` against the acados peer on equal terms, alternating the two sides round by round.

    python tools/acados_ratio.py                              # both NMPCs, N = 5, 20, 40, 6 rounds
    python tools/acados_ratio.py --horizons 5 --rounds 8 --peer-option hpipm_mode=ROBUST

Each side is timed as the wall time of everything its controller does in a step: for auvdp
the call of ``controller.step`` (timed around it here, the force estimate and the thrusts'
allocation included), for acados setting x(0), the bounds and the parameters, ``solve()``
and reading z_0 (the peer's step times, see docs/how-to/acados-peer.md). The peer runs in
its own process (``.venv-acados``), kept alive (:class:`~auvdp_cli.bench.peer.PeerServer`:
its solvers built once). In each round, for each controller and horizon, the ``rti``
closed loop runs in this process and then the peer's. Per round it prints both medians
(the first step left out), the fallbacks and the ratio rti / acados; at the end the median
ratio over the rounds and the load, as one JSON line each.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from functools import wraps
from typing import Any

import numpy as np

from auvdp_cli.bench.peer import PeerServer, parse_options
from auvdp_cli.bench.solvers import with_backend
from auvdp_cli.control import make_controller
from auvdp_cli.experiment.simulate import simulate
from auvdp_cli.model.vehicle import vehicle_of
from auvdp_cli.scenario.load import load_scenario


def timed_controller(case: Any) -> tuple[Any, list[float]]:
    """The case's controller, its ``step`` wrapped to log its wall time (s)."""
    (spec,) = case.controllers
    controller = make_controller(spec, case, vehicle_of(case))
    times: list[float] = []
    inner = controller.step

    @wraps(inner)
    def step(inp: Any) -> Any:
        start = time.perf_counter()
        out = inner(inp)
        times.append(time.perf_counter() - start)
        return out

    controller.step = step  # type: ignore[method-assign]
    return controller, times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--config", default="configs/paper.yaml")
    parser.add_argument("--names", default="inmpc,nmpc")
    parser.add_argument("--horizons", default="5,20,40")
    parser.add_argument("--rounds", type=int, default=6)
    parser.add_argument("--peer-option", action="append", default=[])
    args = parser.parse_args()
    scenario = load_scenario(args.config)
    base = parse_options(args.peer_option)
    jobs = [(n, int(h)) for n in args.names.split(",") for h in args.horizons.split(",")]
    built = {}
    for name, N in jobs:
        case = with_backend(scenario, name, "rti", horizon=N)
        built[(name, N)] = (case, *timed_controller(case))
    peer_jobs = [{"name": n, "peer": "acados-rti", "horizon": h} for n, h in jobs]
    ratios: dict[str, list[float]] = {f"{n}:{h}": [] for n, h in jobs}
    with PeerServer(args.config, peer_jobs, base) as peer:
        for r in range(args.rounds):
            for index, (name, N) in enumerate(jobs):
                case, controller, times = built[(name, N)]
                times.clear()
                traj = simulate(case, controller, vehicle_of(case))
                rti_ms = 1e3 * float(np.median(times[1:]))
                rec = peer.run(index)
                peer_ms = 1e3 * float(np.median(np.asarray(rec["solve_time"])[1:]))
                ratios[f"{name}:{N}"].append(rti_ms / peer_ms)
                stats = rec["peer_stats"]
                line = {
                    "round": r,
                    "job": f"{name}:{N}",
                    "rti_ms": round(rti_ms, 4),
                    "rti_fallbacks": int(np.sum(traj.fallback)),
                    "acados_ms": round(peer_ms, 4),
                    "acados_fallbacks": int(np.sum(rec["fallback"])),
                    "acados_time_tot_ms": round(stats["acados_time_tot_ms"]["median"], 4),
                    "acados_controller_step_ms": round(stats["controller_step_ms"]["median"], 4),
                    "ratio": round(rti_ms / peer_ms, 3),
                    "load": os.getloadavg()[0],
                }
                print(json.dumps(line), flush=True)
    summary = {k: round(float(np.median(v)), 3) for k, v in ratios.items()}
    print(json.dumps({"median_ratio_rti_over_acados": summary, "load": os.getloadavg()}))


if __name__ == "__main__":
    main()
