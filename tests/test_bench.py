"""The benchmark's plumbing and its formulas, on tiny runs (no timing is asserted)."""

from __future__ import annotations

import io
import json
import re
import shutil
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import pytest
from rich.console import Console
from typer.testing import CliRunner

from auvdp_cli.api import load_scenario, run_controller
from auvdp_cli.bench import solvers
from auvdp_cli.bench import sweep as bench_sweep
from auvdp_cli.bench.columns import MEANING
from auvdp_cli.bench.solvers import (
    BenchResult,
    closed_loop_cost,
    closed_loops,
    format_bench,
    residuals,
    run_bench,
    run_summary,
    stage0_held,
)
from auvdp_cli.cli.app import app
from auvdp_cli.cli.bench_tables import BENCH_COLUMNS, bench_tables
from auvdp_cli.cli.output import json_text
from auvdp_cli.control import make_controller
from tests.conftest import CONFIGS, ROOT

SMOKE = str(CONFIGS / "smoke.yaml")
#: the committed result of `make results-bench`: every backend, N = 5..40, the sweep
MEASURED = ROOT / "docs" / "data" / "bench.json"
#: the smoke scenario's PD law alone, 3 steps: a bench that runs in milliseconds
PD_ONLY = ["--set", "duration=0.3", "--set", "controllers=[{kind: pd}]", "--horizons", "2"]


@pytest.mark.slow
def test_report_of_every_backend_and_horizon() -> None:
    result = run_bench(SMOKE, None, (2, 5))  # NLPs the other tests compile too
    assert set(result.runs) == {"pd", "nmpc", "inmpc"}
    law = result.runs.pop("pd")  # a control law: timed as it is, no backends, no scaling
    assert set(law) == {"closed-form"} and law["closed-form"].solve_ms.median > 0
    assert law["closed-form"].residuals["u"] <= 0 and "pd" not in result.scaling
    assert law["closed-form"].horizon is None
    for kind, runs in result.runs.items():
        assert set(runs) == {"sqp", "rti", "ipopt"}
        for r in runs.values():
            assert r.status == "ok" and r.fallbacks == 0 and r.stage0_share == 1.0
            assert r.build_s > 0 and r.max_du > 0
            assert r.horizon == load_scenario(SMOKE).only([kind]).controllers[0].horizon
            assert all(v <= 1e-6 for v in r.residuals.values()), (kind, r.residuals)
        assert runs["ipopt"].speedup == pytest.approx(1.0)
        scaling = result.scaling[kind]["sqp"]
        assert scaling.horizons == [2, 5] and len(scaling.median_ms) == 2
        assert len(scaling.build_s) == 2
        assert np.isfinite(scaling.exponent)
    text = format_bench(result)
    assert "solve time per step" in text and "exponent" in text
    data = json.loads(json.dumps(result.to_json_dict()))  # JSON-able
    assert data["runs"]["inmpc"]["sqp"]["solve_ms"]["median"] > 0
    assert "sweep" not in data


def test_closed_loop_cost_by_hand() -> None:
    """(4a) without the terminal term: dt sum_k e_k^T Q e_k + tau_k^T R tau_k."""
    s = load_scenario(SMOKE, ["duration=0.5"])
    traj = run_controller(s, "inmpc")
    (spec,) = s.only(["inmpc"]).controllers
    Q, R = np.diag(spec.Q), np.diag(spec.R)
    by_hand = sum(
        traj.dt * (traj.error[k] @ Q @ traj.error[k] + traj.tau[k] @ R @ traj.tau[k])
        for k in range(len(traj.u))
    )
    assert closed_loop_cost(traj, spec) == pytest.approx(by_hand, rel=1e-12)
    assert residuals(traj, s, spec)["dtau"] <= 1e-9


@pytest.mark.slow
def test_bench_cli_json_and_bad_input() -> None:
    runner = CliRunner()
    done = runner.invoke(app, ["bench", SMOKE, "--backend", "sqp", "--horizons", "2", "--json"])
    assert done.exit_code == 0, done.output
    assert json.loads(done.output)["backends"] == ["sqp"]
    bad = runner.invoke(app, ["bench", SMOKE, "--horizons", "5,x"])
    assert bad.exit_code == 2 and "--horizons" in bad.output
    bad = runner.invoke(app, ["bench", SMOKE, "--backend", "fatrop"])
    assert bad.exit_code == 2 and "unknown fatrop" in bad.output


