"""Tests of the ``auvdp`` command line (:mod:`auvdp_cli.cli.app`) on short smoke runs."""

from __future__ import annotations

import csv
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner, Result

from auvdp_cli import __version__
from auvdp_cli.cli.app import app
from auvdp_cli.store.runs import read_run
from tests.conftest import CONFIGS, HANG, auvdp_signalled_in_loop, stop, wait_for

SMOKE = CONFIGS / "smoke.yaml"
AUVDP = Path(sys.executable).parent / "auvdp"
SHORT = ["--set", "duration=0.5"]  # 5 samples: t has 6 entries
RUNS = {"pd.h5", "nmpc.h5", "inmpc.h5"}
FIGURES = {"fig1_footprints.png", "fig2_states.png", "fig3_increments.png", "fig5_thrusts.png"}
SUMMARY = {"summary.csv"}  # a run folder has no summary.h5: it could be a run file
PNG = b"\x89PNG\r\n\x1a\n"


def invoke(*args: str | Path) -> Result:
    return CliRunner().invoke(app, [str(a) for a in args])


def flat(result: Result) -> str:
    """The output with rich's line wrapping undone."""
    return " ".join(result.output.split())


def names(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir()}


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def summary_names(folder: Path) -> list[str]:
    with (folder / "summary.csv").open(newline="", encoding="utf-8") as f:
        return [row["name"] for row in csv.DictReader(f)]


def assert_pngs(folder: Path) -> None:
    for name in FIGURES:
        data = (folder / name).read_bytes()
        assert data[:8] == PNG, name
        assert len(data) > 5000, name  # a drawn figure, not an empty canvas


def assert_clean_error(result: Result, *messages: str) -> None:
    """Exit code 2, one 'error:' line per problem naming the file/key, no traceback."""
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert "Traceback" not in result.output
    text = flat(result)
    assert text.startswith("error: ")
    for message in messages:
        assert message in text


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Result]:
    """One run of the three smoke controllers, 0.5 s, shared by the tests that only read."""
    out = tmp_path_factory.mktemp("smoke") / "out"
    result = invoke("run", SMOKE, "--out", out, *SHORT)
    assert result.exit_code == 0, result.output
    return out, result


@pytest.fixture
def run_dir(smoke_run: tuple[Path, Result], tmp_path: Path) -> Path:
    """A private copy of the smoke run folder."""
    return Path(shutil.copytree(smoke_run[0], tmp_path / "run"))


# --- run ---------------------------------------------------------------------------------


def test_run_writes_runs_summary_and_figures(smoke_run: tuple[Path, Result]) -> None:
    out, result = smoke_run
    assert names(out) == RUNS | FIGURES | SUMMARY
    assert_pngs(out)
    assert summary_names(out) == ["pd", "nmpc", "inmpc"]
    for name in ("pd", "nmpc", "inmpc"):
        run = read_run(out / f"{name}.h5")
        assert run.name == run.controller == name
        assert run.status == "ok"
        assert run.t.shape == (6,)
        assert run.config["duration"] == 0.5
    text = flat(result)
    assert f"wrote 3 run files, summary.csv and 4 figures to {out}/" in text
    assert "smoke:" in text and "inmpc" in text


