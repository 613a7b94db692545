"""Per-step solve times of this checkout against an earlier revision, in one process.

    python tools/compare_revisions.py 9c6481f                 # sqp, both NMPCs, N = 5
    python tools/compare_revisions.py 9c6481f --backend rti --horizon 20 --rounds 6

The revision's package is exported with ``git archive`` into a temporary folder and
imported under another name (``auvdp_rev``), beside this checkout's ``auvdp_cli``; the
closed loops of the paper scenario then alternate, revision and checkout, round by round,
so that both see the same machine load. Per round it prints both medians of the per-step
solve time (the first step left out) and their ratio, then the median of the ratios:
the figure to quote, with the machine and its load.
"""

from __future__ import annotations

import argparse
import importlib
import io
import os
import re
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ALIAS = "auvdp_rev"


def export(revision: str, folder: Path) -> None:
    """The revision's ``auvdp_cli`` as the package ``auvdp_rev`` under folder."""
    archive = subprocess.run(
        ["git", "archive", revision, "auvdp_cli"], cwd=ROOT, check=True, capture_output=True
    ).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(folder, filter="data")
    package = folder / ALIAS
    (folder / "auvdp_cli").rename(package)
    for path in package.rglob("*.py"):
        text = path.read_text(encoding="utf-8")
        path.write_text(re.sub(r"\bauvdp_cli\b", ALIAS, text), encoding="utf-8")


def median_step_ms(api, kind: str, backend: str, horizon: int) -> float:
    """Median per-step solve time of one closed loop of the paper scenario, ms."""
    overrides = [f"controllers.{kind}.solver={backend}", f"controllers.{kind}.horizon={horizon}"]
    scenario = api.load_scenario(str(ROOT / "configs" / "paper.yaml"), overrides)
    traj = api.run_controller(scenario, kind, bound=False)
    return float(np.median(1e3 * traj.solve_time[1:]))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("revision", help="a git revision of this repository")
    parser.add_argument("--backend", default="sqp")
    parser.add_argument("--horizon", type=int, default=5)
    parser.add_argument("--rounds", type=int, default=6)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="auvdp-rev-") as folder:
        export(args.revision, Path(folder))
        sys.path.insert(0, folder)
        old = importlib.import_module(f"{ALIAS}.api")
        new = importlib.import_module("auvdp_cli.api")
        print(f"load average at start: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
        for kind in ("nmpc", "inmpc"):
            for api in (old, new):  # build both (compile or load the cache) before timing
                median_step_ms(api, kind, args.backend, args.horizon)
            ratios = []
            for r in range(args.rounds):
                a = median_step_ms(old, kind, args.backend, args.horizon)
                b = median_step_ms(new, kind, args.backend, args.horizon)
                ratios.append(b / a)
                print(f"{kind} round {r + 1}: {args.revision} {a:.3f} ms, checkout {b:.3f} ms")
            print(
                f"{kind} {args.backend} N = {args.horizon}: checkout / {args.revision}, median "
                f"of {args.rounds} rounds: {np.median(ratios):.2f} "
                f"(rounds {min(ratios):.2f} to {max(ratios):.2f})"
            )
        print(f"load average at end: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
