"""Hostile input, round two: config paths that are not scenario files, YAML that would
expand or nest without end, messages in the project's words, and ``--set`` named as the
source of what it set. Every case is one clear line per problem, never a traceback."""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import pytest
import yaml
from typer.testing import CliRunner, Result

from auvdp_cli.cli.app import app
from auvdp_cli.errors import ConfigError
from auvdp_cli.scenario import yamlio
from auvdp_cli.scenario.load import SourcedConfigError, load_scenario, scenario_from_dict
from auvdp_cli.scenario.messages import MEANING
from auvdp_cli.scenario.yamlio import RefusedDocument, parse_yaml

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
PAPER = CONFIGS / "paper.yaml"
SMOKE = CONFIGS / "smoke.yaml"
PAPER_TEXT = PAPER.read_text(encoding="utf-8")

# the classic: 9 levels of 9 aliases, 10^9 values from a few hundred bytes
BILLION_LAUGHS = (
    'a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]\n'
    + "".join(f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]\n" for i in range(1, 10))
)
DEEP = "[" * 10_000 + "]" * 10_000


def write(tmp_path: Path, content: str | bytes, name: str = "s.yaml") -> Path:
    path = tmp_path / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    return path


def error_of(path: Path | str, overrides: list[str] | None = None) -> str:
    """The text of the ConfigError loading a scenario raises."""
    with pytest.raises(ConfigError) as info:
        load_scenario(path, overrides)
    assert info.value.problems
    return str(info.value)


def check(*args: str | Path) -> Result:
    return CliRunner().invoke(app, ["check", *map(str, args)])


def errors_of(result: Result) -> list[str]:
    """The 'error:' lines of a failed command (rich's wrapping undone), checked clean."""
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert "Traceback" not in result.output
    text = " ".join(result.output.split())
    assert text.startswith("error: ")
    return ["error: " + line.strip() for line in text.split("error: ")[1:]]


# --- 1. the config path is checked before any work -------------------------------------


def test_a_folder_is_not_a_scenario_file(tmp_path: Path) -> None:
    assert error_of(tmp_path) == f"{tmp_path}: is a folder, not a scenario file"
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["run", str(tmp_path), "--out", str(out), "--no-plots"])
    assert errors_of(result) == [f"error: {tmp_path}: is a folder, not a scenario file"]
    assert not out.exists()


def test_an_unreadable_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = write(tmp_path, PAPER_TEXT)
    real_open = Path.open

    def denied(self: Path, *args: Any, **kwargs: Any) -> Any:
        if self == path:
            raise PermissionError(13, "Permission denied", str(self))
        return real_open(self, *args, **kwargs)

    monkeypatch.setattr(Path, "open", denied)
    assert error_of(path) == f"{path}: cannot read the file: permission denied"
    assert errors_of(check(path)) == [f"error: {path}: cannot read the file: permission denied"]


def test_a_path_through_a_file(tmp_path: Path) -> None:
    path = write(tmp_path, PAPER_TEXT) / "inner.yaml"
    assert error_of(path) == f"{path}: cannot read the file: not a directory"


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (
            b"\xff\xfe" + "name: x\n".encode("utf-16-le"),
            "not UTF-8 text (byte 0xff at offset 0): a scenario is a YAML text file (it looks "
            "like UTF-16: save it as UTF-8)",
        ),
        (
            b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR",
            "not UTF-8 text (byte 0x89 at offset 0): a scenario is a YAML text file",
        ),
        (
            b"name: caf\xe9\n",  # Latin-1
            "not UTF-8 text (byte 0xe9 at offset 9): a scenario is a YAML text file",
        ),
        (
            b"dt:\x00 1\n",
            "not YAML text (character U+0000 at position 3): a scenario is a YAML text file",
        ),
    ],
    ids=["utf-16", "png", "latin-1", "nul"],
)
def test_a_binary_file(tmp_path: Path, content: bytes, message: str) -> None:
    path = write(tmp_path, content)
    assert error_of(path) == f"{path}: {message}"
    assert errors_of(check(path)) == [f"error: {path}: {message}"]


def test_a_file_too_large_to_be_a_scenario(tmp_path: Path) -> None:
    path = write(tmp_path, PAPER_TEXT + "#" * (1 << 20))
    assert error_of(path) == (
        f"{path}: the file is larger than 1 MiB: a scenario is a short YAML text file"
    )


