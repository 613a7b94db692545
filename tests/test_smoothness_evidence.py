"""Tests of :mod:`auvdp_cli.study.smoothness`, the evidence of
docs/explanation/smoothness.md: its geometry against hand computations, its variants are
public overrides that load, and its rows say what the metrics say."""

from __future__ import annotations

import numpy as np

from auvdp_cli.scenario.load import load_scenario
from auvdp_cli.study.smoothness import (
    ENTRIES,
    HELD,
    compare_row,
    entry_overrides,
    held_cell,
    smoothness_cells,
    turn_angles,
    variants,
)


def test_turn_angles_of_known_velocities() -> None:
    nu = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 2.0, 0.0], [0.0, -1.0, 0.0]])
    np.testing.assert_allclose(turn_angles(nu), [90.0, 0.0, 180.0], atol=1e-12)


def test_every_variant_is_a_scenario_of_public_overrides() -> None:
    for kind in ENTRIES:
        for _, config, overrides in variants(kind):
            scenario = load_scenario(config, entry_overrides(kind, overrides))
            (spec,) = scenario.only([kind]).controllers
            assert spec.kind == kind


def test_heading_variant_changes_only_q() -> None:
    paper = load_scenario(variants("nmpc")[0][1]).only(["nmpc"]).controllers[0]
    _, config, overrides = variants("nmpc")[3]
    heading = load_scenario(config, entry_overrides("nmpc", overrides)).only(["nmpc"])
    (spec,) = heading.controllers
    changed = {k for k in type(spec).model_fields if getattr(spec, k) != getattr(paper, k)}
    assert changed == {"Q"}


METRICS = {
    "settling_time": 28.04,
    "u_hf_share": 0.0283,
    "du_sign_flips": 2,
    "u_total_variation": 201.4,
    "max_abs_u": 80.6,
    "max_abs_du": 46.2,
    "u_violations": 0,
    "du_violations": 1,
    "contraction_violations": 0,
    "fallbacks": 3,
}


def test_rows_carry_the_metrics() -> None:
    assert smoothness_cells(METRICS) == {
        "settling [s]": "28.0",
        "power above f_N/2": "2.8%",
        "sign flips": "2",
        "TV [N]": "201",
    }
    assert held_cell(METRICS) == "0, 1, 0; 3"
    paper = METRICS | {"du_sign_flips": 118, "settling_time": 28.7}
    row = compare_row("nmpc", paper, METRICS)
    assert row["sign flips paper -> smooth"] == "118 -> 2"
    assert row["settling [s]"] == "28.7 -> 28.0"
    assert row[HELD] == "0, 1, 0; 3"