def test_run_only_some_controllers(tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = invoke("run", SMOKE, "--out", out, *SHORT, "--only", "pd", "--only", "inmpc")
    assert result.exit_code == 0, result.output
    assert names(out) == {"pd.h5", "inmpc.h5"} | SUMMARY | FIGURES
    assert summary_names(out) == ["pd", "inmpc"]
    assert "wrote 2 run files" in flat(result)


def test_set_changes_the_number_of_samples(tmp_path: Path) -> None:
    result = invoke(
        "run", SMOKE, "-o", tmp_path, "-s", "duration=0.3", "--only", "pd", "--no-plots"
    )
    assert result.exit_code == 0, result.output
    run = read_run(tmp_path / "pd.h5")
    assert run.t.shape == (4,)
    assert run.x.shape == (4, 6)
    assert run.u.shape == (3, 4)
    assert run.config["duration"] == 0.3


def test_set_adds_a_controller_entry_and_only_runs_it(tmp_path: Path) -> None:
    entry = "controllers.3={kind: pd, name: pd2}"  # smoke has 3 entries
    args = ("--set", entry, "--only", "pd2", "--no-plots")
    result = invoke("run", SMOKE, "-o", tmp_path, *SHORT, *args)
    assert result.exit_code == 0, result.output
    assert names(tmp_path) == {"pd2.h5"} | SUMMARY
    run = read_run(tmp_path / "pd2.h5")
    assert (run.name, run.controller) == ("pd2", "pd")


def test_set_past_the_end_of_the_controllers_names_the_index_that_adds(tmp_path: Path) -> None:
    result = invoke("run", SMOKE, "-o", tmp_path, "--set", "controllers.4={kind: pd, name: b}")
    assert_clean_error(
        result,
        "--set: controllers.4: no entry '4' at controllers.4: use an index below 3 or a name, "
        "or controllers.3={kind: ..., name: ...} to add an entry",
    )
    assert not list(tmp_path.iterdir())


def test_no_plots(tmp_path: Path) -> None:
    result = invoke("run", SMOKE, "--out", tmp_path, *SHORT, "--only", "pd", "--no-plots")
    assert result.exit_code == 0, result.output
    assert names(tmp_path) == {"pd.h5"} | SUMMARY
    assert "and 4 figures" not in flat(result)


def test_default_out_is_results_name(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    result = invoke("run", SMOKE, *SHORT, "--only", "pd", "--no-plots")
    assert result.exit_code == 0, result.output
    assert names(tmp_path / "results" / "smoke") == {"pd.h5"} | SUMMARY


# --- bad input ---------------------------------------------------------------------------


def test_missing_config_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope.yaml"
    result = invoke("run", missing, "--out", tmp_path / "out")
    assert_clean_error(result, f"error: {missing}: file not found")
    assert not (tmp_path / "out").exists()


def test_malformed_yaml(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\ndt: [0.1\nduration: 1\n", encoding="utf-8")
    result = invoke("run", bad, "--out", tmp_path / "out")
    assert_clean_error(result, f"{bad}: malformed YAML at line 3")
    assert not (tmp_path / "out").exists()


def test_unknown_key_in_file(tmp_path: Path) -> None:
    bad = tmp_path / "typo.yaml"
    bad.write_text(SMOKE.read_text(encoding="utf-8") + "durration: 1\n", encoding="utf-8")
    result = invoke("run", bad, "--out", tmp_path / "out")
    assert_clean_error(result, f"{bad}: durration: unknown key (did you mean 'duration'?)")
    assert not (tmp_path / "out").exists()


def test_several_problems_one_line_each(tmp_path: Path) -> None:
    bad = tmp_path / "two.yaml"
    text = SMOKE.read_text(encoding="utf-8").replace("dt: 0.1", "dt: -0.1")
    bad.write_text(text + "durration: 1\n", encoding="utf-8")
    result = invoke("run", bad, "--out", tmp_path / "out")
    assert_clean_error(result)
    lines = [ln for ln in result.output.splitlines() if ln.startswith("error:")]
    assert len(lines) == 2
    assert any(f"{bad}: dt: Input should be greater than 0" in ln for ln in lines)
    assert any(f"{bad}: durration: unknown key" in ln for ln in lines)


def test_set_to_a_path_that_does_not_exist(tmp_path: Path) -> None:
    result = invoke("run", SMOKE, "--out", tmp_path / "out", "--set", "limits.umax=3")
    assert_clean_error(
        result, "--set: limits.umax: no key 'umax' at limits (did you mean 'u_max' or 'du_max'?)"
    )
    assert not (tmp_path / "out").exists()


def test_set_without_equals(tmp_path: Path) -> None:
    result = invoke("run", SMOKE, "--out", tmp_path / "out", "--set", "duration")
    assert_clean_error(result, "--set: duration: expected KEY=VALUE")


def test_set_an_invalid_value(tmp_path: Path) -> None:
    result = invoke("run", SMOKE, "--out", tmp_path / "out", "--set", "dt=-1")
    assert_clean_error(result, "--set: dt: Input should be greater than 0 (got -1)")  # not the file


def test_only_an_unknown_name(tmp_path: Path) -> None:
    result = invoke("run", SMOKE, "--out", tmp_path / "out", "--only", "pdd")
    assert_clean_error(
        result,
        "--only: no controller named 'pdd' (did you mean 'pd'?); the scenario has: pd, nmpc, inmpc",
    )
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("args", "shown"),
    [
        (["--set", "[/x]=1"], "no key '[/x]'"),
        (["--only", "[red]"], "no controller named '[red]'"),
    ],
)
def test_error_text_is_printed_verbatim(tmp_path: Path, args: list[str], shown: str) -> None:
    result = invoke("run", SMOKE, "--out", tmp_path / "out", *args)
    assert_clean_error(result, shown)


def test_yaml_constructor_error_is_reported(tmp_path: Path) -> None:
    result = invoke("run", SMOKE, "--out", tmp_path / "out", "--set", "dt=._")
    assert_clean_error(result, "dt")


# --- results of another scenario ---------------------------------------------------------


def test_rerun_of_the_same_config_replaces_its_results(run_dir: Path) -> None:
    before = read_run(run_dir / "pd.h5")
    result = invoke("run", SMOKE, "--out", run_dir, *SHORT, "--no-plots")
    assert result.exit_code == 0, result.output
    assert names(run_dir) == RUNS | FIGURES | SUMMARY
    assert summary_names(run_dir) == ["pd", "nmpc", "inmpc"]
    after = read_run(run_dir / "pd.h5")
    assert after.config == before.config
    assert after.t.shape == (6,)


def test_rerun_of_a_subset_of_the_same_config(run_dir: Path) -> None:
    result = invoke("run", SMOKE, "--out", run_dir, *SHORT, "--only", "pd", "--no-plots")
    assert result.exit_code == 0, result.output


@pytest.mark.parametrize("other", ["duration", "file"])
def test_other_scenario_is_refused_then_forced(run_dir: Path, tmp_path: Path, other: str) -> None:
    if other == "duration":
        args: list[str | Path] = [SMOKE, "--set", "duration=0.6"]
    else:
        config = tmp_path / "other.yaml"
        text = SMOKE.read_text(encoding="utf-8").replace("name: smoke", "name: other")
        config.write_text(text, encoding="utf-8")
        args = [config, *SHORT]
    before = snapshot(run_dir)
    result = invoke("run", *args, "--out", run_dir)
    assert_clean_error(result, "holds the results of another scenario", "--force")
    assert str(run_dir) in flat(result)
    assert snapshot(run_dir) == before  # byte-identical

    result = invoke("run", *args, "--out", run_dir, "--force", "--only", "pd", "--no-plots")
    assert result.exit_code == 0, result.output
    run = read_run(run_dir / "pd.h5")
    if other == "duration":
        assert run.t.shape == (7,)
    else:
        assert run.config["name"] == "other"


def test_run_file_of_another_format_is_refused(run_dir: Path) -> None:
    (run_dir / "pd.h5").write_bytes(b"not an hdf5 file")
    before = snapshot(run_dir)
    result = invoke("run", SMOKE, "--out", run_dir, *SHORT)
    assert_clean_error(result, "pd.h5")  # named, and kept
    assert "--force" in result.output
    assert snapshot(run_dir) == before


def test_other_scenario_with_other_controllers_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "out"
    first = invoke("run", SMOKE, "--out", out, *SHORT, "--only", "pd")  # with the figures
    assert first.exit_code == 0, first.output
    before = snapshot(out)
    result = invoke(
        "run", SMOKE, "--out", out, "--set", "duration=0.6", "--only", "nmpc", "--no-plots"
    )
    assert result.exit_code == 2, result.output
    assert snapshot(out) == before


# --- plot --------------------------------------------------------------------------------


def test_plot_redraws_from_the_run_files_alone(run_dir: Path) -> None:
    for name in [*FIGURES, *SUMMARY]:
        (run_dir / name).unlink()
    result = invoke("plot", run_dir)
    assert result.exit_code == 0, result.output
    assert names(run_dir) == RUNS | FIGURES
    assert_pngs(run_dir)
    assert (
        f"{run_dir}/: fig1_footprints.png, fig2_states.png, fig3_increments.png, fig5_thrusts.png"
        in flat(result)
    )


@pytest.mark.slow  # the figures of two folders (fast: the redraw of one, above)
def test_plot_parent_redraws_every_run_folder(run_dir: Path, tmp_path: Path) -> None:
    parent = tmp_path / "results"
    a = Path(shutil.move(run_dir, parent / "a"))
    b = Path(shutil.copytree(a, parent / "deeper" / "b"))
    (parent / "empty").mkdir()
    for folder in (a, b):
        for name in FIGURES:
            (folder / name).unlink()
    result = invoke("plot", parent)
    assert result.exit_code == 0, result.output
    for folder in (a, b):
        assert names(folder) == RUNS | FIGURES | SUMMARY
        assert_pngs(folder)
        assert f"{folder}/:" in flat(result)
    assert names(parent / "empty") == set()
    assert names(parent) == {"a", "deeper", "empty"}
    assert names(parent / "deeper") == {"b"}


def test_plot_empty_folder(tmp_path: Path) -> None:
    (tmp_path / "sub").mkdir()
    result = invoke("plot", tmp_path)
    assert_clean_error(result, f"{tmp_path}: no run files (*.h5) in it or below it")
    assert names(tmp_path) == {"sub"}


def test_plot_missing_folder(tmp_path: Path) -> None:
    result = invoke("plot", tmp_path / "nope")
    assert_clean_error(result, f"{tmp_path / 'nope'}: no such folder")


def test_plot_foreign_hdf5(tmp_path: Path) -> None:
    import h5py

    with h5py.File(tmp_path / "x.h5", "w") as f:
        f.attrs["format"] = "something/else"
    result = invoke("plot", tmp_path)
    assert_clean_error(result, "not an auvdp run file")
    assert names(tmp_path) == {"x.h5"}


# --- help and version --------------------------------------------------------------------


def test_version() -> None:
    result = invoke("--version")
    assert result.exit_code == 0
    assert result.output == f"auvdp {__version__}\n"


def test_help() -> None:
    result = invoke("-h")
    assert result.exit_code == 0
    text = flat(result)
    assert "Usage: auvdp" in text
    assert "run " in text and "plot " in text
    assert "--version" in text


def test_run_help() -> None:
    result = invoke("run", "--help")
    assert result.exit_code == 0
    text = flat(result)
    for option in ("--out", "--set", "--only", "--force", "--plots"):
        assert option in text


def test_installed_script_exit_codes(tmp_path: Path) -> None:
    assert AUVDP.is_file(), AUVDP
    home, cwd = tmp_path / "home", tmp_path / "cwd"
    home.mkdir()
    cwd.mkdir()
    env = {"PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg", "HOME": str(home)}
    version = subprocess.run(
        [AUVDP, "--version"], capture_output=True, text=True, env=env, timeout=HANG
    )
    assert version.returncode == 0, version.stderr
    assert version.stdout.strip() == f"auvdp {__version__}"

    bad = subprocess.run(
        [AUVDP, "run", "nope.yaml"], capture_output=True, text=True, cwd=cwd, env=env,
        timeout=HANG,
    )  # fmt: skip
    assert bad.returncode == 2
    assert "Traceback" not in bad.stderr + bad.stdout
    assert bad.stderr.strip() == "error: nope.yaml: file not found"
    assert list(cwd.iterdir()) == []  # no results/ folder

    usage = subprocess.run(
        [AUVDP, "run"], capture_output=True, text=True, cwd=cwd, env=env, timeout=HANG
    )
    assert usage.returncode == 2  # click's usage error: missing CONFIG
    assert "Traceback" not in usage.stderr


@pytest.mark.slow
def test_sigterm_during_run_keeps_finished_files_and_no_traceback(tmp_path: Path) -> None:
    """The first controller's file is complete; the interrupted one leaves no file.

    The signal is sent inside the inmpc run's closed loop, for sure: the command waits at
    the loop's first step (tests/conftest.py, SIGNAL_IN_LOOP) until it has arrived. A fixed
    sleep after pd.h5 appeared could outlast the run on a fast machine or, on a loaded one,
    end while the inmpc controller was still being built, where the signal can be lost."""
    out, marker, log = tmp_path / "out", tmp_path / "in-loop", tmp_path / "stderr.txt"
    command = auvdp_signalled_in_loop(
        out / "pd.h5", marker, signal.SIGTERM,
        "run", CONFIGS / "paper.yaml", "--out", out, "--no-plots",
        "--only", "pd", "--only", "inmpc",
    )  # fmt: skip
    with log.open("w") as stderr:
        proc = subprocess.Popen(
            command, stdout=subprocess.DEVNULL, stderr=stderr, start_new_session=True
        )
        try:
            wait_for(marker.exists, proc, what="the inmpc closed loop")
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=HANG)
        finally:
            stop(proc)
    err = log.read_text(encoding="utf-8")
    assert proc.returncode == 130, f"stderr:\n{err}\nstdout:\n{out}"
    assert "Traceback" not in err and "interrupted" in err
    assert sorted(p.name for p in out.iterdir()) == ["pd.h5"]
    assert read_run(out / "pd.h5").status == "ok"
