"""The table of the run file's datasets in ``docs/reference/run-format.md``, generated from
:data:`auvdp_cli.experiment.arrays.ARRAYS` and :data:`~auvdp_cli.experiment.arrays.DIMS`
(the table the writer itself reads), between two marker lines of the document.

``python -m auvdp_cli.store.reference`` rewrites that part of the file; ``--check`` exits 1
when it differs (``tests/test_run_format_v2.py`` fails then too).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from auvdp_cli.experiment.arrays import ARRAYS, DIMS, FLAGS, Array, column_units, labels

DOC_PATH = Path(__file__).resolve().parents[2] / "docs" / "reference" / "run-format.md"
BEGIN = "<!-- begin: datasets of the run file (python -m auvdp_cli.store.reference) -->"
END = "<!-- end: datasets of the run file -->"
_SIZES = {"t": "K+1", "t_input": "K", "t_increment": "K-1", "thruster": "m"}


def _shape(dims: tuple[str, ...]) -> str:
    return " x ".join(_SIZES.get(d, str(len(labels(d, 0)))) for d in dims)


def _units(array: Array) -> str:
    units = column_units(array, 1)
    if array.name in FLAGS:
        return "0 / 1 (uint8)"
    if array.name == "backend":
        return "text"
    return ", ".join(units) if array.dims[-1] in ("state", "force", "pose") else units[0]


def datasets_markdown() -> str:
    """The generated part: the dimensions, then the arrays, as two Markdown tables."""
    lines = [
        BEGIN,
        "",
        "Dimension scales (a dataset each, of the coordinate values; attributes `long_name`,",
        "`units`):",
        "",
        "| dataset | length | values |",
        "|---------|--------|--------|",
    ]
    for dim in DIMS.values():
        size = _SIZES.get(dim.name, str(len(labels(dim.name, 0))))
        values = dim.long_name + (f", {dim.units}" if dim.units and dim.units != "1" else "")
        if dim.name in ("state", "force", "pose"):
            values = f"`{' '.join(labels(dim.name, 0))}` (text)"
        lines.append(f"| `{dim.name}` | {size} | {values} |")
    lines += [
        "",
        "Arrays (attributes `long_name`, `units` and, along `state`, `force` or `pose`,",
        "`columns`: the labels and the units of the columns, comma-separated):",
        "",
        "| dataset | dimensions | shape | units | content |",
        "|---------|------------|-------|-------|---------|",
    ]
    for a in ARRAYS:
        dims = ", ".join(f"`{d}`" for d in a.dims)
        lines.append(f"| `{a.name}` | {dims} | {_shape(a.dims)} | {_units(a)} | {a.long_name} |")
    return "\n".join([*lines, "", END])


def updated(text: str) -> str:
    """The document ``text`` with its generated part replaced.

    Raises
    ------
    ValueError
        If the markers are missing.
    """
    start, stop = text.find(BEGIN), text.find(END)
    if start < 0 or stop < start:
        raise ValueError(f"the markers {BEGIN!r} and {END!r} are missing")
    return text[:start] + datasets_markdown() + text[stop + len(END) :]


def main(argv: list[str] | None = None) -> int:
    """Rewrite the generated part of the document, or with ``--check`` exit 1 if stale."""
    parser = argparse.ArgumentParser(prog="python -m auvdp_cli.store.reference")
    parser.add_argument("--check", action="store_true", help="exit 1 if the file differs")
    parser.add_argument("--path", type=Path, default=DOC_PATH, help=f"default: {DOC_PATH}")
    args = parser.parse_args(argv)
    path: Path = args.path
    text = path.read_text(encoding="utf-8")
    new = updated(text)
    if args.check:
        print(f"{path}: {'up to date' if new == text else 'stale'}", file=sys.stderr)
        return 0 if new == text else 1
    path.write_text(new, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
