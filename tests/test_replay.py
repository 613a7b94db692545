"""A sweep rerun with nothing to do is answered from the folder's record, as a rerun would."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from auvdp_cli import api
from auvdp_cli.cli import replay
from auvdp_cli.cli.app import app
from tests.conftest import CONFIGS, ROOT

ARGS = ["sweep", str(CONFIGS / "smoke.yaml"), "--set", "duration=0.3", "--only", "pd"]
ARGS += ["--workers", "1", "--grid", "auxiliary.kp=5,10", "--no-plots"]


def sweep(folder: Path, *extra: str) -> tuple[str, str]:
    result = CliRunner().invoke(app, [*ARGS, "--out", str(folder), *extra])
    assert result.exit_code == 0, result.output
    return result.stdout, result.stderr


def no_sweep_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("the sweep ran")

    monkeypatch.setattr(api, "sweep_scenario", refuse)


def test_a_rerun_prints_from_the_record_what_a_rerun_prints(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = tmp_path / "sweep"
    sweep(folder)
    (folder / replay.STAMP).unlink()
    expected = sweep(folder)  # a rerun of the library, which records its answer again
    assert "nothing to run" in expected[1]
    no_sweep_runs(monkeypatch)
    assert sweep(folder) == expected
    assert sweep(folder, "--json")[0].startswith("{")


@pytest.mark.parametrize("change", ["touch", "remove", "option"])
def test_a_changed_folder_or_command_runs_the_sweep(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, change: str
) -> None:
    sweep(tmp_path)
    run = next((tmp_path / "runs").glob("*.h5"))
    extra = []
    if change == "touch":
        os.utime(run, ns=(run.stat().st_atime_ns, run.stat().st_mtime_ns + 1))
    elif change == "remove":
        (tmp_path / "summary.csv").unlink()
    else:
        extra = ["--set", "auxiliary.kd=11"]
    no_sweep_runs(monkeypatch)
    result = CliRunner().invoke(app, [*ARGS, "--out", str(tmp_path), *extra])
    assert isinstance(result.exception, AssertionError) and "the sweep ran" in str(result.exception)


def test_the_key_follows_the_scenario_file(tmp_path: Path) -> None:
    config = tmp_path / "s.yaml"
    config.write_text("name: a\n")
    first = replay.key(config, {"grid": ["auxiliary.kp=5,10"]})
    assert replay.key(config, {"grid": ["auxiliary.kp=5,10"]}) == first
    assert replay.key(config, {"grid": ["auxiliary.kp=5,11"]}) != first
    config.write_text("name: b\n")
    assert replay.key(config, {"grid": ["auxiliary.kp=5,10"]}) != first


def test_a_replay_converts_no_option_and_loads_no_library(tmp_path: Path) -> None:
    """Typer converts options with pydantic, whose import costs more than the replay: the
    answer comes from the command's words alone."""
    sweep(tmp_path)
    code = (
        "import sys\n"
        "from auvdp_cli.cli.app import app\n"
        "try:\n"
        "    app(sys.argv[1:], prog_name='auvdp')\n"
        "except SystemExit as exc:\n"
        "    assert not exc.code, exc.code\n"
        "print([m for m in ('pydantic', 'casadi', 'h5py', 'auvdp_cli.api') if m in sys.modules])"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, *ARGS, "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        check=True,
        cwd=os.getcwd(),  # the replay key holds the working folder
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert "nothing to run" in done.stderr
    assert done.stdout.strip().splitlines()[-1] == "[]"
