"""Loading a scenario: the YAML file, ``KEY=VALUE`` overrides by dotted path, and the
error messages that name the file, the key, the value and what was expected.

The models are in :mod:`auvdp_cli.scenario.schema`; this module imports them, never the
reverse.
"""

from __future__ import annotations

import copy
import re
import typing
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError

from auvdp_cli.errors import ConfigError, did_you_mean
from auvdp_cli.scenario.schema import KINDS, Scenario
from auvdp_cli.scenario.values import _show
from auvdp_cli.scenario.yamlio import parse_yaml

# --- loading -------------------------------------------------------------------------


def load_scenario(path: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Read a scenario YAML file, apply ``KEY=VALUE`` overrides and validate it.

    Raises
    ------
    ConfigError
        With one problem per wrong key, naming the file, the key, the value and what was
        expected.
    """
    path = Path(path)
    source = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError([("", "file not found")], source) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError([("", f"cannot read the file: {exc}")], source) from None
    try:
        data = parse_yaml(text)
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        at = f" at line {where.line + 1}, column {where.column + 1}" if where else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError([("", f"malformed YAML{at}: {problem}")], source) from None
    return scenario_from_dict(data, overrides, source)


def scenario_from_dict(
    data: Any, overrides: list[str] | None = None, source: str = "<config>"
) -> Scenario:
    """Validate a scenario given as plain data (a parsed YAML document)."""
    if data is None:
        raise ConfigError([("", "the document is empty: expected a mapping of keys")], source)
    if not isinstance(data, dict):
        raise ConfigError(
            [("", f"expected a mapping of keys at the top, got {type(data).__name__}")], source
        )
    data = copy.deepcopy(data)
    for item in overrides or []:
        apply_override(data, item)
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_problems(exc, data), source) from None


def apply_override(data: dict[str, Any], item: str) -> None:
    """Set ``KEY=VALUE`` (dotted key, YAML-typed value) in a raw scenario mapping, in place.

    A path must name a key the schema knows (present in the file or not); controller
    entries are named by index or by name.
    """
    key, sep, text = item.partition("=")
    if not sep or not key.strip():
        raise ConfigError([(item, "expected KEY=VALUE, e.g. auxiliary.kp=5")], "--set")
    try:
        value = parse_yaml(text)
    except yaml.YAMLError:
        value = text  # not YAML: take it as the string it is
    set_path(data, key.strip(), value)


def set_path(data: dict[str, Any], key: str, value: Any, source: str = "--set") -> None:
    """Set a dotted key of a raw scenario mapping to a value, in place (see
    :func:`apply_override`)."""
    node: Any = data
    path: list[Any] = []
    parts = key.split(".")
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, list):
            index = _list_index(node, part, ".".join(parts[: i + 1]), key, source)
            path.append(index)
            if last:
                node[index] = value
                return
            node = node[index]
            continue
        if not isinstance(node, dict):
            where = ".".join(parts[:i])
            raise ConfigError([(key, f"{where} is {_show(node)}, not a mapping")], source)
        model = _model_at(path, data)
        if model is not None and part not in model.model_fields:
            hint = did_you_mean(part, sorted(model.model_fields))
            where = ".".join(parts[:i]) or "the top level"
            raise ConfigError([(key, f"no key {part!r} at {where}{hint}")], source)
        path.append(part)
        if last:
            node[part] = value
            return
        if node.get(part) is None:
            node[part] = {}
        node = node[part]


def _list_index(node: list[Any], part: str, here: str, key: str, source: str) -> int:
    if re.fullmatch(r"-?[0-9]+", part) and -len(node) <= int(part) < len(node):
        return int(part)
    names = [str(e.get("name") or e.get("kind")) for e in node if isinstance(e, dict)]
    if part in names:
        return names.index(part)
    hint = did_you_mean(part, names)
    raise ConfigError(
        [(key, f"no entry {part!r} at {here}{hint}: use an index below {len(node)} or a name")],
        source,
    )


def _entry_model(entry: Any) -> type[BaseModel] | None:
    return KINDS.get(str(entry.get("kind"))) if isinstance(entry, dict) else None


def _model_at(path: list[Any], data: dict[str, Any]) -> type[BaseModel] | None:
    """The model that validates the mapping at ``path`` in ``data``, or None (free form)."""
    model: type[BaseModel] | None = Scenario
    i = 0
    while model is not None and i < len(path):
        if model is Scenario and path[i] == "controllers":
            model = _entry_model(_lookup(data, path[: i + 2])) if i + 1 < len(path) else None
            i += 2
            continue
        field = model.model_fields.get(str(path[i]))
        model = _record_of(field.annotation) if field else None
        i += 1
    return model


def _record_of(annotation: Any) -> type[BaseModel] | None:
    """The model of a field's annotation: the model itself, or the one of ``Model | None``."""
    for ann in (annotation, *typing.get_args(annotation)):
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            return ann
    return None


# --- error messages ------------------------------------------------------------------


def _problems(exc: ValidationError, data: dict[str, Any]) -> list[tuple[str, str]]:
    problems = []
    for err in exc.errors():
        loc = _clean_loc(err["loc"], data)
        path = ".".join(str(p) for p in loc)
        problems.append((path, _message(err, loc, data)))
    return problems


def _clean_loc(loc: tuple[Any, ...], data: dict[str, Any]) -> list[Any]:
    """Drop pydantic's union tags (the controller kind, 'list[...]' of matrices)."""
    out: list[Any] = []
    for part in loc:
        if isinstance(part, str) and (
            part in KINDS and out[:1] == ["controllers"] and len(out) == 2
        ):
            continue
        if isinstance(part, str) and (part.startswith(("list[", "float", "function-after"))):
            continue
        out.append(part)
    return out


def _message(err: Any, loc: list[Any], data: dict[str, Any]) -> str:
    kind = err["type"]
    value = err.get("input")
    if kind == "extra_forbidden":
        model = _model_at(loc[:-1], data)
        known = sorted(model.model_fields) if model else []
        hint = did_you_mean(str(loc[-1]), known)
        return f"unknown key{hint}" + ("" if hint or not known else f"; known: {', '.join(known)}")
    if kind == "missing":
        return "required key is missing"
    if kind == "union_tag_invalid" or kind == "union_tag_not_found":
        got = value.get("kind") if isinstance(value, dict) else value
        return f"kind {got!r} is not one of {', '.join(KINDS)}{did_you_mean(str(got), list(KINDS))}"
    msg = str(err["msg"]).removeprefix("Value error, ")
    if kind.endswith("_type") or kind in (
        "literal_error",
        "greater_than",
        "greater_than_equal",
        "less_than",
        "less_than_equal",
        "too_short",
        "too_long",
        "finite_number",
    ):
        return f"{msg} (got {_show(value)})"
    return msg


def _lookup(data: Any, loc: list[Any]) -> Any:
    node = data
    for part in loc:
        try:
            node = node[part]
        except (KeyError, IndexError, TypeError):
            return None
    return node
