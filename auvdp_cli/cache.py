"""The compiled-code cache: CasADi functions generated as C, compiled with the system
compiler once, and kept on disk under :func:`cache_dir`, keyed by a hash of the source,
or of a text that fixes the source and costs less to make (:func:`library_of`: CasADi
functions' serialization, say), the source then made only to be compiled.

A second build of the same functions, in this process or another, loads the cached
library. A library's name ends in the SHA-256 of its bytes, checked before it is handed to
the loader: one that fails the check (cut short by a full disk or a crash, overwritten, not
a file) is compiled again, with a warning, and never loaded. Without a working C compiler
there is no library, and the callers say why (the NMPCs' ``sqp`` and ``rti`` then run as
``ipopt``). A cache folder that cannot be used (a file, or a folder that cannot be made or
written) is replaced, with a warning, by a temporary folder of the process.
"""

from __future__ import annotations

import atexit
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
import warnings
from collections.abc import Callable, Sequence
from contextlib import suppress
from functools import cache
from pathlib import Path

import casadi as ca

from auvdp_cli.atomic import atomic_path
from auvdp_cli.errors import AuvdpWarning

#: Compiler and flags; the hash of the cached libraries includes them.
COMPILER = os.environ.get("CC", "gcc")
CFLAGS = ("-O2", "-fPIC", "-shared")
#: Hex digits of a SHA-256 in a library's name: of its source (the key), of its bytes.
DIGITS = 20

_compiled: list[Path] = []  # libraries this process compiled, in order
_folders: dict[str, Path] = {}  # the folder in use for each value of $AUVDP_CACHE_DIR


def cache_dir() -> Path:
    """Folder of the compiled libraries (and of :mod:`auvdp_cli.analysis.disk_cache`):
    ``$AUVDP_CACHE_DIR``, else ``~/.cache/auvdp``, made if missing. When that cannot be used
    (a file, a folder that cannot be made, read or written, no home folder), a temporary
    folder of this process instead, removed when the process exits, with one warning."""
    setting = os.environ.get("AUVDP_CACHE_DIR", "")
    if setting not in _folders:
        _folders[setting] = _usable(setting)
    return _folders[setting]


def _usable(setting: str) -> Path:
    """The folder ``$AUVDP_CACHE_DIR`` names (``setting``, the default when empty) when it
    can hold the cache, else :func:`_temporary`, with a warning."""
    try:
        folder = Path(setting) if setting else Path.home() / ".cache" / "auvdp"
    except RuntimeError as exc:  # Path.home(): no $HOME, no entry in the password database
        problem = str(exc)
    else:
        problem = _unusable(folder)
        if not problem:
            return folder
    name = f"AUVDP_CACHE_DIR={setting}" if setting else "~/.cache/auvdp"
    temporary = _temporary()
    warnings.warn(
        f"the cache folder {name} cannot be used ({problem}): this process caches in "
        f"{temporary} instead, removed when it exits",
        AuvdpWarning,
        stacklevel=3,
    )
    return temporary


def _unusable(folder: Path) -> str:
    """Why a folder cannot hold the cache (made if missing), or "" when a file can be made
    in it and its names read."""
    try:
        if folder.exists() and not folder.is_dir():
            return "a file, not a folder"
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()  # a file can be made in it
        os.listdir(folder)  # and its names read
    except OSError as exc:
        return exc.strerror or str(exc)
    return ""


@cache
def _temporary() -> Path:
    """This process's own cache folder, removed when it exits (at exit, as a sweep's
    spawned workers exit too; not when it is killed)."""
    folder = tempfile.mkdtemp(prefix="auvdp-cache-")
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    return Path(folder)


def compiled_libraries() -> tuple[Path, ...]:
    """The libraries this process has compiled so far (not those loaded from the cache)."""
    return tuple(_compiled)


def source_of(functions: Sequence[ca.Function], name: str = "auvdp_nlp") -> str:
    """C source of the functions, as one file."""
    generator = ca.CodeGenerator(name, {"with_header": False})
    for function in functions:
        generator.add(function)
    return str(generator.dump())


def compiled(
    functions: Sequence[ca.Function],
    prefix: str,
    name: str = "auvdp_nlp",
    flags: Sequence[str] = (),
) -> tuple[Path | None, str]:
    """:func:`library` of the functions' C source (:func:`source_of` with ``name``), looked
    up by their serialization (:func:`library_of`): the source is generated only to be
    compiled."""
    return library_of(
        serialized(functions, name), lambda: source_of(functions, name), prefix, flags
    )


def serialized(functions: Sequence[ca.Function], name: str = "auvdp_nlp") -> str:
    """The functions as CasADi serializes them, and the name of their C file: what fixes
    their C source, given CasADi's version."""
    return "\n".join([name, *(f.serialize() for f in functions)])


def library_of(
    key: str, source: Callable[[], str], prefix: str, flags: Sequence[str] = ()
) -> tuple[Path | None, str]:
    """:func:`library` of the C source ``source()``, looked up by ``key`` in its place:
    a text that fixes that source (as :func:`serialized` does), cheaper to make than the
    source itself, which is made only when the cache has no sound library of the key."""
    return _library(f"{prefix}-{_key(key, flags)}", source, flags)


