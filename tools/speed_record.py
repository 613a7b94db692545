"""The speed targets of this host, measured side by side, into one JSON (``make bench``).

    python tools/speed_record.py --out docs/data/speed.json            # all, 6 rounds each
    python tools/speed_record.py --out /tmp/speed.json --rounds 2 --skip acados

Three measurements, each alternating its two sides round by round in one run:

- ``acados``: ``rti`` against the acados peer at its best (tools/acados_ratio.py: both NMPCs,
  N = 5, 20, 40, the peer through its Cython interface), when ``.venv-acados`` exists;
- ``loops``: whole closed loops and ``auvdp run paper --no-plots`` against revision
  ``--against`` (tools/time_loops.py, on a temporary worktree of it);
- ``startup``: a sweep rerun with nothing to do against ``auvdp --version``, each in a
  fresh process.

The record keeps one entry per host kind (``intel``, ``amd``, from the CPU's vendor): this
run replaces its own host's and keeps the others', so that the docs show one current table
per host kind (docs/results/speed.md, rendered by ``python -m auvdp_cli.docgen``).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
AGAINST = "a372496"
ACADOS_PYTHON = ROOT / ".venv-acados" / "bin" / "python"


def host_kind() -> str:
    """``intel``, ``amd`` or ``other``, from the CPU's vendor."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return "other"
    if "GenuineIntel" in text:
        return "intel"
    return "amd" if "AuthenticAMD" in text else "other"


def _python(script: str, *args: str) -> list[str]:
    """The lines a tool of this folder printed on stdout (its progress goes to stderr)."""
    done = subprocess.run(
        [sys.executable, str(ROOT / "tools" / script), *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode != 0:
        raise SystemExit(f"{script} failed:\n{done.stderr[-2000:]}")
    return done.stdout.strip().splitlines()


def acados(rounds: int) -> dict[str, Any]:
    """Per job (controller:N), the medians over the rounds of both sides' median step
    times and of their ratio, and the most fallbacks of a round on each side."""
    lines = _python("acados_ratio.py", "--rounds", str(rounds), "--peer-option", "interface=cython")
    rows = [json.loads(line) for line in lines if line.startswith('{"round"')]
    jobs: dict[str, Any] = {}
    for job in dict.fromkeys(row["job"] for row in rows):
        mine = [row for row in rows if row["job"] == job]
        jobs[job] = {
            "rti_ms": float(np.median([r["rti_ms"] for r in mine])),
            "acados_ms": float(np.median([r["acados_ms"] for r in mine])),
            "ratio": float(np.median([r["ratio"] for r in mine])),
            "rti_fallbacks": max(r["rti_fallbacks"] for r in mine),
            "acados_fallbacks": max(r["acados_fallbacks"] for r in mine),
        }
    return {"rounds": rounds, "peer_options": ["interface=cython"], "jobs": jobs}


def loops(rounds: int, against: str) -> dict[str, Any]:
    """tools/time_loops.py against a temporary worktree of ``against``."""
    with tempfile.TemporaryDirectory() as tmp:
        other = Path(tmp) / against
        subprocess.run(
            ["git", "worktree", "add", "--detach", "-q", str(other), against],
            cwd=ROOT,
            check=True,
        )
        try:
            lines = _python("time_loops.py", str(other), "--rounds", str(rounds), "--run")
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(other)], cwd=ROOT)
    report = json.loads("\n".join(lines))
    return {"against": against, "rounds": rounds, **report}


def startup(rounds: int) -> dict[str, Any]:
    """The wall times of ``auvdp --version`` and of a finished sweep run again, each in a
    fresh process, alternating; their medians and the median of their ratio."""
    auvdp = [sys.executable, "-m", "auvdp_cli"]
    with tempfile.TemporaryDirectory() as tmp:
        sweep = [
            *auvdp,
            "sweep",
            "configs/paper.yaml",
            "--only",
            "pd",
            "--grid",
            "auxiliary.kp=5,10",
            "--no-plots",
            "-q",
            "--out",
            str(Path(tmp) / "sweep"),
        ]
        subprocess.run(sweep, cwd=ROOT, check=True, capture_output=True)  # the sweep itself
        times: dict[str, list[float]] = {"version": [], "sweep_noop": []}
        for r in range(2 * rounds + 1):  # the first pair warms the file cache
            pair = [("version", [*auvdp, "--version"]), ("sweep_noop", sweep)]
            for name, command in pair if r % 2 == 0 else pair[::-1]:
                start = time.perf_counter()
                subprocess.run(command, cwd=ROOT, check=True, capture_output=True)
                if r > 0:
                    times[name].append(time.perf_counter() - start)
    ratios = np.asarray(times["sweep_noop"]) / np.asarray(times["version"])
    return {
        "rounds": 2 * rounds,
        "version_s": float(np.median(times["version"])),
        "sweep_noop_s": float(np.median(times["sweep_noop"])),
        "ratio": float(np.median(ratios)),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="the record (kept per host)")
    parser.add_argument("--rounds", type=int, default=6)
    parser.add_argument("--against", default=AGAINST, help="the revision of the loop targets")
    parser.add_argument(
        "--skip", action="append", default=[], choices=["acados", "loops", "startup"]
    )
    args = parser.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from auvdp_cli.bench.solvers import load_average, machine

    revision = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
    ).stdout.strip()
    entry: dict[str, Any] = {
        "host": machine() | {"kind": host_kind(), "revision": revision},
        "date": datetime.date.today().isoformat(),
    }
    if "acados" not in args.skip:
        if ACADOS_PYTHON.exists():
            print("acados: rti against the peer ...", file=sys.stderr, flush=True)
            entry["acados"] = acados(args.rounds)
        else:
            entry["acados"] = {"missing": "no .venv-acados (make acados)"}
    if "loops" not in args.skip:
        print(f"loops: against {args.against} ...", file=sys.stderr, flush=True)
        entry["loops"] = loops(max(4, args.rounds // 2 * 2), args.against)
    if "startup" not in args.skip:
        print("startup: a sweep with nothing to do against --version ...", file=sys.stderr)
        entry["startup"] = startup(args.rounds)
    entry["host"]["load_average_end"] = load_average()
    record = json.loads(args.out.read_text()) if args.out.exists() else {"hosts": {}}
    record["hosts"][entry["host"]["kind"]] = entry
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=1) + "\n")
    print(f"wrote {args.out} ({entry['host']['kind']} host)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")
    raise SystemExit(main())
