"""Tests of :mod:`auvdp_cli.scenario.schema`: the paper scenario, validation messages, overrides."""

from __future__ import annotations

import copy
import json
import math
import string
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st

from auvdp_cli.control.incremental import INMPCSpec
from auvdp_cli.control.nmpc import NMPCSpec
from auvdp_cli.control.pd import PDSpec
from auvdp_cli.errors import ConfigError
from auvdp_cli.scenario.load import apply_override, load_scenario, scenario_from_dict
from auvdp_cli.scenario.schema import Scenario, as_matrix
from auvdp_cli.scenario.yamlio import parse_yaml
from tests.conftest import CONFIGS

PAPER = CONFIGS / "paper.yaml"
SMOKE = CONFIGS / "smoke.yaml"
PAPER_DATA: dict[str, Any] = parse_yaml(PAPER.read_text(encoding="utf-8"))


def paper(**changes: Any) -> dict[str, Any]:
    """A deep copy of the paper document with top-level keys replaced."""
    data = copy.deepcopy(PAPER_DATA)
    data.update(changes)
    return data


def problems_of(data: Any, overrides: list[str] | None = None) -> list[tuple[str, str]]:
    """The problems of a document that must be rejected."""
    with pytest.raises(ConfigError) as info:
        scenario_from_dict(data, overrides, "F.yaml")
    assert info.value.problems, "a ConfigError must name at least one problem"
    return info.value.problems


def only_problem(data: Any, overrides: list[str] | None = None) -> tuple[str, str]:
    """The single problem of a document with exactly one mistake."""
    problems = problems_of(data, overrides)
    assert len(problems) == 1, problems
    return problems[0]


def write(tmp_path: Path, text: str, name: str = "s.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# --- the paper scenario ------------------------------------------------------------------


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return load_scenario(PAPER)


def test_paper_top_level(scenario: Scenario) -> None:
    assert scenario.name == "paper"
    assert scenario.dt == 0.1
    assert scenario.duration == 60.0
    assert scenario.steps == 600
    assert scenario.x0 == [-5.0, 5.0, -math.pi / 2, 0.0, 0.0, 0.0]
    assert scenario.target == [0.0, 0.0, 0.0]
    assert scenario.auxiliary.kp == 10.0
    assert scenario.auxiliary.kd == 10.0
    assert scenario.limits.u_max == 500.0
    assert scenario.limits.du_max == 100.0


def test_paper_controllers(scenario: Scenario) -> None:
    assert [c.name for c in scenario.controllers] == ["pd", "nmpc", "inmpc"]
    assert [c.kind for c in scenario.controllers] == ["pd", "nmpc", "inmpc"]
    pd, nmpc, inmpc = scenario.controllers
    assert type(pd) is PDSpec
    assert type(nmpc) is NMPCSpec
    assert type(inmpc) is INMPCSpec
    for spec in (nmpc, inmpc):
        assert isinstance(spec, NMPCSpec)
        assert spec.horizon == 5
        np.testing.assert_array_equal(as_matrix(spec.Q, 6), np.diag([1e4, 1e4, 1e2, 1e1, 1e1, 1e1]))
        np.testing.assert_allclose(
            as_matrix(spec.R, 3), 5 * np.diag([1e-3, 1e-3, 1e-2]), rtol=1e-15
        )
        np.testing.assert_array_equal(as_matrix(spec.P, 6), np.diag([1e3, 1e3, 1e1, 1.0, 1.0, 1.0]))
    assert inmpc.H == 200.0
    assert inmpc.tau_max is None and inmpc.dtau_max is None  # they follow the limits


def test_as_matrix_forms() -> None:
    np.testing.assert_array_equal(as_matrix(2.0, 3), 2.0 * np.eye(3))
    np.testing.assert_array_equal(as_matrix([1, 2, 3], 3), np.diag([1.0, 2.0, 3.0]))
    full = [[2.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 0.0, 1.0]]
    np.testing.assert_array_equal(as_matrix(full, 3), np.array(full))


def test_smoke_uses_defaults() -> None:
    smoke = load_scenario(SMOKE)
    assert smoke.name == "smoke"
    assert smoke.steps == 30
    inmpc = smoke.controllers[2]
    assert isinstance(inmpc, INMPCSpec)
    assert inmpc.tau_max is None and inmpc.dtau_max is None
    assert inmpc.horizon == 5
    assert inmpc.R == [5e-3, 5e-3, 5e-2]
    assert smoke.plant.substeps == 20


def test_exponent_without_dot_is_a_number(tmp_path: Path) -> None:
    text = "q: [1e4, 1E-3, -2e+2, 1.0e4]\n"
    assert yaml.safe_load(text) == {"q": ["1e4", "1E-3", "-2e+2", "1.0e4"]}  # PyYAML alone
    assert parse_yaml(text) == {"q": [1e4, 1e-3, -200.0, 1e4]}
    assert yaml.safe_load("x: 1e4") == {"x": "1e4"}, "the loader must not patch SafeLoader"
    body = PAPER.read_text(encoding="utf-8").replace("dt: 0.1 ", "dt: 1e-1")
    body = body.replace("1.0e4, 1.0e4", "1e4, 1e4").replace("u_max: 500.0", "u_max: 5e2")
    s = load_scenario(write(tmp_path, body))
    assert s.dt == 0.1
    assert s.limits.u_max == 500.0
    assert s.controllers[1].Q[:2] == [1e4, 1e4]  # type: ignore[union-attr]


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("*.yaml")), ids=lambda p: p.name)
def test_plain_safe_load_data_validates_as_the_file(path: Path) -> None:
    """yaml.safe_load (YAML 1.1) leaves paper.yaml's 1.0e4 as text; the numbers' places
    read it as the number, as load_scenario reads the file."""
    plain = yaml.safe_load(path.read_text(encoding="utf-8"))
    assert scenario_from_dict(plain) == load_scenario(path)


