"""The acados peer of ``auvdp bench``: its records become the bench's own rows, the CLI
says what to do when the peer is missing, the core never imports acados, and (when
``make acados`` has been run) the peer's closed loop holds the first stage's exact
constraints. No timing is asserted."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from auvdp_cli.api import run_controller
from auvdp_cli.bench import peer
from auvdp_cli.bench.solvers import summarize, with_backend
from auvdp_cli.cli.app import app
from tests.conftest import CONFIGS, paper_scenario

SHORT = ("duration=1.0",)


def _record(name: str = "inmpc", horizon: int = 5) -> tuple[dict, object]:
    """A peer's record of a short auvdp rti run, through JSON as the peer sends it, and the
    job's scenario."""
    s = with_backend(paper_scenario(*SHORT), name, "rti", horizon=horizon)
    traj = run_controller(s, name)
    job = {"name": name, "peer": "acados-rti", "horizon": horizon}
    record = peer.closed_loop_record(traj, job, build_s=1.5, wall_s=0.2)
    record["peer_stats"] = {"statuses": {"0": len(traj.u)}, "stage0_misses": 0}
    return json.loads(json.dumps(record)), (s, traj)


@pytest.mark.parametrize("name", ["nmpc", "inmpc"])
def test_record_becomes_the_same_bench_row(name: str) -> None:
    """A record read back gives the row the core computes from the run itself: the forces,
    V and the Lyapunov rates are recomputed from what was applied and measured."""
    record, (s, traj) = _record(name)
    (spec,) = s.controllers
    row = peer.bench_run_of(record, paper_scenario(*SHORT))
    direct = summarize(traj, s, spec, build_s=1.5, wall_s=0.2)
    assert row.stage0_share == direct.stage0_share == 1.0
    assert row.closed_loop_cost == pytest.approx(direct.closed_loop_cost, rel=1e-12)
    assert row.residuals.keys() == direct.residuals.keys()
    for key, value in direct.residuals.items():
        assert row.residuals[key] == pytest.approx(value, abs=1e-9), key
    assert row.max_du == pytest.approx(direct.max_du)
    assert row.solve_ms == direct.solve_ms and row.fallbacks == direct.fallbacks == 0
    assert row.build_s == 1.5 and row.peer["statuses"] == {"0": len(traj.u)}
    rebuilt = peer.trajectory_of(record, s)
    np.testing.assert_allclose(rebuilt.lyapunov_rate, traj.lyapunov_rate, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(rebuilt.V, traj.V, rtol=1e-12)


def test_core_checks_the_peers_inputs_itself() -> None:
    """The stage-0 share is the core's: a thrust the peer applied beyond (19e) at one step
    counts against it, whatever else the peer reported."""
    record, _ = _record("inmpc")
    u = np.array(record["u"])
    u[3] += 60.0  # B+ u: a force far beyond h(x) +- dtau_max at step 3
    record["u"] = u.tolist()
    row = peer.bench_run_of(record, paper_scenario(*SHORT))
    assert row.stage0_share == pytest.approx(1 - 1 / len(u))
    assert row.residuals["dtau"] > 0


def test_broken_records_are_refused() -> None:
    record, (s, _) = _record("nmpc")
    short = dict(record, x=record["x"][:-2])
    with pytest.raises(peer.PeerFailedError, match="do not fit"):
        peer.trajectory_of(short, s)
    with pytest.raises(peer.PeerFailedError, match="without its arrays"):
        peer.trajectory_of({k: v for k, v in record.items() if k != "h"}, s)


def test_jobs_each_horizon_once() -> None:
    jobs = peer.peer_jobs({"nmpc": "nmpc", "inmpc": "inmpc"}, ["acados-rti"], [5, 10, 5])
    assert [(j["name"], j["horizon"]) for j in jobs] == [
        ("nmpc", 5),
        ("nmpc", 10),
        ("inmpc", 5),
        ("inmpc", 10),
    ]


def test_environment_only_for_the_peer(tmp_path: Path) -> None:
    """acados' variables go into the child's environment, not this process's."""
    lib = tmp_path / "lib" / "python3.11" / "site-packages" / "acados" / "install" / "lib"
    lib.mkdir(parents=True)
    env = peer.environment(tmp_path, base={"LD_LIBRARY_PATH": "/elsewhere"})
    assert env["LD_LIBRARY_PATH"].split(":") == [str(lib), "/elsewhere"]
    assert env["ACADOS_SOURCE_DIR"] == str(lib.parent)
    assert env["ACADOS_PYTHON_INTERFACE_PATH"].endswith("acados/acados_template")

    assert str(lib) not in os.environ.get("LD_LIBRARY_PATH", "")
    with pytest.raises(peer.PeerMissingError, match="make acados"):
        peer.peer_python(tmp_path)  # acados but no interpreter


def test_cli_names_make_acados_when_the_peer_is_missing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(peer.VENV_VARIABLE, str(tmp_path / "nothing-here"))
    runner = CliRunner()
    for args in (["--peer", "acados-rti"], ["--backend", "acados-sqp"]):
        done = runner.invoke(app, ["bench", str(CONFIGS / "smoke.yaml"), *args])
        assert done.exit_code == 2, done.output
        assert "make acados" in done.output and "Traceback" not in done.output
    done = runner.invoke(app, ["bench", str(CONFIGS / "smoke.yaml"), "--peer", "acados"])
    assert done.exit_code == 2 and "unknown acados" in done.output


def test_core_never_imports_acados() -> None:
    """Importing the CLI, the bench and the peer's host side loads no acados module."""
    code = (
        "import sys, auvdp_cli.cli.app, auvdp_cli.bench.peer, auvdp_cli.bench.solvers;"
        "print([m for m in sys.modules if m.split('.')[0] == 'acados' or '.acados' in m])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.slow
def test_peer_holds_the_first_stage_at_n5() -> None:
    """acados SQP_RTI and SQP at N = 5 on 3 s of the paper scenario, in the peer's own
    process: every applied input holds the exact first-stage constraints, every residual
    is <= 0, as the core computes them."""
    try:
        peer.peer_python()
    except peer.PeerMissingError as exc:
        pytest.skip(f"no acados peer ({exc})")
    overrides = ["duration=3.0"]
    jobs = [
        {"name": name, "peer": mode, "horizon": 5}
        for name in ("nmpc", "inmpc")
        for mode in peer.PEERS
    ]
    config, options = str(CONFIGS / "paper.yaml"), {"interface": "ctypes"}  # builds in seconds
    answer = peer.run_peer(config, jobs, options, overrides=overrides)
    assert answer["peer"]["casadi"].startswith("3.6")  # the wheel's own casadi, not ours
    assert len(answer["runs"]) == len(jobs)
    for record in answer["runs"]:
        row = peer.bench_run_of(record, paper_scenario(*overrides))
        what = (record["name"], record["peer"])
        assert row.status == "ok", what
        assert row.stage0_share == 1.0, what
        assert all(v <= 1e-6 for v in row.residuals.values()), (what, row.residuals)
        assert sum(row.peer["statuses"].values()) == 30, what
        assert row.fallbacks <= 1, what  # step 0 of the scenario is degenerate (v = 0)


def test_peer_options_from_the_command_line() -> None:
    assert peer.parse_options(["shift=true", "cond_N=5", "tol_stage0=1e-6"]) == {
        "shift": True,
        "cond_N": 5,
        "tol_stage0": 1e-6,
    }
    assert peer.parse_options(["hpipm_mode=ROBUST", "qp_tol=1e-8", "soft=false"]) == {
        "hpipm_mode": "ROBUST",
        "qp_tol": 1e-8,
        "soft": False,
    }
    with pytest.raises(peer.AuvdpError, match="unknown 'shfit'"):
        peer.parse_options(["shfit=true"])
    with pytest.raises(peer.AuvdpError, match="KEY=VALUE"):
        peer.parse_options(["shift"])


def test_peer_step_times_are_each_steps_fastest_loop() -> None:
    """The peer's log of 2 loops of 3 steps (ms) becomes each step's smallest (s); a log
    of another length is refused."""
    times = peer.fastest_steps([1.0, 5.0, 3.0, 2.0, 4.0, 1.0], K=3, repeats=2)
    np.testing.assert_allclose(times, [1e-3, 4e-3, 1e-3])
    np.testing.assert_allclose(peer.fastest_steps([2.0, 1.0, 7.0], K=2, repeats=1), [2e-3, 1e-3])
    with pytest.raises(peer.PeerFailedError, match="5 step times"):
        peer.fastest_steps([1.0] * 5, K=3, repeats=2)


@pytest.mark.slow
def test_peer_linear_cost_is_the_nonlinear_one() -> None:
    """The residual is affine in (x, z) without a force estimate, so LINEAR_LS (the peer's
    default there) and NONLINEAR_LS are the same Gauss-Newton QP: the same thrusts, through
    acados' Cython interface (the default) and its ctypes one alike."""
    try:
        peer.peer_python()
    except peer.PeerMissingError as exc:
        pytest.skip(f"no acados peer ({exc})")
    overrides, jobs = ["duration=2.0"], [{"name": "inmpc", "peer": "acados-rti", "horizon": 5}]
    config = str(CONFIGS / "paper.yaml")
    runs = [
        peer.run_peer(config, jobs, {"cost": cost, "interface": api}, overrides=overrides)["runs"][
            0
        ]
        for cost, api in (("LINEAR_LS", "cython"), ("NONLINEAR_LS", "ctypes"))
    ]
    assert [r["peer_stats"]["options"]["cost"] for r in runs] == ["LINEAR_LS", "NONLINEAR_LS"]
    np.testing.assert_allclose(runs[0]["u"], runs[1]["u"], rtol=1e-6, atol=1e-6)
    assert runs[0]["fallback"] == runs[1]["fallback"]