@pytest.mark.parametrize("text", ["", "\n\n  \n", "# only\n# comments\n", "---\n", "null\n"])
def test_an_empty_file(tmp_path: Path, text: str) -> None:
    path = write(tmp_path, text)
    assert error_of(path) == f"{path}: the document is empty: expected a mapping of keys"


def test_a_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope.yaml"
    assert errors_of(check(path)) == [f"error: {path}: file not found"]


# --- 2. documents that expand or nest without end --------------------------------------


def test_billion_laughs_is_refused_before_it_expands(tmp_path: Path) -> None:
    message = (
        "the document expands through aliases by more than 100000 values (a 'billion "
        "laughs' document?)"
    )
    with pytest.raises(RefusedDocument) as info:
        parse_yaml(BILLION_LAUGHS)
    assert str(info.value) == message
    assert isinstance(info.value, yaml.YAMLError)
    path = write(tmp_path, PAPER_TEXT + BILLION_LAUGHS)
    assert errors_of(check(path)) == [f"error: {path}: {message}"]


def test_billion_laughs_through_merge_keys_is_refused() -> None:
    text = "m0: &m0 {k: 1}\n" + "".join(
        f"m{i}: &m{i} {{<<: [{', '.join([f'*m{i - 1}'] * 9)}], k{i}: 1}}\n" for i in range(1, 10)
    )
    with pytest.raises(RefusedDocument, match="billion laughs"):
        parse_yaml(text)


def test_deep_nesting_is_refused(tmp_path: Path) -> None:
    with pytest.raises(RefusedDocument) as info:
        parse_yaml(DEEP)
    assert str(info.value) == "the document is nested deeper than 50 levels at line 1, column 51"
    path = write(tmp_path, PAPER_TEXT.replace("name: paper", f"name: {DEEP}"))
    ((line,),) = [errors_of(check(path))]
    assert (
        line == f"error: {path}: the document is nested deeper than 50 levels at line 4, column 57"
    )


@pytest.mark.parametrize(
    "text",
    [
        "{a: " * 10_000 + "1" + "}" * 10_000,
        "".join("  " * i + "a:\n" for i in range(1000)),
        "".join("  " * i + "-\n" for i in range(1000)),
    ],
    ids=["flow-mappings", "block-mappings", "block-sequences"],
)
def test_deep_nesting_of_any_style_is_refused(text: str) -> None:
    with pytest.raises(RefusedDocument, match="nested deeper than 50 levels at line"):
        parse_yaml(text)


def test_fifty_levels_are_read_and_fifty_one_are_not() -> None:
    assert parse_yaml("[" * 50 + "]" * 50) is not None
    with pytest.raises(RefusedDocument):
        parse_yaml("[" * 51 + "]" * 51)


def test_nesting_through_aliases_is_refused() -> None:
    text = "a0: &a0 [1]\n" + "".join(f"a{i}: &a{i} [*a{i - 1}]\n" for i in range(1, 60))
    with pytest.raises(RefusedDocument) as info:
        parse_yaml(text)
    assert str(info.value) == "the document is nested deeper than 50 levels through aliases"


@pytest.mark.parametrize("text", ["&a [*a]", "&a {x: [1, *a]}", "a: &a {<<: *a}"])
def test_a_recursive_document_is_refused(text: str) -> None:
    with pytest.raises(RefusedDocument, match=r"the alias \*a refers to a value that contains it"):
        parse_yaml(text)


