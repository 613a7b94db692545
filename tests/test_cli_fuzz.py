"""The whole command line under random argument vectors: real command and option names with
random values give exit 0 or 2, never a traceback, and never a file outside --out."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from auvdp_cli.cli.app import app
from tests.conftest import CONFIGS

runner = CliRunner()

KEYS = [
    "duration",
    "dt",
    "x0",
    "x0.2",
    "target",
    "limits.u_max",
    "limits.u_min",
    "limits.du_max",
    "auxiliary.kp",
    "controllers.nmpc.horizon",
    "controllers.inmpc.H",
    "controllers.0.kind",
    "controllers.7.horizon",
    "vehicle.preset",
    "vehicle.mass",
    "vehicle.B",
    "faults",
    "nosuch.key",
    "metrics.settle_position",
]
VALUES = [
    "-1", "0", "0.2", "1", "1e9", "1e-300", "nan", "inf", "abc", "null", "[]", "{}",
    "[1, 2]", "[-1, 2, 0, 0, 0, 0]", "bluerov2-heavy", "true", "&a [*a]", "'", "{x: [",
]  # fmt: skip
CONFIG_CHOICES = ["smoke", "missing", "folder", "binary", "laughs", "empty"]


def config_path(kind: str, root: Path) -> str:
    """A scenario path of the given kind (real, or hostile) under root."""
    if kind == "smoke":
        return str(CONFIGS / "smoke.yaml")
    path = root / f"{kind}.yaml"
    if kind == "folder":
        path.mkdir()
    elif kind == "binary":
        path.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00")
    elif kind == "laughs":
        lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
        lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 9)]
        path.write_text("\n".join(lines) + "\n")
    elif kind == "empty":
        path.write_text("# nothing\n")
    return str(path)


sets = st.lists(
    st.tuples(st.sampled_from(KEYS), st.sampled_from(VALUES)).map(lambda kv: f"{kv[0]}={kv[1]}"),
    max_size=3,
)
grids = st.lists(
    st.tuples(
        st.sampled_from(["limits.du_max", "auxiliary.kp", "dt", "nosuch"]),
        st.sampled_from(["5,10", "1:3:1", "linspace(1, 2, 2)", "x", "", "1:1e9:1"]),
    ).map(lambda kv: f"{kv[0]}={kv[1]}"),
    max_size=2,
)


@settings(
    max_examples=int(os.environ.get("AUVDP_FUZZ_EXAMPLES", "40")),
    derandomize=os.environ.get("AUVDP_FUZZ_EXAMPLES") is None,  # CI: the same examples
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(
    command=st.sampled_from(["run", "check", "sweep", "plot", "bench"]),
    config=st.sampled_from(CONFIG_CHOICES),
    overrides=sets,
    grid=grids,
    only=st.lists(st.sampled_from(["pd", "nmpc", "inmpc", "nope"]), max_size=2),
    flags=st.lists(
        st.sampled_from(["--json", "--force", "--no-plots", "--bound", "-h"]), max_size=2
    ),
)
@pytest.mark.slow
def test_random_argument_vectors_exit_0_or_2_without_traceback(
    command: str,
    config: str,
    overrides: list[str],
    grid: list[str],
    only: list[str],
    flags: list[str],
) -> None:
    root = Path(tempfile.mkdtemp(prefix="auvdp-fuzz-"))
    try:
        out = root / "out"
        args = [command, config_path(config, root)]
        if command in ("run", "sweep"):
            args += ["--out", str(out), "--set", "duration=0.2"]  # short, unless overridden
        if command == "bench":
            args += ["--horizons", "x"]  # refused before any timing: the bench is long
        for item in overrides:
            args += ["--set", item]
        if command == "sweep":
            for item in grid:
                args += ["--grid", item]
            args += ["--workers", "1"]
        if command in ("run", "sweep"):
            for name in only:
                args += ["--only", name]
        args += [f for f in flags if command != "plot" or f == "-h"]
        before = set(root.iterdir())
        result = runner.invoke(app, args)
        assert result.exit_code in (0, 2), (args, result.output)
        assert result.exception is None or isinstance(result.exception, SystemExit), (
            args,
            result.exception,
        )
        assert "Traceback" not in result.output, args
        new = set(root.iterdir()) - before
        assert new <= {out}, (args, new)  # nothing outside --out
    finally:
        shutil.rmtree(root, ignore_errors=True)