#: each form of a YAML 1.2 float that YAML 1.1 reads as text, in each kind of number's place
#: (a number, a gain, a list, a per-thruster list, a matrix, a solver option); names that
#: look like numbers stay names
YAML12_NUMBERS = """\
name: '1e4'
duration: 1e0
dt: 1.0e-1
x0: [-2E-3, .5, -.5, +1e-1, 0, 1_0.0e-1]
auxiliary: {kp: 1e1, kd: [1e1, 1.0e1, 1E1]}
limits: {u_max: [5e2, 5e2, 5e2, 5e2], du_max: 1.0e2}
disturbance: {constant: [5e1, 0, 0]}
controllers:
  - {kind: pd, name: '2e-3'}
  - kind: nmpc
    Q: [1e4, 1.0e4, 1E2, 1e1, 1e1, 1e1]
    R: [[5e-3, 0, 0], [0, 5e-3, 0], [0, 0, 5e-2]]
    solver: ipopt
    solver_options: {tol: 1e-6, linear_solver: mumps}
"""


def test_each_yaml12_number_form_reads_as_a_number_from_plain_safe_load(tmp_path: Path) -> None:
    plain = yaml.safe_load(YAML12_NUMBERS)
    assert plain["duration"] == "1e0" and plain["x0"][:3] == ["-2E-3", 0.5, "-.5"]  # PyYAML
    s = scenario_from_dict(plain)
    assert s == load_scenario(write(tmp_path, YAML12_NUMBERS))
    assert (s.name, s.duration, s.dt) == ("1e4", 1.0, 0.1)
    assert s.x0 == [-2e-3, 0.5, -0.5, 0.1, 0.0, 1.0]
    assert s.auxiliary.kp == 10.0 and s.auxiliary.kd == [10.0] * 3
    assert s.limits.u_max == [500.0] * 4 and s.limits.du_max == 100.0
    pd, nmpc = s.controllers
    assert pd.name == "2e-3"
    assert isinstance(nmpc, NMPCSpec) and nmpc.Q[:3] == [1e4, 1e4, 1e2]
    assert nmpc.R[2] == [0, 0, 5e-2]
    assert nmpc.solver_options == {"tol": 1e-6, "linear_solver": "mumps"}


@pytest.mark.parametrize("text", ["'0.1'", "'fast'", "'1e-1x'"])
def test_a_quoted_yaml11_number_or_a_word_is_still_no_number(text: str) -> None:
    """A text that YAML 1.1 reads as a number too was quoted on purpose: still refused."""
    assert only_problem(paper(dt=yaml.safe_load(text))) == (
        "dt",
        f"expected a number, got {text}",
    )


# --- bad documents -------------------------------------------------------------------


def test_unknown_top_level_key() -> None:
    data = paper()
    data["durration"] = 1.0
    assert only_problem(data) == ("durration", "unknown key (did you mean 'duration'?)")


def test_unknown_nested_key() -> None:
    data = paper()
    data["limits"]["umax"] = 1.0
    path, msg = only_problem(data)
    assert path == "limits.umax"
    assert msg.startswith("unknown key") and "'u_max'" in msg


def test_unknown_key_in_an_optional_section() -> None:
    data = paper()
    data["controllers"][2]["disturbance_estimate"] = {"gian": 0.3}
    assert only_problem(data) == (
        "controllers.2.disturbance_estimate.gian",
        "unknown key (did you mean 'gain'?)",
    )
    _, msg = only_problem(paper(), ["controllers.inmpc.disturbance_estimate.gian=0.3"])
    assert msg.endswith("(did you mean 'gain'?)")


