"""The README's set-up and example commands, as written, in a fresh clone (slow tier).

Every command of the README's ``sh`` blocks is either run here, in the README's order and in
one shell (so that its ``. .venv/bin/activate`` carries over), or listed in :data:`NOT_RUN`
with the reason: a command added to the README is run by this test from then on, and one that
stops working fails it. The shell starts as a newcomer's does: no virtual environment on
PATH, an empty compiled-code cache, a clone of the committed tree (``git clone``), where
``make run`` creates ``.venv`` from nothing.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"

#: README commands this test does not run, and why. Each must still be in the README.
NOT_RUN = {
    "make test": "the test suite itself, which this test is part of",
    "auvdp sweep configs/paper-sweep.yaml --executor dask --scheduler tcp://head-node:8786 -q": (
        "needs a Dask scheduler at tcp://head-node:8786"
    ),
    "auvdp bench": "every backend's timing loops at N = 5..40: minutes (make bench)",
    "auvdp bench --sweep --repeat 3": "= make bench: minutes of timing loops",
    "auvdp bench --backend rti --backend ipopt --peer acados-rti --peer acados-sqp": (
        "needs the acados peer's own environment (make acados)"
    ),
}

FENCE = re.compile(r"^```sh\n(.*?)^```", re.DOTALL | re.MULTILINE)


def readme_commands(text: str) -> list[str]:
    """The commands of the ``sh`` blocks, in order: continuation lines joined, ``#``
    comments and blank lines dropped (a ``#`` inside quotes is kept)."""
    commands = []
    for block in FENCE.findall(text):
        for line in block.replace("\\\n", " ").splitlines():
            words = shlex.split(line, comments=True)
            if words:
                command = _without_comment(line)
                commands.append(re.sub(r"\s+", " ", command).strip())
    return commands


def _without_comment(line: str) -> str:
    """The line up to its comment: a ``#`` outside quotes that starts a word."""
    quote = None
    for i, ch in enumerate(line):
        if quote:
            quote = None if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (i == 0 or line[i - 1].isspace()):
            return line[:i]
    return line


def test_readme_commands_are_parsed_as_written() -> None:
    text = (
        "```sh\nmake run     # the paper\nauvdp sweep a.yaml --zip k=1:2 \\\n"
        '    --grid "x=linspace(1, 2, 3)" --out r  # two lines\n```\n'
        "```python\nprint(1)\n```\n"
        "```sh\nauvdp run current --json | jq '.runs[].iae'  # at sea\n```\n"
    )
    assert readme_commands(text) == [
        "make run",
        'auvdp sweep a.yaml --zip k=1:2 --grid "x=linspace(1, 2, 3)" --out r',
        "auvdp run current --json | jq '.runs[].iae'",
    ]


def test_every_command_left_out_is_in_the_readme() -> None:
    """NOT_RUN names README commands only, so that it cannot hide one that changed."""
    commands = readme_commands(README.read_text(encoding="utf-8"))
    assert set(NOT_RUN) <= set(commands), set(NOT_RUN) - set(commands)


def _newcomers_environment(home: Path) -> dict[str, str]:
    """This process's environment without a virtual environment (no folder on PATH that
    holds ``auvdp`` or an ``activate`` script), the package's import path, the make that
    runs the suite, or a compiled-code cache: a newcomer's shell."""
    drop = ("VIRTUAL_ENV", "PYTHON", "MAKE", "MFLAGS", "AUVDP_")
    env = {k: v for k, v in os.environ.items() if not k.startswith(drop)}
    env["PATH"] = os.pathsep.join(
        p
        for p in env.get("PATH", "").split(os.pathsep)
        if p and not (Path(p) / "auvdp").exists() and not (Path(p) / "activate").exists()
    )
    env["AUVDP_CACHE_DIR"] = str(home / "cache")
    env["MPLBACKEND"] = "Agg"
    return env


@pytest.mark.slow
def test_readme_set_up_and_examples_work_as_written(tmp_path: Path) -> None:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout: no clone to make")
    clone = tmp_path / "auvdp"
    subprocess.run(["git", "clone", "--quiet", str(ROOT), str(clone)], check=True)
    env = _newcomers_environment(tmp_path)
    assert shutil.which("auvdp", path=env["PATH"]) is None, "auvdp on PATH before the set-up"
    commands = [c for c in readme_commands(README.read_text(encoding="utf-8")) if c not in NOT_RUN]
    script = ["set -o pipefail"]
    for i, command in enumerate(commands):
        script += [
            f'echo "@@ {i} $(date +%s.%N)" >&2',
            f'{{ {command} ; }} || {{ echo "@@ failed {i} $?" >&2; exit 1; }}',
        ]
    script.append(f'echo "@@ {len(commands)} $(date +%s.%N)" >&2')
    done = subprocess.run(
        ["bash", "-c", "\n".join(script)],
        cwd=clone,
        env=env,
        capture_output=True,
        text=True,
        timeout=1200,
        stdin=subprocess.DEVNULL,
    )
    failed = re.search(r"^@@ failed (\d+) (\d+)$", done.stderr, re.MULTILINE)
    if failed or done.returncode:
        i = int(failed[1]) if failed else -1
        tail = done.stderr[done.stderr.rfind("@@ ", 0, failed.start() if failed else None) :]
        pytest.fail(
            f"README command {commands[i] if failed else '?'!r} failed (exit "
            f"{failed[2] if failed else done.returncode}) in a fresh clone:\n{tail[-3000:]}"
        )
    starts = [float(t) for t in re.findall(r"^@@ \d+ ([\d.]+)$", done.stderr, re.MULTILINE)]
    for command, start, end in zip(commands, starts, starts[1:], strict=False):
        print(f"{end - start:6.1f} s  {command}")  # pytest -rP shows where the time goes
