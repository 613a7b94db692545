"""YAML in and out: the safe loader (with YAML 1.2 numbers) and a dumper that round-trips.

PyYAML follows YAML 1.1, where ``1e4`` is text; scenario files are written by people who
mean a number. The dumper quotes every string the loader would read as something else, so
``parse_yaml(dump_yaml(d)) == d``.
"""

from __future__ import annotations

import re
from typing import Any

import yaml


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader, reading 1e4 and 1.0e-3 as numbers instead of text."""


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


def parse_yaml(text: str) -> Any:
    """Parse YAML text with the safe loader (no Python object is ever constructed).

    Raises
    ------
    yaml.YAMLError
        For malformed text, and for values PyYAML's constructors reject (``!!int abc``).
    """
    try:
        return yaml.load(text, Loader=_Loader)  # _Loader is a SafeLoader
    except yaml.YAMLError:
        raise
    except (ValueError, TypeError, AttributeError, OverflowError) as exc:
        raise yaml.YAMLError(f"a value cannot be read: {exc}") from None


def _represent_str(dumper: yaml.SafeDumper, value: str) -> yaml.ScalarNode:
    try:
        plain = parse_yaml(value) == value
    except yaml.YAMLError:
        plain = False
    style = None if plain else "'"
    return dumper.represent_scalar("tag:yaml.org,2002:str", value, style=style)


_Dumper.add_representer(str, _represent_str)


def dump_yaml(data: Any) -> str:
    """YAML text that :func:`parse_yaml` reads back as ``data`` (keys in their order)."""
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False)