@pytest.mark.slow
def test_bench_cold_cache_compiles_afresh(tmp_path: Path) -> None:
    """--cold-cache builds on an empty cache: the stage code of rti is compiled again even
    though the cache of this process already holds it."""
    from auvdp_cli import cache

    if not shutil.which(cache.COMPILER):
        pytest.skip("no C compiler")
    # the smoke scenario's inmpc alone, 3 steps: one controller's code to compile
    text = Path(SMOKE).read_text(encoding="utf-8").replace("duration: 3.0", "duration: 0.3")
    one = tmp_path / "one.yaml"
    one.write_text(text.split("controllers:")[0] + "controllers:\n  - kind: inmpc\n")
    runner = CliRunner()
    args = ["bench", str(one), "--backend", "rti", "--horizons", "2", "--json"]
    assert runner.invoke(app, args).exit_code == 0  # warm: whatever the cache holds
    before = len(cache.compiled_libraries())
    done = runner.invoke(app, [*args, "--cold-cache"])
    assert done.exit_code == 0, done.output
    assert len(cache.compiled_libraries()) > before


@pytest.mark.slow
def test_sweep_benchmark_runs_its_eight_points() -> None:
    seconds = bench_sweep.time_runs(str(CONFIGS / "paper-sweep.yaml"), 0.3, 1)
    assert seconds > 0
    result = {
        "runs": 8,
        "duration_s": 60.0,
        "workers": 2,
        "repeats": 5,
        "run_phase": {"seconds_1_worker": 8.0, "seconds_2_workers": 4.4, "ratio": 0.55},
        "command": {"seconds_1_worker": 9.0, "seconds_2_workers": 5.6, "ratio": 0.62},
    }
    text = bench_sweep.format_speedup(result)
    assert "run phase" in text and "ratio 0.55" in text and "ratio 0.62" in text


def test_stage0_share_checks_each_constraint() -> None:
    """The bench's exact first-stage check: every step of a short rti run holds; a force
    moved beyond (19e), a thrust beyond the box, or a contraction gap fails that step."""
    s = load_scenario(SMOKE, ["duration=0.5", "controllers.inmpc.solver=rti"])
    traj = run_controller(s, "inmpc")
    (spec,) = s.only(["inmpc"]).controllers
    held = stage0_held(traj, s, spec)
    assert held.shape == (len(traj.u),) and held.all()
    bad = traj.tau.copy()
    bad[2] = traj.h[2] + 40.0  # beyond dtau_max = 31.8
    object.__setattr__(traj, "tau", bad)
    assert stage0_held(traj, s, spec).tolist() == [k != 2 for k in range(len(traj.u))]
    r = run_summary(s.only(["inmpc"]), "inmpc")
    assert r.stage0_share == 1.0 and r.build_s > 0 and r.fallbacks == 0
    assert r.horizon == spec.horizon


def test_repeated_closed_loops_keep_each_steps_smallest_time(monkeypatch) -> None:
    """--repeat: the loops are run again with the same controller; each step's time is the
    smallest of the loops' (here they are the same computation: the same inputs); a loop
    that applied other inputs leaves the first loop's times, with a warning."""
    s = load_scenario(SMOKE).only(["inmpc"])
    controller = make_controller(s.controllers[0], s)
    loops = []
    real = solvers.simulate

    def simulate(*args):
        loops.append(real(*args))
        return loops[-1]

    monkeypatch.setattr(solvers, "simulate", simulate)
    traj, wall, repeats = closed_loops(s, controller, 3)
    assert repeats == 3 and len(loops) == 3 and wall > 0
    assert all(np.array_equal(t.u, loops[0].u) for t in loops)
    assert np.array_equal(traj.solve_time, np.min([t.solve_time for t in loops], axis=0))
    assert np.array_equal(traj.u, loops[0].u)

    def other(*args):  # a second loop that applied other inputs
        t = real(*args)
        loops.append(t if len(loops) == 0 else replace(t, u=t.u + 1.0))
        return loops[-1]

    loops.clear()
    monkeypatch.setattr(solvers, "simulate", other)
    with pytest.warns(UserWarning, match="other inputs"):
        traj, _, repeats = closed_loops(s, controller, 3)
    assert repeats == 1 and len(loops) == 2
    assert np.array_equal(traj.solve_time, loops[0].solve_time)


