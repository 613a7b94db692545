"""A run folder with a damaged run file: `auvdp run` rewrites its own, and refuses to write
beside a damaged file it does not own (naming it)."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from auvdp_cli.cli.app import app
from auvdp_cli.store.runs import read_run
from tests.conftest import CONFIGS

runner = CliRunner()
ARGS = ["run", str(CONFIGS / "smoke.yaml"), "--set", "duration=0.3", "--only", "pd", "--no-plots"]


def test_a_damaged_file_of_the_run_itself_is_named_then_forced(tmp_path: Path) -> None:
    assert runner.invoke(app, [*ARGS, "--out", str(tmp_path)]).exit_code == 0
    whole = (tmp_path / "pd.h5").read_bytes()
    (tmp_path / "pd.h5").write_bytes(whole[:1000])  # a crash mid-write of an older tool
    result = runner.invoke(app, [*ARGS, "--out", str(tmp_path)])
    assert result.exit_code == 2 and "pd.h5" in result.output and "--force" in result.output
    assert (tmp_path / "pd.h5").read_bytes() == whole[:1000]  # nothing lost unasked
    forced = runner.invoke(app, [*ARGS, "--out", str(tmp_path), "--force"])
    assert forced.exit_code == 0, forced.output
    assert read_run(tmp_path / "pd.h5").status == "ok"


def test_a_damaged_file_of_another_run_is_named_and_kept(tmp_path: Path) -> None:
    (tmp_path / "other.h5").write_bytes(b"\x89HDF\r\n\x1a\n" + b"\x00" * 100)
    result = runner.invoke(app, [*ARGS, "--out", str(tmp_path)])
    assert result.exit_code == 2, result.output
    assert "other.h5" in result.output and "--force" in result.output
    assert "Traceback" not in result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other.h5"]
