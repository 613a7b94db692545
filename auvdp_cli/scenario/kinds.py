"""The controller kinds a scenario may name, found where a plug-in's would be.

A ``kind`` in a controller entry names a class, the kind, in one of two ways:

- a name (``pd``, ``lqr``): an entry point of the group ``auvdp.controllers`` of an
  installed package (``lqr = "mypkg.dp:LQR"``); the built-in kinds are listed the same way
  in auvdp's own ``pyproject.toml``;
- ``module:Class`` (``mypkg.dp:SlidingMode``): a class of an importable module (the
  current directory included, as ``python -m`` has it).

Either way the module is imported as with any ``import`` (its top-level code runs: a scenario
names code, it never carries any), and the class must declare itself an auvdp controller
kind, by subclassing :class:`ControllerKind` (through ``auvdp_cli.control.Controller``), before
anything is built from it. The kind's ``Spec`` (a :class:`.controllers.ControllerSpec`) then
validates the entry's keys.

This module is the scenario layer's only view of the kinds: it knows a kind's ``Spec`` and
nothing of its control law.
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.metadata
import os
import sys
from collections.abc import Iterator
from functools import cache
from typing import Any, ClassVar

from auvdp_cli.errors import did_you_mean
from auvdp_cli.scenario.controllers import ControllerSpec

#: The entry-point group of controller kinds.
GROUP = "auvdp.controllers"


class ControllerKind:
    """The mark of a controller kind: its class subclasses this (``auvdp_cli.control.Controller``
    does) and carries ``Spec``, the pydantic record of its entry's keys."""

    Spec: ClassVar[type[ControllerSpec]] = ControllerSpec


class KindError(ValueError):
    """A kind that names no controller kind: one line that says why."""


@cache
def _entry_points() -> dict[str, importlib.metadata.EntryPoint]:
    return {ep.name: ep for ep in importlib.metadata.entry_points(group=GROUP)}


def names() -> list[str]:
    """The kinds installed under a name (the built-in ones first, as listed)."""
    return list(_entry_points())


def unknown(kind: object) -> str:
    """The message for a kind that names nothing installed."""
    points = names()
    hint = did_you_mean(str(kind), points)
    return f"kind {kind!r} is not one of {', '.join(points)} or module:Class{hint}"


@cache
def resolve(kind: str) -> type[ControllerKind]:
    """The kind's class.

    Raises
    ------
    KindError
        For a name that no entry point has, a module that cannot be imported, a class it
        lacks, and a class that is not a controller kind.
    """
    points = _entry_points()
    if kind in points:
        target = points[kind].value
    elif ":" in kind:
        target = kind
    else:
        raise KindError(unknown(kind))
    module_name, _, attribute = target.partition(":")
    try:
        with _current_directory_importable():
            module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        raise KindError(f"kind {kind!r}: no module {module_name!r} ({exc})") from None
    except Exception as exc:  # its top-level code failed: say how, in one line
        problem = f"{type(exc).__name__}: {exc}"
        raise KindError(f"kind {kind!r}: importing {module_name!r} failed: {problem}") from None
    cls: Any = module
    for part in attribute.split("."):
        cls = getattr(cls, part, None)
        if cls is None:
            raise KindError(f"kind {kind!r}: module {module_name!r} has no {attribute!r}")
    if not (isinstance(cls, type) and issubclass(cls, ControllerKind)):
        raise KindError(
            f"kind {kind!r}: {target} is not an auvdp controller "
            "(a controller kind subclasses auvdp_cli.control.Controller)"
        )
    return cls


@contextlib.contextmanager
def _current_directory_importable() -> Iterator[None]:
    """The current directory on the import path while a kind's module is imported, as
    ``python -m`` has it (the ``auvdp`` script does not)."""
    here = os.getcwd()
    added = here not in sys.path and "" not in sys.path
    if added:
        sys.path.insert(0, here)
    try:
        yield
    finally:
        if added:
            sys.path.remove(here)


def spec_of(kind: str) -> type[ControllerSpec]:
    """The record that validates an entry of this kind."""
    return resolve(kind).Spec


def origin(cls: type) -> dict[str, str]:
    """Where a kind's class comes from, for the run file: its module and the version of the
    installed package that holds it ("" when none does, as for a module on the path)."""
    version = _version(cls.__module__.split(".")[0])
    return {"module": cls.__module__, "class": cls.__qualname__, "version": version}


@cache
def _version(top: str) -> str:
    """The version of the installed package that holds the top-level module ``top``: first
    among the packages named like it that declare it (``auvdp`` for ``auvdp_cli``), then
    by packages_distributions(), which reads every installed package's metadata (~0.2 s)."""
    for name in dict.fromkeys([top, top.replace("_", "-"), top.split("_")[0]]):
        with contextlib.suppress(importlib.metadata.PackageNotFoundError):
            dist = importlib.metadata.distribution(name)
            if top in (dist.read_text("top_level.txt") or "").split():
                return dist.version
    dists = importlib.metadata.packages_distributions().get(top, [])
    with contextlib.suppress(importlib.metadata.PackageNotFoundError, IndexError):
        return importlib.metadata.version(dists[0])
    return ""