def test_aliases_count_by_what_they_add(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(yamlio, "MAX_ALIAS_VALUES", 10)
    assert parse_yaml(str(list(range(100)))) == list(range(100))  # long, but no alias
    assert parse_yaml("a: &a [1, 2, 3, 4]\nb: *a\nc: *a") == {"a": [1, 2, 3, 4]} | {
        "b": [1, 2, 3, 4],
        "c": [1, 2, 3, 4],
    }  # the aliases add 10 values
    with pytest.raises(RefusedDocument, match="more than 10 values"):
        parse_yaml("a: &a [1, 2, 3, 4]\nb: *a\nc: *a\nd: *a")


def test_the_shipped_configs_read_as_with_the_plain_safe_loader() -> None:
    class Plain(yaml.SafeLoader):
        yaml_implicit_resolvers = yamlio._Loader.yaml_implicit_resolvers  # 1e4 as a number

    for path in sorted(CONFIGS.glob("*.yaml")):
        text = path.read_text(encoding="utf-8")
        assert parse_yaml(text) == yaml.load(text, Loader=Plain), path.name


def test_aliases_in_a_scenario_work_and_an_override_changes_only_its_key(tmp_path: Path) -> None:
    text = PAPER_TEXT.replace("kp: 10.0", "kp: &gain [1.0, 2.0, 3.0]").replace(
        "kd: 10.0", "kd: *gain"
    )
    path = write(tmp_path, text)
    s = load_scenario(path)
    assert s.auxiliary.kp == s.auxiliary.kd == [1.0, 2.0, 3.0]
    s = load_scenario(path, ["auxiliary.kp.0=5"])
    assert s.auxiliary.kp == [5, 2.0, 3.0]
    assert s.auxiliary.kd == [1.0, 2.0, 3.0]


def test_a_refused_set_value_names_set() -> None:
    result = check(PAPER, "--set", f"x0={DEEP}")
    assert errors_of(result) == [
        "error: --set: x0: the document is nested deeper than 50 levels at line 1, column 51"
    ]


# --- 3. messages in the project's words ------------------------------------------------


def one_problem(overrides: list[str]) -> tuple[str, str]:
    with pytest.raises(ConfigError) as info:
        load_scenario(PAPER, overrides)
    ((path, message),) = info.value.problems
    return path, message


@pytest.mark.parametrize(
    ("item", "path", "message"),
    [
        (
            "x0=[1, 2]",
            "x0",
            "expected 6 numbers [x, y, psi, surge, sway, yaw_rate] (m, m, rad, m/s, m/s, "
            "rad/s), got 2",
        ),
        ("target=[1, 2, 3, 4]", "target", "expected 3 numbers [x, y, psi] (m, m, rad), got 4"),
        (
            "auxiliary.kp=-1",
            "auxiliary.kp",
            "expected a positive number or 3 positive diagonal entries, got -1",
        ),
        (
            "auxiliary.kd=[1, 2]",
            "auxiliary.kd",
            "expected a positive number or 3 positive diagonal entries, got [1.0, 2.0]",
        ),
        ("auxiliary.kp=[1, a, 3]", "auxiliary.kp.1", "expected a number, got 'a'"),
        (
            "plant.mismatch.M=-1",
            "plant.mismatch.M",
            "expected a positive factor or 3 of them (surge, sway, yaw), got -1",
        ),
        (
            "plant.mismatch.M=[1, -2, 3]",
            "plant.mismatch.M.1",
            "Input should be greater than 0 (got -2)",
        ),
        (
            "plant.mismatch.B=abc",
            "plant.mismatch.B",
            "expected a positive factor or one per thruster, got 'abc'",
        ),
        ("dt=abc", "dt", "expected a number, got 'abc'"),
        ("plant.substeps=2.5", "plant.substeps", "expected a whole number, got 2.5"),
        (
            "controllers.nmpc.solver_options={tol: [1]}",
            "controllers.1.solver_options.tol",
            "expected true or false, a number or a text, got [1]",
        ),
        ("limits.u_min=5", "limits.u_min", "expected a list, got 5"),
        ("limits=5", "limits", "expected a mapping of keys (u_max, u_min, du_max), got 5"),
        ("controllers.0=pd", "controllers.0", "expected a mapping of keys, got 'pd'"),
        (
            "controllers=[]",
            "controllers",
            "expected at least one controller entry, each {kind, name, ...}, got 0",
        ),
        (
            "controllers.nmpc.solver_options={1: 2}",
            "controllers.1.solver_options.1",
            "expected a text as the key, got 1",
        ),
    ],
)
def test_messages_name_what_was_expected(item: str, path: str, message: str) -> None:
    assert one_problem([item]) == (path, message)


# one override per entry of MEANING: a wrong size or form at each key it names
MEANING_CASES = {
    "x0": ("x0=[1]", "x0", "1"),
    "target": ("target=[1]", "target", "1"),
    "measurement.noise_std": ("measurement.noise_std=[1]", "measurement.noise_std", "1"),
    "disturbance.constant": ("disturbance.constant=[1]", "disturbance.constant", "1"),
    "disturbance.noise_std": ("disturbance.noise_std=[1]", "disturbance.noise_std", "1"),
    "disturbance.waves.*.amplitude": (
        "disturbance.waves=[{amplitude: [1], period: 1}]",
        "disturbance.waves.0.amplitude",
        "1",
    ),
    "vehicle.mass": ("vehicle.mass=[1]", "vehicle.mass", "[1]"),
    "vehicle.linear_damping": ("vehicle.linear_damping=[1]", "vehicle.linear_damping", "[1]"),
    "vehicle.quadratic_damping": (
        "vehicle.quadratic_damping=[1]",
        "vehicle.quadratic_damping",
        "1",
    ),
    "vehicle.thrusters": ("vehicle.thrusters=[{x: 1, y: 1, angle: 0}]", "vehicle.thrusters", "1"),
    "controllers": ("controllers=[]", "controllers", "0"),
    "auxiliary.kp": ("auxiliary.kp=0", "auxiliary.kp", "0"),
    "auxiliary.kd": ("auxiliary.kd=-1", "auxiliary.kd", "-1"),
    "auxiliary.ki": ("auxiliary.ki=-1", "auxiliary.ki", "-1"),
    "plant.mismatch.M": ("plant.mismatch.M=[1, 2]", "plant.mismatch.M", "[1, 2]"),
    "plant.mismatch.linear_damping": (
        "plant.mismatch.linear_damping=0",
        "plant.mismatch.linear_damping",
        "0",
    ),
    "plant.mismatch.quadratic_damping": (
        "plant.mismatch.quadratic_damping=x",
        "plant.mismatch.quadratic_damping",
        "'x'",
    ),
    "plant.mismatch.B": ("plant.mismatch.B=[]", "plant.mismatch.B", "[]"),
    "controllers.*.solver_options.*": (
        "controllers.inmpc.solver_options={a: {b: 1}}",
        "controllers.2.solver_options.a",
        "{'b': 1}",
    ),
    "sweep.grid.*": ("sweep.grid={auxiliary.kp: 5}", "sweep.grid.auxiliary.kp", "5"),
    "sweep.zip.*": ("sweep.zip={auxiliary.kp: null}", "sweep.zip.auxiliary.kp", "None"),
}


def test_every_meaning_names_a_key_of_the_schema() -> None:
    assert set(MEANING_CASES) == set(MEANING)


@pytest.mark.parametrize("key", sorted(MEANING_CASES))
def test_a_wrong_size_or_form_says_what_the_key_holds(key: str) -> None:
    item, path, got = MEANING_CASES[key]
    assert one_problem([item]) == (path, f"expected {MEANING[key]}, got {got}")


def test_the_good_messages_are_kept(tmp_path: Path) -> None:
    body = PAPER_TEXT.replace("horizon: 5", "horizn: 5", 1) + "durration: 3\n"
    path = write(tmp_path, body)
    assert errors_of(check(path)) == [
        f"error: {path}: controllers.1.horizn: unknown key (did you mean 'horizon'?)",
        f"error: {path}: durration: unknown key (did you mean 'duration'?)",
    ]
    assert one_problem(["controllers.inmpc.R=[1, -2, 1]"]) == (
        "controllers.2.R",
        "expected a positive definite matrix, smallest eigenvalue is -2",
    )


def test_a_key_that_would_break_the_line_is_quoted() -> None:
    data = parse_yaml(PAPER_TEXT)
    data["dur\nration"] = 1
    with pytest.raises(ConfigError) as info:
        scenario_from_dict(data, source="F.yaml")
    assert str(info.value) == "F.yaml: 'dur\\nration': unknown key (did you mean 'duration'?)"
    assert len(str(info.value).splitlines()) == 1


def test_a_flood_of_problems_is_cut_short() -> None:
    data = parse_yaml(PAPER_TEXT)
    data["limits"]["u_min"] = ["x"] * 500
    with pytest.raises(ConfigError) as info:
        scenario_from_dict(data, source="F.yaml")
    lines = str(info.value).splitlines()
    assert len(lines) == 21
    assert lines[0] == "F.yaml: limits.u_min.0: expected a number, got 'x'"
    assert lines[-1] == "F.yaml: and 480 more problems"


# --- 4. a --set problem names --set ------------------------------------------------------


def test_a_set_value_is_reported_against_set() -> None:
    assert errors_of(check(PAPER, "--set", "limits.u_max=-5")) == [
        "error: --set: limits.u_max: expected positive finite numbers, got -5"
    ]


def test_file_and_set_problems_each_name_their_source(tmp_path: Path) -> None:
    path = write(tmp_path, PAPER_TEXT.replace("dt: 0.1", "dt: -0.1"))
    result = check(path, "--set", "x0=[1, 2]", "--set", "controllers.nmpc.horizon=abc")
    assert errors_of(result) == [
        f"error: {path}: dt: Input should be greater than 0 (got -0.1)",
        "error: --set: x0: expected 6 numbers [x, y, psi, surge, sway, yaw_rate] (m, m, rad, "
        "m/s, m/s, rad/s), got 2",
        "error: --set: controllers.1.horizon: expected a whole number, got 'abc'",
    ]
    with pytest.raises(SourcedConfigError) as info:
        load_scenario(path, ["x0=[1, 2]"])
    assert [(e.source, e.problems) for e in info.value.parts] == [
        (str(path), [("dt", "Input should be greater than 0 (got -0.1)")]),
        ("--set", [("x0", f"expected {MEANING['x0']}, got 2")]),
    ]
    assert info.value.problems == [p for e in info.value.parts for p in e.problems]
    again = pickle.loads(pickle.dumps(info.value))
    assert str(again) == str(info.value)


def test_a_problem_below_an_overridden_key_names_set() -> None:
    with pytest.raises(ConfigError) as info:
        load_scenario(PAPER, ["limits={u_max: -5, du_max: 0}"])
    assert info.value.source == "--set"
    assert info.value.problems == [
        ("limits.u_max", "expected positive finite numbers, got -5"),
        ("limits.du_max", "Input should be greater than 0 (got 0)"),
    ]


def test_an_overridden_kind_names_set() -> None:
    with pytest.raises(ConfigError) as info:
        load_scenario(PAPER, ["controllers.nmpc.kind=mpcc"])
    text = str(info.value)  # the installed kinds, a plug-in's too
    assert text.startswith("--set: controllers.1: kind 'mpcc' is not one of inmpc, nmpc, pd")
    assert text.endswith("or module:Class (did you mean 'nmpc' or 'inmpc'?)")


def test_a_set_elsewhere_leaves_the_file_named() -> None:
    data = parse_yaml(PAPER_TEXT)
    data["dt"] = "fast"
    with pytest.raises(ConfigError) as info:
        scenario_from_dict(data, ["duration=10", "controllers.-1.horizon=3"], "F.yaml")
    assert str(info.value) == "F.yaml: dt: expected a number, got 'fast'"


def test_a_check_across_keys_names_set_for_the_key_it_names() -> None:
    with pytest.raises(ConfigError) as info:
        load_scenario(SMOKE, ["limits.u_max=[500, 500]"])
    assert str(info.value) == (
        "--set: limits.u_max: expected one value per thruster (4, the columns of vehicle B), got 2"
    )


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["duration=0.05"], "duration 0.05 is shorter than one sample dt=0.1"),
        (["controllers.nmpc.name=pd"], "controller names must be unique, repeated: pd"),
    ],
)
def test_a_whole_scenario_problem_an_override_caused_names_set(
    overrides: list[str], message: str
) -> None:
    """A check across keys (no key of its own) that fails only with the overrides is
    theirs: it names --set, not the file."""
    with pytest.raises(ConfigError) as info:
        load_scenario(str(PAPER), overrides)
    assert str(info.value) == f"--set: {message}"


def test_a_whole_scenario_problem_of_the_file_names_the_file(tmp_path: Path) -> None:
    data = parse_yaml(PAPER_TEXT)
    data["duration"] = 0.05
    with pytest.raises(ConfigError) as info:  # an unrelated override does not take it over
        scenario_from_dict(data, ["auxiliary.kp=5"], "F.yaml")
    assert str(info.value) == "F.yaml: duration 0.05 is shorter than one sample dt=0.1"
