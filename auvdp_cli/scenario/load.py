"""Loading a scenario: the YAML file, ``KEY=VALUE`` overrides by dotted path, and the
error messages that name the file, the key, the value and what was expected.

The models are in :mod:`auvdp_cli.scenario.schema`; this module imports them, never the
reverse.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from auvdp_cli.errors import ConfigError, did_you_mean
from auvdp_cli.scenario.messages import (
    Problem,
    key_text,
    known_keys,
    model_at,
    one_line,
    problems,
)
from auvdp_cli.scenario.schema import Scenario
from auvdp_cli.scenario.values import _show
from auvdp_cli.scenario.yamlio import RefusedDocument, parse_yaml

# --- loading -------------------------------------------------------------------------

#: a scenario file is a few kilobytes; past this it is not one (and reading stops there)
MAX_FILE_BYTES = 1 << 20
#: problems shown of one document (the rest are counted)
MAX_PROBLEMS = 20


def load_scenario(path: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Read a scenario YAML file, apply ``KEY=VALUE`` overrides and validate it.

    Raises
    ------
    ConfigError
        With one problem per wrong key, naming the file (or ``--set`` for a value an
        override gave), the key, the value and what was expected.
    """
    path = Path(path)
    source = str(path)
    text = _read_text(path, source)
    try:
        data = parse_yaml(text)
    except RefusedDocument as exc:
        raise ConfigError([("", str(exc))], source) from None
    except yaml.reader.ReaderError as exc:
        character = exc.character if isinstance(exc.character, int) else 0
        raise ConfigError(
            [
                (
                    "",
                    f"not YAML text (character U+{character:04X} at position {exc.position}): "
                    "a scenario is a YAML text file",
                )
            ],
            source,
        ) from None
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        at = f" at line {where.line + 1}, column {where.column + 1}" if where else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError([("", f"malformed YAML{at}: {one_line(problem)}")], source) from None
    return scenario_from_dict(data, overrides, source)


