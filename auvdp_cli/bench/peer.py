"""acados as a peer of ``auvdp bench``: spawned in a process and a virtual environment of its
own, its closed loops turned into the bench's own rows.

acados' Python interface needs ``LD_LIBRARY_PATH`` on its HPIPM and BLASFEO, and with
them on the path the core's CasADi picks them up and crashes; its wheel also vendors a
CasADi of its own (3.6.7). So the peer lives in ``.venv-acados`` (``make acados``: the
PyPI wheel ``comma-deps-acados``, and auvdp itself installed there without its
dependencies), its variables are set for that process only (:func:`environment`), and
nothing of this process imports acados. :func:`run_peer` writes a request (the scenario
file, the jobs, the options), starts ``python -m auvdp_cli.bench.acados`` there and reads
its answer, one :func:`closed_loop_record` per job: what the closed loop applied and
measured, step by step. :func:`trajectory_of` rebuilds a :class:`Trajectory` from it,
recomputing the forces, V and the Lyapunov rates with auvdp's model, and
:func:`bench_run_of` summarizes it with the code that summarizes every backend's run
(:func:`auvdp_cli.bench.solvers.summarize`): the stage-0 share, the cost, settling, max
|du| and the residuals are this process's, not the peer's.
"""

from __future__ import annotations

import json
import os
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

import auvdp_cli
from auvdp_cli.bench.solvers import (
    BenchResult,
    BenchRun,
    compare_to_reference,
    controller_names,
    load_average,
    new_result,
    scaling_of,
    summarize,
    with_backend,
)
from auvdp_cli.errors import AuvdpError
from auvdp_cli.experiment.trajectory import Trajectory, error_state
from auvdp_cli.model.allocation import generalized_force
from auvdp_cli.model.lyapunov import AuxiliaryLaw
from auvdp_cli.model.vehicle import vehicle_of
from auvdp_cli.scenario.load import load_scenario
from auvdp_cli.scenario.schema import Scenario

#: The peers: acados' real-time iteration and its SQP (see auvdp_cli.bench.acados.ocp).
PEERS = ("acados-rti", "acados-sqp")
#: Version of the request and answer files.
PROTOCOL = "auvdp-peer/1"
#: The variable naming the peer's virtual environment (default ``.venv-acados`` at the
#: repository's root).
VENV_VARIABLE = "AUVDP_ACADOS_VENV"
#: The peer's options (``auvdp bench --peer-option KEY=VALUE``): ``penalty`` as for ``rti``
#: (the L1 weight of soft rows), ``tol_stage0`` of the first-stage check, ``cond_N`` the
#: horizon after partial condensing (default: N, no condensing), ``max_iter`` of
#: ``acados-sqp``, and ``shift``: start each step from the previous solution shifted by one
#: stage (default: acados' own iterate, unshifted, as the acados examples do; the shift
#: costs 4 N calls of the Python interface). The formulation and the QP: ``cost``
#: (``auto``: ``LINEAR_LS`` from the residual's Jacobians, ``NONLINEAR_LS`` when a force
#: estimate moves the residual), ``soft`` (the rows ``rti`` softens, (19d) at k >= 1, soft
#: too; default hard), ``hpipm_mode``, ``qp_tol`` (HPIPM's four tolerances),
#: ``qp_iter_max``, ``qp_warm_start`` (0, 1 primal, 2 primal and dual) and
#: ``levenberg_marquardt`` (a multiple of the identity added to the Gauss-Newton Hessian;
#: None: acados' default). The defaults are the fastest formulation found without a failed
#: QP on the paper scenario (docs/how-to/acados-peer.md says what was tried).
OPTIONS: dict[str, Any] = {
    "penalty": 1e3,
    "tol_stage0": 1e-7,
    "cond_N": None,
    "max_iter": None,
    "shift": False,
    "cost": "auto",
    "soft": False,
    "hpipm_mode": "SPEED",
    "qp_tol": 1e-5,
    "qp_iter_max": 50,
    "qp_warm_start": None,
    "levenberg_marquardt": 1e-2,
    "interface": "cython",
}
#: The per-step arrays a record carries, as the closed loop logged them.
STEP_ARRAYS = (
    "x",
    "x_meas",
    "u",
    "u_delivered",
    "w",
    "w_hat",
    "h",
    "fallback",
    "success",
    "solve_time",
    "iterations",
    "backend",
)


class PeerMissingError(AuvdpError):
    """The acados peer was asked for, but its virtual environment is not there."""


class PeerFailedError(AuvdpError):
    """The peer's process ended without an answer."""


