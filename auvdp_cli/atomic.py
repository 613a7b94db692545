"""Atomic file writes: a final name is never a half-written file.

Every file the tool writes (run files, summaries, manifests, figures, compiled libraries)
goes through :func:`atomic_path`: it is written under a temporary name in the same folder
and renamed onto its final name only once complete. An interrupted or failed write leaves
the previous file, if any, untouched; concurrent writers of one file are safe, the last
rename wins.
"""

from __future__ import annotations

import os
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from auvdp_cli.errors import AuvdpError


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to; renamed onto ``path`` when the block
    ends without an error, removed otherwise.

    The temporary name starts with a dot and ends in ``.tmp`` (readers of a folder skip
    such names); writers that infer a format from the suffix must be told the format.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text(path: str | Path, text: str) -> Path:
    """Write a UTF-8 text file atomically; returns its path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def output_folder(path: str | Path) -> Path:
    """``path`` as an output folder, checked before any work: an existing folder, or one
    that can be made. Raises AuvdpError when it is a file, lies below a file, or its
    nearest existing folder cannot be written."""
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        raise AuvdpError(f"{folder}: is a file, not a folder: choose another --out")
    parent = folder
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise AuvdpError(f"{folder}: lies below {parent}, which is a file: choose another --out")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise AuvdpError(f"{folder}: cannot write in {parent} (permission denied)")
    return folder
