"""``python -m auvdp_cli.docgen [--check]``: re-render every generated block of README.md and
docs/ from its JSON (``--check``: exit 1, naming the stale files, and write nothing).
``python -m auvdp_cli.docgen stamp FILE...``: add the date and the machine to JSON files
that a command wrote (``auvdp run --json`` records neither)."""

from __future__ import annotations

import argparse
import datetime
import json
import sys
from pathlib import Path

from auvdp_cli.docgen.blocks import ROOT, stale, write_all


def stamp(path: Path) -> None:
    """Add ``recorded: {date, machine}`` to the JSON object in ``path``."""
    from auvdp_cli.bench.solvers import machine

    data = json.loads(path.read_text(encoding="utf-8"))
    data["recorded"] = {"date": datetime.date.today().isoformat(), "machine": machine()}
    path.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m auvdp_cli.docgen", description=__doc__)
    parser.add_argument("--check", action="store_true", help="exit 1 if a block is stale")
    parser.add_argument("--root", type=Path, default=ROOT, help="the repository's root")
    parser.add_argument("stamp", nargs="*", help="'stamp' and the JSON files to stamp")
    args = parser.parse_args(argv)
    if args.stamp:
        if args.stamp[0] != "stamp" or len(args.stamp) < 2:
            parser.error("positional arguments: stamp FILE...")
        for name in args.stamp[1:]:
            stamp(Path(name))
        return 0
    if args.check:
        files = stale(args.root)
        for p in files:
            print(f"{p}: stale generated blocks: run `make results-docs`", file=sys.stderr)
        return 1 if files else 0
    for p in write_all(args.root):
        print(f"rewrote {p.relative_to(args.root)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
