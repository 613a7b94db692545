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


def _check_length(folder: Path) -> None:
    """Raise AuvdpError for a path the operating system refuses for its length or a NUL:
    a part longer than its file system allows a file name (NAME_MAX, 255 bytes on most),
    or a whole path longer than PATH_MAX."""
    text = os.fsencode(folder.absolute())
    if b"\0" in text:
        raise AuvdpError(
            f"{folder!s:.80}: a path cannot hold a NUL character: choose another --out"
        )
    existing = folder.absolute()
    while not _exists(existing):
        existing = existing.parent
    name_max = _pathconf(existing, "PC_NAME_MAX", 255)
    for part in folder.absolute().parts:
        size = len(os.fsencode(part))
        if size > name_max:
            raise AuvdpError(
                f"{part:.40}...: a name of {size} bytes in {folder!s:.80}... is longer than "
                f"the {name_max} the file system allows: choose another --out"
            )
    path_max = _pathconf(existing, "PC_PATH_MAX", 4096)
    if len(text) + 64 > path_max:  # room for the files written in it
        raise AuvdpError(
            f"{folder!s:.80}...: a path of {len(text)} bytes, too long for the files in it "
            f"(the system allows {path_max}): choose another --out"
        )


def _exists(path: Path) -> bool:
    """Whether the path exists; False too for one the system cannot even look up (a name
    too long)."""
    try:
        path.stat()
    except OSError:
        return False
    return True


def _pathconf(path: Path, name: str, default: int) -> int:
    try:
        return int(os.pathconf(path, name))
    except (OSError, ValueError, AttributeError):
        return default


def output_folder(path: str | Path) -> Path:
    """``path`` as an output folder, checked before any work: an existing folder, or one
    that can be made. Raises AuvdpError when it is a file, lies below a file, or its
    nearest existing folder cannot be written."""
    folder = Path(path)
    _check_length(folder)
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
