"""Controller kinds: each kind's knowledge stays in its own module (no branch on a built-in
kind's name elsewhere in the package), and the kinds answer what the rest of the tool asks
(the keys their closed loops ignore, their constraint residuals, their colour)."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import numpy as np
import pytest

from auvdp_cli.analysis.check import check_run
from auvdp_cli.api import load_scenario, run_controller
from auvdp_cli.bench.solvers import residuals, stage0_held
from auvdp_cli.control import Controller, kind_named
from auvdp_cli.scenario import kinds
from tests.conftest import CONFIGS

PACKAGE = Path(__file__).resolve().parents[1] / "auvdp_cli"
BUILT_IN = {"pd", "nmpc", "inmpc"}


def _names_in(node: ast.AST) -> set[str]:
    """The built-in kind names that a constant or a tuple, list or set of them holds."""
    items = node.elts if isinstance(node, (ast.Tuple, ast.List, ast.Set)) else [node]
    return {i.value for i in items if isinstance(i, ast.Constant) and i.value in BUILT_IN}


def kind_branches(source: str) -> list[tuple[int, str]]:
    """(line, kind) of every comparison with, dict key of and Literal of a built-in kind's
    name in a module's source."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Compare):
            parts = [node.left, *node.comparators]
            found += [(node.lineno, k) for part in parts for k in _names_in(part)]
        elif isinstance(node, ast.Dict):
            found += [(node.lineno, k) for key in node.keys if key for k in _names_in(key)]
        elif isinstance(node, ast.Subscript):
            target = node.value
            name = target.attr if isinstance(target, ast.Attribute) else getattr(target, "id", "")
            if name == "Literal":
                found += [(node.lineno, k) for k in _names_in(node.slice)]
    return found


def test_the_finder_finds_what_it_looks_for() -> None:
    source = (
        'if spec.kind == "inmpc": pass\n'
        'ok = entry["kind"] in ("pd", "nmpc")\n'
        'COLOURS = {"pd": "black"}\n'
        'kind: Literal["nmpc"] = "nmpc"\n'
        'message = f"sweep it for inmpc entries"\n'  # text that names a kind is fine
        'entry = {"kind": "pd"}\n'  # a value, not a key
    )
    expected = [(1, "inmpc"), (2, "nmpc"), (2, "pd"), (3, "pd"), (4, "nmpc")]
    assert sorted(kind_branches(source)) == sorted(expected)


def test_no_branch_on_a_built_in_kind_outside_control() -> None:
    found = [
        f"{path.relative_to(PACKAGE)}:{line}: {kind!r}"
        for path in sorted(PACKAGE.rglob("*.py"))
        if "control" not in path.relative_to(PACKAGE).parts
        for line, kind in kind_branches(path.read_text(encoding="utf-8"))
    ]
    assert found == []


def test_the_built_in_kinds_are_entry_points_and_controllers() -> None:
    assert set(kinds.names()) >= BUILT_IN
    for name in BUILT_IN:
        cls = kind_named(name)
        assert issubclass(cls, Controller) and cls.colour and cls.theory
    assert [kind_named(k).colour for k in ("pd", "nmpc", "inmpc")] == ["black", "blue", "red"]
    assert kind_named("pd").backends == () and "sqp" in kind_named("nmpc").backends


def test_the_keys_a_kind_only_measures_against() -> None:
    entry = {"kind": "inmpc", "name": "inmpc", "dtau_max": None, "tau_max": None}
    assert kind_named("inmpc").unused_keys(entry) == {}
    pinned = kind_named("inmpc").unused_keys({**entry, "tau_max": 300.0})
    assert set(pinned) == {"limits.u_max", "limits.u_min"}
    assert "pins tau_max = 300" in pinned["limits.u_max"][0]
    assert set(kind_named("nmpc").unused_keys({"kind": "nmpc", "name": "n"})) == {"limits.du_max"}


@pytest.mark.parametrize("kind", ["nmpc", "inmpc"])
def test_the_residuals_of_a_short_paper_run_hold_and_are_computed_by_hand(kind: str) -> None:
    """Two seconds of the paper scenario: every residual of the kind holds at every step,
    and the thrust box's is max(u - u_max, u_min - u) computed here."""
    s = load_scenario(str(CONFIGS / "paper.yaml"), ["duration=2"])
    traj = run_controller(s, kind, bound=False)
    (spec,) = s.only([kind]).controllers
    per_step = kind_named(kind).residuals(traj, s, spec)
    u_max = s.limits.u_max
    hand = np.max(np.maximum(traj.u - u_max, -u_max - traj.u), axis=1)
    assert np.allclose(per_step["u"], hand)
    assert all(v.shape == (traj.u.shape[0],) for v in per_step.values())
    assert stage0_held(traj, s, spec).all()
    assert all(v <= 1e-6 for v in residuals(traj, s, spec).values())
    assert ("du" in residuals(traj, s, spec)) == (kind == "inmpc")  # only inmpc imposes it
    logged = {k: traj.metrics[f"residual_{k}"] for k in per_step}  # the run's logs hold them
    assert logged == {k: float(np.nanmax(v, initial=-np.inf)) for k, v in per_step.items()}
    checked = check_run(traj)
    assert checked.residuals == logged and checked.rows_hold


def test_configs_keys_lists_the_kinds_and_a_kinds_keys() -> None:
    from typer.testing import CliRunner

    from auvdp_cli.cli.app import app

    runner = CliRunner()
    listed = runner.invoke(app, ["configs", "keys"])
    assert listed.exit_code == 0
    assert "auvdp_cli.control.nmpc:NMPC" in listed.output
    shown = runner.invoke(app, ["configs", "keys", "inmpc"])
    assert shown.exit_code == 0
    assert "| `controllers.<name>.dtau_max` |" in shown.output
    refused = runner.invoke(app, ["configs", "keys", "os:system"])
    assert refused.exit_code == 2
    assert "os:system is not an auvdp controller" in refused.output


def test_module_class_imports_from_the_current_directory(tmp_path: Path, monkeypatch) -> None:
    """``kind: module:Class`` finds a module in the current directory, as ``python -m``
    would, though the ``auvdp`` script does not put it on the path."""
    (tmp_path / "my_dp_law.py").write_text(
        "from auvdp_cli.control import Controller\n\nclass Hold(Controller):\n    pass\n",
        encoding="utf-8",
    )
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", ".")])
    cls = kinds.resolve("my_dp_law:Hold")
    assert cls.__name__ == "Hold" and issubclass(cls, Controller)
    assert str(tmp_path) not in sys.path  # only while importing