@pytest.mark.slow
def test_bench_cli_repeat() -> None:
    """--repeat R is recorded with the result and in each row; R < 1 is refused."""
    runner = CliRunner()
    args = ["bench", SMOKE, "--backend", "rti", "--horizons", "2", "--repeat", "2", "--json"]
    done = runner.invoke(app, args)
    assert done.exit_code == 0, done.output
    data = json.loads(done.output)
    assert data["scenario"]["repeat"] == 2
    assert {r["repeats"] for r in data["runs"]["inmpc"].values()} == {2}
    bad = runner.invoke(app, ["bench", SMOKE, "--repeat", "0"])
    assert bad.exit_code == 2 and "--repeat" in bad.output


# --- the report: 80 columns, every header explained (issue 28, item 10) -------------------


def rendered(result: BenchResult, width: int) -> list[str]:
    """The default report's lines on a console ``width`` wide (as the CLI's: no markup)."""
    console = Console(width=width, record=True, file=io.StringIO(), markup=False)
    console.print(bench_tables(result))
    return console.export_text().splitlines()


def measured() -> BenchResult:
    return BenchResult.from_json_dict(json.loads(MEASURED.read_text(encoding="utf-8")))


@pytest.mark.parametrize("width", [80, 120])  # a terminal; a pipe or a log (120 wide)
def test_the_default_report_fits_80_columns_and_explains_each_header(width: int) -> None:
    """The whole bench of the docs (3 backends, the PD law, 4 horizons, the sweep) within 80
    columns, no cell cut into an ellipsis, and a legend entry for every header shown and
    for the marks ``ref`` (the reference row) and ``-`` (a control law's row)."""
    lines = rendered(measured(), width)
    assert max(map(len, lines)) <= 80 and not any("…" in line for line in lines)
    text = "\n".join(lines)
    flat = " ".join(text.split())
    headers = [line.split() for line in lines if line.startswith("controller ")]
    result = measured()
    recorded = any(r.horizon is not None for runs in result.runs.values() for r in runs.values())
    assert headers[0] == [h for h in BENCH_COLUMNS if recorded or h != "N"]  # older files: no N
    assert headers[1] == ["controller", "backend", "N=5", "N=10", "N=20", "N=40", "p"]
    for header in [*headers[0], "N=n", "p", "ref", "-"]:
        assert f"{header}: {' '.join(MEANING[header].split())}" in flat, header
    rows: dict[tuple[str, ...], list[str]] = {}
    for line in lines:  # the step table's rows: the first of each pair
        if line.startswith("nmpc "):
            rows.setdefault(tuple(line.split()[:2]), line.split())
    at = headers[0].index("speed-up")
    assert rows[("nmpc", "ipopt")][at : at + 2] == ["ref", "ref"]  # the reference itself
    rti = result.runs["nmpc"]["rti"]
    assert rows[("nmpc", "rti")][at : at + 2] == [f"{rti.speedup:.1f}x", f"{rti.cost_change:+.2%}"]
    (pd,) = [line.split() for line in lines if line.startswith("pd ")]
    assert pd[at : at + 2] == ["-", "-"]
    assert "ratio: the time on 2 workers over the time on 1" in flat


def test_without_the_reference_the_report_says_why_there_is_no_speed_up() -> None:
    """With no ipopt run (``--backend sqp``) speed-up and cost are left out, and a line
    says why and how to have them; the horizon column shows each entry's N."""
    result = measured()
    for kind, runs in result.runs.items():
        result.runs[kind] = {b: replace(r, speedup=None, cost_change=None, horizon=5)
                             for b, r in runs.items() if b != "ipopt"}  # fmt: skip
    result.runs["pd"]["closed-form"].horizon = None
    lines = rendered(result, 80)
    assert max(map(len, lines)) <= 80
    header = next(line.split() for line in lines if line.startswith("controller "))
    assert header == [h for h in BENCH_COLUMNS if h not in ("speed-up", "cost")]
    assert [line.split()[2] for line in lines if line.startswith(("nmpc ", "inmpc "))][:4] == [
        "5"
    ] * 4
    flat = " ".join(" ".join(lines).split())
    assert "no ipopt run to compare with (add --backend ipopt)" in flat
    assert "ref:" not in flat and "-: does not apply: a control law" in flat


