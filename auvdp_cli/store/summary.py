"""The summary table of a folder of runs: one schema for run folders and sweep folders.

A row per run: ``run_id`` (a hash of the run's resolved config, see :func:`run_id`),
``name`` (the controller entry), ``kind``, then one column per swept key (sweep folders
only, named by its dotted path), ``status``, one column per condition of the paper
(``holds_11`` ... ``holds_32``: 1 if it holds for the run's scenario, 0 if not), then the
metrics of :data:`SUMMARY_METRICS` in that order (NaN where a run has none, or did not
run), then any other metric a run carries. Written as ``summary.csv``, and in sweep folders
also as ``summary.h5`` (group ``summary``, a dataset per column), atomically. A run folder
has no ``summary.h5``: its run files are ``<name>.h5`` beside it, and an entry may be
called ``summary``.
"""

from __future__ import annotations

import csv
import hashlib
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from auvdp_cli.atomic import atomic_path
from auvdp_cli.experiment.trajectory import Trajectory

#: the leading columns of every summary, before the swept keys
KEYS = ("run_id", "name", "kind")
#: metrics of the summary table, in this order, after the status
SUMMARY_METRICS = (
    "settling_time",
    "settling_ratio",
    "time_bound",
    "iae",
    "final_position_error",
    "steady_state_error",
    "max_abs_u",
    "max_abs_du",
    "control_energy",
    "u_hf_share",
    "du_sign_flips",
    "du_sign_flip_rate",
    "u_total_variation",
    "r_hf_share",
    "r_sign_flips",
    "r_total_variation",
    "fallbacks",
    "u_violations",
    "du_violations",
    "contraction_violations",
    "max_contraction_residual",
    "solve_time_median",
    "solve_time_p95",
    "solve_time_max",
)


def run_id(config: Mapping[str, Any]) -> str:
    """A stable 12-hex-digit hash of a resolved run config."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def summary_row(
    run: Trajectory | None,
    *,
    run_id: str,
    name: str,
    kind: str,
    values: Mapping[str, Any] | None = None,
    status: str = "not run",
    conditions: Mapping[str, int] | None = None,
) -> dict[str, Any]:
    """One row: the run's keys, its swept ``values``, its status, which conditions hold
    (``conditions``, the columns of :data:`auvdp_cli.analysis.conditions.FLAG_COLUMNS`) and
    its metrics (without a run, ``status`` says why and the metrics are NaN)."""
    row: dict[str, Any] = {"run_id": run_id, "name": name, "kind": kind}
    row |= {k: _cell(v) for k, v in (values or {}).items()}
    row["status"] = run.status if run is not None else status
    row |= dict(conditions or {})
    metrics = run.metrics if run is not None else {}
    row |= {m: metrics.get(m, float("nan")) for m in SUMMARY_METRICS}
    row |= {m: v for m, v in metrics.items() if m not in row}
    return row


def run_rows(
    runs: Sequence[Trajectory], conditions: Sequence[Mapping[str, int]] | None = None
) -> list[dict[str, Any]]:
    """The rows of a run folder (nothing swept), with each run's condition flags."""
    flags = conditions or [{}] * len(runs)
    return [
        summary_row(r, run_id=run_id(r.config), name=r.name, kind=r.controller, conditions=c)
        for r, c in zip(runs, flags, strict=True)
    ]


def write_summary(
    rows: Sequence[dict[str, Any]], folder: str | Path, *, hdf5: bool = False
) -> list[Path]:
    """``summary.csv`` (and with ``hdf5``, ``summary.h5``) of the rows in ``folder``;
    returns the paths written."""
    folder = Path(folder)
    columns = _columns(rows)
    csv_path, h5_path = folder / "summary.csv", folder / "summary.h5"
    with atomic_path(csv_path) as tmp, tmp.open("w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=columns, restval=float("nan"))
        writer.writeheader()
        writer.writerows(rows)
    if not hdf5:
        return [csv_path]
    with atomic_path(h5_path) as tmp, h5py.File(tmp, "w") as f:
        group = f.create_group("summary", track_order=True)
        for column in columns:
            cells = [r.get(column, float("nan")) for r in rows]
            if all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in cells):
                group.create_dataset(column, data=np.asarray(cells, dtype=float))
            else:
                group.create_dataset(
                    column, data=[str(c) for c in cells], dtype=h5py.string_dtype()
                )
    return [csv_path, h5_path]


#: columns that are text even when they read as a number (a run id of hex digits such as
#: ``774345678749`` or ``12e456789012``, an entry named ``1``)
TEXT = (*KEYS, "status")


def read_summary_csv(path: str | Path) -> list[dict[str, Any]]:
    """Rows of a summary.csv: the columns of :data:`TEXT` as text, numbers as floats."""
    with Path(path).open(newline="", encoding="utf-8") as f:
        return [
            {k: v if k in TEXT else _from_cell(v) for k, v in row.items()}
            for row in csv.DictReader(f)
        ]


def _columns(rows: Sequence[dict[str, Any]]) -> list[str]:
    columns: list[str] = list(KEYS)
    for r in rows:
        columns += [k for k in r if k not in columns]
    return columns


def _cell(value: Any) -> Any:
    return value if isinstance(value, (int, float, str)) else json.dumps(value)


def _from_cell(text: str) -> Any:
    try:
        return float(text)
    except ValueError:
        return text
