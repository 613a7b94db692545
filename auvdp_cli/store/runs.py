"""The HDF5 run format ``auvdp-run/1``.

One file per closed-loop run. Root attributes: ``format``, ``controller`` (the kind),
``name``, ``config`` (the resolved scenario with this controller only, YAML text),
``status``, ``auvdp_version``. Datasets: ``t`` (K+1), ``x`` (K+1, 6), ``u`` (K, m),
``tau`` (K, 3), ``w`` (K, 3), ``x_meas`` (K, 6), ``u_delivered`` (K, m), ``w_hat`` (K, 3),
``fallback`` (K), ``solver/time``, ``solver/iterations``,
``solver/success`` (K), ``lyapunov/V`` (K+1), ``lyapunov/rate``, ``lyapunov/rate_aux`` (K),
``target`` (3), and per step ``h`` (K, 3), ``solver/backend`` (K, strings) and
``solver/rescue`` (K). Group ``metrics``: one attribute per metric. ``docs/run-format.md``
is the reference. Files written before ``h``, ``solver/backend`` and ``solver/rescue``
existed are read with those fields at their defaults (see :class:`Trajectory`).
Files are written under a temporary name and renamed (:mod:`auvdp_cli.atomic`), so a
final name is never a half-written file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import h5py
import numpy as np
import yaml

from auvdp_cli import __version__
from auvdp_cli.atomic import atomic_path
from auvdp_cli.errors import StoreError
from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.scenario.yamlio import dump_yaml, parse_yaml

FORMAT = "auvdp-run/1"

_DATASETS = {  # HDF5 path -> Trajectory field
    "t": "t",
    "x": "x",
    "u": "u",
    "tau": "tau",
    "w": "w",
    "fallback": "fallback",
    "solver/time": "solve_time",
    "solver/iterations": "iterations",
    "solver/success": "success",
    "lyapunov/V": "V",
    "lyapunov/rate": "lyapunov_rate",
    "lyapunov/rate_aux": "lyapunov_rate_aux",
    "target": "target",
    "x_meas": "x_meas",
    "u_delivered": "u_delivered",
    "w_hat": "w_hat",
    "h": "h",
    "solver/backend": "backend",
    "solver/rescue": "rescue",
}
_STRINGS = {"solver/backend"}  # variable-length UTF-8 strings


def write_run(traj: Trajectory, path: str | Path) -> Path:
    """Write one run file atomically; returns its path."""
    path = Path(path)
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["format"] = FORMAT
        f.attrs["controller"] = traj.controller
        f.attrs["name"] = traj.name
        f.attrs["config"] = dump_yaml(traj.config)
        f.attrs["status"] = traj.status
        f.attrs["auvdp_version"] = __version__
        for key, attr in _DATASETS.items():
            value = getattr(traj, attr)
            if key in _STRINGS:
                f.create_dataset(key, data=[str(v) for v in value], dtype=h5py.string_dtype())
            else:
                f.create_dataset(key, data=np.asarray(value))
        metrics = f.create_group("metrics", track_order=True)
        for key, value in traj.metrics.items():
            metrics.attrs[key] = value
    return path


def read_run(path: str | Path) -> Trajectory:
    """Read a run file back into a :class:`Trajectory`.

    Raises
    ------
    StoreError
        If the file is missing, not of the ``auvdp-run/1`` format, or not a complete run
        file: cut short by a crash (a truncated or empty file), or damaged.
    """
    path = Path(path)
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != FORMAT:
                raise StoreError(f"{path}: not an auvdp run file (format {FORMAT!r} expected)")
            arrays = {attr: _array(f, k) for k, attr in _DATASETS.items() if k in f}
            metrics = {k: _scalar(v) for k, v in f["metrics"].attrs.items()}
            return Trajectory(
                name=str(f.attrs["name"]),
                controller=str(f.attrs["controller"]),
                config=parse_yaml(str(f.attrs["config"])),
                status=str(f.attrs["status"]),
                metrics=metrics,
                **arrays,
            )
    except FileNotFoundError:
        raise StoreError(f"{path}: no such file") from None
    except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError) as exc:
        raise StoreError(f"{path}: cannot read the run file: {_why(path, exc)}") from None


def _why(path: Path, exc: Exception) -> str:
    """Why a file that is there is no run. Files are renamed into place whole, so a partial
    one is what a crash, a full disk or a cut copy leaves: say so, not just HDF5's words."""
    if path.is_dir():
        return "it is a folder"
    if isinstance(exc, PermissionError):
        return "permission denied"
    try:
        empty = path.stat().st_size == 0
    except OSError:
        empty = False
    detail = "the file is empty" if empty else str(exc)
    return f"not a complete run file (truncated or damaged): {detail}"


def run_files(folder: str | Path) -> list[Path]:
    """The run files directly in a folder, sorted by name (temporary files excluded)."""
    return sorted(p for p in Path(folder).glob("*.h5") if not p.name.startswith("."))


def read_runs(folder: str | Path) -> list[Trajectory]:
    """Every run file of a folder."""
    return [read_run(p) for p in run_files(folder)]


def _array(f: h5py.File, key: str) -> np.ndarray:
    if key in _STRINGS:
        return np.asarray(f[key].asstr()[()], dtype=str)
    return np.asarray(f[key][()])


def _scalar(value: Any) -> float | int:
    return int(value) if isinstance(value, (np.integer, int)) else float(value)