def test_a_value_above_its_bound_names_the_value() -> None:
    data = paper()
    data["controllers"][1]["disturbance_estimate"] = {"gain": 2.0}
    assert only_problem(data) == (
        "controllers.1.disturbance_estimate.gain",
        "Input should be less than or equal to 1 (got 2.0)",
    )


def test_unknown_key_in_a_controller() -> None:
    data = paper()
    data["controllers"][2]["tau_mx"] = 1.0
    assert only_problem(data) == (
        "controllers.2.tau_mx",
        "unknown key (did you mean 'tau_max' or 'dtau_max'?)",
    )


def test_unknown_key_without_close_match_lists_the_known_ones() -> None:
    data = paper()
    data["plant"] = {"zzz": 1}
    path, msg = only_problem(data)
    assert path == "plant.zzz"
    assert msg == "unknown key; known: mismatch, substeps"


def test_missing_required_key() -> None:
    data = paper()
    del data["dt"]
    assert only_problem(data) == ("dt", "required key is missing")


@pytest.mark.parametrize(
    ("key", "value", "expect"),
    [
        ("dt", "fast", "expected a number, got 'fast'"),
        ("duration", True, "expected a number, got True"),
        ("name", 5, "expected a text, got 5"),
        (
            "x0",
            "origin",
            "expected a list of 6 numbers [x, y, psi, surge, sway, yaw_rate] (m, m, rad, m/s, "
            "m/s, rad/s), got 'origin'",
        ),
    ],
)
def test_wrong_type(key: str, value: Any, expect: str) -> None:
    assert only_problem(paper(**{key: value})) == (key, expect)


def test_wrong_type_nested() -> None:
    data = paper()
    data["controllers"][1]["horizon"] = 2.5
    path, msg = only_problem(data)
    assert path == "controllers.1.horizon"
    assert msg == "expected a whole number, got 2.5"


@pytest.mark.parametrize("key", ["dt", "duration"])
@pytest.mark.parametrize("value", [0, -0.1])
def test_non_positive_times(key: str, value: float) -> None:
    assert only_problem(paper(**{key: value})) == (
        key,
        f"Input should be greater than 0 (got {value})",
    )


def test_non_positive_horizon_and_u_max() -> None:
    data = paper()
    data["controllers"][1]["horizon"] = 0
    assert only_problem(data) == (
        "controllers.1.horizon",
        "Input should be greater than or equal to 1 (got 0)",
    )
    data = paper()
    data["limits"]["u_max"] = -500.0
    assert only_problem(data) == ("limits.u_max", "expected positive finite numbers, got -500.0")


def test_duration_shorter_than_dt() -> None:
    path, msg = only_problem(paper(duration=0.05))
    assert path == ""
    assert "shorter than one sample" in msg and "dt=0.1" in msg


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_numbers(value: float) -> None:
    assert only_problem(paper(dt=value)) == (
        "dt",
        f"Input should be a finite number (got {value})",
    )
    x0 = [value, 5.0, 0.0, 0.0, 0.0, 0.0]
    path, msg = only_problem(paper(x0=x0))
    assert path == "x0.0"
    assert "finite number" in msg


def test_non_finite_matrix_entry() -> None:
    data = paper()
    data["controllers"][1]["Q"] = [1e4, math.inf, 1, 1, 1, 1]
    path, msg = only_problem(data)
    assert path == "controllers.1.Q"
    assert msg.startswith("expected finite numbers") and "inf" in msg


@pytest.mark.parametrize("x0", [[1, 2, 3], [0] * 7])
def test_x0_of_wrong_length(x0: list[float]) -> None:
    path, msg = only_problem(paper(x0=x0))
    assert path == "x0"
    assert msg == (
        "expected 6 numbers [x, y, psi, surge, sway, yaw_rate] (m, m, rad, m/s, m/s, rad/s), "
        f"got {len(x0)}"
    )


def test_Q_of_wrong_size() -> None:
    data = paper()
    data["controllers"][1]["Q"] = [1.0, 2.0, 3.0]
    assert only_problem(data) == (
        "controllers.1.Q",
        "expected 6 diagonal entries or a 6x6 matrix, got shape 3",
    )
    data["controllers"][1]["Q"] = np.eye(5).tolist()
    assert only_problem(data)[1].endswith("got shape 5x5")


def test_R_not_positive_definite() -> None:
    data = paper()
    data["controllers"][2]["R"] = [1.0, 0.0, 1.0]
    assert only_problem(data) == (
        "controllers.2.R",
        "expected a positive definite matrix, smallest eigenvalue is 0",
    )
    data["controllers"][2]["R"] = [1.0, -2.0, 1.0]
    assert only_problem(data)[1].endswith("smallest eigenvalue is -2")


