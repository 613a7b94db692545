"""Start-up: what a command imports, in a fresh interpreter. ``--version``, ``--help``, a
command's help, ``configs`` and shell completion import neither CasADi nor h5py nor
matplotlib; a run without figures imports no matplotlib."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import CONFIGS, HANG

HEAVY = ("casadi", "h5py", "matplotlib")
PROBE = f"""
import json, sys
from auvdp_cli.cli.app import app
try:
    app(json.loads(sys.argv[1]), prog_name="auvdp")
except SystemExit:
    pass
with open(sys.argv[2], "w") as f:
    json.dump(sorted(m for m in {HEAVY} if m in sys.modules), f)
"""


def imported(tmp_path: Path, *args: str, env: dict[str, str] | None = None) -> list[str]:
    """The heavy modules imported after ``auvdp ARGS`` in a fresh interpreter."""
    report = tmp_path / "modules.json"
    done = subprocess.run(
        [sys.executable, "-c", PROBE, json.dumps(list(args)), str(report)],
        capture_output=True, text=True, timeout=HANG, cwd=tmp_path,
        env={**os.environ, "MPLBACKEND": "Agg", **(env or {})},
    )  # fmt: skip
    assert report.exists(), done.stderr
    return list(json.loads(report.read_text()))


@pytest.mark.parametrize(
    "args", [["--version"], ["--help"], ["run", "--help"], ["sweep", "-h"], ["configs"]]
)
def test_light_commands_import_nothing_heavy(tmp_path: Path, args: list[str]) -> None:
    assert imported(tmp_path, *args) == []


def test_shell_completion_imports_nothing_heavy(tmp_path: Path) -> None:
    env = {"_AUVDP_COMPLETE": "complete_bash", "COMP_WORDS": "auvdp run pa", "COMP_CWORD": "2"}
    assert imported(tmp_path, env=env) == []


@pytest.mark.slow  # two runs in fresh interpreters, a start-up cost and not the science
def test_a_run_without_figures_imports_no_matplotlib(tmp_path: Path) -> None:
    args = ["run", str(CONFIGS / "smoke.yaml"), "--set", "duration=0.2", "--only", "pd", "-q"]
    args += ["--out", str(tmp_path / "out")]
    assert imported(tmp_path, *args, "--no-plots") == ["casadi", "h5py"]  # the probe sees them
    assert imported(tmp_path, *args) == ["casadi", "h5py", "matplotlib"]