def _read_text(path: Path, source: str) -> str:
    """The text of a scenario file, checked before any work: a file (not a folder), that
    can be read, of at most :data:`MAX_FILE_BYTES`, UTF-8.

    Raises
    ------
    ConfigError
        One line naming what the path is instead.
    """

    def refuse(message: str) -> ConfigError:
        return ConfigError([("", message)], source)

    try:
        if path.is_dir():
            raise refuse("is a folder, not a scenario file")
        with path.open("rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise refuse("file not found") from None
    except IsADirectoryError:
        raise refuse("is a folder, not a scenario file") from None
    except PermissionError:
        raise refuse("cannot read the file: permission denied") from None
    except (OSError, ValueError) as exc:  # ValueError: a NUL byte in the path
        reason = getattr(exc, "strerror", None) or str(exc)
        raise refuse(f"cannot read the file: {one_line(reason[:1].lower() + reason[1:])}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise refuse(
            f"the file is larger than {MAX_FILE_BYTES >> 20} MiB: a scenario is a short YAML "
            "text file"
        )
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        utf16 = (
            " (it looks like UTF-16: save it as UTF-8)"
            if raw[:2] in (b"\xff\xfe", b"\xfe\xff")
            else ""
        )
        raise refuse(
            f"not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start}): a scenario "
            f"is a YAML text file{utf16}"
        ) from None


def scenario_from_dict(
    data: Any, overrides: list[str] | None = None, source: str = "<config>"
) -> Scenario:
    """Validate a scenario given as plain data (a parsed YAML document: of
    :func:`~auvdp_cli.scenario.yamlio.parse_yaml`, or of plain ``yaml.safe_load``, whose
    YAML 1.1 leaves ``1e4`` and ``1.0e4`` as text: where a number is expected, such a text
    is read as the number, as :func:`load_scenario` reads the same file).

    A problem in a value an override set (its key, or a key below it) is reported against
    ``--set``, the others against ``source``.
    """
    if data is None:
        raise ConfigError([("", "the document is empty: expected a mapping of keys")], source)
    if not isinstance(data, dict):
        raise ConfigError(
            [("", f"expected a mapping of keys at the top, got {type(data).__name__}")], source
        )
    data = _unshared(data)
    given = _unshared(data) if overrides else data  # the file's own, for whole-scenario checks
    overridden = [apply_override(data, item) for item in overrides or []]
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        found = problems(exc, data)
        from_file = _file_problems(given, found) if overridden else set()
        raise _config_error(found, source, overridden, from_file) from None


def _file_problems(given: dict[str, Any], found: list[Problem]) -> set[tuple[str, str]]:
    """Which whole-scenario problems (a check across keys: no key of its own) the file has
    without its overrides, by (path, message); the others came with an override."""
    if not any(p.subject == () for p in found):
        return set()
    try:
        Scenario.model_validate(given)
    except ValidationError as exc:
        return {(p.path, p.message) for p in problems(exc, given) if p.subject == ()}
    except Exception:  # the file alone may fail in ways the overrides mend: no claim then
        return {(p.path, p.message) for p in found}
    return set()


class SourcedConfigError(ConfigError):
    """Problems of more than one source (the file and its ``--set`` overrides), each line
    naming its own: ``parts`` holds one ConfigError per run of problems of one source;
    ``problems`` all of them and ``source`` the first part's."""

    def __init__(self, parts: Sequence[ConfigError]) -> None:
        self.parts = list(parts)
        super().__init__([p for part in self.parts for p in part.problems], self.parts[0].source)

    def __str__(self) -> str:
        return "\n".join(str(part) for part in self.parts)

    def __reduce__(self) -> tuple[Any, ...]:  # ConfigError's own args are its text
        return (_sourced, ([(part.problems, part.source) for part in self.parts],))


def _sourced(parts: list[tuple[list[tuple[str, str]], str]]) -> SourcedConfigError:
    return SourcedConfigError([ConfigError(problems, source) for problems, source in parts])


def _config_error(
    problems: list[Problem],
    source: str,
    overridden: list[tuple[str, ...]],
    from_file: set[tuple[str, str]] = frozenset(),  # type: ignore[assignment]
) -> ConfigError:
    """One ConfigError for the problems: those whose key is or lies below an overridden
    key name ``--set``, and so do whole-scenario ones (a check across keys) that the file
    has not without its overrides; the others name ``source``."""

    def origin(problem: Problem) -> str:
        subject = tuple(str(p) for p in problem.subject)
        if not subject and overridden:
            return source if (problem.path, problem.message) in from_file else "--set"
        hit = any(subject[: len(key)] == key for key in overridden)
        return "--set" if hit else source

    shown = problems[:MAX_PROBLEMS]
    parts: list[tuple[str, list[tuple[str, str]]]] = []
    for problem in shown:
        where = origin(problem)
        if not parts or parts[-1][0] != where:
            parts.append((where, []))
        parts[-1][1].append((problem.path, problem.message))
    if len(problems) > len(shown):
        more = len(problems) - len(shown)
        parts[-1][1].append(("", f"and {more} more problem{'s' if more > 1 else ''}"))
    errors = [ConfigError(found, where) for where, found in parts]
    return errors[0] if len(errors) == 1 else SourcedConfigError(errors)


def _unshared(node: Any, above: frozenset[int] = frozenset()) -> Any:
    """A copy of plain data in which no two keys share a list or a mapping (a YAML alias
    shares its anchor's: an override of one must not change the other)."""
    if id(node) in above or not isinstance(node, (dict, list)):
        return node  # a value that contains itself stays as it is: validation names it
    inner = above | {id(node)}
    if isinstance(node, dict):
        return {k: _unshared(v, inner) for k, v in node.items()}
    return [_unshared(v, inner) for v in node]


def apply_override(data: dict[str, Any], item: str) -> tuple[str, ...]:
    """Set ``KEY=VALUE`` (dotted key, YAML-typed value) in a raw scenario mapping, in place.

    A path must name a key the schema knows (present in the file or not); controller
    entries are named by index or by name. Returns the key it set, resolved (controller
    names and negative indices as indices).
    """
    key, sep, text = item.partition("=")
    if not sep or not key.strip():
        raise ConfigError([(key_text(item), "expected KEY=VALUE, e.g. auxiliary.kp=5")], "--set")
    try:
        value = parse_yaml(text)
    except RefusedDocument as exc:
        raise ConfigError([(key_text(key.strip()), str(exc))], "--set") from None
    except yaml.YAMLError:
        value = text  # not YAML: take it as the string it is
    return set_path(data, key.strip(), value, add_entries=True)


def set_path(
    data: dict[str, Any], key: str, value: Any, source: str = "--set", add_entries: bool = False
) -> tuple[str, ...]:
    """Set a dotted key of a raw scenario mapping to a value, in place (see
    :func:`apply_override`); returns the key resolved, as the parts of its path.

    With ``add_entries`` (``--set``), ``controllers.N`` with N the number of entries adds
    the value as a new entry (validated as any entry). No other list grows: their lengths
    are fixed (x0, target) or their entries are records of the file (waves, faults).
    """
    node: Any = data
    path: list[Any] = []
    parts = key.split(".")
    shown = key_text(key)
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, list):
            grows = add_entries and path == ["controllers"]
            if grows and last and part == str(len(node)):
                node.append(value)
                path.append(len(node) - 1)
                break
            here = ".".join(parts[: i + 1])
            index = _list_index(node, part, here, shown, source, grows)
            path.append(index)
            if last:
                node[index] = value
                break
            node = node[index]
            continue
        if not isinstance(node, dict):
            where = key_text(".".join(parts[:i]))
            raise ConfigError([(shown, f"{where} is {_show(node)}, not a mapping")], source)
        model = model_at(path, data)
        if model is not None and part not in model.model_fields:
            where = key_text(".".join(parts[:i])) or "the top level"
            hint = known_keys(part, model)
            raise ConfigError([(shown, f"no key {part!r} at {where}{hint}")], source)
        path.append(part)
        if last:
            node[part] = value
            break
        if node.get(part) is None:
            node[part] = {}
        node = node[part]
    return tuple(str(p) for p in path)


def _list_index(
    node: list[Any], part: str, here: str, key: str, source: str, grows: bool = False
) -> int:
    """The index of an existing entry named by its index or its name; ``grows``: the list
    is one that ``controllers.N={...}`` adds to, which the message says."""
    if re.fullmatch(r"-?[0-9]+", part) and -len(node) <= int(part) < len(node):
        return int(part) % len(node)
    names = [str(e.get("name") or e.get("kind")) if isinstance(e, dict) else "" for e in node]
    if part and part in names:
        return names.index(part)
    hint = did_you_mean(part, [n for n in names if n])
    where = key_text(here)
    n = len(node)
    use = f"use an index below {n} or a name"
    if grows:  # controllers.N: the whole new entry, N = the number of entries
        use += f", or {here.rpartition('.')[0]}.{n}={{kind: ..., name: ...}} to add an entry"
    raise ConfigError([(key, f"no entry {part!r} at {where}{hint}: {use}")], source)
