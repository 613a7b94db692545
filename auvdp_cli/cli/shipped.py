"""The scenarios shipped in the package, ``auvdp_cli/configs/*.yaml`` (the repository's
``configs/`` is a link to that folder). Every command that takes a CONFIG accepts a shipped
scenario's name in place of a path (``auvdp run paper``), from any folder.

A shipped file's first line is a comment that says in one sentence what it is (the schema
forbids unknown keys, so the description cannot be a key); a YAML file added to the folder
is shipped, listed and named without further ado.
"""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path

from auvdp_cli.errors import ConfigError, did_you_mean

#: a shipped scenario is named by its file name without ``.yaml``: no folder, no suffix
_NAME = re.compile(r"[A-Za-z0-9_-]+")


def folder() -> Path:
    """The folder of the shipped scenarios, package data of ``auvdp_cli``."""
    return Path(str(resources.files("auvdp_cli") / "configs"))


def shipped() -> dict[str, Path]:
    """The shipped scenarios, name -> file, sorted by name."""
    return {p.stem: p for p in sorted(folder().glob("*.yaml"), key=lambda p: p.stem)}


def description(path: Path) -> str:
    """What a scenario file is, from its first line (a ``#`` comment), or ""."""
    with path.open(encoding="utf-8") as f:
        first = f.readline().strip()
    return first.lstrip("#").strip() if first.startswith("#") else ""


def unknown(name: str, known: dict[str, Path]) -> str:
    """The end of the message for a name that is no shipped scenario."""
    return f"{did_you_mean(name, list(known))} (auvdp configs lists them: {', '.join(known)})"


def resolve(config: str) -> Path:
    """The scenario file a CONFIG argument means: the path as given when it exists or has
    a folder or a suffix, else the shipped scenario of that name.

    Raises
    ------
    ConfigError
        For a bare name that is neither a file here nor a shipped scenario.
    """
    path = Path(config)
    if path.exists() or not _NAME.fullmatch(config):
        return path  # a missing path is the loader's to report: "file not found"
    known = shipped()
    if config in known:
        return known[config]
    message = f"no such file, and no shipped scenario of that name{unknown(config, known)}"
    raise ConfigError([("", message)], config)


def complete(incomplete: str) -> list[str]:
    """Shell completion of a CONFIG: the shipped names it begins (when none, the shell's
    own completion of file names takes over)."""
    return [name for name in shipped() if name.startswith(incomplete)]