def test_Q_may_be_semi_definite_but_not_indefinite() -> None:
    data = paper()
    data["controllers"][1]["Q"] = [1, 1, 0, 0, 0, 0]
    assert scenario_from_dict(data).controllers[1].Q == [1, 1, 0, 0, 0, 0]  # type: ignore[union-attr]
    data["controllers"][1]["Q"] = [1, 1, -1, 0, 0, 0]
    path, msg = only_problem(data)
    assert path == "controllers.1.Q"
    assert "positive semi-definite" in msg


def test_non_symmetric_matrix() -> None:
    data = paper()
    data["controllers"][1]["R"] = [[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    assert only_problem(data) == ("controllers.1.R", "expected a symmetric matrix")


def test_ragged_and_non_numeric_matrices() -> None:
    data = paper()
    data["controllers"][1]["R"] = [[1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    assert only_problem(data) == ("controllers.1.R", "expected rows of equal length")
    data["controllers"][1]["R"] = [1.0, "a", 1.0]
    assert only_problem(data)[1].startswith("expected numbers")


def test_unknown_controller_kind() -> None:
    data = paper()
    data["controllers"][1]["kind"] = "mpc"
    path, msg = only_problem(data)
    assert path == "controllers.1"  # the installed kinds (a plug-in's too), the closest first
    assert msg.startswith("kind 'mpc' is not one of inmpc, nmpc, pd")
    assert msg.endswith("or module:Class (did you mean 'nmpc' or 'inmpc'?)")


def test_missing_controller_kind() -> None:
    data = paper()
    del data["controllers"][0]["kind"]
    path, msg = only_problem(data)
    assert path == "controllers.0"
    assert "None" in msg and "inmpc, nmpc, pd" in msg


def test_keys_of_another_kind_are_unknown() -> None:
    data = paper()
    data["controllers"][0]["horizon"] = 5
    assert only_problem(data) == ("controllers.0.horizon", "unknown key; known: kind, name")


def test_duplicate_names() -> None:
    data = paper()
    data["controllers"].append({"kind": "inmpc"})
    path, msg = only_problem(data)
    assert path == ""
    assert msg == "controller names must be unique, repeated: inmpc"
    data = paper()
    data["controllers"][1]["name"] = "pd"
    assert only_problem(data)[1].endswith("repeated: pd")


def test_explicit_names_are_kept() -> None:
    data = paper()
    data["controllers"].append({"kind": "inmpc", "name": "inmpc-h10", "horizon": 10})
    s = scenario_from_dict(data)
    assert [c.name for c in s.controllers] == ["pd", "nmpc", "inmpc", "inmpc-h10"]


@pytest.mark.parametrize("name", ["../x", "a/b", ".hidden", "a b", "x\\y"])
def test_unsafe_controller_names(name: str) -> None:
    data = paper()
    data["controllers"][0]["name"] = name
    path, msg = only_problem(data)
    assert path == "controllers.0.name"
    assert msg.startswith(f"{name!r} cannot be used as a file name")


def test_empty_controller_name_falls_back_to_the_kind() -> None:
    data = paper()
    data["controllers"][0]["name"] = ""
    assert scenario_from_dict(data).controllers[0].name == "pd"


@pytest.mark.parametrize("name", ["../x", "a/b", "a..b"])
def test_unsafe_scenario_names(name: str) -> None:
    path, msg = only_problem(paper(name=name))
    assert path == "name"
    assert repr(name) in msg and "file name" in msg


def test_several_problems_are_all_reported() -> None:
    data = paper(dt=-1, durration=3)
    data["limits"]["u_max"] = "big"
    paths = sorted(p for p, _ in problems_of(data))
    assert paths == ["dt", "durration", "limits.u_max"]


@pytest.mark.parametrize(
    ("doc", "expect"),
    [
        (None, "the document is empty: expected a mapping of keys"),
        ([1, 2], "expected a mapping of keys at the top, got list"),
        ("text", "expected a mapping of keys at the top, got str"),
        (3.5, "expected a mapping of keys at the top, got float"),
    ],
)
def test_empty_or_non_mapping_document(doc: Any, expect: str) -> None:
    assert only_problem(doc) == ("", expect)


def test_empty_file(tmp_path: Path) -> None:
    path = write(tmp_path, "# nothing here\n")
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert str(info.value) == f"{path}: the document is empty: expected a mapping of keys"


def test_non_string_keys() -> None:
    data = paper()
    data[1] = 2
    assert only_problem(data) == ("1", "Keys should be strings")


def test_malformed_yaml_names_the_line(tmp_path: Path) -> None:
    path = write(tmp_path, "name: x\ndt: [0.1\nduration: 1\n")
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    ((where, msg),) = info.value.problems
    assert where == ""
    assert msg.startswith("malformed YAML at line 3, column 9:")
    assert str(info.value).startswith(f"{path}: malformed YAML at line 3")


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope.yaml"
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert info.value.problems == [("", "file not found")]
    assert info.value.source == str(path)
    assert str(info.value) == f"{path}: file not found"


def test_folder_instead_of_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as info:
        load_scenario(tmp_path)
    assert info.value.problems == [("", "is a folder, not a scenario file")]


def test_error_text_is_file_path_message(tmp_path: Path) -> None:
    body = PAPER.read_text(encoding="utf-8") + "durration: 3\n"
    path = write(tmp_path, body)
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert str(info.value) == f"{path}: durration: unknown key (did you mean 'duration'?)"


def test_unsafe_yaml_tags_are_refused(tmp_path: Path) -> None:
    path = write(tmp_path, "name: !!python/object/apply:os.getcwd []\n")
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert info.value.problems[0][1].startswith("malformed YAML at line 1")


# --- overrides -----------------------------------------------------------------------


def load(*overrides: str) -> Scenario:
    return load_scenario(PAPER, list(overrides))


def test_override_top_level() -> None:
    s = load("duration=2.5", "name=other")
    assert s.duration == 2.5
    assert s.name == "other"


def test_override_nested() -> None:
    s = load("auxiliary.kp=5", "limits.du_max=50.0")
    assert s.auxiliary.kp == 5
    assert s.auxiliary.kd == 10.0
    assert s.limits.du_max == 50.0


def test_override_controller_by_name_and_by_index() -> None:
    s = load("controllers.inmpc.H=150", "controllers.1.horizon=7", "controllers.-1.horizon=3")
    nmpc, inmpc = s.controllers[1], s.controllers[2]
    assert isinstance(inmpc, INMPCSpec) and isinstance(nmpc, NMPCSpec)
    assert inmpc.H == 150
    assert nmpc.horizon == 7
    assert inmpc.horizon == 3


def test_override_list_element() -> None:
    s = load("x0.2=0.5", "x0.0=-4")
    assert s.x0 == [-4, 5.0, 0.5, 0.0, 0.0, 0.0]


def test_override_yaml_typed_values() -> None:
    s = load("auxiliary.kp=[1, 2, 3]", "controllers.nmpc.R=[1e-2, 1e-2, 1e-1]")
    assert s.auxiliary.kp == [1, 2, 3]
    assert s.controllers[1].R == [1e-2, 1e-2, 1e-1]  # type: ignore[union-attr]
    assert load("controllers.inmpc.tau_max=null").controllers[2].tau_max is None  # type: ignore[union-attr]
    assert load("name='1e4'").name == "1e4"


def test_override_keys_absent_from_the_file() -> None:
    assert "plant" not in PAPER_DATA
    s = load(
        "plant.substeps=5",
        "metrics.settle_position=0.2",
        "controllers.nmpc.prediction.method=euler",
    )
    assert s.plant.substeps == 5
    assert s.metrics.settle_position == 0.2
    assert s.controllers[1].prediction.method == "euler"  # type: ignore[union-attr]
    smoke = load_scenario(SMOKE, ["target=[1.0, -2.0, 0.5]"])
    assert smoke.target == [1.0, -2.0, 0.5]


def test_override_mapping_value_and_equals_sign_in_value() -> None:
    s = load(  # IPOPT's options (the engine's are checked: see test_solver_option_ranges.py)
        "controllers.nmpc.solver=ipopt",
        "controllers.nmpc.solver_options={print_level: 0, tol: 1e-8, opt: a=b}",
    )
    assert s.controllers[1].solver_options == {  # type: ignore[union-attr]
        "print_level": 0,
        "tol": 1e-8,
        "opt": "a=b",
    }


def test_override_then_validation_names_the_file() -> None:
    with pytest.raises(ConfigError) as info:
        load("dt=-1")
    assert info.value.source == "--set"
    assert info.value.problems == [("dt", "Input should be greater than 0 (got -1)")]


def set_error(*overrides: str) -> tuple[str, str]:
    with pytest.raises(ConfigError) as info:
        load(*overrides)
    assert info.value.source == "--set"
    ((path, msg),) = info.value.problems
    return path, msg


def test_override_unknown_path_suggests() -> None:
    assert set_error("durration=1") == (
        "durration",
        "no key 'durration' at the top level (did you mean 'duration'?)",
    )
    assert set_error("limits.umax=1") == (
        "limits.umax",
        "no key 'umax' at limits (did you mean 'u_max' or 'du_max'?)",
    )
    assert set_error("controllers.nmpc.horizn=1") == (
        "controllers.nmpc.horizn",
        "no key 'horizn' at controllers.nmpc (did you mean 'horizon'?)",
    )
    path, msg = set_error("controllers.nmpcc.horizon=1")
    assert path == "controllers.nmpcc.horizon"
    assert "no entry 'nmpcc'" in msg and "did you mean 'nmpc'" in msg


def test_override_key_of_another_kind() -> None:
    assert set_error("controllers.pd.horizon=3") == (
        "controllers.pd.horizon",
        "no key 'horizon' at controllers.pd; known: kind, name",  # the keys of pd
    )


@pytest.mark.parametrize(
    "key",
    ["disturbance.current", "limits.zzz", "zzz", "controllers.0.zzz", "controllers.2.zzz"],
)
def test_an_unknown_key_lists_the_same_known_keys_in_set_and_in_the_file(key: str) -> None:
    """No near miss: ``--set`` and the file list the same keys, those of the mapping the
    key is in (of a controller entry: its kind's)."""
    *above, unknown = key.split(".")
    data = paper()
    node: Any = data
    for part in above:  # the key put in the file's mapping (pd, inmpc: entries 0 and 2)
        node = node[int(part)] if isinstance(node, list) else node.setdefault(part, {})
    node[unknown] = 0.3
    path, in_file = only_problem(data)
    assert path == key and in_file.startswith("unknown key; known: ")
    where = ".".join(above) or "the top level"
    assert set_error(f"{key}=0.3") == (key, f"no key {unknown!r} at {where}" + in_file[11:])


def test_the_known_keys_of_a_controller_entry_are_its_kinds() -> None:
    def known(item: str) -> set[str]:
        return set(set_error(item)[1].split("; known: ")[1].split(", "))

    assert known("controllers.pd.zzz=1") == set(PDSpec.model_fields)
    assert known("controllers.nmpc.zzz=1") == set(NMPCSpec.model_fields)
    assert known("disturbance.current=1") == {"constant", "frame", "noise_std", "seed", "waves"}


def test_override_into_a_scalar() -> None:
    assert set_error("dt.x=1") == ("dt.x", "dt is 0.1, not a mapping")


@pytest.mark.parametrize("item", ["dt", "=1", " =1", ""])
def test_override_without_equals(item: str) -> None:
    path, msg = set_error(item)
    assert path == item
    assert msg == "expected KEY=VALUE, e.g. auxiliary.kp=5"


@pytest.mark.parametrize(
    ("item", "where", "below"),
    [
        ("x0.6=1", "x0.6", 6),
        ("x0.-7=1", "x0.-7", 6),
        ("controllers.3.horizon=1", "controllers.3", 3),
    ],
)
def test_override_index_out_of_range(item: str, where: str, below: int) -> None:
    path, msg = set_error(item)
    assert path == item.partition("=")[0]
    assert msg.startswith(f"no entry {where.rsplit('.', 1)[1]!r} at {where}")
    assert f"use an index below {below} or a name" in msg


def test_override_adds_a_controller_entry_at_the_index_past_the_last() -> None:
    s = load(
        "controllers.3={kind: nmpc, name: n10, horizon: 10}", "controllers.n10.P=[1, 1, 1, 1, 1, 1]"
    )
    assert [c.name for c in s.controllers] == ["pd", "nmpc", "inmpc", "n10"]
    added = s.controllers[3]
    assert isinstance(added, NMPCSpec) and added.horizon == 10 and added.P == [1] * 6
    assert load("controllers.-1={kind: pd, name: p}").controllers[-1].name == "p"  # replaced


@pytest.mark.parametrize(
    ("items", "message"),
    [
        (["controllers.3={kind: pd}"], "controller names must be unique, repeated: pd"),
        (["controllers.3={kind: pdd, name: a}"], "kind 'pdd' is not one of"),
        (["controllers.3={kind: pd, name: a, horizon: 5}"], "unknown key"),
    ],
)
def test_an_added_entry_is_validated_as_any_entry(items: list[str], message: str) -> None:
    path, msg = set_error(*items)
    assert message in msg, (path, msg)


@pytest.mark.parametrize("item", ["controllers.4={kind: pd}", "controllers.3.kind=pd"])
def test_only_the_index_past_the_last_adds_and_only_a_whole_entry(item: str) -> None:
    path, msg = set_error(item)
    assert path == item.partition("=")[0]
    assert msg.endswith(
        ": use an index below 3 or a name, or controllers.3={kind: ..., name: ...} to add an entry"
    )


def test_no_other_list_grows() -> None:
    assert set_error("x0.6=1") == ("x0.6", "no entry '6' at x0.6: use an index below 6 or a name")


def test_override_does_not_touch_the_input() -> None:
    data = paper()
    before = copy.deepcopy(data)
    scenario_from_dict(data, ["x0.0=1", "controllers.nmpc.horizon=9"])
    assert data == before


def test_apply_override_in_place() -> None:
    data: dict[str, Any] = {"controllers": [{"kind": "nmpc", "name": "a"}]}
    apply_override(data, "controllers.a.prediction.substeps=4")
    assert data == {"controllers": [{"kind": "nmpc", "name": "a", "prediction": {"substeps": 4}}]}
    apply_override(data, "x0=[1, 2]")
    assert data["x0"] == [1, 2]
    apply_override(data, "name=not: [yaml")  # text that is not YAML stays text
    assert data["name"] == "not: [yaml"


# --- only ------------------------------------------------------------------------------


def test_only_keeps_the_named_subset(scenario: Scenario) -> None:
    sub = scenario.only(["inmpc", "pd"])
    assert [c.name for c in sub.controllers] == ["pd", "inmpc"]  # the scenario's order
    assert sub.dt == scenario.dt and sub.x0 == scenario.x0
    assert [c.name for c in scenario.controllers] == ["pd", "nmpc", "inmpc"]  # unchanged


def test_only_unknown_name_suggests(scenario: Scenario) -> None:
    with pytest.raises(ConfigError) as info:
        scenario.only(["pd", "inmcp"])
    assert info.value.problems == [
        (
            "--only",
            "no controller named 'inmcp' (did you mean 'inmpc' or 'nmpc'?); "
            "the scenario has: pd, nmpc, inmpc",
        )
    ]


# --- to_yaml ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "overrides",
    [
        [],
        ["auxiliary.kp=[1, 2, 3]", "controllers.nmpc.solver_options={max_iter: 50, tol: 1e-8}"],
        ["controllers.inmpc.R=[[1, 0.5, 0], [0.5, 1, 0], [0, 0, 1]]", "target=[1, 2, 0.5]"],
        ["controllers.inmpc.tau_max=null", "plant.substeps=3", "x0.5=1e-3"],
    ],
)
def test_to_yaml_round_trips(tmp_path: Path, overrides: list[str]) -> None:
    s = load(*overrides)
    text = s.to_yaml()
    assert scenario_from_dict(parse_yaml(text)) == s
    assert load_scenario(write(tmp_path, text)) == s
    assert parse_yaml(text) == s.to_dict()


def test_to_yaml_is_resolved() -> None:
    data = parse_yaml(load_scenario(SMOKE).to_yaml())
    assert data["plant"]["substeps"] == 20
    assert data["plant"]["mismatch"] == {
        "M": 1.0,
        "linear_damping": 1.0,
        "quadratic_damping": 1.0,
        "B": 1.0,
    }
    assert data["disturbance"]["constant"] == [0.0, 0.0, 0.0] and data["faults"] == []
    assert data["target"] == [0.0, 0.0, 0.0]
    assert [c["name"] for c in data["controllers"]] == ["pd", "nmpc", "inmpc"]
    assert data["controllers"][1]["Q"] == [1e4, 1e4, 1e2, 1e1, 1e1, 1e1]


def test_to_yaml_round_trips_numeric_looking_names() -> None:
    s = load("name='1e4'", "controllers.pd.name='2e-3'")
    assert scenario_from_dict(parse_yaml(s.to_yaml())) == s


# --- known crashes (anything but ConfigError escaping is a bug) ------------------------


@pytest.mark.parametrize("text", ["dt: ._\n", "dt: ._e5\n"])
def test_bad_float_like_scalar_is_a_config_error(tmp_path: Path, text: str) -> None:
    path = write(tmp_path, PAPER.read_text(encoding="utf-8").replace("dt: 0.1", text.strip()))
    with pytest.raises(ConfigError):
        load_scenario(path)


@pytest.mark.parametrize("value", ["!!float abc", "!!int abc", "!!timestamp abc", "0x_", "0b_"])
def test_bad_tagged_scalar_is_a_config_error(tmp_path: Path, value: str) -> None:
    path = write(tmp_path, f"name: x\nduration: 1\ndt: {value}\n")
    with pytest.raises(ConfigError):
        load_scenario(path)


@pytest.mark.parametrize("item", ["dt=._", "dt=!!float abc"])
def test_bad_override_value_is_a_config_error(item: str) -> None:
    with pytest.raises(ConfigError):
        load(item)


def test_non_ascii_digit_index_is_a_config_error() -> None:
    with pytest.raises(ConfigError):
        load("x0.²=1")


@pytest.mark.parametrize("kind", [["nmpc"], {"a": 1}])
def test_unhashable_kind_with_override_is_a_config_error(kind: Any) -> None:
    data = paper()
    data["controllers"][1]["kind"] = kind
    path, msg = only_problem(data, ["controllers.1.horizon=3"])
    assert path == "controllers.1"
    assert msg.startswith(f"kind {kind!r} is not one of inmpc, nmpc, pd")


def test_huge_integer_in_matrix_is_a_config_error() -> None:
    data = paper()
    data["controllers"][1]["Q"] = [10**400, 1, 1, 1, 1, 1]
    with pytest.raises(ConfigError):
        scenario_from_dict(data)


def test_huge_integer_scalar_is_a_config_error() -> None:
    path, msg = only_problem(paper(dt=10**400))
    assert path == "dt"
    assert msg.startswith("expected a number, got an integer of about 1e400")


# --- property: nothing but ConfigError escapes ---------------------------------------

KEYS = [
    *Scenario.model_fields,
    *INMPCSpec.model_fields,
    "kp", "kd", "u_max", "du_max", "substeps", "settle_position", "method",
    "pd", "nmpc", "inmpc", "0", "1", "-1", "7",
]  # fmt: skip


def _dotted_paths(node: Any, prefix: tuple[str, ...] = ()) -> list[str]:
    out = [".".join(prefix)] if prefix else []
    if isinstance(node, dict):
        for key, value in node.items():
            out += _dotted_paths(value, (*prefix, str(key)))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            out += _dotted_paths(value, (*prefix, str(i)))
            if isinstance(value, dict) and "kind" in value:
                out += _dotted_paths(value, (*prefix, str(value["kind"])))
    return out


PATHS = sorted(set(_dotted_paths(PAPER_DATA)) | {"plant.substeps", "target", "metrics.x"})

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.floats(),
    st.text(max_size=8),
    st.sampled_from(KEYS),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=7),
        st.dictionaries(
            st.one_of(st.sampled_from(KEYS), st.text(max_size=5), st.integers(-3, 3)),
            inner,
            max_size=5,
        ),
    ),
    max_leaves=24,
)


