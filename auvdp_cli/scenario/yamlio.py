"""YAML in and out: the safe loader (with YAML 1.2 numbers) and a dumper that round-trips.

PyYAML follows YAML 1.1, where ``1e4`` is text; scenario files are written by people who
mean a number. The dumper quotes every string the loader would read as something else, so
``parse_yaml(dump_yaml(d)) == d``.

The loader refuses, before it builds any Python object, a document nested deeper than
:data:`MAX_DEPTH` levels (PyYAML's composer recurses: 10,000 ``[`` would end in a
RecursionError) and one whose aliases multiply it (a "billion laughs" document: a few
hundred bytes that expand to 10^9 values in whoever walks the result). Aliases are counted
by what they add: a long document without aliases (a sweep manifest of 10,000 runs) is
read, a short one whose aliases add more than :data:`MAX_ALIAS_VALUES` values is not.
"""

from __future__ import annotations

import re
from functools import lru_cache
from typing import Any

import yaml

#: collections nested in one another (a scenario needs 5: controllers, an entry, Q, a row)
MAX_DEPTH = 50
#: values that aliases may add to a document (each alias adds what its anchor expands to)
MAX_ALIAS_VALUES = 100_000


class RefusedDocument(yaml.YAMLError):
    """Well-formed YAML refused for its shape: nested too deep, recursive, or multiplied
    by aliases past :data:`MAX_ALIAS_VALUES` values. ``str()`` is one line."""

    def __init__(self, problem: str, mark: Any = None) -> None:
        self.problem = problem
        self.problem_mark = mark
        super().__init__(problem)

    def __str__(self) -> str:
        mark = self.problem_mark
        return (
            f"{self.problem} at line {mark.line + 1}, column {mark.column + 1}"
            if mark
            else self.problem
        )


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader, reading 1e4 and 1.0e-3 as numbers instead of text, and
    refusing deep, recursive and alias-multiplied documents (:class:`RefusedDocument`)."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0
        self._open: set[str] = set()  # anchors of the collections being composed

    def fetch_flow_collection_start(self, TokenClass: Any) -> None:
        # the scanner looks up to 1024 characters ahead for a key at every open bracket:
        # ``[[[[...`` costs a quarter of a second before the composer sees level 51
        if self.flow_level >= MAX_DEPTH:
            raise RefusedDocument(
                f"the document is nested deeper than {MAX_DEPTH} levels", self.get_mark()
            )
        super().fetch_flow_collection_start(TokenClass)

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node | None:
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent) and event.anchor in self._open:
            raise RefusedDocument(
                f"the alias *{event.anchor} refers to a value that contains it (a recursive "
                "document)",
                event.start_mark,
            )
        if not isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
            return super().compose_node(parent, index)
        if self._depth >= MAX_DEPTH:
            raise RefusedDocument(
                f"the document is nested deeper than {MAX_DEPTH} levels", event.start_mark
            )
        anchor = event.anchor
        self._depth += 1
        if anchor is not None:
            self._open.add(anchor)
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1
            if anchor is not None:
                self._open.discard(anchor)

    def construct_document(self, node: yaml.Node) -> Any:
        _check_expansion(node)
        return super().construct_document(node)


