"""Options that would hollow a controller out are refused when the scenario loads (issue 27,
class 3): every numeric option of the engine's backends has its valid values, which the
generated configuration reference shows, and a value outside them (qp_iter_max = 0, a
negative tolerance, NaN) is one line that names the key, before any run."""

from __future__ import annotations

import dataclasses

import pytest
from typer.testing import CliRunner

from auvdp_cli.cli.app import app
from auvdp_cli.control.nlp import engine
from auvdp_cli.errors import ConfigError
from auvdp_cli.scenario.load import load_scenario
from tests.conftest import CONFIGS

PAPER = str(CONFIGS / "paper.yaml")
CASES = [
    (backend, f.name, bad)
    for backend, options in engine.OPTIONS.items()
    for f in dataclasses.fields(options)
    if f.name != "hessian"
    for bad in (
        [engine.RANGES[f.name][1] - 1]
        if isinstance(getattr(options, f.name), int)
        else [engine.RANGES[f.name][1], -1.0, "nan", "inf"]
    )
]


@pytest.mark.parametrize(("backend", "option", "bad"), CASES)
def test_an_option_out_of_its_range_is_refused_at_load(backend: str, option: str, bad) -> None:
    entry = "controllers.inmpc"
    overrides = [f"{entry}.solver={backend}", f"{entry}.solver_options.{option}={bad}"]
    with pytest.raises(ConfigError) as info:
        load_scenario(PAPER, overrides)
    (problem,) = info.value.problems
    assert info.value.source == "--set"  # the override's value, not the file's
    assert f"solver_options.{option}: {backend} option {option}: " in problem[1]


def test_the_hollow_budget_of_the_issue_is_one_line_through_the_cli(tmp_path) -> None:
    """qp_iter_max = 0 made rti apply its projected start, the PD law's force, as an ok run
    with no fallback; now it stops at load, nothing written."""
    args = ["run", PAPER, "--out", str(tmp_path / "out"), "--no-plots"]
    sets = ["controllers.inmpc.solver=rti", "controllers.inmpc.solver_options.qp_iter_max=0"]
    done = CliRunner().invoke(app, [*args, *(x for s in sets for x in ("--set", s))])
    assert done.exit_code == 2, done.output
    assert done.output.strip() == (
        "error: --set: controllers.2: solver_options.qp_iter_max: rti option qp_iter_max: 0 "
        "is not an integer >= 1"
    )
    assert not (tmp_path / "out").exists()


def test_the_reference_shows_each_options_valid_values() -> None:
    from auvdp_cli.scenario.reference import configuration_markdown

    text = configuration_markdown()
    for backend, options in engine.OPTIONS.items():
        assert f"`solver_options` of `solver: {backend}`" in text
        for f in dataclasses.fields(options):
            assert f"| `{f.name}` | `{getattr(options, f.name)!r}` | " in text
    assert "| `qp_iter_max` | `20` | an integer >= 1 |" in text
