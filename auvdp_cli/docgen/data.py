"""Reading the generated JSON files: one error, one way to name a value in them."""

from __future__ import annotations

from typing import Any


class DocgenError(ValueError):
    """A block that names a missing file, key or renderer."""


def lookup(data: Any, path: str) -> Any:
    """The value at a dotted ``path``: a key of a mapping, an index of a list, or, in a list
    of records, the record whose ``name`` is that part (``runs.nmpc.settling_time``)."""
    for part in path.split(".") if path else []:
        if isinstance(data, dict):
            if part not in data:
                raise DocgenError(f"no key {part!r} in {path!r} (keys: {', '.join(data)})")
            data = data[part]
        elif isinstance(data, list):
            named = [r for r in data if isinstance(r, dict) and r.get("name") == part]
            if named:
                data = named[0]
            elif part.lstrip("-").isdigit() and -len(data) <= int(part) < len(data):
                data = data[int(part)]
            else:
                raise DocgenError(f"no entry {part!r} in {path!r}")
        else:
            raise DocgenError(f"{path!r}: {part!r} is below a value")
    return data
