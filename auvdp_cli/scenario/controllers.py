"""The keys every controller entry has. Each kind's own keys are its ``Spec``, a subclass
of :class:`ControllerSpec` in the kind's module (``auvdp_cli.control.pd``, ``.nmpc``,
``.incremental`` for the built-in ones); :mod:`.kinds` finds the kind an entry names."""

from __future__ import annotations

from typing import Any

from pydantic import Field, model_validator

from auvdp_cli.scenario.values import Record, SafeName


class ControllerSpec(Record):
    """Keys every controller entry has."""

    kind: str = Field(
        description="the controller kind: an installed kind's name (`pd`, `nmpc`, `inmpc` are "
        "built in; their keys below) or `module:Class` of an importable module"
    )
    name: SafeName = Field(
        "",
        description="name of the entry, unique among the controllers (letters, digits, "
        "`_ - .`); empty or left out: the kind (for `module:Class`, the class's name)",
    )

    @model_validator(mode="before")
    @classmethod
    def _default_name(cls, data: Any) -> Any:
        if isinstance(data, dict) and not data.get("name"):  # module:Class: the class's name
            return {**data, "name": str(data.get("kind", "")).rpartition(":")[2]}
        return data
