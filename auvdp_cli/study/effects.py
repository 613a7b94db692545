"""What a swept key changes: every axis of a sweep must take effect.

A run's *closed loop* is defined by its resolved config less the keys it only measures
against: the limits its kind names (``Controller.unused_keys``: the increment limit
``limits.du_max`` for ``pd`` and ``nmpc``, which never impose it, say) and the settling
tolerances of ``metrics``. Two points with the same loop
config have the same closed loop.

The sweep uses this twice:

- an axis that changes the closed loop of *no* selected controller is refused before
  anything runs, naming the key, the reason and the fix (an axis over ``metrics.*`` keys,
  which only measure, is allowed);
- points whose loops are the same (``nmpc`` under a ``limits.du_max`` axis beside
  ``inmpc``, say) are run once, and the run is reported for each point, measured against
  that point's own limits and tolerances.
"""

from __future__ import annotations

import copy
import itertools
from collections.abc import Sequence
from typing import Any

from auvdp_cli.control import kind_named
from auvdp_cli.errors import ConfigError
from auvdp_cli.scenario.kinds import KindError
from auvdp_cli.store.summary import run_id

#: keys of ``metrics`` that only measure a run (``divergence_bound`` stops it: not here)
_MEASURING = ("settle_position", "settle_heading", "steady_window")


def loop_config(config: dict[str, Any]) -> dict[str, Any]:
    """A single-run config without the keys that do not change its closed loop (a config
    that is not a valid run is its own loop)."""
    c = copy.deepcopy(config)
    try:
        entry, limits = c["controllers"][0], c["limits"]
    except (KeyError, IndexError, TypeError):
        return c
    for key in _MEASURING:
        c.get("metrics", {}).pop(key, None)
    c.pop("name", None)
    for key in _unused(entry):
        limits.pop(key.removeprefix("limits."), None)
    return c


def _unused(entry: dict[str, Any]) -> dict[str, tuple[str, str]]:
    """The limits the entry's kind only measures against (``Controller.unused_keys``), none
    for an entry that names no kind (its run fails and says why)."""
    try:
        unused = kind_named(str(entry["kind"])).unused_keys(entry)
    except KindError:
        return {}
    return {k: v for k, v in unused.items() if k.startswith("limits.")}


def loop_id(config: dict[str, Any]) -> str:
    """The id of a run's closed loop (equal for runs that differ only in what they measure)."""
    return run_id(loop_config(config))


def refuse_idle_axes(points: Sequence[Any], axes: Sequence[Any]) -> None:
    """Raise ConfigError for every axis along which no selected controller's closed loop
    changes. ``points`` are the sweep's points (``name``, ``values``, ``config``)."""
    problems = []
    for axis in axes:
        if len(axis.values) < 2 or all(k.startswith("metrics.") for k in axis.keys):
            continue  # one value sets a key; measuring keys: one loop, measured per point
        if not any(_moves(points, axis, name) for name in _names(points)):
            problems.append((" = ".join(axis.keys), _reason(axis.keys, points)))
    if problems:
        raise ConfigError(problems, "sweep")


def _names(points: Sequence[Any]) -> list[str]:
    return list(dict.fromkeys(p.name for p in points))


def _moves(points: Sequence[Any], axis: Any, name: str) -> bool:
    """Whether the entry's loop changes along the axis, the other axes held."""
    groups: dict[str, set[str]] = {}
    for p in points:
        if p.name != name:
            continue
        others = {k: v for k, v in p.values.items() if k not in axis.keys}
        groups.setdefault(repr(sorted(others.items())), set()).add(loop_id(p.config))
    return any(len(ids) > 1 for ids in groups.values())


def _reason(keys: Sequence[str], points: Sequence[Any]) -> str:
    """Why the keys change no selected controller, and what to do."""
    entries = {p.name: p.config["controllers"][0] for p in points}
    reasons, fixes = [], []
    for name, entry in entries.items():
        unused = _unused(entry)
        for key in keys:
            if key.startswith("controllers."):
                reasons.append(f"{name} is not the entry {key.split('.')[1]!r}")
                fixes.append("select that entry with --only, or sweep a key of the selected ones")
            elif key in unused:
                reasons.append(unused[key][0])
                fixes.append(unused[key][1])
    if not reasons:
        reasons = [f"it does not change the closed loop of {', '.join(entries)}"]
        fixes = ["sweep a key these controllers use"]
    unique = list(dict.fromkeys(fixes))
    return f"changes nothing: {'; '.join(reasons)} (fix: {'; or '.join(unique)})"


def shared_loops(points: Sequence[Any]) -> dict[str, list[Any]]:
    """The points grouped by closed loop, in order: ``{loop id: [points]}``."""
    groups: dict[str, list[Any]] = {}
    for p in points:
        groups.setdefault(loop_id(p.config), []).append(p)
    return groups


def shared_notes(points: Sequence[Any]) -> list[str]:
    """One line per controller whose points share closed loops, e.g. ``"nmpc: 9 points
    from 3 closed loops (limits.du_max is only measured)"``."""
    notes = []
    for name, group in itertools.groupby(sorted(points, key=lambda p: p.name), lambda p: p.name):
        members = list(group)
        loops = len({loop_id(p.config) for p in members})
        if loops < len(members):
            notes.append(
                f"{name}: {len(members)} points from {loops} closed loops, each run once and "
                "measured against each point's own limits"
            )
    return notes
