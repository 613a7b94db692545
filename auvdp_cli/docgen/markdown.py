"""A Markdown table, the shape of every generated table."""

from __future__ import annotations

from collections.abc import Sequence


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]], left: int = 1) -> str:
    """A Markdown table, its first ``left`` columns left-aligned and the others right."""
    esc = [[c.replace("|", "\\|") for c in row] for row in [header, *rows]]
    rule = ["---" if i < left else "--:" for i in range(len(header))]
    lines = [esc[0], rule, *esc[1:]]
    return "\n".join("| " + " | ".join(row) + " |" for row in lines)