def _locations(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix] if prefix else []
    if isinstance(node, dict):
        for key, value in node.items():
            out += _locations(value, (*prefix, key))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            out += _locations(value, (*prefix, i))
    return out


@st.composite
def mutated_paper(draw: st.DrawFn) -> dict[str, Any]:
    """The paper document with a few keys deleted, replaced or added."""
    data = copy.deepcopy(PAPER_DATA)
    for _ in range(draw(st.integers(0, 3))):
        where = draw(st.sampled_from(_locations(data) or [("name",)]))
        parent: Any = data
        for part in where[:-1]:
            parent = parent[part]
        action = draw(st.sampled_from(["delete", "replace", "add"]))
        if action == "delete":
            del parent[where[-1]]
        elif action == "replace":
            parent[where[-1]] = draw(values)
        elif isinstance(parent, dict):
            parent[draw(st.sampled_from(KEYS) | st.text(max_size=4))] = draw(values)
    return data


plausible = st.one_of(
    st.integers(1, 20).map(str),
    st.floats(-10.0, 1e3).map(repr),
    st.lists(st.floats(0.01, 1e4), min_size=3, max_size=3).map(json.dumps),
    st.lists(st.floats(-10.0, 1e4), min_size=6, max_size=6).map(json.dumps),
    st.sampled_from(["pd", "nmpc", "inmpc", "euler", "null", "x-1"]),
)
override_values = st.one_of(
    plausible,
    st.text(max_size=20),
    st.text(alphabet=string.printable, max_size=20),
    values.map(lambda v: json.dumps(v, allow_nan=True)),
)
override_paths = st.one_of(
    st.sampled_from(PATHS),
    st.lists(st.sampled_from(KEYS) | st.text(max_size=4), min_size=1, max_size=4).map(".".join),
)
good_override = st.builds(lambda k, v: f"{k}={v}", st.sampled_from(PATHS), plausible)
overrides = st.lists(
    st.one_of(
        good_override,
        good_override,
        st.builds(lambda k, v: f"{k}={v}", override_paths, override_values),
        st.text(max_size=12),
    ),
    max_size=3,
)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.one_of(values, mutated_paper(), mutated_paper()), items=overrides)
@example(data=PAPER_DATA, items=[])
@example(data=PAPER_DATA, items=["controllers.1.kind=[1]", "controllers.1.horizon=2"])
@example(data=PAPER_DATA, items=["controllers.0={kind: {a: 1}}", "controllers.0.name=x"])
@example(data={"controllers": "pd"}, items=["controllers.0.horizon=1"])
@example(data={"x0": None}, items=["x0.0=1", "plant.substeps.x=1"])
def test_any_input_gives_a_scenario_or_a_config_error(data: Any, items: list[str]) -> None:
    try:
        result = scenario_from_dict(data, items, "F.yaml")
    except ConfigError as exc:
        event("ConfigError")
        assert exc.problems
        assert all(isinstance(p, str) and isinstance(m, str) and m for p, m in exc.problems)
        assert str(exc)
    else:
        event("Scenario")
        assert isinstance(result, Scenario)
        names = [c.name for c in result.controllers]
        assert names and len(set(names)) == len(names)
        assert result.steps >= 1


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("*.yaml")), ids=lambda p: p.name)
def test_every_shipped_config_is_valid(path: Path) -> None:
    scenario = load_scenario(str(path))
    assert scenario.controllers and scenario.steps >= 1