def _check_expansion(root: yaml.Node) -> None:
    """Refuse a composed document whose aliases add more than :data:`MAX_ALIAS_VALUES`
    values, or nest it deeper than :data:`MAX_DEPTH` levels.

    Each node is measured once (an alias is the node of its anchor, so an alias-shared
    node's size and height are remembered): the work is the size of the text, not of the
    expansion. The recursion is at most :data:`MAX_DEPTH` deep.
    """
    sizes: dict[int, tuple[int, int]] = {}  # id -> (values it expands to, levels of it)
    distinct: set[int] = set()

    def measure(node: yaml.Node, depth: int) -> tuple[int, int]:
        key = id(node)
        known = sizes.get(key)
        if known is None:
            distinct.add(key)
            if isinstance(node, yaml.ScalarNode):
                return 1, 0
            if depth >= MAX_DEPTH:
                raise RefusedDocument(
                    f"the document is nested deeper than {MAX_DEPTH} levels through aliases"
                )
            children = (
                node.value
                if isinstance(node, yaml.SequenceNode)
                else [n for pair in node.value for n in pair]
            )
            size, height = 1, 0
            for child in children:
                s, h = measure(child, depth + 1)
                size, height = size + s, max(height, h)
            known = sizes[key] = (size, height + 1)
        if depth + known[1] > MAX_DEPTH:
            raise RefusedDocument(
                f"the document is nested deeper than {MAX_DEPTH} levels through aliases"
            )
        return known

    total, _ = measure(root, 0)
    if total - len(distinct) > MAX_ALIAS_VALUES:
        raise RefusedDocument(
            f"the document expands through aliases by more than {MAX_ALIAS_VALUES} values "
            "(a 'billion laughs' document?)"
        )


class _Dumper(yaml.SafeDumper):
    """PyYAML's safe dumper, quoting strings that :class:`_Loader` would not read as text."""


_FLOAT = re.compile(
    r"""^(?:[-+]?[0-9][0-9_]*\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+
    |[-+]?\.[0-9][0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)
_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))


#: PyYAML's own resolver (YAML 1.1), what ``yaml.safe_load`` resolves plain scalars by
_YAML11 = yaml.resolver.Resolver()
_TEXT = "tag:yaml.org,2002:str"


def yaml12_number(value: Any) -> Any:
    """``value`` as a float if it is a text that :func:`parse_yaml` (YAML 1.2) reads as a
    number and ``yaml.safe_load`` (YAML 1.1) leaves as text: ``1e4``, ``1.0e4`` (an exponent
    without a dot or without a sign), ``-2E-3``, ``-.5``; any other value as it is.

    The number validators of :mod:`auvdp_cli.scenario.values` apply it, so that plain data
    from ``yaml.safe_load`` validates as the same text through :func:`parse_yaml`. A text
    that YAML 1.1 reads as a number too (``'0.1'``) was quoted on purpose: it stays text.
    """
    if (
        isinstance(value, str)
        and _FLOAT.match(value)
        and _YAML11.resolve(yaml.ScalarNode, value, (True, False)) == _TEXT
    ):
        return float(value.replace("_", ""))
    return value


def parse_yaml(text: str) -> Any:
    """Parse YAML text with the safe loader (no Python object is ever constructed).

    Raises
    ------
    yaml.YAMLError
        For malformed text, and for values PyYAML's constructors reject (``!!int abc``);
        :class:`RefusedDocument` for a document nested deeper than :data:`MAX_DEPTH`,
        recursive, or whose aliases add more than :data:`MAX_ALIAS_VALUES` values.
    """
    try:
        return yaml.load(text, Loader=_Loader)  # _Loader is a SafeLoader
    except yaml.YAMLError:
        raise
    except (ValueError, TypeError, AttributeError, OverflowError) as exc:
        raise yaml.YAMLError(f"a value cannot be read: {exc}") from None


@lru_cache(maxsize=4096)  # the same keys and names recur in every config written
def _reads_as_itself(value: str) -> bool:
    """Whether a text, written unquoted, reads back as that text."""
    try:
        return bool(parse_yaml(value) == value)
    except yaml.YAMLError:
        return False


def _represent_str(dumper: yaml.SafeDumper, value: str) -> yaml.ScalarNode:
    style = None if _reads_as_itself(value) else "'"
    return dumper.represent_scalar("tag:yaml.org,2002:str", value, style=style)


_Dumper.add_representer(str, _represent_str)


def dump_yaml(data: Any) -> str:
    """YAML text that :func:`parse_yaml` reads back as ``data`` (keys in their order)."""
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False)