def library(source: str, prefix: str, flags: Sequence[str] = ()) -> tuple[Path | None, str]:
    """The compiled library of a C source, from the cache or compiled now, and why not
    (no compiler, gcc's message, nowhere to write it) when it is None; ``flags`` are the
    compiler's and linker's beyond :data:`CFLAGS` (part of the key).

    The library is ``<prefix>-<key>-<digest>.so``: the key hashes the source, the compiler,
    the flags, CasADi's version and the machine; the digest is that of the file's bytes,
    so a file whose bytes do not hash to it is damaged. A damaged file is compiled again
    (with one warning each) and replaced, or removed when the new one has another name.
    """
    return _library(f"{prefix}-{_key(source, flags)}", lambda: source, flags)


def _library(
    stem: str, make_source: Callable[[], str], flags: Sequence[str]
) -> tuple[Path | None, str]:
    """:func:`library` under the name ``<stem>-<digest>.so``, the source made only to be
    compiled."""
    found, damaged = _cached(cache_dir(), stem)
    if found is not None:
        return found, ""
    compiler = shutil.which(COMPILER) is not None
    for path, problem in damaged.items():
        again = "compiling it again" if compiler else "no C compiler to build it again"
        warnings.warn(
            f"the compiled library {path} is damaged ({problem}), not loaded: {again}",
            AuvdpWarning,
            stacklevel=2,
        )
    if not compiler:
        return None, f"no C compiler {COMPILER!r}"
    built, problem = _compile(make_source(), flags)
    if built is None:
        return None, problem
    try:
        path = _store(built, f"{stem}-{_digest(built)}.so")
    except OSError as exc:
        return None, f"cannot write the compiled library: {exc}"
    for old in damaged:
        if old != path:
            _discard(old)
    _compiled.append(path)
    return path, ""


def _key(source: str, flags: Sequence[str]) -> str:
    """The hash of what the library's bytes follow from (its name's key)."""
    tag = "\n".join(
        [source, COMPILER, *CFLAGS, *flags, ca.CasadiMeta.version(), platform.machine()]
    )
    return hashlib.sha256(tag.encode()).hexdigest()[:DIGITS]


def _digest(data: bytes) -> str:
    """The hash of a library's bytes (its name's digest)."""
    return hashlib.sha256(data).hexdigest()[:DIGITS]


def _cached(folder: Path, stem: str) -> tuple[Path | None, dict[Path, str]]:
    """The first cached library of this key whose bytes hash to the digest in its name, or
    None; and what is wrong with each damaged one met on the way."""
    damaged: dict[Path, str] = {}
    for path in sorted(folder.glob(f"{stem}-*.so")):
        problem = _damage(path)
        if not problem:
            return path, damaged
        damaged[path] = problem
    return None, damaged


def _damage(path: Path) -> str:
    """What is wrong with a cached library, or "" when its bytes hash to its name's digest."""
    if path.is_dir():
        return "a folder, not a file"
    try:
        data = path.read_bytes()
    except OSError as exc:
        return f"unreadable: {exc.strerror}"
    if _digest(data) != path.stem.rsplit("-", 1)[-1]:
        return f"{len(data)} bytes that do not match the SHA-256 in its name"
    return ""


class _CompileError(Exception):
    """gcc refused the generated source (the message is gcc's)."""


def _compile(source: str, flags: Sequence[str] = ()) -> tuple[bytes | None, str]:
    """The library's bytes, compiled in a temporary folder, or None and the error message."""
    try:
        with tempfile.TemporaryDirectory() as tmp:
            code, built = Path(tmp, "auvdp_nlp.c"), Path(tmp, "auvdp_nlp.so")
            code.write_text(source)
            command = [COMPILER, *CFLAGS, str(code), "-o", str(built), *flags, "-lm"]
            done = subprocess.run(command, capture_output=True, text=True, check=False)
            if done.returncode != 0:
                raise _CompileError(done.stderr.strip()[:300])
            return built.read_bytes(), ""
    except (_CompileError, OSError) as exc:
        return None, f"compiling the NLP functions failed: {exc}"


def _store(data: bytes, name: str) -> Path:
    """Write a library into the cache under its name; when the cache refuses it (a full
    disk, a folder in the way), into this process's temporary folder, with a warning.
    Raises OSError when that fails too."""
    path = cache_dir() / name
    try:
        return _write(data, path)
    except OSError as exc:
        temporary = _temporary()
        if path.parent == temporary:
            raise
        fallback = _write(data, temporary / name)
        warnings.warn(
            f"cannot write {path} ({exc.strerror or exc}): this process loads the library "
            f"from {fallback}, removed when it exits",
            AuvdpWarning,
            stacklevel=3,
        )
        return fallback


def _write(data: bytes, path: Path) -> Path:
    """Write a library atomically: concurrent builds of the same code write the same bytes
    under the same name, and a damaged file there is replaced whole. An empty folder in the
    way is removed first."""
    if path.is_dir():
        with suppress(OSError):
            path.rmdir()
    with atomic_path(path) as partial:
        partial.write_bytes(data)
    return path


def _discard(path: Path) -> None:
    """Remove a damaged library (a file, or an empty folder), if this process may."""
    with suppress(OSError):
        if path.is_dir():
            path.rmdir()
        else:
            path.unlink()
