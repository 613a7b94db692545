"""The generated blocks of the Markdown docs: each between two markers, made from a JSON file
that a command wrote.

A block is written::

    <!-- generated from data/paper.json: runs -->
    (the table, rewritten by ``python -m auvdp_cli.docgen``)
    <!-- end generated -->

``data/paper.json`` is relative to the Markdown file, as a link is; ``runs`` names a renderer
of :data:`auvdp_cli.docgen.tables.RENDERERS` and may be followed by its arguments. A number in
prose is a block too, on one line: ``<!-- generated from data/paper.json: value
runs.nmpc.settling_time .1f -->28.7<!-- end generated -->``. The text between the markers is
the renderer's alone: :func:`render_text` replaces it, and ``--check`` (the test) fails when
a committed block differs from what its JSON gives.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from functools import cache
from pathlib import Path
from typing import Any

from auvdp_cli.docgen.data import DocgenError
from auvdp_cli.docgen.tables import RENDERERS

#: the repository's root, whose README.md and docs/ hold the blocks
ROOT = Path(__file__).resolve().parents[2]

BLOCK = re.compile(
    r"(?P<open><!-- generated from (?P<source>[^\s:]+): (?P<spec>[^>]*?) -->)"
    r"(?P<body>.*?)"
    r"(?P<close><!-- end generated -->)",
    re.DOTALL,
)


def documents(root: Path = ROOT) -> list[Path]:
    """The Markdown files that may hold blocks: README.md, CHANGELOG.md and docs/**."""
    tops = [root / name for name in ("README.md", "CHANGELOG.md")]
    return [p for p in tops if p.exists()] + sorted((root / "docs").rglob("*.md"))


@cache
def _load(path: Path) -> Any:
    if not path.exists():
        raise DocgenError(f"{path}: missing (its make target writes it)")
    return json.loads(path.read_text(encoding="utf-8"))


def render_block(data: Any, spec: str) -> str:
    """The text of one block from its JSON's ``data`` and its ``spec`` (renderer and
    arguments)."""
    name, *args = spec.split()
    if name not in RENDERERS:
        raise DocgenError(f"unknown renderer {name!r} (known: {', '.join(RENDERERS)})")
    return RENDERERS[name](data, args)


def render_text(text: str, base: Path) -> str:
    """``text`` with every block re-rendered from its JSON (paths relative to ``base``)."""

    def replace(m: re.Match[str]) -> str:
        data = _load((base / m["source"]).resolve())
        body = render_block(data, m["spec"])
        if "\n" in m["body"]:  # a table: on lines of its own
            body = f"\n{body}\n"
        return m["open"] + body + m["close"]

    return BLOCK.sub(replace, text)


def blocks(text: str) -> Iterator[re.Match[str]]:
    """The blocks of a Markdown text."""
    return BLOCK.finditer(text)


def stale(root: Path = ROOT) -> list[Path]:
    """The documents whose blocks differ from what their JSON files give."""
    _load.cache_clear()
    return [
        p
        for p in documents(root)
        if render_text(text := p.read_text(encoding="utf-8"), p.parent) != text
    ]


def write_all(root: Path = ROOT) -> list[Path]:
    """Re-render every block; the documents that changed."""
    changed = stale(root)
    for p in changed:
        p.write_text(render_text(p.read_text(encoding="utf-8"), p.parent), encoding="utf-8")
    return changed
