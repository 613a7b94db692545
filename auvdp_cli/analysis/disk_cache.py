"""Numbers that take seconds to compute and depend on a few inputs only, kept across runs:
one JSON file per distinct input under ``cache_dir()/<kind>/`` (beside the compiled NLP
libraries: ``$AUVDP_CACHE_DIR``, else ``~/.cache/auvdp``, else, when that cannot be used, a
temporary folder of the process), written atomically, and in memory for the rest of the
process.

The file is named by the SHA-256 of the inputs, which the caller must make complete: every
value the computation reads, and the code that computes it (:func:`source_hash`). A file
that cannot be read is computed again; one that cannot be written is not kept.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
from collections.abc import Callable, Mapping
from contextlib import suppress
from pathlib import Path
from typing import Any

from auvdp_cli.atomic import write_text
from auvdp_cli.cache import cache_dir

_MEMORY: dict[str, float] = {}


def key(inputs: Mapping[str, Any]) -> str:
    """The SHA-256 (hex) of the inputs as canonical JSON."""
    text = json.dumps(inputs, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def path(kind: str, inputs: Mapping[str, Any]) -> Path:
    """The cache file of these inputs."""
    return cache_dir() / kind / f"{key(inputs)}.json"


def number(kind: str, inputs: Mapping[str, Any], compute: Callable[[], float]) -> float:
    """``compute()``, or the value it gave for the same inputs before (NaN included)."""
    file = path(kind, inputs)
    name = str(file)
    if name not in _MEMORY:
        value = _read(file)
        if value is None:
            value = float(compute())
            with suppress(OSError):  # a read-only cache: the value is right, only not kept
                write_text(file, json.dumps({"value": value, "inputs": inputs}, indent=1))
        _MEMORY[name] = value
    return _MEMORY[name]


def _read(file: Path) -> float | None:
    try:
        return float(json.loads(file.read_text(encoding="utf-8"))["value"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def source_hash(*modules: str) -> str:
    """The SHA-256 of the source files of the named modules (imported or not): a change of
    the code that computes a value is a change of its inputs."""
    digest = hashlib.sha256()
    for module in modules:
        spec = importlib.util.find_spec(module)
        if spec is None or spec.origin is None:
            raise ModuleNotFoundError(module)
        digest.update(Path(spec.origin).read_bytes())
    return digest.hexdigest()