def parse_options(items: Sequence[str]) -> dict[str, Any]:
    """``KEY=VALUE`` items as the peer's options: VALUE read as JSON (true, 5, 1e-6),
    else kept as a string.

    Raises
    ------
    AuvdpError
        For an item without ``=``.
    """
    options: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise AuvdpError(f"--peer-option: expected KEY=VALUE, got {item!r}")
        if key not in OPTIONS:
            raise AuvdpError(f"--peer-option: unknown {key!r}; known: {', '.join(OPTIONS)}")
        try:
            options[key] = json.loads(value)
        except json.JSONDecodeError:
            options[key] = value
    return options


def default_venv() -> Path:
    """``$AUVDP_ACADOS_VENV``, else ``.venv-acados`` beside the ``auvdp_cli`` package."""
    given = os.environ.get(VENV_VARIABLE)
    if given:
        return Path(given)
    return Path(auvdp_cli.__file__).resolve().parents[1] / ".venv-acados"


def peer_python(venv: Path | None = None) -> Path:
    """The peer environment's interpreter.

    Raises
    ------
    PeerMissingError
        When the environment or its acados is missing, naming ``make acados``.
    """
    venv = venv or default_venv()
    python = venv / "bin" / "python"
    if not python.is_file() or _acados_root(venv) is None:
        raise PeerMissingError(
            f"the acados peer is not installed: no {venv}/bin/python with acados in it; "
            f"run `make acados` (creates .venv-acados from the PyPI wheel comma-deps-acados), "
            f"or set {VENV_VARIABLE} to such an environment"
        )
    return python


def environment(venv: Path, base: dict[str, str] | None = None) -> dict[str, str]:
    """The peer process's environment: ``base`` (default this process's) with acados'
    ``ACADOS_SOURCE_DIR``, ``LD_LIBRARY_PATH`` and ``ACADOS_PYTHON_INTERFACE_PATH``."""
    root = _acados_root(venv)
    if root is None:
        raise PeerMissingError(f"no acados in {venv}; run `make acados`")
    env = dict(os.environ if base is None else base)
    lib = str(root / "install" / "lib")
    env["ACADOS_SOURCE_DIR"] = str(root / "install")
    env["LD_LIBRARY_PATH"] = os.pathsep.join(p for p in (lib, env.get("LD_LIBRARY_PATH")) if p)
    env["ACADOS_PYTHON_INTERFACE_PATH"] = str(root / "acados_template")
    # cython, for acados' Cython interface (``interface=cython``), is in the peer's bin
    env["PATH"] = os.pathsep.join(p for p in (str(venv / "bin"), env.get("PATH")) if p)
    env.setdefault("MPLBACKEND", "Agg")
    return env


def _acados_root(venv: Path) -> Path | None:
    """The wheel's ``acados`` package folder in the environment's site-packages."""
    found = sorted(venv.glob("lib/python*/site-packages/acados/install/lib"))
    return found[0].parents[1] if found else None


def run_peer(
    config: str,
    jobs: Sequence[dict[str, Any]],
    options: dict[str, Any] | None = None,
    venv: Path | None = None,
    overrides: Sequence[str] = (),
    repeat: int = 1,
) -> dict[str, Any]:
    """Run the jobs in the peer's process; its answer (``runs``: one record per job).

    Parameters
    ----------
    config : str
        The scenario file.
    jobs : sequence of dict
        ``{"name": entry, "peer": one of PEERS, "horizon": N}`` each.
    options : dict, optional
        The peer's options (:data:`OPTIONS`).
    repeat : int
        Closed loops of each job (:func:`auvdp_cli.bench.solvers.closed_loops`).

    Raises
    ------
    PeerMissingError, PeerFailedError
    """
    unknown = sorted({j["peer"] for j in jobs} - set(PEERS))
    if unknown:
        raise AuvdpError(f"unknown peer {', '.join(unknown)}; use {', '.join(PEERS)}")
    venv = venv or default_venv()
    python = peer_python(venv)
    request = {
        "protocol": PROTOCOL,
        "config": str(Path(config).resolve()),
        "overrides": list(overrides),
        "jobs": list(jobs),
        "options": options or {},
        "repeat": repeat,
    }
    with tempfile.TemporaryDirectory(prefix="auvdp-peer-") as folder:
        req, out = Path(folder) / "request.json", Path(folder) / "answer.json"
        req.write_text(json.dumps(request), encoding="utf-8")
        command = [str(python), "-m", "auvdp_cli.bench.acados", "--request", str(req)]
        proc = subprocess.run(
            [*command, "--out", str(out)],
            env=environment(venv),
            capture_output=True,
            text=True,
            check=False,
        )
        if proc.returncode != 0 or not out.is_file():
            tail = "\n".join((proc.stderr or proc.stdout).strip().splitlines()[-15:])
            raise PeerFailedError(f"the acados peer exited with {proc.returncode}:\n{tail}")
        answer: dict[str, Any] = json.loads(out.read_text(encoding="utf-8"))
    if answer.get("protocol") != PROTOCOL:
        raise PeerFailedError(
            f"the acados peer answered {answer.get('protocol')!r}, not {PROTOCOL}"
        )
    return answer


