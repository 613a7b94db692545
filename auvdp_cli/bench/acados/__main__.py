"""The peer process: ``python -m auvdp_cli.bench.acados --request R.json --out O.json``.

Runs in ``.venv-acados`` with acados' environment (:func:`auvdp_cli.bench.peer.environment`).
The request names the scenario file, the jobs (controller entry, peer, horizon) and the
peer's options; for each job this process builds the controller of the scenario entry with
an acados solver in place of its backend's (:func:`build`), runs auvdp's own closed loop
(:func:`auvdp_cli.experiment.simulate.simulate`, the plant and the model of auvdp) and logs
what the loop applied and measured (:func:`auvdp_cli.bench.peer.closed_loop_record`). The
bench's figures (stage-0 share, cost, settling, residuals) are computed from that log by
the core's process, not here.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import replace
from importlib import metadata
from pathlib import Path
from typing import Any
from unittest import mock

import numpy as np

from auvdp_cli.bench.acados.ocp import MODES, AcadosSolver
from auvdp_cli.bench.peer import PROTOCOL, closed_loop_record, fastest_steps
from auvdp_cli.bench.solvers import closed_loops, with_backend
from auvdp_cli.control import make_controller, nmpc
from auvdp_cli.control.base import Controller
from auvdp_cli.model.vehicle import vehicle_of
from auvdp_cli.scenario.load import load_scenario
from auvdp_cli.scenario.schema import Scenario


def build(
    scenario: Scenario, name: str, mode: str, folder: Path, options: dict[str, Any]
) -> tuple[Controller, AcadosSolver]:
    """The scenario's controller ``name`` with an acados solver of ``mode``.

    The controller is auvdp's own (its candidate, its fallback, its allocation of the
    thrusts, its time budget); it is built for the ``rti`` backend, whose stage-wise OCP
    (:meth:`~auvdp_cli.control.nmpc.NMPC.stage_ocp`) becomes the acados OCP, and the solver
    factory is replaced for the build, so that no auvdp solver is compiled.
    """
    made: dict[str, AcadosSolver] = {}
    (spec,) = scenario.controllers
    options = dict(options)
    if options.get("cost", "auto") == "auto":
        # a force estimate moves the residual's w with psi: not a linear least squares
        moving = getattr(spec, "disturbance_estimate", None) is not None
        options["cost"] = "NONLINEAR_LS" if moving else "LINEAR_LS"

    def factory(backend: str, label: str, ocp: Any, N: int, opts: Any) -> Any:
        made["solver"] = AcadosSolver(ocp, N, mode, folder, options)
        return made["solver"]

    with mock.patch.object(nmpc, "make_solver", factory):
        controller = make_controller(spec, scenario, vehicle_of(scenario))
    return controller, made["solver"]


def build_job(
    scenario: Scenario, job: dict[str, Any], root: Path, options: dict[str, Any]
) -> tuple[Scenario, Controller, AcadosSolver, float]:
    """The job's scenario (one controller entry at the job's horizon), its controller with
    an acados solver and the build's time (s)."""
    name, mode, N = job["name"], job["peer"], int(job["horizon"])
    if mode not in MODES:
        raise ValueError(f"unknown peer {mode!r}; known: {', '.join(MODES)}")
    case = with_backend(scenario, name, "rti", horizon=N)
    start = time.perf_counter()
    controller, solver = build(case, name, mode, root / f"{name}_{mode}_N{N}", options)
    return case, controller, solver, time.perf_counter() - start


def loop_record(
    built: tuple[Scenario, Controller, AcadosSolver, float], job: dict[str, Any], repeat: int = 1
) -> dict:
    """The closed loop of a built job (``repeat`` times, as the core's
    :func:`~auvdp_cli.bench.solvers.closed_loops`), as the record the core reads: the step
    times are acados' side of each step (:func:`~auvdp_cli.bench.peer.fastest_steps`),
    the controller's whole step in ``peer_stats``."""
    case, controller, solver, build_s = built
    solver.clear_log()
    traj, wall, repeats = closed_loops(case, controller, repeat)
    step_ms = 1e3 * np.asarray(traj.solve_time)
    traj = replace(traj, solve_time=fastest_steps(solver.wall_ms, len(traj.solve_time), repeats))
    record = closed_loop_record(traj, job, build_s=build_s, wall_s=wall, repeats=repeats)
    record["peer_stats"] = solver.stats()
    record["peer_stats"]["controller_step_ms"] = {
        "median": float(np.median(step_ms[1:])),
        "p99": float(np.percentile(step_ms[1:], 99)),
    }
    return record


def run_job(
    scenario: Scenario, job: dict[str, Any], root: Path, options: dict[str, Any], repeat: int = 1
) -> dict:
    """The closed loop of one job, built here, as the record the core reads."""
    return loop_record(build_job(scenario, job, root, options), job, repeat)


def serve(scenario: Scenario, request: dict[str, Any], root: Path) -> None:
    """Build every job once, then run one closed loop per line ``INDEX OUT`` of stdin,
    writing the answer (one record) to OUT and ``@@done INDEX`` to stderr (acados' C code
    prints to stdout): so that a driver can alternate the peer's loops with its own
    without rebuilding (tools/acados_ratio.py)."""
    options = dict(request.get("options") or {})
    built = [build_job(scenario, job, root, options) for job in request["jobs"]]
    print("@@ready", file=sys.stderr, flush=True)
    for line in sys.stdin:
        index, out = line.split(maxsplit=1)
        job = request["jobs"][int(index)]
        record = loop_record(built[int(index)], job)
        payload = {"protocol": PROTOCOL, "peer": _versions(), "runs": [record]}
        Path(out.strip()).write_text(json.dumps(payload), encoding="utf-8")
        print(f"@@done {index}", file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m auvdp_cli.bench.acados")
    parser.add_argument("--request", required=True, type=Path)
    parser.add_argument("--out", type=Path)
    parser.add_argument("--serve", action="store_true", help="see serve()")
    args = parser.parse_args(argv)
    request = json.loads(args.request.read_text(encoding="utf-8"))
    if request.get("protocol") != PROTOCOL:
        print(f"peer: protocol {request.get('protocol')!r}, expected {PROTOCOL!r}", file=sys.stderr)
        return 2
    scenario = load_scenario(request["config"], request.get("overrides") or None)
    options = dict(request.get("options") or {})
    with tempfile.TemporaryDirectory(prefix="auvdp-acados-") as folder:
        if args.serve:
            serve(scenario, request, Path(folder))
            return 0
        repeat = int(request.get("repeat", 1))
        records = [run_job(scenario, job, Path(folder), options, repeat) for job in request["jobs"]]
    payload = {"protocol": PROTOCOL, "peer": _versions(), "runs": records}
    if args.out is None:
        parser.error("--out is needed without --serve")
    args.out.write_text(json.dumps(payload), encoding="utf-8")
    return 0


def _versions() -> dict[str, str]:
    import casadi

    def version_of(package: str) -> str:
        try:
            return metadata.version(package)
        except metadata.PackageNotFoundError:
            return "unknown"

    return {
        "comma-deps-acados": version_of("comma-deps-acados"),
        "casadi": casadi.CasadiMeta.version(),
        "auvdp": version_of("auvdp"),
    }


if __name__ == "__main__":
    sys.exit(main())
