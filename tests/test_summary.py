"""Tests of :mod:`auvdp_cli.store.summary`: one summary schema for run and sweep folders."""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import math
from pathlib import Path

import h5py
import pytest

from auvdp_cli.api import run_controller
from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.scenario.load import load_scenario
from auvdp_cli.store.runs import read_runs, write_run
from auvdp_cli.store.summary import (
    KEYS,
    SUMMARY_METRICS,
    read_summary_csv,
    run_id,
    run_rows,
    summary_row,
    write_summary,
)
from tests.conftest import CONFIGS

SMOKE = CONFIGS / "smoke.yaml"


@pytest.fixture(scope="module")
def runs() -> list[Trajectory]:
    scenario = load_scenario(SMOKE, ["duration=1.0"])
    return [run_controller(scenario, "pd"), run_controller(scenario, "inmpc")]


def header(path: Path) -> list[str]:
    with path.open(newline="", encoding="utf-8") as f:
        return next(csv.reader(f))


def test_run_id_is_the_hash_of_the_sorted_config() -> None:
    config = {"b": [1, 2.5], "a": {"y": None, "x": "s"}}
    text = '{"a":{"x":"s","y":null},"b":[1,2.5]}'  # keys sorted, no spaces
    assert run_id(config) == hashlib.sha256(text.encode()).hexdigest()[:12]
    assert run_id(json.loads(json.dumps(config))) == run_id(config)


def test_run_folder_summary_in_csv_and_hdf5(runs: list[Trajectory], tmp_path: Path) -> None:
    csv_path, h5_path = write_summary(run_rows(runs), tmp_path, hdf5=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.csv", "summary.h5"]
    leading = [*KEYS, "status", *SUMMARY_METRICS]
    assert header(csv_path)[: len(leading)] == leading
    names = ("du_sign_flips", "u_total_variation")
    per_thruster = {f"{m}_{i}" for m in names for i in (1, 2, 3, 4)}
    rows_of_kinds = {f"residual_{r}" for r in ("u", "contraction", "tau", "f", "dtau")}
    extra = set(header(csv_path)[len(leading) :])  # the other metrics, after
    assert extra == per_thruster | rows_of_kinds  # pd's u; inmpc's u and (19c-f)
    rows = read_summary_csv(csv_path)
    assert [r["name"] for r in rows] == ["pd", "inmpc"]
    assert [r["kind"] for r in rows] == ["pd", "inmpc"]
    assert [r["run_id"] for r in rows] == [run_id(r.config) for r in runs]
    for run, row in zip(runs, rows, strict=True):
        for key in SUMMARY_METRICS:
            value = run.metrics.get(key, math.nan)
            if math.isnan(value):
                assert math.isnan(row[key]), key
            else:
                assert row[key] == value, key  # written with repr precision
    with h5py.File(h5_path) as f:
        group = f["summary"]
        assert list(group)[: len(leading)] == leading
        assert list(group["name"].asstr()[()]) == ["pd", "inmpc"]
        assert list(group["max_abs_u"][()]) == [r.metrics["max_abs_u"] for r in runs]


def test_sweep_rows_add_the_swept_keys_between_kind_and_status(runs: list[Trajectory]) -> None:
    values = {"auxiliary.kp": 5, "x0": [1.0, 2.0, 0.0, 0.0, 0.0, 0.0]}
    row = summary_row(runs[0], run_id="abc", name="pd", kind="pd", values=values)
    assert list(row)[: len(KEYS) + 3] == [*KEYS, "auxiliary.kp", "x0", "status"]
    assert row["x0"] == "[1.0, 2.0, 0.0, 0.0, 0.0, 0.0]"  # lists as JSON text
    missing = summary_row(None, run_id="def", name="pd", kind="pd", values=values, status="error")
    assert missing["status"] == "error"
    assert all(math.isnan(missing[m]) for m in SUMMARY_METRICS)
    # the same fixed schema for a point that did not run (the per-thruster metrics a run
    # carries follow them; write_summary fills them with NaN for such a point)
    assert list(missing) == list(row)[: len(missing)]
    assert list(missing)[-1] == SUMMARY_METRICS[-1]


def test_other_metrics_follow_the_fixed_ones(runs: list[Trajectory], tmp_path: Path) -> None:
    a = dataclasses.replace(runs[0], name="a", metrics={"x": 1.5})
    b = dataclasses.replace(runs[0], name="b", metrics={"y": 2})
    (csv_path,) = write_summary(run_rows([a, b]), tmp_path)
    assert header(csv_path)[-2:] == ["x", "y"]
    rows = read_summary_csv(csv_path)
    assert rows[0]["x"] == 1.5 and math.isnan(rows[0]["y"])
    assert math.isnan(rows[1]["x"]) and rows[1]["y"] == 2


def test_summary_from_files_matches_summary_from_runs(
    runs: list[Trajectory], tmp_path: Path
) -> None:
    for r in runs:
        write_run(r, tmp_path / "runs" / f"{r.name}.h5")
    direct = run_rows(sorted(runs, key=lambda r: r.name))
    from_files = run_rows(read_runs(tmp_path / "runs"))
    assert json.dumps(direct) == json.dumps(from_files)


def test_ids_and_names_that_read_as_numbers_stay_text(
    runs: list[Trajectory], tmp_path: Path
) -> None:
    """A run id is 12 hex digits: all digits (774345678749) or with an 'e' (12e456789012, a
    float overflow) it must still come back as the text it is, and so must a name like 1."""
    rows = [
        summary_row(runs[0], run_id=rid, name=name, kind="pd")
        for rid, name in (("774345678749", "1"), ("12e456789012", "pd"))
    ]
    (csv_path,) = write_summary(rows, tmp_path)
    back = read_summary_csv(csv_path)
    assert [(r["run_id"], r["name"], r["kind"]) for r in back] == [
        ("774345678749", "1", "pd"),
        ("12e456789012", "pd", "pd"),
    ]
    assert isinstance(back[0]["iae"], float)
