"""The scenarios ship inside the package (``auvdp_cli/configs``, linked from ``configs/``):
``auvdp configs`` lists them, ``auvdp configs copy`` writes one out, and every command takes
a shipped name in place of a path, from any folder."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from typer.testing import CliRunner, Result

from auvdp_cli.cli import shipped
from auvdp_cli.cli.app import app
from auvdp_cli.scenario.load import load_scenario
from tests.conftest import HANG, ROOT

PACKAGED = ROOT / "auvdp_cli" / "configs"
NAMES = sorted(p.stem for p in PACKAGED.glob("*.yaml"))
AUVDP = Path(sys.executable).parent / "auvdp"


def invoke(*args: str | Path) -> Result:
    return CliRunner().invoke(app, [str(a) for a in args], env={"COLUMNS": "80"})


@pytest.fixture
def elsewhere(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A working directory outside the repository."""
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    return cwd


def test_configs_is_a_relative_link_to_the_packaged_folder() -> None:
    link = ROOT / "configs"
    assert link.is_symlink() and os.readlink(link) == "auvdp_cli/configs"
    assert sorted(p.name for p in link.iterdir()) == sorted(p.name for p in PACKAGED.iterdir())
    assert {"paper", "smoke", "paper-sweep", "current"} <= set(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_each_shipped_file_says_what_it_is_in_its_first_line(name: str) -> None:
    """The convention `auvdp configs` reads: a first comment line, one sentence that fits
    beside the name in 80 columns."""
    first = (PACKAGED / f"{name}.yaml").read_text(encoding="utf-8").splitlines()[0]
    assert first.startswith("# ") and first.endswith("."), first
    assert len(first) - 2 <= 66, first


def test_configs_lists_every_shipped_file_one_line_each() -> None:
    result = invoke("configs")
    assert result.exit_code == 0, result.output
    lines = result.stdout.splitlines()
    assert [line.split()[0] for line in lines] == NAMES
    assert max(map(len, lines)) <= 80
    paper = (PACKAGED / "paper.yaml").read_text(encoding="utf-8").splitlines()[0][2:]
    width = max(map(len, NAMES)) + 2  # the names in one padded column
    assert f"{'paper':<{width}}{paper}" in lines


def test_a_new_file_in_the_folder_is_shipped_without_further_ado(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, elsewhere: Path
) -> None:
    package = tmp_path / "package"
    shutil.copytree(PACKAGED, package / "configs")
    smoke = (PACKAGED / "smoke.yaml").read_text(encoding="utf-8")
    (package / "configs" / "later.yaml").write_text(
        "# A later scenario.\n" + smoke.split("\n", 1)[1], encoding="utf-8"
    )
    monkeypatch.setattr(shipped, "folder", lambda: package / "configs")
    listed = invoke("configs").stdout.splitlines()
    assert [line.split(maxsplit=1) for line in listed if line.startswith("later ")] == [
        ["later", "A later scenario."]
    ]
    result = invoke("check", "later", "--json")
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["conditions"]


@pytest.mark.parametrize("name", NAMES)
def test_every_shipped_scenario_loads_by_name_from_elsewhere(name: str, elsewhere: Path) -> None:
    """No shipped scenario names another file or a relative path."""
    path = shipped.resolve(name)
    assert path == PACKAGED / f"{name}.yaml"
    assert (
        load_scenario(path).to_dict() == load_scenario(ROOT / "configs" / f"{name}.yaml").to_dict()
    )


def test_run_and_check_a_shipped_name_from_elsewhere(elsewhere: Path) -> None:
    checked = invoke("check", "paper", "--json")
    assert checked.exit_code == 0, checked.output
    assert json.loads(checked.stdout)["quantities"]
    ran = invoke("run", "smoke", "--set", "duration=0.3", "--only", "pd", "--no-plots")
    assert ran.exit_code == 0, ran.output
    assert sorted(p.name for p in (elsewhere / "results" / "smoke").iterdir()) == [
        "pd.h5",
        "summary.csv",
    ]


def test_the_installed_script_runs_a_shipped_name_from_elsewhere(elsewhere: Path) -> None:
    env = {"PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg", "HOME": str(elsewhere)}
    done = subprocess.run(
        [AUVDP, "check", "paper", "--json"], capture_output=True, text=True, env=env,
        timeout=HANG,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert {c["eq"] for c in json.loads(done.stdout)["conditions"]} >= {"(11)", "(32)"}


def test_a_file_of_that_name_here_comes_first(elsewhere: Path) -> None:
    smoke = (PACKAGED / "smoke.yaml").read_text(encoding="utf-8")
    (elsewhere / "paper").write_text(smoke.replace("name: smoke", "name: mine"), encoding="utf-8")
    result = invoke("run", "paper", "--set", "duration=0.3", "--only", "pd", "--no-plots", "-q")
    assert result.exit_code == 0, result.output
    assert (elsewhere / "results" / "mine" / "pd.h5").exists()


@pytest.mark.parametrize(
    ("config", "message"),
    [
        ("papr", "error: papr: no such file, and no shipped scenario of that name (did you mean "
                 "'paper'?) (auvdp configs lists them: "),
        ("paper.yml", "error: paper.yml: file not found"),
        ("sub/paper", "error: sub/paper: file not found"),
    ],
)  # fmt: skip
def test_an_unknown_name_is_one_clear_error(elsewhere: Path, config: str, message: str) -> None:
    for command in ("run", "check", "sweep", "bench"):
        result = invoke(command, config)
        assert result.exit_code == 2, (command, result.output)
        assert " ".join(result.stderr.split()).startswith(message), (command, result.stderr)
        assert "Traceback" not in result.output
    assert list(elsewhere.iterdir()) == []


# --- auvdp configs copy -------------------------------------------------------------------


def test_copy_writes_the_file_and_refuses_to_overwrite_it(elsewhere: Path) -> None:
    original = (PACKAGED / "paper.yaml").read_bytes()
    result = invoke("configs", "copy", "paper")
    assert result.exit_code == 0, result.output
    assert (elsewhere / "paper.yaml").read_bytes() == original
    assert result.stdout == "wrote paper.yaml\n"

    (elsewhere / "paper.yaml").write_text("# mine\n", encoding="utf-8")
    again = invoke("configs", "copy", "paper")
    assert again.exit_code == 2
    assert again.stderr == "error: paper.yaml: exists; pass --force to overwrite it\n"
    assert (elsewhere / "paper.yaml").read_text(encoding="utf-8") == "# mine\n"

    forced = invoke("configs", "copy", "paper", "--force")
    assert forced.exit_code == 0, forced.output
    assert (elsewhere / "paper.yaml").read_bytes() == original


def test_copy_into_a_folder_to_a_name_or_to_stdout(elsewhere: Path) -> None:
    (elsewhere / "mine").mkdir()
    assert invoke("configs", "copy", "smoke", "mine").exit_code == 0
    assert invoke("configs", "copy", "smoke", "mine/short.yaml").exit_code == 0
    assert sorted(p.name for p in (elsewhere / "mine").iterdir()) == ["short.yaml", "smoke.yaml"]
    text = (PACKAGED / "smoke.yaml").read_text(encoding="utf-8")
    assert invoke("configs", "copy", "smoke", "-").stdout == text
    edited = load_scenario(elsewhere / "mine" / "short.yaml")  # a copy runs as the original
    assert edited.to_dict() == load_scenario(PACKAGED / "smoke.yaml").to_dict()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["papr"], "error: papr: no shipped scenario of that name (did you mean 'paper'?)"),
        (["paper", "nowhere/paper.yaml"], "error: nowhere/paper.yaml: no folder nowhere to write"),
        ([], "Missing argument 'NAME'"),
    ],
)
def test_copy_bad_input_is_one_clear_error(elsewhere: Path, args: list[str], message: str) -> None:
    result = invoke("configs", "copy", *args)
    assert result.exit_code == 2
    assert message in " ".join(result.stderr.split())
    assert "Traceback" not in result.output
    assert list(elsewhere.iterdir()) == []


# --- packaging ----------------------------------------------------------------------------


@pytest.mark.slow
def test_the_wheel_holds_every_shipped_scenario(tmp_path: Path) -> None:
    """Built from a copy of the sources (the build leaves build/ and egg-info behind)."""
    source = tmp_path / "source"
    source.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, source / name)
    shutil.copytree(ROOT / "auvdp_cli", source / "auvdp_cli",
                    ignore=shutil.ignore_patterns("__pycache__"))  # fmt: skip
    built = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(tmp_path), "."],
        cwd=source, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert built.returncode == 0, built.stderr
    (wheel,) = tmp_path.glob("auvdp-*.whl")
    with zipfile.ZipFile(wheel) as z:
        packed = sorted(n for n in z.namelist() if n.startswith("auvdp_cli/configs/"))
    assert packed == sorted(f"auvdp_cli/configs/{name}.yaml" for name in NAMES)
