"""One study per folder: ``sweep.yaml`` records the study's identity (a hash of the base
scenario and the axes), a different study aimed at the folder is refused before anything
in it changes, and ``--force`` starts the folder afresh (removing only what a sweep
writes there)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from auvdp_cli.errors import AuvdpError
from auvdp_cli.scenario.yamlio import parse_yaml
from auvdp_cli.store.summary import run_id

MANIFEST = "sweep.yaml"


def study_id(base: dict[str, Any], axes: Sequence[Any]) -> str:
    """The identity of a study: its base scenario (resolved, without ``sweep``) and axes."""
    data = {"base": base, "axes": [[list(a.keys), [list(v) for v in a.values]] for a in axes]}
    return run_id(json.loads(json.dumps(data)))


def prepare(out_dir: Path, study: str, run_ids: Sequence[str], force: bool = False) -> None:
    """Make ``out_dir`` this study's folder, or raise AuvdpError and change nothing.

    The folder may be missing or empty, or hold this study (a resume). A manifest written
    before studies had an id is this study if it lists the same run ids.
    """
    manifest = out_dir / MANIFEST
    if manifest.exists():
        theirs = _read(manifest)
        same = (
            theirs.get("study_id") == study
            if "study_id" in theirs
            else {r.get("run_id") for r in theirs.get("runs", [])} == set(run_ids)
        )
        if same:
            return
        if not force:
            raise AuvdpError(
                f"{out_dir} holds another study ({_difference(theirs)}); choose another "
                "--out, or pass --force to start this one there afresh (its runs are deleted)"
            )
    elif out_dir.exists() and any(out_dir.iterdir()) and not force:
        raise AuvdpError(
            f"{out_dir} is not empty and holds no sweep ({MANIFEST} missing); choose another "
            "--out, or pass --force to start the sweep there"
        )
    clear(out_dir)


def clear(out_dir: Path) -> None:
    """Remove what a sweep writes in a folder: the run files and their logs, summaries,
    figures and the manifest; nothing else."""
    runs = out_dir / "runs"
    if runs.is_dir():
        for f in [*runs.glob("*.h5"), *runs.glob("*.log")]:
            f.unlink()
        for f in runs.glob(".*.tmp"):
            f.unlink()
    for name in ("summary.csv", "summary.h5", MANIFEST):
        (out_dir / name).unlink(missing_ok=True)
    for f in out_dir.glob("sweep_*.png") if out_dir.is_dir() else []:
        f.unlink()


def _read(manifest: Path) -> dict[str, Any]:
    try:
        data = parse_yaml(manifest.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise AuvdpError(f"{manifest}: not a sweep manifest: {exc}") from None
    if not isinstance(data, dict):
        raise AuvdpError(f"{manifest}: not a sweep manifest")
    return data


def _difference(theirs: dict[str, Any]) -> str:
    axes = theirs.get("axes") or []
    keys = [" = ".join(a.get("keys", [])) for a in axes if isinstance(a, dict)]
    name = (theirs.get("base") or {}).get("name", "?")
    if "study_id" not in theirs:
        return f"an older sweep over {', '.join(keys) or 'no axes'}"
    return f"scenario {name!r} over {', '.join(keys) or 'no axes'}"
