"""Every relative link of README.md, CHANGELOG.md and docs/ resolves: to a file of the
repository, and, with a ``#fragment``, to a heading of that file (GitHub's anchors)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from auvdp_cli.docgen.blocks import ROOT, documents

LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
FENCE = re.compile(r"^```.*?^```", re.DOTALL | re.MULTILINE)


def anchor(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[`*]", "", heading)
    text = re.sub(r"[^\w\- ]", "", text.strip().lower())
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    text = FENCE.sub("", path.read_text(encoding="utf-8"))
    return {anchor(m[1]) for m in re.finditer(r"^#+\s+(.*)$", text, re.MULTILINE)}


def links(path: Path) -> list[str]:
    text = FENCE.sub("", path.read_text(encoding="utf-8"))
    return [t for t in LINK.findall(text) if not re.match(r"[a-z]+:", t)]


def test_anchor_is_githubs() -> None:
    assert anchor("Solver backends and `auvdp bench`") == "solver-backends-and-auvdp-bench"
    assert anchor("The sweep's parallel speed-up") == "the-sweeps-parallel-speed-up"


@pytest.mark.parametrize("doc", documents(), ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(doc: Path) -> None:
    broken = []
    for target in links(doc):
        file, _, fragment = target.partition("#")
        dest = (doc.parent / file).resolve() if file else doc
        if not dest.exists():
            broken.append(f"{target}: no such file")
        elif fragment and dest.suffix == ".md" and fragment not in anchors(dest):
            broken.append(f"{target}: no heading #{fragment} in {dest.name}")
    assert not broken, f"{doc.relative_to(ROOT)}: " + "; ".join(broken)


def test_no_file_holds_a_merge_conflict_marker() -> None:
    """A merge resolved by hand leaves none behind (one once did, in CHANGELOG.md)."""
    root = Path(__file__).resolve().parents[1]
    skip = {".venv", ".venv-acados", ".git", "results", ".mypy_cache", ".ruff_cache"}
    found = [
        f"{path.relative_to(root)}:{number}"
        for pattern in ("*.md", "*.py", "*.toml", "*.yaml", "*.c", "Makefile")
        for path in root.rglob(pattern)
        if not skip & set(path.relative_to(root).parts)
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
        if line.startswith(("<<<<<<< ", ">>>>>>> ")) or line == "======="
    ]
    assert found == []
