"""Tests of :mod:`auvdp_cli.scenario.reference`: ``docs/reference/configuration.md`` is
current, every key has a description, and the documented defaults are the models'."""

from __future__ import annotations

import typing
from pathlib import Path

import pytest
from pydantic import BaseModel

from auvdp_cli.control.nmpc import NMPCSpec
from auvdp_cli.control.observer import DisturbanceEstimate
from auvdp_cli.scenario import kinds, schema
from auvdp_cli.scenario.reference import configuration_markdown, main
from auvdp_cli.scenario.schema import Auxiliary, Limits, Metrics, Scenario
from auvdp_cli.scenario.values import Record

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "reference" / "configuration.md"


#: auvdp's own kinds' Specs (an installed plug-in's keys are not in the reference)
BUILT_IN_SPECS = [
    kinds.spec_of(k) for k in kinds.names() if kinds.resolve(k).__module__.startswith("auvdp_cli.")
]


def test_committed_reference_is_current() -> None:
    assert DOC.exists(), "docs/reference/configuration.md is missing: run `make docs`"
    assert DOC.read_text(encoding="utf-8") == configuration_markdown(), (
        "docs/reference/configuration.md is stale: run `make docs`"
    )


def test_check_flags_a_stale_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    stale = tmp_path / "configuration.md"
    stale.write_text(configuration_markdown() + "edited by hand\n", encoding="utf-8")
    assert main(["--check", "--path", str(stale)]) == 1
    assert str(stale) in capsys.readouterr().err
    assert main(["--path", str(stale)]) == 0
    assert main(["--check", "--path", str(stale)]) == 0


def test_reference_is_deterministic() -> None:
    assert configuration_markdown() == configuration_markdown()


def _models_below(model: type[BaseModel], seen: set[type[BaseModel]]) -> None:
    """Every model reachable from ``model`` through its fields' annotations."""
    if model in seen:
        return
    seen.add(model)
    stack = [field.annotation for field in model.model_fields.values()]
    while stack:
        ann = stack.pop()
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            _models_below(ann, seen)
        stack.extend(typing.get_args(ann))


def _all_records() -> set[type[BaseModel]]:
    seen: set[type[BaseModel]] = set()
    for model in (Scenario, *BUILT_IN_SPECS):
        _models_below(model, seen)
    # and any record of the schema module that no field reaches
    seen |= {
        v
        for v in vars(schema).values()
        if isinstance(v, type) and issubclass(v, Record) and v is not Record
    }
    return seen


def test_every_field_of_every_record_has_a_description() -> None:
    records = _all_records()
    assert {"Scenario", "Auxiliary", "Mismatch", "Wave", "MonteCarlo", "INMPCSpec"} <= {
        r.__name__ for r in records
    }
    missing = [
        f"{model.__name__}.{name}"
        for model in sorted(records, key=lambda m: m.__name__)
        for name, field in model.model_fields.items()
        if not (field.description or "").strip()
    ]
    assert not missing, f"fields without a description: {', '.join(missing)}"


def _documented_defaults() -> dict[str, str]:
    """Key -> default cell of every table row of the reference."""
    out: dict[str, str] = {}
    for line in configuration_markdown().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split(" | ")]
        if line.startswith("| `") and len(cells) >= 4:
            out[cells[0].strip("`")] = cells[2]
    return out


@pytest.mark.parametrize(
    ("key", "model", "field"),
    [
        ("limits.u_max", Limits, "u_max"),
        ("controllers.<name>.horizon", NMPCSpec, "horizon"),
        ("auxiliary.kp", Auxiliary, "kp"),
        ("metrics.divergence_bound", Metrics, "divergence_bound"),
        ("controllers.<name>.disturbance_estimate.gain", DisturbanceEstimate, "gain"),
    ],
)
def test_documented_default_is_the_models(key: str, model: type[BaseModel], field: str) -> None:
    cell = _documented_defaults()[key]
    assert float(cell.strip("`")) == model.model_fields[field].default


def test_known_defaults_as_documented() -> None:
    defaults = _documented_defaults()
    assert defaults["limits.u_max"] == "`500`"
    assert defaults["controllers.<name>.horizon"] == "`5`"


def test_required_and_optional_keys_are_marked() -> None:
    defaults = _documented_defaults()
    for key in ("name", "duration", "dt", "x0", "controllers"):
        assert defaults[key] == "required", key
    assert defaults["controllers.<name>.tau_max"] == "none"
    assert defaults["controllers.<name>.Q"] == "`[10000, 10000, 100, 10, 10, 10]`"


def test_every_key_is_documented() -> None:
    """Each field of the top level and of each controller kind has a row."""
    defaults = _documented_defaults()
    for name in Scenario.model_fields:
        assert name in defaults, name
    for spec in BUILT_IN_SPECS:
        for name in spec.model_fields:
            assert f"controllers.<name>.{name}" in defaults, (spec.__name__, name)
