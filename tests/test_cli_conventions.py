"""The command line follows click's conventions (issue 12): help printed as written, with
metavars, defaults and shell completion; a parser that refuses bad choices before any work;
results on stdout, the rest on stderr; ``--json``, ``--quiet``, ``--verbose``; a summary
table that fits in 80 columns; one warning line for the paper's conditions, and for each of
the tool's own warnings."""

from __future__ import annotations

import csv
import io
import json
import math
import re
import shlex
import warnings
from pathlib import Path
from types import SimpleNamespace

import click
import pytest
import typer
from rich.console import Console
from typer.testing import CliRunner, Result

from auvdp_cli.cli import tables
from auvdp_cli.cli.app import app
from auvdp_cli.cli.output import Output, warnings_to
from auvdp_cli.errors import AuvdpWarning
from tests.conftest import CONFIGS

SMOKE = str(CONFIGS / "smoke.yaml")
SHORT = ["--set", "duration=0.3"]
#: Typer's type tags (<bool>, <list[str]>, <int range>, <path>, <local|dask>)
TYPE_TAG = re.compile(r"<[a-z][a-z0-9_ |,\[\]]*>")
#: emoji and pictographs, where rich's :code: replacement puts them (KEY=a:b:step -> 🅱)
EMOJI = re.compile("[\u2600-\u27bf\U0001f000-\U0001faff]")


def invoke(*args: str, columns: int = 200) -> Result:
    return CliRunner().invoke(app, list(args), env={"COLUMNS": str(columns)})


def flat(text: str) -> str:
    return " ".join(text.split())


def commands(
    group: click.Group, path: tuple[str, ...] = ()
) -> list[tuple[tuple[str, ...], click.Command]]:
    """Every command and group below ``group``, by its words on the command line."""
    found: list[tuple[tuple[str, ...], click.Command]] = [(path, group)]
    for name, command in sorted(group.commands.items()):  # type: ignore[attr-defined]
        if isinstance(command, click.Group):
            found += commands(command, (*path, name))
        else:
            found.append(((*path, name), command))
    return found


ALL = commands(typer.main.get_command(app))  # type: ignore[arg-type]


def shown_defaults(command: click.Command) -> int:
    """The parameters whose help should say [default: ...]: a default described in words,
    or any default but none, an empty list, and False for a lone flag (--force)."""

    def shown(p: click.Parameter) -> bool:
        if isinstance(p.show_default, str):
            return True
        if p.default is False:
            return bool(getattr(p, "secondary_opts", []))  # --sweep/--no-sweep
        return p.default not in (None, (), [])

    return sum(1 for p in command.params if p.name != "help" and shown(p))


# --- help ----------------------------------------------------------------------------------


@pytest.mark.parametrize(("words", "command"), ALL, ids=[" ".join(w) or "auvdp" for w, _ in ALL])
def test_help_is_printed_as_written(words: tuple[str, ...], command: click.Command) -> None:
    result = invoke(*words, "--help")
    assert result.exit_code == 0, result.output
    text = result.stdout
    assert not TYPE_TAG.findall(text), TYPE_TAG.findall(text)
    assert not EMOJI.findall(text)
    usage = text.splitlines()[0]
    assert usage.startswith("Usage: ") and not re.search(r"\{\w+\}", usage), usage
    assert text.count("[default:") == shown_defaults(command), text


def test_sweep_help_shows_the_axis_syntax_and_defaults_literally() -> None:
    text = flat(invoke("sweep", "--help").stdout)
    for literal in (
        "KEY=V1,V2,...",
        "KEY=a:b:step",
        "KEY=linspace(a,b,n)",
        "-e, --executor [local|dask]",
        "[default: local]",
        "-w, --workers N",
        "[default: (CPUs); x>=1]",
        "--scheduler ADDRESS",
        "[default: (results/NAME-sweep)]",
        "Usage: auvdp sweep [OPTIONS] CONFIG",
    ):
        assert literal in text, literal


def test_run_help_shows_metavars_and_fits_80_columns() -> None:
    result = invoke("run", "--help", columns=80)
    assert max(map(len, result.stdout.splitlines())) <= 80
    text = flat(result.stdout)
    for literal in ("-o, --out DIR", "[default: (results/NAME)]", "-s, --set KEY=VALUE"):
        assert literal in text, literal
    for option in ("--json", "-q, --quiet", "-v, --verbose"):
        assert option in text


def test_shell_completion_is_offered_and_completes_configs_and_choices() -> None:
    assert "--install-completion" in invoke("--help").stdout

    def complete(line: str) -> list[str]:
        words = line.split(" ")
        env = {"_AUVDP_COMPLETE": "complete_bash", "COMP_WORDS": line}
        env["COMP_CWORD"] = str(len(words) - 1)
        result = CliRunner().invoke(app, [], prog_name="auvdp", env=env)
        assert result.exit_code == 0, result.output
        return result.stdout.split()

    assert complete("auvdp run pa") == ["paper", "paper-sweep"]
    assert complete("auvdp configs copy smok") == ["smoke"]
    assert complete("auvdp configs copy smoo") == ["smooth", "smooth-sweep"]
    assert complete("auvdp sweep smoke --executor ") == ["local", "dask"]


