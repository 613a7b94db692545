"""Names and paths the operating system refuses (too long, a NUL) are answered with one
line and exit 2 before any work, whichever command and whichever path (issue 27, class 5)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.conftest import CONFIGS
from tests.test_ceilings import refused as refused_by_cli

SMOKE = str(CONFIGS / "smoke.yaml")
SWEEP = str(CONFIGS / "paper-sweep.yaml")
LONG = "a" * 300  # a file name longer than the 255 bytes of common file systems


def refused(args: list[str], *words: str) -> str:
    """The one error line of a refused command (exit 2, no traceback: test_ceilings')."""
    (line,) = [line for line in refused_by_cli(args).splitlines() if line.startswith("error:")]
    assert all(word in line for word in words), line
    return line


@pytest.mark.parametrize(
    "args",
    [
        ["run", SMOKE, "--no-plots", "--out", "{tmp}/" + LONG],
        ["sweep", SWEEP, "--out", "{tmp}/" + LONG],
        ["run", SMOKE, "--no-plots", "--out", "{tmp}/" + "/".join(["d" * 200] * 25)],
    ],
)
def test_an_output_folder_the_system_refuses(args: list[str], tmp_path: Path) -> None:
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    refused(args, "choose another --out")
    assert list(tmp_path.iterdir()) == []  # nothing made


@pytest.mark.parametrize(
    "args",
    [
        ["run", "{tmp}/" + LONG + ".yaml"],
        ["check", "{tmp}/" + LONG + ".yaml"],
        ["plot", "{tmp}/" + LONG],
        ["configs", "copy", "paper", "{tmp}/" + LONG + ".yaml"],
    ],
)
def test_an_input_or_a_file_the_system_refuses(args: list[str], tmp_path: Path) -> None:
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    refused(args, "File name too long")


@pytest.mark.parametrize("key", ["name", "controllers.pd.name"])
def test_a_name_that_would_make_a_file_name_too_long(key: str) -> None:
    refused(["run", SMOKE, "--set", f"{key}={'b' * 200}"], "200 characters", "at most 128")
