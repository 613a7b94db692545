"""Tests of :mod:`auvdp_cli.docgen`: every generated block of README.md and docs/ is what
its JSON file gives (so a documented number that no longer matches its source fails here),
every JSON file under docs/data/ has its make target, and the renderers are those of the
command line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from auvdp_cli.cli.tables import cell
from auvdp_cli.docgen.__main__ import main
from auvdp_cli.docgen.blocks import ROOT, blocks, documents, render_text, stale
from auvdp_cli.docgen.data import DocgenError, lookup
from auvdp_cli.docgen.tables import RENDERERS, markdown_table


def test_every_generated_block_matches_its_file() -> None:
    assert stale() == [], "generated blocks are stale: run `make results-docs`"


def test_readme_and_every_results_page_have_blocks() -> None:
    assert any(True for _ in blocks((ROOT / "README.md").read_text(encoding="utf-8")))
    for page in sorted((ROOT / "docs" / "results").glob("*.md")):
        assert any(True for _ in blocks(page.read_text(encoding="utf-8"))), page


def test_every_data_file_is_used_and_written_by_a_make_target() -> None:
    used = set()
    for doc in documents():
        for m in blocks(doc.read_text(encoding="utf-8")):
            used.add((doc.parent / m["source"]).resolve())
    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    for data in (ROOT / "docs" / "data").rglob("*.json"):
        assert data.resolve() in used, f"{data} is not shown by any doc"
        stem = data.relative_to(ROOT / "docs" / "data").parts[0].removesuffix(".json")
        assert stem in makefile, f"no make target writes {data}"


def test_a_changed_number_makes_its_block_stale(tmp_path: Path) -> None:
    (tmp_path / "docs" / "data").mkdir(parents=True)
    data = {"runs": [{"name": "nmpc", "settling_time": 28.7}]}
    source = tmp_path / "docs" / "data" / "x.json"
    source.write_text(json.dumps(data), encoding="utf-8")
    block = "<!-- generated from docs/data/x.json: value runs.nmpc.settling_time .1f -->"
    readme = tmp_path / "README.md"
    readme.write_text(f"settles in {block}28.7<!-- end generated --> s\n", encoding="utf-8")
    assert stale(tmp_path) == []
    data["runs"][0]["settling_time"] = 30.1
    source.write_text(json.dumps(data), encoding="utf-8")
    assert stale(tmp_path) == [readme]
    assert main(["--check", "--root", str(tmp_path)]) == 1
    assert main(["--root", str(tmp_path)]) == 0
    assert "30.1<!-- end generated -->" in readme.read_text(encoding="utf-8")
    assert main(["--check", "--root", str(tmp_path)]) == 0


def test_run_table_has_the_command_lines_columns_and_cells() -> None:
    data = {"runs": [{"name": "pd", "status": "ok", "settling_time": 57.5, "max_abs_du": 0.00406}]}
    text = RENDERERS["runs"](data, [])
    header, rule, row = text.splitlines()[:3]
    assert header.startswith("| run | status | settle | steady |")
    assert "max\\|Δu\\|" in header  # escaped for Markdown
    assert rule.startswith("| --- | --- | --: |")
    assert f"| {cell(57.5)} |" in row and f"| {cell(0.00406)} |" in row
    assert "| - |" in row  # a metric the file lacks


def test_lookup_names_records_and_says_what_is_missing() -> None:
    data = {"runs": [{"name": "pd", "iae": 1.0}, {"name": "nmpc", "iae": 2.0}]}
    assert lookup(data, "runs.nmpc.iae") == 2.0
    assert lookup(data, "runs.0.iae") == 1.0
    with pytest.raises(DocgenError, match="no entry 'inmpc'"):
        lookup(data, "runs.inmpc.iae")
    with pytest.raises(DocgenError, match="no key 'x'"):
        lookup(data, "x")


def test_unknown_renderer_is_an_error(tmp_path: Path) -> None:
    (tmp_path / "d.json").write_text("{}", encoding="utf-8")
    with pytest.raises(DocgenError, match="unknown renderer"):
        render_text("<!-- generated from d.json: nope -->\n<!-- end generated -->", tmp_path)


def test_markdown_table_aligns_and_escapes() -> None:
    assert markdown_table(["a", "b|c"], [["x", "1"]]) == "| a | b\\|c |\n| --- | --: |\n| x | 1 |"


def test_the_bench_sweep_block_shows_the_measured_times_and_ratios() -> None:
    """The sweep's block of docs/results/bench.md gives its seconds and ratios (it once
    listed the settings alone: runs, duration, workers, repeats)."""
    data = json.loads((ROOT / "docs" / "data" / "bench.json").read_text(encoding="utf-8"))
    text = RENDERERS["bench-sweep"](data, [])
    for way in ("run_phase", "command"):
        r = data["sweep"][way]
        assert (
            f"| {r['seconds_1_worker']:.1f} | {r['seconds_2_workers']:.1f} | {r['ratio']:.2f} |"
            in text
        )
    assert "the median of 5" in text
    assert "not measured" in RENDERERS["bench-sweep"]({"sweep": None}, [])


def test_the_speed_block_judges_each_target_and_names_missing_hosts() -> None:
    host = {
        "cpu_model": "CPU X",
        "cpu_count": 2,
        "casadi": "3.8.2",
        "revision": "abc1234",
        "load_average_start": [1.0, 1, 1],
        "load_average_end": [1.5, 1, 1],
    }
    job = {"rti_ms": 0.2, "acados_ms": 0.1, "ratio": 2.0, "rti_fallbacks": 0}
    fast = {"rti_ms": 0.1, "acados_ms": 0.2, "ratio": 0.5, "rti_fallbacks": 0}
    entry = {
        "host": host,
        "date": "2026-12-22",
        "acados": {
            "rounds": 6,
            "jobs": {
                "inmpc:5": job | {"acados_fallbacks": 0},
                "nmpc:5": fast | {"acados_fallbacks": 3},
            },
        },
        "startup": {"rounds": 4, "ratio": 2.5, "sweep_noop_s": 0.5, "version_s": 0.2},
    }
    text = RENDERERS["speed"]({"hosts": {"intel": entry}}, [])
    lines = {line.split(" | ")[0].lstrip("| "): line for line in text.splitlines()}
    inmpc = lines["`rti` / acados, inmpc N = 5 (median of 6 rounds)"]
    assert "2.00 (0.200 / 0.100 ms; 0 / 0 fallbacks)" in inmpc and inmpc.endswith("**no** |")
    assert lines["`rti` / acados, nmpc N = 5 (median of 6 rounds)"].endswith("| yes |")
    assert "2.50" in text and "CPU X" in text and "revision abc1234" in text
    assert "### AMD EPYC host\n\nNot measured yet" in text
