"""The validation problems of a scenario in the project's own words: one line per wrong
value, naming what was expected with its meaning (:data:`MEANING`), instead of pydantic's
messages. :mod:`auvdp_cli.scenario.load` raises them as a ConfigError."""

from __future__ import annotations

import math
import re
import typing
from collections.abc import Sequence
from typing import Any

from pydantic import BaseModel, ValidationError
from pydantic.fields import FieldInfo

from auvdp_cli.errors import did_you_mean
from auvdp_cli.scenario import kinds
from auvdp_cli.scenario.schema import KIND_ERROR, Scenario
from auvdp_cli.scenario.values import _show


def _entry_model(entry: Any) -> type[BaseModel] | None:
    if not isinstance(entry, dict):
        return None
    try:
        return kinds.spec_of(str(entry.get("kind")))
    except kinds.KindError:
        return None


def model_at(path: Sequence[Any], data: dict[str, Any]) -> type[BaseModel] | None:
    """The model that validates the mapping at ``path`` in ``data``, or None (free form).

    An entry of a list of records (``disturbance.waves.0``) is validated by the record."""
    model: type[BaseModel] | None = Scenario
    i = 0
    while model is not None and i < len(path):
        if model is Scenario and path[i] == "controllers":
            model = _entry_model(_lookup(data, path[: i + 2])) if i + 1 < len(path) else None
            i += 2
            continue
        field = model.model_fields.get(str(path[i]))
        model, listed = _record_of(field.annotation) if field else (None, False)
        i += 2 if listed else 1  # a list of records: the next part is an entry's index
    return model


def field_at(key: str, kinds_of: dict[str, str] | None = None) -> tuple[FieldInfo, str] | None:
    """The field a dotted key names, and the list indices that follow it (``"[0]"``), or
    None for a key no record knows.

    A controller entry (``controllers.<entry>.<key>``) is looked up in its kind's Spec:
    ``kinds_of`` maps entry names to kinds; an entry that is not in it is taken for a kind's
    name, else the first installed kind whose Spec has the key answers. An index names an
    entry of a list of records (``disturbance.waves.0.period``) or, after the field, an
    element of its value (``x0.2``: ``("x0" field, "[2]")``).
    """
    parts = key.split(".")
    if parts[0] == "controllers":
        if len(parts) < 3:
            return None
        kind = (kinds_of or {}).get(parts[1], parts[1])
        candidates = [kind] if kind in kinds.names() else kinds.names()
        for name in candidates:
            try:
                found = _field_in(kinds.spec_of(name), parts[2:])
            except kinds.KindError:
                continue
            if found is not None:
                return found
        return None
    return _field_in(Scenario, parts)


def _field_in(model: type[BaseModel], parts: list[str]) -> tuple[FieldInfo, str] | None:
    i = 0
    while i < len(parts):
        field = model.model_fields.get(parts[i])
        if field is None:
            return None
        record, listed = _record_of(field.annotation)
        rest = parts[i + 1 :]
        if record is None or not rest:
            indices = "".join(f"[{p}]" for p in rest if p.isdigit())
            return (field, indices) if len(indices) == sum(len(p) + 2 for p in rest) else None
        model = record
        i += 2 if listed else 1
    return None


