"""The compiled-code cache: CasADi functions generated as C, compiled with the system
compiler once, and kept on disk under :func:`cache_dir`, keyed by a hash of the source.

A second build of the same functions, in this process or another, loads the cached
library. Without a working C compiler there is no library, and the callers say why (the
NMPCs' ``sqp`` and ``rti`` then run as ``ipopt``).
"""

from __future__ import annotations

import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path

import casadi as ca

from auvdp_cli.atomic import atomic_path

#: Compiler and flags; the hash of the cached libraries includes them.
COMPILER = os.environ.get("CC", "gcc")
CFLAGS = ("-O2", "-fPIC", "-shared")

_compiled: list[Path] = []  # libraries this process compiled, in order


def cache_dir() -> Path:
    """Folder of the compiled libraries: ``$AUVDP_CACHE_DIR``, else ``~/.cache/auvdp``."""
    return Path(os.environ.get("AUVDP_CACHE_DIR") or Path.home() / ".cache" / "auvdp")


def compiled_libraries() -> tuple[Path, ...]:
    """The libraries this process has compiled so far (not those loaded from the cache)."""
    return tuple(_compiled)


def source_of(functions: Sequence[ca.Function], name: str = "auvdp_nlp") -> str:
    """C source of the functions, as one file."""
    generator = ca.CodeGenerator(name, {"with_header": False})
    for function in functions:
        generator.add(function)
    return str(generator.dump())


def library(source: str, prefix: str, flags: Sequence[str] = ()) -> tuple[Path | None, str]:
    """The compiled library of a C source, from the cache or compiled now, and why not
    (no compiler, gcc's message) when it is None; ``flags`` are the compiler's and
    linker's beyond :data:`CFLAGS` (part of the hash)."""
    tag = "\n".join(
        [source, COMPILER, *CFLAGS, *flags, ca.CasadiMeta.version(), platform.machine()]
    )
    path = cache_dir() / f"{prefix}-{hashlib.sha256(tag.encode()).hexdigest()[:20]}.so"
    if path.exists():
        return path, ""
    if shutil.which(COMPILER) is None:
        return None, f"no C compiler {COMPILER!r}"
    problem = _compile(source, path, flags)
    return (None, problem) if problem else (path, "")


class _CompileError(Exception):
    """gcc refused the generated source (the message is gcc's)."""


def _compile(source: str, path: Path, flags: Sequence[str] = ()) -> str:
    """Compile into the cache under a temporary name, then rename, so that concurrent
    builds of the same code are safe; the error message, or "" on success."""
    try:
        with tempfile.TemporaryDirectory() as tmp, atomic_path(path) as partial:
            code = Path(tmp, "auvdp_nlp.c")
            code.write_text(source)
            command = [COMPILER, *CFLAGS, str(code), "-o", str(partial), *flags, "-lm"]
            done = subprocess.run(command, capture_output=True, text=True, check=False)
            if done.returncode != 0:
                raise _CompileError(done.stderr.strip()[:300])
    except _CompileError as exc:
        return f"compiling the NLP functions failed: {exc}"
    _compiled.append(path)
    return ""
