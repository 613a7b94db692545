"""The compiled-code cache survives damage (issue 27): a cached library is checked against
the SHA-256 in its name before it is loaded, and a damaged one (cut short, overwritten,
empty, not a library, a folder) is compiled again with one warning, in this process and in
a fresh one; it is never handed to the loader, which would end the process (SIGBUS, or a
failing dlopen). A cache folder that cannot be used (a file, below a file, read-only, one that
cannot be made) gives one warning and a temporary folder of the process, removed at exit."""

from __future__ import annotations

import csv
import ctypes
import multiprocessing
import os
import shutil
import subprocess
import sys
import warnings
from collections.abc import Callable
from hashlib import sha256
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import casadi as ca
import pytest

from auvdp_cli import cache
from auvdp_cli.cache import DIGITS
from auvdp_cli.control import make_controller
from auvdp_cli.control.nlp import ocp
from auvdp_cli.control.nlp.engine import Engine
from auvdp_cli.errors import AuvdpWarning
from auvdp_cli.scenario.load import load_scenario
from tests.conftest import CONFIGS, ROOT, STATES, step

pytestmark = pytest.mark.skipif(shutil.which(cache.COMPILER) is None, reason="no C compiler")

SMOKE = str(CONFIGS / "smoke.yaml")
#: a library that compiles in a blink, for the cache's own behaviour
ANSWER = "int auvdp_answer(void) { return 42; }\n"


def answer(path: Path) -> int:
    """What the small library's function returns, loaded by ctypes."""
    return int(ctypes.CDLL(str(path)).auvdp_answer())