def _record_of(annotation: Any, listed: bool = False) -> tuple[type[BaseModel] | None, bool]:
    """The model of a field's annotation (``Model``, ``Model | None``, ``list[Model]``...)
    and whether the field is a list of them."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation, listed
    origin = typing.get_origin(annotation)
    if origin is dict:
        return None, False  # free keys
    for arg in typing.get_args(annotation):
        model, in_list = _record_of(arg, listed or origin is list)
        if model is not None:
            return model, in_list
    return None, False


# --- error messages ------------------------------------------------------------------

#: What a key holds, for the messages of a wrong size or type: by schema path ('*' for an
#: index or a free key). A list's meaning names its size ("6 numbers ..."); a union's, its
#: forms. The other keys are described by their type.
MEANING: dict[str, str] = {
    "x0": "6 numbers [x, y, psi, surge, sway, yaw_rate] (m, m, rad, m/s, m/s, rad/s)",
    "target": "3 numbers [x, y, psi] (m, m, rad)",
    "measurement.noise_std": "6 standard deviations >= 0 of [x, y, psi, surge, sway, yaw_rate] "
    "(m, m, rad, m/s, m/s, rad/s)",
    "disturbance.constant": "3 numbers, a force (N, N, N m)",
    "disturbance.noise_std": "3 standard deviations >= 0 of the force (N, N, N m)",
    "disturbance.waves.*.amplitude": "3 amplitudes (N, N, N m)",
    "vehicle.mass": "3 positive numbers, the diagonal of M (kg, kg, kg m^2), or M as 3 rows "
    "of 3 numbers",
    "vehicle.linear_damping": "3 numbers >= 0, X_u, Y_v, N_r (N s/m, N s/m, N m s), or D as "
    "3 rows of 3 numbers",
    "vehicle.quadratic_damping": "3 numbers >= 0, X_u|u|, Y_v|v|, N_r|r| (N s^2/m^2, "
    "N s^2/m^2, N m s^2)",
    "vehicle.thrusters": "at least 3 thrusters, each {x, y, angle}",
    "controllers": "at least one controller entry, each {kind, name, ...}",
    "auxiliary.kp": "a positive number or 3 positive diagonal entries",
    "auxiliary.kd": "a positive number or 3 positive diagonal entries",
    "auxiliary.ki": "a number >= 0 or 3 of them (diagonal entries)",
    "plant.mismatch.M": "a positive factor or 3 of them (surge, sway, yaw)",
    "plant.mismatch.linear_damping": "a positive factor or 3 of them (surge, sway, yaw)",
    "plant.mismatch.quadratic_damping": "a positive factor or 3 of them (surge, sway, yaw)",
    "plant.mismatch.B": "a positive factor or one per thruster",
    "controllers.*.solver_options.*": "true or false, a number or a text",
    "sweep.grid.*": "a list of values or a text ('start:stop:step' or 'linspace(a, b, n)')",
    "sweep.zip.*": "a list of values or a text ('start:stop:step' or 'linspace(a, b, n)')",
}

#: pydantic's type errors in words: what was expected
_TYPE_WORDS = {
    "float_type": "a number",
    "float_parsing": "a number",
    "int_type": "a whole number",
    "int_parsing": "a whole number",
    "int_from_float": "a whole number",
    "bool_type": "true or false",
    "bool_parsing": "true or false",
    "string_type": "a text",
    "list_type": "a list",
    "tuple_type": "a list",
    "set_type": "a list",
    "dict_type": "a mapping of keys",
    "model_type": "a mapping of keys",
    "model_attributes_type": "a mapping of keys",
    "none_required": "null",
}
_LIST_TYPES = ("list_type", "tuple_type", "set_type")
_MAPPING_TYPES = ("dict_type", "model_type", "model_attributes_type")


class Problem(typing.NamedTuple):
    """One problem: the dotted key, the message, and the key it is about (for its source)."""

    path: str
    message: str
    subject: tuple[Any, ...]


class _Entry(typing.NamedTuple):
    """A pydantic error with its location split: keys and indices, and union tags."""

    err: Any
    steps: tuple[tuple[bool, Any], ...]  # (is a union tag, the part)

    def keys(self) -> list[Any]:
        return [part for tag, part in self.steps if not tag]


def problems(exc: ValidationError, data: dict[str, Any]) -> list[Problem]:
    """One problem per wrong value, in pydantic's order (a union's branches collapsed)."""
    entries = [_Entry(err, _steps(err, data)) for err in exc.errors()]
    return [_problem(entry, data) for entry in _collapse(entries, data)]


def _steps(err: Any, data: dict[str, Any]) -> tuple[tuple[bool, Any], ...]:
    """The parts of an error's location, each marked as a key (or index) of the data or as
    a union tag (the branch pydantic tried: 'constrained-float', 'list[float]', a kind).

    The data decides: a part that names nothing at its place is a tag (but the last part
    of a missing key is the key).
    """
    loc = err["loc"]
    steps: list[tuple[bool, Any]] = []
    node: Any = data
    for i, part in enumerate(loc):
        keys = [p for tag, p in steps if not tag]
        if part == "[key]":
            continue  # pydantic's mark of a wrong key (the part before it)
        if (
            isinstance(part, str)
            and part in kinds.names()
            and keys[:1] == ["controllers"]
            and len(keys) == 2
        ):
            steps.append((True, part))
        elif _has_key(node, part):
            node = node[part]
            steps.append((False, part))
        else:
            steps.append((i < len(loc) - 1 or err["type"] != "missing", part))
    return tuple(steps)


def _has_key(node: Any, part: Any) -> bool:
    """Whether ``part`` is a key of a mapping ``node`` or an index of a list ``node``."""
    if isinstance(node, dict):
        try:
            return part in node
        except TypeError:
            return False
    if isinstance(node, (list, tuple)):
        return isinstance(part, int) and -len(node) <= part < len(node)
    return False


def _collapse(entries: list[_Entry], data: dict[str, Any]) -> list[_Entry | Problem]:
    """The errors of a union's branches collapsed to the one that matters: the errors of
    the branch the value got furthest into (an element of a list, a key of a mapping),
    else one problem naming the union's forms. Order kept."""
    slots: list[Any] = []
    groups: dict[tuple[Any, ...], list[_Entry]] = {}
    for entry in entries:
        first = next((i for i, (tag, _) in enumerate(entry.steps) if tag), None)
        if first is None:
            slots.append(entry)
            continue
        prefix = tuple(entry.steps[:first])
        if prefix not in groups:
            groups[prefix] = []
            slots.append(prefix)
        groups[prefix].append(entry)
    out: list[_Entry | Problem] = []
    for slot in slots:
        if isinstance(slot, _Entry):
            out.append(slot)
            continue
        group = groups[slot]
        at = len(slot)
        tags = list(dict.fromkeys(e.steps[at][1] for e in group))
        # a branch got into the value when it has an error below it that is not an element
        # of another shape (a number where it wants a list: [1] is no matrix, nor [[1, 0]]
        # a diagonal)
        deeper = [
            t
            for t in tags
            if any(
                e.steps[at][1] == t and len(e.steps) > at + 1 and not _other_shape(e, at)
                for e in group
            )
        ]
        if len(tags) == 1 or deeper:
            # one branch (a controller's kind), or the branch the value got into: its errors
            tag = (
                min(deeper, key=lambda t: sum(e.steps[at][1] == t for e in group))
                if deeper
                else tags[0]
            )
            chosen = [
                _Entry(e.err, e.steps[:at] + e.steps[at + 1 :])
                for e in group
                if e.steps[at][1] == tag
            ]
            out.extend(_collapse(chosen, data))
        else:
            out.append(_union_problem(group, [p for _, p in slot], data))
    return out