def test_a_result_reads_back_from_its_json() -> None:
    """BenchResult.from_json_dict inverts to_json_dict through the JSON text (NaN: null)."""
    data = json.loads(MEASURED.read_text(encoding="utf-8"))
    data.pop("recorded", None)
    again = json.loads(json_text(BenchResult.from_json_dict(data).to_json_dict()))
    unrecorded = {"horizon": None, "loop_ms": None, "steps_ms": None, "overhead_share": None}
    for kind, runs in data["runs"].items():  # the file predates these fields of each row
        for backend, r in runs.items():
            assert again["runs"][kind][backend] == {**unrecorded, **r}
    assert (
        again["scaling"]["inmpc"]["rti"]["median_ms"]
        == data["scaling"]["inmpc"]["rti"]["median_ms"]
    )
    assert again["sweep"] == data["sweep"] and again["machine"] == data["machine"]


def test_every_header_is_documented_in_the_how_to() -> None:
    """docs/how-to/benchmarks.md explains each header of the default and -v tables."""
    page = (ROOT / "docs" / "how-to" / "benchmarks.md").read_text(encoding="utf-8")
    missing = [h for h in MEANING if f"`{h}`" not in page]
    assert missing == []


def test_bench_set_applies_as_on_run_and_the_report_fits() -> None:
    """--set changes the bench's scenario as it changes run's (here: 0.3 s of the PD law
    alone), is recorded in the JSON and the report's first line; the default report fits
    80 columns, -v prints every column."""
    runner = CliRunner()
    done = runner.invoke(app, ["bench", SMOKE, *PD_ONLY, "--json"])
    assert done.exit_code == 0, done.output
    data = json.loads(done.stdout)
    assert data["scenario"]["duration_s"] == 0.3 and list(data["runs"]) == ["pd"]
    assert data["scenario"]["overrides"] == ["duration=0.3", "controllers=[{kind: pd}]"]
    assert len(data["runs"]["pd"]["closed-form"]["residuals"]) == 1 and data["scaling"] == {}
    done = runner.invoke(app, ["bench", SMOKE, *PD_ONLY], env={"COLUMNS": "80"})
    assert done.exit_code == 0, done.output
    lines = done.stdout.splitlines()
    assert " ".join(lines[0:2]).startswith(f"scenario: {SMOKE} (0.3 s) --set duration=0.3")
    assert max(map(len, lines)) <= 80
    assert [line.split()[:2] for line in lines if line.startswith("pd ")] == [["pd", "closed-form"]]
    wide = runner.invoke(app, ["bench", SMOKE, *PD_ONLY, "-v"], env={"COLUMNS": "80"})
    assert wide.exit_code == 0, wide.output
    assert any(
        re.match(r"controller +backend +N +median +p95 +p99", x) for x in wide.stdout.splitlines()
    )


def test_a_bad_set_is_the_same_one_line_error_as_on_run() -> None:
    """A wrong key in bench's --set is refused before any run, in run's words."""
    runner = CliRunner()
    args = [SMOKE, "--set", "controllers.1.horizn=3"]
    bench = runner.invoke(app, ["bench", *args])
    run = runner.invoke(app, ["run", *args, "--no-plots", "--out", "/nonexistent/never"])
    assert bench.exit_code == run.exit_code == 2
    assert bench.stderr == run.stderr
    assert bench.stderr.startswith("error: --set: controllers.1.horizn: ")
    assert "did you mean 'horizon'" in bench.stderr and len(bench.stderr.splitlines()) == 1
    assert bench.stdout == "" and "Traceback" not in bench.output


def test_a_row_records_the_loops_overhead_over_its_steps() -> None:
    """loop_ms - steps_ms is what the loop costs beside its controller, per step."""
    s = load_scenario(SMOKE, ["duration=0.5", "controllers=[{kind: pd}]"])
    traj = run_controller(s, "pd")
    (spec,) = s.controllers
    steps_s = float(traj.solve_time.sum())
    row = solvers.summarize(traj, s, spec, build_s=0.0, wall_s=3 * steps_s)
    assert row.steps_ms == pytest.approx(1e3 * steps_s / 5)
    assert row.loop_ms == pytest.approx(3 * row.steps_ms)
    assert row.overhead_share == pytest.approx(2.0)
    again = solvers.BenchRun.from_json_dict(json.loads(json.dumps(asdict(row))))
    assert (again.loop_ms, again.overhead_share) == (row.loop_ms, row.overhead_share)