def cut_short(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def overwritten(path: Path) -> None:
    """Bytes in the middle flipped: the size kept, the content not."""
    data = bytearray(path.read_bytes())
    middle = len(data) // 2
    data[middle : middle + 64] = bytes(b ^ 0xFF for b in data[middle : middle + 64])
    path.write_bytes(bytes(data))


def emptied(path: Path) -> None:
    path.write_bytes(b"")


def not_a_library(path: Path) -> None:
    path.write_text("not a shared library\n", encoding="utf-8")


def a_folder(path: Path) -> None:
    path.unlink()
    path.mkdir()


DAMAGES: dict[str, Callable[[Path], None]] = {
    "cut short": cut_short,
    "overwritten": overwritten,
    "empty": emptied,
    "not a library": not_a_library,
    "a folder": a_folder,
}


def replaced(path: Path, damage: Callable[[Path], None]) -> None:
    """A damaged copy renamed onto ``path``: the file this process may have mapped stays
    whole (damaging a mapped library in place would end this process too)."""
    copy = path.with_name("copy")
    shutil.copyfile(path, copy)
    damage(copy)
    os.replace(copy, path)


def libraries(folder: Path) -> list[tuple[str, bool]]:
    """Each library of the cache, by its name without the digest, and whether its bytes
    hash to the digest in its name."""
    return sorted(
        (p.stem.rsplit("-", 1)[0], p.stem.endswith(sha256(p.read_bytes()).hexdigest()[:DIGITS]))
        for p in folder.glob("*.so")
    )


def built(folder: Path) -> list[tuple[str, bool]]:
    """:func:`libraries` of a controller's build, the engine and the stage code (it also
    compiles its roll-out, and a closed loop the plant and law: :mod:`auvdp_cli.model.native`)."""
    return [lib for lib in libraries(folder) if lib[0].split("-")[0] in ("engine", "stages")]


@pytest.fixture(scope="module")
def warm(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A cache holding smoke.yaml's inmpc (sqp): its stage library, the engine and its
    roll-out (``auvdp-native``)."""
    folder = tmp_path_factory.mktemp("warm")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("AUVDP_CACHE_DIR", str(folder))
        assert isinstance(build_inmpc().solver, Engine)
    assert [name.split("-")[0] for name, _ in libraries(folder)] == ["auvdp", "engine", "stages"]
    return folder


def build_inmpc() -> Any:
    """smoke.yaml's inmpc, built from the cache of $AUVDP_CACHE_DIR."""
    scenario = load_scenario(SMOKE)
    (spec,) = scenario.only(["inmpc"]).controllers
    return make_controller(spec, scenario)


def copy_of(warm: Path, folder: Path, monkeypatch: pytest.MonkeyPatch | None = None) -> Path:
    """A copy of the warm cache (files this process has never loaded), used from now on
    when ``monkeypatch`` is given."""
    shutil.copytree(warm, folder)
    if monkeypatch is not None:
        monkeypatch.setenv("AUVDP_CACHE_DIR", str(folder))
    return folder


def auvdp_run(cache_folder: Path, out: Path) -> list[str]:
    """``auvdp run`` of smoke.yaml's inmpc for 0.5 s in a fresh process on this cache
    folder: exit 0, no traceback, the run ok; its lines on stderr."""
    done = subprocess.run(
        [sys.executable, "-m", "auvdp_cli", "run", SMOKE, "--set", "duration=0.5",
         "--only", "inmpc", "--no-plots", "--out", str(out)],
        cwd=ROOT, env={**os.environ, "AUVDP_CACHE_DIR": str(cache_folder)},
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr + done.stdout
    with (out / "summary.csv").open(newline="", encoding="utf-8") as f:
        assert [(r["name"], r["status"]) for r in csv.DictReader(f)] == [("inmpc", "ok")]
    return done.stderr.splitlines()


# --- the cache's own behaviour, on a small library -----------------------------------------


@pytest.mark.parametrize("damage", DAMAGES.values(), ids=list(DAMAGES))
def test_a_damaged_library_is_compiled_again_with_one_warning(
    damage: Callable[[Path], None], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("AUVDP_CACHE_DIR", str(tmp_path))
    path, _ = cache.library(ANSWER, "answer")
    assert path is not None
    damage(path)
    with pytest.warns(AuvdpWarning) as caught:
        again, problem = cache.library(ANSWER, "answer")
    (warning,) = caught  # one, and no other
    assert f"the compiled library {path} is damaged" in str(warning.message)
    assert "compiling it again" in str(warning.message)
    assert again is not None and problem == ""
    assert libraries(tmp_path) == [(path.stem.rsplit("-", 1)[0], True)]  # sound, and alone
    assert answer(again) == 42
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        compiled = cache.compiled_libraries()
        assert cache.library(ANSWER, "answer") == (again, "")  # sound now: loaded as it is
        assert cache.compiled_libraries() == compiled


def test_a_damaged_library_under_another_digest_is_removed_once_rebuilt(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """What a toolchain that does not give the same bytes twice would leave: a damaged file
    whose digest is not that of the new build; it goes once the new one is written."""
    monkeypatch.setenv("AUVDP_CACHE_DIR", str(tmp_path))
    path, _ = cache.library(ANSWER, "answer")
    assert path is not None
    stale = path.with_name(f"{path.stem.rsplit('-', 1)[0]}-{'0' * DIGITS}.so")
    path.rename(stale)
    with pytest.warns(AuvdpWarning, match=f"{stale.name} is damaged"):
        again, _ = cache.library(ANSWER, "answer")
    assert again is not None and again != stale and not stale.exists()
    assert libraries(tmp_path) == [(path.stem.rsplit("-", 1)[0], True)]


def test_a_damaged_library_without_a_compiler_is_not_loaded(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("AUVDP_CACHE_DIR", str(tmp_path))
    path, _ = cache.library(ANSWER, "answer")
    assert path is not None
    cut_short(path)
    monkeypatch.setattr(shutil, "which", lambda name: None)  # the compiler gone since
    with pytest.warns(AuvdpWarning, match="damaged .*not loaded: no C compiler to build it again"):
        assert cache.library(ANSWER, "answer") == (None, f"no C compiler {cache.COMPILER!r}")


#: a fresh process that builds the small library and calls it
BUILD_AND_CALL = (
    "import ctypes, sys\n"
    "from auvdp_cli import cache\n"
    "path, problem = cache.library(sys.argv[1], 'answer')\n"
    "print(ctypes.CDLL(str(path)).auvdp_answer())\n"
)


@pytest.mark.parametrize("start", ["empty", "damaged"])
def test_processes_building_at_once_each_load_a_sound_library(
    start: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Three processes build one library at once, into an empty cache or over a damaged
    copy: each loads a sound one, and one file is left, with no temporary file beside it."""
    monkeypatch.setenv("AUVDP_CACHE_DIR", str(tmp_path))
    if start == "damaged":
        path, _ = cache.library(ANSWER, "answer")
        assert path is not None
        cut_short(path)
    env = {**os.environ, "AUVDP_CACHE_DIR": str(tmp_path)}
    command = [sys.executable, "-c", BUILD_AND_CALL, ANSWER]
    pipe = subprocess.PIPE
    runs = [
        subprocess.Popen(command, cwd=ROOT, env=env, stdout=pipe, stderr=pipe, text=True)
        for _ in range(3)
    ]
    outputs = [run.communicate() for run in runs]
    assert [run.returncode for run in runs] == [0, 0, 0]
    assert [out for out, _ in outputs] == ["42\n"] * 3
    assert all(err.count("is damaged") <= 1 for _, err in outputs)
    (library,) = tmp_path.iterdir()
    assert libraries(tmp_path) == [(library.stem.rsplit("-", 1)[0], True)]


# --- a controller's libraries ---------------------------------------------------------------


def test_a_damaged_stage_library_is_rebuilt_by_the_next_build_in_this_process(
    warm: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = copy_of(warm, tmp_path / "cache", monkeypatch)
    assert isinstance(build_inmpc().solver, Engine)  # loads the copy's libraries
    (stages,) = folder.glob("stages-*.so")
    replaced(stages, overwritten)
    with pytest.warns(AuvdpWarning) as caught:
        ctrl = build_inmpc()
    (warning,) = caught
    assert f"{stages} is damaged" in str(warning.message)
    assert isinstance(ctrl.solver, Engine) and step(ctrl, STATES[1])[1].success
    assert built(folder) == built(warm)


@pytest.mark.slow  # a fresh interpreter and a cold build: seconds
def test_a_fresh_process_rebuilds_both_libraries_and_the_cli_run_completes(
    warm: Path, tmp_path: Path
) -> None:
    """The stage library cut short (SIGBUS in the loader before), the engine overwritten
    at its size: ``auvdp run`` in a fresh process says so in one line each, compiles both
    again and runs; no traceback, exit 0."""
    folder = copy_of(warm, tmp_path / "cache")
    (stages,), (engine,) = folder.glob("stages-*.so"), folder.glob("engine-*.so")
    cut_short(stages)
    overwritten(engine)
    sizes = {path: path.stat().st_size for path in (stages, engine)}
    out = tmp_path / "out"
    stderr = auvdp_run(folder, out)
    damaged = [line for line in stderr if "damaged" in line]
    assert sorted(damaged) == sorted(
        f"warning: the compiled library {path} is damaged ({size} bytes that do not match "
        "the SHA-256 in its name), not loaded: compiling it again"
        for path, size in sizes.items()
    )
    assert built(folder) == built(warm)


# --- a cache folder that cannot be used ------------------------------------------------------


def a_file(tmp_path: Path) -> Path:
    (tmp_path / "file").write_text("", encoding="utf-8")
    return tmp_path / "file"


def below_a_file(tmp_path: Path) -> Path:
    return a_file(tmp_path) / "cache"


def read_only(tmp_path: Path) -> Path:
    folder = tmp_path / "read-only"
    folder.mkdir()
    folder.chmod(0o555)
    return folder


def in_proc(tmp_path: Path) -> Path:
    return Path("/proc/auvdp-cache")  # not even root can make a folder there


def sysfs(tmp_path: Path) -> Path:
    return Path("/sys")  # a folder in which not even root can make a file


UNUSABLE = [
    pytest.param(a_file, id="a file"),
    pytest.param(below_a_file, id="below a file"),
    pytest.param(
        read_only,
        id="read-only",
        marks=pytest.mark.skipif(os.geteuid() == 0, reason="root writes into any folder"),
    ),
    pytest.param(
        in_proc,
        id="cannot be made",
        marks=pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="no /proc"),
    ),
    pytest.param(
        sysfs,
        id="refuses files",
        marks=pytest.mark.skipif(not Path("/sys/kernel").is_dir(), reason="no /sys"),
    ),
]


@pytest.mark.parametrize("unusable", UNUSABLE)
def test_a_cache_folder_that_cannot_be_used_gives_one_warning_and_a_temporary_one(
    unusable: Callable[[Path], Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    setting = unusable(tmp_path)
    monkeypatch.setenv("AUVDP_CACHE_DIR", str(setting))
    with pytest.warns(AuvdpWarning) as caught:
        path, problem = cache.library(ANSWER, "answer")
        assert cache.library(ANSWER, "answer") == (path, problem)
    (warning,) = caught
    assert path is not None and problem == ""
    assert str(warning.message).startswith(
        f"the cache folder AUVDP_CACHE_DIR={setting} cannot be used ("
    )
    assert path.parent == cache.cache_dir() != setting
    assert f"this process caches in {path.parent} instead" in str(warning.message)
    assert answer(path) == 42


def test_without_a_home_folder_the_cache_is_a_temporary_one(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def no_home(cls: type) -> Path:
        raise RuntimeError("Could not determine home directory.")

    monkeypatch.delenv("AUVDP_CACHE_DIR", raising=False)
    monkeypatch.setattr(cache, "_folders", {})  # ~/.cache/auvdp not yet looked at
    monkeypatch.setattr(Path, "home", classmethod(no_home))
    message = r"~/.cache/auvdp cannot be used \(Could not determine home directory.\)"
    with pytest.warns(AuvdpWarning, match=message):
        folder = cache.cache_dir()
    assert folder.is_dir() and folder.name.startswith("auvdp-cache-")


def test_a_library_the_cache_cannot_take_is_kept_in_a_temporary_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A folder with files in it where the library should be: the user's files are left
    alone, and this process loads the library from its temporary folder."""
    monkeypatch.setenv("AUVDP_CACHE_DIR", str(tmp_path))
    path, _ = cache.library(ANSWER, "answer")
    assert path is not None
    a_folder(path)
    (path / "kept").write_text("", encoding="utf-8")
    with pytest.warns(AuvdpWarning) as caught:
        again, _ = cache.library(ANSWER, "answer")
    damaged, refused = (str(w.message) for w in caught)
    assert f"{path} is damaged (a folder, not a file)" in damaged
    assert refused.startswith(f"cannot write {path} (")
    assert again is not None and again.parent != tmp_path and answer(again) == 42
    assert (path / "kept").is_file()


def send_the_cache_folder(setting: str, conn: Connection) -> None:
    """What a sweep's worker does (a process of multiprocessing's spawn context): work in
    the cache folder, send the result back, return."""
    os.environ["AUVDP_CACHE_DIR"] = setting
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", AuvdpWarning)
        conn.send(str(cache.cache_dir()))


def test_the_temporary_folder_is_removed_when_a_spawned_worker_exits(tmp_path: Path) -> None:
    """The folder of a sweep's worker goes when the worker exits, as the parent's does."""
    context = multiprocessing.get_context("spawn")
    ours, theirs = context.Pipe()
    worker = context.Process(target=send_the_cache_folder, args=(str(a_file(tmp_path)), theirs))
    worker.start()
    folder = Path(ours.recv())
    worker.join()
    assert worker.exitcode == 0 and folder.name.startswith("auvdp-cache-")
    assert not folder.exists()


@pytest.mark.slow  # a fresh interpreter and a cold build: seconds
def test_auvdp_run_with_a_cache_folder_that_is_a_file(tmp_path: Path) -> None:
    """One warning line, the run done in a temporary cache that is gone after, exit 0."""
    blocked, out = a_file(tmp_path), tmp_path / "out"
    (warning,) = [line for line in auvdp_run(blocked, out) if "cannot be used" in line]
    assert warning.startswith(
        f"warning: the cache folder AUVDP_CACHE_DIR={blocked} cannot be used (a file, not a "
        "folder): this process caches in "
    )
    assert not Path(warning.split(" caches in ")[1].split(" instead")[0]).exists()


def test_cached_functions_are_found_without_generating_their_source(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("AUVDP_CACHE_DIR", str(tmp_path))
    x = ca.SX.sym("x", 2)
    functions = [ca.Function("auvdp_twice", [x], [2 * x])]
    path, problem = cache.compiled(functions, "twice")
    assert path is not None and problem == ""
    monkeypatch.setattr(cache, "source_of", lambda *a, **k: pytest.fail("source generated"))
    again = [ca.Function("auvdp_twice", [x], [2 * x])]  # the same functions, built again
    assert cache.compiled(again, "twice") == (path, "")


def test_cached_stage_code_is_loaded_without_deriving_it(
    warm: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    copy_of(warm, tmp_path / "cache", monkeypatch)
    monkeypatch.setattr(ocp, "derivative_functions", lambda *a: pytest.fail("derived"))
    ctrl = build_inmpc()
    assert isinstance(ctrl.solver, Engine) and step(ctrl, STATES[1])[1].success