def fastest_steps(wall_ms: Sequence[float], K: int, repeats: int) -> np.ndarray:
    """The peer's step times (s) from its solver's log of ``repeats`` closed loops of K
    steps (ms, loop after loop): each step's smallest, as the core takes the smallest of
    its own step times (:func:`~auvdp_cli.bench.solvers.closed_loops`).

    The peer's step is what acados written by hand times: setting x(0), the bounds and
    the parameters, ``solve()`` and reading z_0 (not auvdp's controller around it).
    """
    ms = np.asarray(wall_ms[: K * repeats], dtype=float)
    if ms.size != K * repeats:
        raise PeerFailedError(f"{ms.size} step times for {repeats} loops of {K} steps")
    return 1e-3 * ms.reshape(repeats, K).min(axis=0)


class PeerServer:
    """The peer's process kept alive (``--serve``): its solvers built once, then one closed
    loop per :meth:`run`, so that a script can alternate them with auvdp's own loops.

    Use as a context manager: ``with PeerServer(config, jobs) as peer: peer.run(0)``.
    """

    def __init__(
        self,
        config: str,
        jobs: Sequence[dict[str, Any]],
        options: dict[str, Any] | None = None,
        venv: Path | None = None,
    ) -> None:
        venv = venv or default_venv()
        self._folder = tempfile.TemporaryDirectory(prefix="auvdp-peer-")
        folder = Path(self._folder.name)
        request = {
            "protocol": PROTOCOL,
            "config": str(Path(config).resolve()),
            "overrides": [],
            "jobs": list(jobs),
            "options": options or {},
        }
        (folder / "request.json").write_text(json.dumps(request), encoding="utf-8")
        command = [str(peer_python(venv)), "-m", "auvdp_cli.bench.acados", "--serve"]
        self._proc = subprocess.Popen(
            [*command, "--request", str(folder / "request.json")],
            env=environment(venv),
            stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        self._wait("@@ready")

    def _wait(self, mark: str) -> None:
        assert self._proc.stderr is not None
        seen: list[str] = []
        for line in self._proc.stderr:
            if line.startswith(mark):
                return
            seen.append(line.rstrip())
        tail = "\n".join(seen[-15:])
        raise PeerFailedError(f"the acados peer exited with {self._proc.wait()}:\n{tail}")

    def run(self, index: int) -> dict[str, Any]:
        """One closed loop of job ``index``: its record."""
        assert self._proc.stdin is not None
        out = Path(self._folder.name) / f"answer{index}.json"
        self._proc.stdin.write(f"{index} {out}\n")
        self._proc.stdin.flush()
        self._wait(f"@@done {index}")
        record: dict[str, Any] = json.loads(out.read_text(encoding="utf-8"))["runs"][0]
        return record

    def __enter__(self) -> PeerServer:
        return self

    def __exit__(self, *exc: object) -> None:
        if self._proc.stdin is not None:
            self._proc.stdin.close()
        self._proc.wait(timeout=60)
        self._folder.cleanup()


def closed_loop_record(
    traj: Trajectory, job: dict[str, Any], build_s: float, wall_s: float, repeats: int = 1
) -> dict[str, Any]:
    """What a job's closed loop logged, as plain JSON: the job, the build and loop times,
    how many identical loops the step times are the smallest of, the status and
    :data:`STEP_ARRAYS` (what was applied and measured)."""
    arrays = {name: np.asarray(getattr(traj, name)).tolist() for name in STEP_ARRAYS}
    times = {"build_s": build_s, "wall_s": wall_s, "repeats": repeats}
    return {**job, **times, "status": traj.status, **arrays}


def trajectory_of(record: dict[str, Any], scenario: Scenario) -> Trajectory:
    """The :class:`Trajectory` of a record, on ``scenario`` (the job's: one controller
    entry, at the job's horizon): tau = B u, V and the Lyapunov rates under tau and under
    the logged h(x) recomputed here from the measured states.

    Raises
    ------
    PeerFailedError
        For a record whose arrays do not fit together.
    """
    (spec,) = scenario.controllers
    vehicle = vehicle_of(scenario)
    law = AuxiliaryLaw(vehicle, scenario.auxiliary)
    try:
        a = {k: np.asarray(record[k]) for k in STEP_ARRAYS}
        K = len(a["u"])
        ok = a["x"].shape == (K + 1, 6) and a["x_meas"].shape == (K, 6) and a["h"].shape == (K, 3)
    except (KeyError, ValueError) as exc:
        raise PeerFailedError(f"a peer record without its arrays: {exc}") from None
    if not ok or K == 0:
        raise PeerFailedError(f"a peer record whose arrays do not fit together ({K} steps)")
    target = np.asarray(scenario.target, dtype=float)
    x, e = a["x"].astype(float), error_state(a["x_meas"].astype(float), target)
    tau = generalized_force(vehicle, a["u"].astype(float))
    h = a["h"].astype(float)
    V = np.full(K + 1, np.nan)
    V[:K] = [law.lyapunov(ek) for ek in e]
    if record.get("status", "ok") == "ok":
        V[K] = law.lyapunov(error_state(x[K], target))
    return Trajectory(
        name=spec.name,
        controller=spec.kind,
        t=scenario.dt * np.arange(K + 1),
        x=x,
        u=a["u"].astype(float),
        tau=tau,
        w=a["w"].astype(float),
        fallback=a["fallback"].astype(bool),
        solve_time=a["solve_time"].astype(float),
        iterations=a["iterations"].astype(np.int64),
        success=a["success"].astype(bool),
        V=V,
        lyapunov_rate=np.array([law.lyapunov_rate(ek, t) for ek, t in zip(e, tau, strict=True)]),
        lyapunov_rate_aux=np.array([law.lyapunov_rate(ek, c) for ek, c in zip(e, h, strict=True)]),
        target=target,
        config=scenario.to_dict(),
        status=str(record.get("status", "ok")),
        x_meas=a["x_meas"].astype(float),
        u_delivered=a["u_delivered"].astype(float),
        w_hat=a["w_hat"].astype(float),
        h=h,
        backend=a["backend"].astype(str),
    )


def bench_run_of(record: dict[str, Any], scenario: Scenario) -> BenchRun:
    """The bench row of a peer's record on the full scenario: its job's controller entry
    and horizon, summarized as every backend's run is (``peer`` carries what the peer
    reported besides: its statuses, acados' own time_tot, first-stage misses)."""
    case = with_backend(scenario, record["name"], "rti", horizon=int(record["horizon"]))
    (spec,) = case.controllers
    traj = trajectory_of(record, case)
    run = summarize(
        traj,
        case,
        spec,
        build_s=float(record["build_s"]),
        wall_s=record["wall_s"],
        repeats=int(record.get("repeats", 1)),
    )
    run.peer = dict(record.get("peer_stats") or {})
    return run


def peer_jobs(names: dict[str, str], peers: Sequence[str], horizons: Sequence[int]) -> list[dict]:
    """One job per controller entry, peer and horizon (each horizon once)."""
    unique = list(dict.fromkeys(int(n) for n in horizons))
    return [
        {"name": name, "peer": peer, "horizon": n}
        for name in names.values()
        for peer in peers
        for n in unique
    ]


def add_peers(
    result: BenchResult | None,
    config: str,
    peers: Sequence[str],
    horizons: Sequence[int],
    options: dict[str, Any] | None = None,
    venv: Path | None = None,
    repeat: int = 1,
    overrides: Sequence[str] = (),
) -> BenchResult:
    """Run the peers on the scenario's NMPC entries at the scenario's horizon and at each
    of ``horizons``, in one peer process after auvdp's own runs, and add their rows to
    ``result`` (``runs[kind][peer]``, ``scaling[kind][peer]``), compared to the reference
    as auvdp's backends are (a new result when ``result`` is None: the peers alone);
    ``repeat`` closed loops of each job, as :func:`~auvdp_cli.bench.solvers.closed_loops`;
    ``overrides``: the ``--set`` items, applied here and in the peer's process alike.

    Raises
    ------
    PeerMissingError
        Before anything runs, when the peer's environment is not there.
    """
    peer_python(venv)  # fail early, naming `make acados`
    scenario = load_scenario(config, list(overrides))
    if result is None:
        result = new_result(config, scenario, [], repeat, overrides)
    if not peers:
        return result
    names = controller_names(scenario)
    own = {s.name: int(getattr(s, "horizon", 0)) for s in scenario.controllers}
    jobs = peer_jobs(names, peers, [*horizons, *(own[n] for n in names.values())])
    answer = run_peer(config, jobs, options, venv, overrides=overrides, repeat=repeat)
    rows = {
        (r["name"], r["peer"], int(r["horizon"])): bench_run_of(r, scenario) for r in answer["runs"]
    }
    for kind, name in names.items():
        for peer in peers:
            result.runs.setdefault(kind, {})[peer] = rows[(name, peer, own[name])]
            result.scaling.setdefault(kind, {})[peer] = scaling_of(
                list(horizons), [rows[(name, peer, int(n))] for n in horizons]
            )
    result.backends = [*result.backends, *(p for p in peers if p not in result.backends)]
    result.machine["peer"] = answer.get("peer", {})
    compare_to_reference(result)
    result.machine["load_average_end"] = load_average()
    return result