# --- the parser refuses before any work -------------------------------------------------


def test_an_unknown_executor_is_a_usage_error_before_anything_runs(tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = invoke("sweep", SMOKE, "--grid", "limits.du_max=50,100", "--executor", "slurm",
                    "--out", str(out))  # fmt: skip
    assert result.exit_code == 2
    assert "'slurm' is not one of 'local', 'dask'" in flat(result.stderr)
    assert "warning" not in result.output and "Traceback" not in result.output
    assert not out.exists()


def test_quiet_and_verbose_exclude_each_other(tmp_path: Path) -> None:
    result = invoke("run", SMOKE, "-q", "-v", "--out", str(tmp_path / "out"))
    assert result.exit_code == 2
    assert "--quiet and --verbose exclude each other" in flat(result.stderr)
    assert not (tmp_path / "out").exists()


# --- stdout, stderr, --json, --quiet, --verbose -----------------------------------------


def test_run_json_is_one_document_on_stdout_that_matches_summary_csv(tmp_path: Path) -> None:
    result = invoke("run", SMOKE, *SHORT, "--no-plots", "--json", "--out", str(tmp_path))
    assert result.exit_code == 0, result.output
    document = json.loads(result.stdout)  # the whole of stdout, nothing else
    assert document["out"] == str(tmp_path)
    with (tmp_path / "summary.csv").open(newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert (
        [r["name"] for r in document["runs"]]
        == [r["name"] for r in rows]
        == ["pd", "nmpc", "inmpc"]
    )
    for got, row in zip(document["runs"], rows, strict=True):
        for key in ("iae", "max_abs_du", "settling_time", "time_bound"):
            value = float(row[key])
            assert got[key] is None if math.isnan(value) else got[key] == pytest.approx(value)
    assert "warning:" in result.stderr and "wrote 3 run files" in result.stderr


def test_sweep_json_is_one_document_on_stdout(tmp_path: Path) -> None:
    result = invoke("sweep", SMOKE, *SHORT, "--only", "inmpc", "--grid", "limits.du_max=50,100",
                    "--workers", "1", "--no-plots", "--json", "--out", str(tmp_path))  # fmt: skip
    assert result.exit_code == 0, result.output
    document = json.loads(result.stdout)
    assert sorted(r["limits.du_max"] for r in document["runs"]) == [50, 100]
    assert all(r["status"] == "ok" for r in document["runs"])
    assert "2 to run" in result.stderr and "2 runs (0 not ok)" in result.stderr


def test_quiet_prints_only_the_warning(tmp_path: Path) -> None:
    result = invoke(
        "run", SMOKE, *SHORT, "--only", "inmpc", "--no-plots", "-q", "--out", str(tmp_path)
    )
    assert result.exit_code == 0, result.output
    assert result.stdout == ""
    assert [line.split(":")[0] for line in result.stderr.splitlines()] == ["warning"]
    assert (tmp_path / "inmpc.h5").exists()


@pytest.mark.slow  # a run that draws its figures, for the names of the phases
def test_verbose_prints_the_wall_time_of_each_phase(tmp_path: Path) -> None:
    result = invoke("run", SMOKE, *SHORT, "--only", "pd", "--only", "inmpc", "-v",
                    "--out", str(tmp_path))  # fmt: skip
    assert result.exit_code == 0, result.output
    phases = [line.split()[1:-2] for line in result.stderr.splitlines() if line.startswith("time:")]
    assert [" ".join(p) for p in phases] == [
        "imports",
        "scenario and conditions",
        "build pd",
        "closed loop pd",
        "minimum-time bound",
        "run files",
        "build inmpc",
        "closed loop inmpc",
        "summary.csv",
        "figures",
        "total",
    ]
    assert "time:" not in result.stdout


# --- the summary table ------------------------------------------------------------------


def test_the_run_table_fits_in_80_columns_one_line_per_run(tmp_path: Path) -> None:
    result = invoke("run", SMOKE, *SHORT, "--no-plots", "--out", str(tmp_path), columns=80)
    assert result.exit_code == 0, result.output
    *lines, closing = result.stdout.splitlines()  # the closing line names --out in full
    assert closing.startswith("wrote 3 run files")
    assert max(map(len, lines)) <= 80
    header = ["run", "status", "settle", "steady", "IAE", "max|u|", "max|Δu|", "Δu>max", "fb",
              "solve"]  # fmt: skip
    assert [line.split() for line in lines if line.startswith("run ")] == [header]
    rows = [line.split() for line in lines if line.split()[:1] in (["pd"], ["nmpc"], ["inmpc"])]
    assert [len(r) for r in rows] == [len(header)] * 3
    legend = flat(result.stdout)
    assert (
        "settle: settling time, s" in legend and "solve: median solve time of a step, ms" in legend
    )
    assert "max|u|: largest thrust, N" in legend


def test_the_table_of_a_diverged_run_with_the_widest_numbers_still_fits() -> None:
    metrics = {key: -0.000406 for _, key, _ in tables.SUMMARY_COLUMNS}
    metrics |= {"iae": 12345.6, "fallbacks": 600, "du_violations": 599, "solve_time_median": 0.123}
    runs = [
        SimpleNamespace(name="inmpc-h50", controller="inmpc", metrics=metrics,
                        status="diverged: |error| = 1.2e+03 > 1000 at t=42.1 s"),
        SimpleNamespace(name="pd", controller="pd", metrics={}, status="ok"),
    ]  # fmt: skip
    console = Console(width=80, record=True, file=io.StringIO())
    console.print(tables.summary_table(runs, title="x: results/x"))  # type: ignore[arg-type]
    lines = console.export_text().splitlines()
    assert max(map(len, lines)) <= 80
    (row,) = [line.split() for line in lines if line.startswith("inmpc-h50 ")]
    assert row == ["inmpc-h50", "diverged", "-4e-04", "-4e-04", "12346", "-4e-04", "-4e-04",
                   "599", "600", "123"]  # fmt: skip
    assert ["pd", "ok", *["-"] * 8] in [line.split() for line in lines]
    assert "inmpc-h50: diverged: |error| = 1.2e+03 > 1000 at t=42.1 s" in lines


# --- the paper's conditions: one warning line ---------------------------------------------


def test_the_conditions_warning_is_one_line_that_check_explains(tmp_path: Path) -> None:
    args = [SMOKE, "--set", "duration=0.3", "--set", "controllers.inmpc.H=300"]
    result = invoke("run", *args, "--no-plots", "--out", str(tmp_path), columns=80)
    assert result.exit_code == 0, result.output
    (warning,) = [line for line in result.stderr.splitlines() if "warning" in line]
    assert warning.startswith("warning: the paper's conditions (21), (21) bound, (32) do not hold")
    assert "so the increment bound of Theorem 2 is not guaranteed" in warning
    command = shlex.split(warning.split("how to fix them: ")[1])
    assert command == ["auvdp", "check", *args]
    report = json.loads(invoke(*command[1:], "--json").stdout)
    failing = [c["eq"] for c in report["conditions"] if not c["holds"]]
    assert ", ".join(failing) in warning


def test_no_warning_when_every_condition_holds(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from auvdp_cli import api

    monkeypatch.setattr(api, "failing_conditions", lambda scenario: [])
    result = invoke("run", SMOKE, *SHORT, "--only", "pd", "--no-plots", "--out", str(tmp_path))
    assert result.exit_code == 0, result.output
    assert "warning" not in result.stderr


@pytest.mark.parametrize(
    ("value", "cell"),
    [
        (57.5, "57.5"),
        (0.0601, "0.0601"),
        (0.00406, "0.0041"),
        (0.000406, "4e-04"),
        (-0.000406, "-4e-04"),
        (999.6, "1000"),
        (1234.5, "1234"),
        (12345.6, "12346"),
        (float("nan"), "-"),
        (52, "52"),
    ],
)
def test_a_cell_holds_three_digits_in_six_characters_where_it_can(value: float, cell: str) -> None:
    assert tables.cell(value) == cell


def test_the_tools_own_warnings_are_one_line_and_others_pass_through(
    capsys: pytest.CaptureFixture[str], recwarn: pytest.WarningsRecorder
) -> None:
    """An AuvdpWarning (a backend that falls back, a cache that cannot be used) is one
    'warning:' line, without Python's file, line and source; any other warning goes on to
    Python's own printer (here pytest's recorder)."""
    with warnings_to(Output()):
        warnings.warn("the cache is damaged; compiling again", AuvdpWarning, stacklevel=1)
        warnings.warn("overflow in exp", RuntimeWarning, stacklevel=1)
    assert capsys.readouterr().err == "warning: the cache is damaged; compiling again\n"
    assert [(w.category, str(w.message)) for w in recwarn] == [(RuntimeWarning, "overflow in exp")]


# --- progress bars ------------------------------------------------------------------------

#: a clock of rich's time columns: elapsed 0:00:01, remaining 0:00:09 or -:--:-- (unknown)
CLOCK = re.compile(r"(?:\d+|-):(?:\d\d|--):(?:\d\d|--)")


def test_a_single_runs_bar_shows_the_remaining_time_as_the_sweeps_does() -> None:
    """Each controller's bar of ``auvdp run`` has an ETA beside the elapsed time (issue 28,
    item 15), as the sweep's has: two clocks on each bar's line."""
    output = Output()
    output.stderr = Console(file=io.StringIO(), force_terminal=True, width=100, record=True)
    with output.run_progress() as advance:
        assert advance is not None
        for name in ("pd", "inmpc"):
            advance(name, 0, 600)
            advance(name, 300, 600)
    with output.sweep_progress() as sweep_advance:
        assert sweep_advance is not None
        sweep_advance(3, 8, 0)
    bars = [line for line in output.stderr.export_text().splitlines() if "/" in line]
    assert {line.split()[0] for line in bars} == {"pd", "inmpc", "sweep"}
    for line in bars:  # a line holds each refresh of the bar; the last: done/total, clocks
        last = re.split(r"\d+/\d+", line)[-1]
        assert len(CLOCK.findall(last)) == 2, line