def _other_shape(entry: _Entry, at: int) -> bool:
    """Whether the error is an element of a union's value (the union's tag at ``at``) that
    has another shape than the branch wants: a number for a list, a list for a number."""
    if len(entry.steps) != at + 2:
        return False
    kind, value = entry.err["type"], entry.err.get("input")
    return kind in _LIST_TYPES or (kind in _TYPE_WORDS and isinstance(value, (list, dict)))


def _union_problem(group: list[_Entry], keys: list[Any], data: dict[str, Any]) -> Problem:
    """One problem for a value no branch of a union accepted."""
    value = group[0].err.get("input")
    meaning = MEANING.get(_schema_path(keys, data))
    if meaning is None:
        matched = [e for e in group if e.err["type"] not in _TYPE_WORDS]
        if matched:  # the value has a branch's type: that branch's own message
            return _problem(_Entry(matched[0].err, tuple((False, k) for k in keys)), data)
        words = list(dict.fromkeys(_TYPE_WORDS[e.err["type"]] for e in group))
        meaning = ", ".join(words[:-1]) + " or " + words[-1] if len(words) > 1 else words[0]
    return Problem(_path_text(keys), f"expected {meaning}, got {_show(value)}", tuple(keys))


def _problem(entry: _Entry | Problem, data: dict[str, Any]) -> Problem:
    if isinstance(entry, Problem):
        return entry
    keys = entry.keys()
    subject = tuple(keys)
    if entry.err["type"] in ("union_tag_invalid", "union_tag_not_found", KIND_ERROR):
        subject += ("kind",)  # the kind is wrong, not the entry: an override of it counts
    if entry.err["loc"][-1:] == ("[key]",):
        message = f"expected a text as the key, got {_show(entry.err.get('input'))}"
        return Problem(_path_text(keys), message, subject)
    message = _message(entry.err, keys, data)
    named = _NAMED_KEY.match(message) if entry.err["type"] == "value_error" else None
    if named:  # a check across keys names the key it is about: "limits.u_max: expected ..."
        subject += _by_index(tuple(named.group(1).split(".")), data)
    return Problem(_path_text(keys), message, subject)


