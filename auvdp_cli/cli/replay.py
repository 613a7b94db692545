"""A sweep rerun with nothing to do, answered from its folder without loading the library.

After a sweep whose every point has its run file, the folder keeps ``.sweep-replay.json``:
the key of what the sweep followed from (its options as written on the command line and
the working folder, the scenario file's bytes, the package's source and the versions of
CasADi and numpy: ``auvdp_cli.cli.app._replay_sweep``), the size and modification time
of every file in the folder, and what the command printed from them (the conditions'
warning, the notes, the rows). The same command again, with the same key and every file
as it was left, prints the same from that record in the time the CLI takes to start;
anything else (an edited scenario, a changed option or source, a file touched, added or
removed) runs the sweep as usual, which finds what is missing.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.metadata
import json
from pathlib import Path
from typing import Any

from auvdp_cli.atomic import write_text

STAMP = ".sweep-replay.json"
PACKAGE = Path(__file__).resolve().parents[1]
_SOURCES = {".py", ".c", ".h", ".yaml"}


def key(config: Path, options: dict[str, Any]) -> str:
    """The SHA-256 of what a sweep's results follow from: the options, the scenario file,
    the package's sources and the numerical libraries' versions."""
    digest = hashlib.sha256(json.dumps(options, sort_keys=True, default=str).encode())
    digest.update(config.read_bytes())
    for path in sorted(PACKAGE.rglob("*")):
        if path.suffix in _SOURCES and "__pycache__" not in path.parts:
            digest.update(str(path.relative_to(PACKAGE)).encode() + path.read_bytes())
    for name in ("casadi", "numpy"):
        digest.update(importlib.metadata.version(name).encode())
    return digest.hexdigest()


def files(folder: Path) -> dict[str, list[int]]:
    """Every file under the folder but the stamp: [size, modification time in ns]."""
    found = {}
    for path in sorted(folder.rglob("*")):
        if path.is_file() and path.name != STAMP:
            stat = path.stat()
            found[str(path.relative_to(folder))] = [stat.st_size, stat.st_mtime_ns]
    return found


def load(folder: Path, stamp_key: str) -> dict[str, Any] | None:
    """What the last sweep of the folder printed, when it is still the answer: the same
    key and every file as that sweep left it; else None."""
    try:
        data = json.loads((folder / STAMP).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("key") != stamp_key:
        return None
    return data.get("answer") if data.get("files") == files(folder) else None


def save(folder: Path, stamp_key: str, answer: dict[str, Any]) -> None:
    """Keep what a sweep printed (JSON-able), with the files it left; a folder that cannot
    be written only loses the shortcut."""
    data = {"key": stamp_key, "files": files(folder), "answer": answer}
    with contextlib.suppress(OSError):
        write_text(folder / STAMP, json.dumps(data, allow_nan=True))
