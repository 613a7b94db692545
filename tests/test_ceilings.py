"""Absurd sizes and bad output paths are answered before any work: one line, exit 2, and
nothing written (the ceilings of :mod:`auvdp_cli.scenario.ceilings`)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from typer.testing import CliRunner

from auvdp_cli.cli.app import app
from auvdp_cli.scenario import ceilings
from tests.conftest import CONFIGS

SMOKE = str(CONFIGS / "smoke.yaml")
SWEEP = str(CONFIGS / "paper-sweep.yaml")
runner = CliRunner()


def refused(args: list[str], *words: str) -> str:
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert "Traceback" not in result.output
    for word in words:
        assert word in result.output, result.output
    return result.output


@pytest.mark.parametrize(
    ("sets", "words"),
    [
        (["duration=1e8"], ["--set: duration: 1e+09 samples", "ceiling of 1000000", "MB"]),
        (["dt=1e-12"], ["duration: 3e+12 samples", "AUVDP_MAX_SAMPLES"]),
        (["controllers.nmpc.horizon=" + "9" * 400], ["a number of 400 digits"]),
        (["controllers.nmpc.horizon=200000"], ["controllers.nmpc.horizon: 200000", "of 100"]),
        (["controllers.inmpc.horizon=101"], ["controllers.inmpc.horizon: 101"]),
    ],
)
def test_absurd_sizes_are_refused_before_any_work(
    sets: list[str], words: list[str], tmp_path: Path
) -> None:
    out = tmp_path / "out"
    args = ["run", SMOKE, "--out", str(out)]
    for item in sets:
        args += ["--set", item]
    refused(args, *words)
    assert not out.exists()  # nothing was run, nothing written


def test_the_log_memory_ceiling_names_its_estimate(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("AUVDP_MAX_RUN_MB", "1")
    # 3000 s at 0.1 s: 30000 samples of ~360 bytes, about 11 MB
    estimate = ceilings.log_megabytes(30000, 4)
    assert 10 < estimate < 12
    refused(["check", SMOKE, "--set", "duration=3000"], "MB of estimated run log", "ceiling of 1")


def test_a_ceiling_can_be_raised(monkeypatch: pytest.MonkeyPatch) -> None:
    refused(["check", SMOKE, "--set", "controllers.nmpc.horizon=150"], "AUVDP_MAX_HORIZON")
    monkeypatch.setenv("AUVDP_MAX_HORIZON", "200")
    assert ceilings.HORIZON.value == 200
    result = runner.invoke(app, ["check", SMOKE, "--set", "controllers.nmpc.horizon=150"])
    assert result.exit_code == 0, result.output  # check builds no NLP
    monkeypatch.setenv("AUVDP_MAX_HORIZON", "inf")
    assert ceilings.HORIZON.value == float("inf")


@pytest.mark.parametrize("ceiling", [ceilings.SAMPLES, ceilings.RUN_MB, ceilings.HORIZON])
@pytest.mark.parametrize("text", ["not a number", "0", "-5", "nan", "1e3x"])
def test_a_ceiling_set_to_garbage_is_refused_in_one_line(
    ceiling: ceilings.Ceiling, text: str, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """Any variable of a ceiling that a run consults, set to anything but a positive number,
    is refused with one line naming it and its value, before anything is written (it was
    silently replaced by the default)."""
    monkeypatch.setenv(ceiling.variable, text)
    out = tmp_path / "out"
    args = ["run", SMOKE, "--set", "duration=0.3", "--no-plots", "--out", str(out)]
    output = refused(args, f"environment: {ceiling.variable}: {text!r} is not a positive number")
    assert len(output.strip().splitlines()) == 1
    assert not out.exists()


def test_the_sweep_ceiling_set_to_garbage_is_refused(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setenv("AUVDP_MAX_POINTS", "many")
    args = ["sweep", SWEEP, "--out", str(tmp_path / "out")]
    refused(args, "AUVDP_MAX_POINTS: 'many' is not a positive number")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("grids", "words"),
    [
        (["limits.du_max=linspace(1, 2, 1e12)"], ["limits.du_max: 1e+12", "values of one axis"]),
        (["limits.du_max=1:1e9:1"], ["limits.du_max: 1e+09"]),
        (
            ["limits.du_max=1:200:1", "controllers.inmpc.H=1:100:1"],
            ["the sweep: 120000 runs", "200 x 100 x 3 points x 2 controllers", "AUVDP_MAX_POINTS"],
        ),
    ],
)
def test_absurd_sweeps_are_refused_before_any_run(
    grids: list[str], words: list[str], tmp_path: Path
) -> None:
    out = tmp_path / "sweep"
    args = ["sweep", SWEEP, "--out", str(out)]
    for grid in grids:
        args += ["--grid", grid]
    refused(args, *words)
    assert not out.exists()


def test_a_monte_carlo_of_a_billion_starts_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "mc"
    sets = ["--set", "sweep={montecarlo: {samples: 1000000000}}"]
    refused(["sweep", SMOKE, *sets, "--out", str(out)], "sweep.montecarlo.samples: 1e+09")
    assert not out.exists()


@pytest.mark.parametrize("command", ["run", "sweep"])
def test_an_output_path_that_is_a_file_or_below_one_is_refused_first(
    command: str, tmp_path: Path
) -> None:
    config = SMOKE if command == "run" else SWEEP
    blocker = tmp_path / "a-file"
    blocker.write_text("keep me")
    refused([command, config, "--out", str(blocker)], "is a file, not a folder")
    refused([command, config, "--out", str(blocker / "below")], "lies below", "which is a file")
    assert blocker.read_text() == "keep me"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]


def test_an_output_folder_that_cannot_be_written_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Tests run as root, whom permissions do not stop: the check's answer is faked."""
    real = os.access
    monkeypatch.setattr(
        os, "access", lambda p, mode: False if Path(p) == tmp_path else real(p, mode)
    )
    refused(["run", SMOKE, "--out", str(tmp_path / "out")], "cannot write in", "permission")
    assert list(tmp_path.iterdir()) == []