def _by_index(key: tuple[str, ...], data: dict[str, Any]) -> tuple[Any, ...]:
    """A key with a controller entry named by its name, by its index (as overrides are)."""
    entries = data.get("controllers")
    if key[:1] != ("controllers",) or len(key) < 2 or not isinstance(entries, list):
        return key
    names = [str(e.get("name") or e.get("kind")) if isinstance(e, dict) else "" for e in entries]
    return ("controllers", names.index(key[1]), *key[2:]) if key[1] in names else key


_NAMED_KEY = re.compile(r"([A-Za-z_]\w*(?:\.\w+)*): ")


def known_keys(key: str, model: type[BaseModel] | None) -> str:
    """What a message of an unknown ``key`` of ``model``'s mapping adds, the same in a file
    and in ``--set``: `` (did you mean 'kp'?)`` for a near miss, else ``; known: `` and the
    model's keys (for a controller entry, its kind's), sorted; "" for a free mapping."""
    known = sorted(model.model_fields) if model is not None else []
    hint = did_you_mean(key, known)
    return hint or (f"; known: {', '.join(known)}" if known else "")


def _path_text(keys: Sequence[Any]) -> str:
    return ".".join(key_text(str(k)) for k in keys)


def key_text(text: str) -> str:
    """A key as a message shows it: as written, or quoted if it would break the line."""
    return text if text.isprintable() and len(text) <= 80 else _show(text)


def _schema_path(keys: Sequence[Any], data: dict[str, Any]) -> str:
    """The key as :data:`MEANING` names it: indices and free keys as '*'."""
    parts = []
    for i, part in enumerate(keys):
        model = model_at(keys[:i], data)
        named = model is not None and isinstance(part, str) and part in model.model_fields
        parts.append(part if named else "*")
    return ".".join(parts)


def _message(err: Any, loc: list[Any], data: dict[str, Any]) -> str:
    kind = err["type"]
    value = err.get("input")
    if kind == "extra_forbidden":
        model = model_at(loc[:-1], data)
        return f"unknown key{known_keys(str(loc[-1]), model)}"
    if kind == "missing":
        return "required key is missing"
    if kind == KIND_ERROR:
        return str(err["msg"])
    if kind == "union_tag_invalid" or kind == "union_tag_not_found":
        got = value.get("kind") if isinstance(value, dict) else value
        known = kinds.names()
        return f"kind {got!r} is not one of {', '.join(known)}{did_you_mean(str(got), known)}"
    meaning = MEANING.get(_schema_path(loc, data))
    if kind in ("too_short", "too_long"):
        got = (err.get("ctx") or {}).get(
            "actual_length", len(value) if isinstance(value, list) else "?"
        )
        if meaning is not None:
            return f"expected {meaning}, got {got}"
        ctx = err.get("ctx") or {}
        bound = ctx.get("min_length") if kind == "too_short" else ctx.get("max_length")
        least = "at least" if kind == "too_short" else "at most"
        return f"expected {least} {bound} entr{'y' if bound == 1 else 'ies'}, got {got}"
    if kind in _TYPE_WORDS:
        return f"expected {_expected(kind, loc, data, meaning)}, got {_got(kind, value)}"
    msg = str(err["msg"]).removeprefix("Value error, ")
    if kind.endswith("_type") or kind in (
        "literal_error",
        "greater_than",
        "greater_than_equal",
        "less_than",
        "less_than_equal",
        "finite_number",
    ):
        return f"{msg} (got {_show(value)})"
    return msg


def _expected(kind: str, loc: list[Any], data: dict[str, Any], meaning: str | None) -> str:
    words = _TYPE_WORDS[kind]
    if kind in _LIST_TYPES and meaning is not None:
        return f"a list of {meaning}"
    if kind in _MAPPING_TYPES:
        model = model_at(loc, data)
        if model is not None:
            return f"{words} ({', '.join(model.model_fields)})"
    return words


def _got(kind: str, value: Any) -> str:
    if kind == "float_type" and isinstance(value, int) and not isinstance(value, bool):
        exponent = int(abs(value).bit_length() * math.log10(2))
        return f"an integer of about 1e{exponent}, beyond the range of numbers (1.8e308)"
    return _show(value)


def one_line(text: str) -> str:
    return "; ".join(line.strip() for line in str(text).splitlines() if line.strip())


def _lookup(data: Any, loc: Sequence[Any]) -> Any:
    node = data
    for part in loc:
        try:
            node = node[part]
        except (KeyError, IndexError, TypeError):
            return None
    return node
