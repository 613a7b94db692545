"""How the commands read on the terminal: click's plain help (no rich markup: help texts
are printed as written, ``[default: ...]`` and ``KEY=a:b:step`` included), metavars in
place of Typer's ``<type>`` tags, and the parameters the commands share."""

from __future__ import annotations

from typing import Annotated, Any, Optional

import typer
from typer.core import TyperCommand

from auvdp_cli.cli.shipped import complete


def group(name: str, **settings: Any) -> typer.Typer:
    """A command group with plain help (no rich markup) and -h as well as --help."""
    return typer.Typer(
        name=name,
        context_settings={"help_option_names": ["-h", "--help"]},
        rich_markup_mode=None,
        **settings,
    )


class Command(TyperCommand):
    """A Typer command whose help shows each argument by its metavar alone, in the usage
    line as ``CONFIG`` (required) or ``[PATH]`` (optional), as click and POSIX write them."""

    def collect_usage_pieces(self, ctx: Any) -> list[str]:
        pieces = [self.options_metavar] if self.options_metavar else []
        for param in self.get_params(ctx):
            if param.param_type_name == "argument":
                name = _name(param)
                pieces.append(name if param.required else f"[{name}]")
            else:
                pieces.extend(param.get_usage_pieces(ctx))
        return pieces

    def format_options(self, ctx: Any, formatter: Any) -> None:
        arguments, options = [], []
        for param in self.get_params(ctx):
            record = param.get_help_record(ctx)
            if record is None:
                continue
            if param.param_type_name == "argument":  # the name, without Typer's <type> tag
                arguments.append((_name(param), record[1]))
            else:
                options.append(record)
        for title, rows in (("Arguments", arguments), ("Options", options)):
            if rows:
                with formatter.section(title):
                    formatter.write_dl(rows)


def _name(argument: Any) -> str:
    return str(argument.metavar or (argument.name or "").upper())


ConfigArg = Annotated[
    str,
    typer.Argument(
        metavar="CONFIG",
        help="A scenario YAML file, or the name of a shipped one (auvdp configs lists them), "
        "e.g. configs/paper.yaml or paper.",
        autocompletion=complete,
        show_default=False,
    ),
]
SetOpt = Annotated[
    Optional[list[str]],
    typer.Option(
        "--set",
        "-s",
        metavar="KEY=VALUE",
        help="Override a key by dotted path, the value read as YAML (repeatable).",
        show_default=False,
    ),
]
OnlyOpt = Annotated[
    Optional[list[str]],
    typer.Option(
        "--only",
        metavar="NAME",
        help="Run only this controller entry (repeatable).",
        show_default=False,
    ),
]
PlotsOpt = Annotated[bool, typer.Option("--plots/--no-plots", help="Draw the figures.")]
FormatOpt = Annotated[
    Optional[list[str]],
    typer.Option(
        "--format",
        metavar="FORMATS",
        help="Figure file formats: png, pdf, svg; comma-separated or repeated.",
        show_default="png",
    ),
]
DpiOpt = Annotated[
    Optional[int],
    typer.Option(
        "--dpi",
        metavar="N",
        help="Resolution of PNG figures, dots per inch.",
        show_default="150; 300 for the paper styles",
    ),
]
StyleOpt = Annotated[
    str,
    typer.Option(
        "--style",
        metavar="STYLE",
        help="Figure look: default, paper (3.5 in, one column) or paper-wide (7 in).",
    ),
]
LabelOpt = Annotated[
    Optional[list[str]],
    typer.Option(
        "--label",
        metavar="KEY=TEXT",
        help="Axis label of a swept key in the sweep figures, e.g. "
        "'limits.du_max=du_max (N)' (repeatable); default: the schema's, e.g. Δu_max [N].",
        show_default=False,
    ),
]
TickFormatOpt = Annotated[
    Optional[str],
    typer.Option(
        "--tick-format",
        metavar="SPEC",
        help="Format spec of the swept values' ticks in the sweep figures, e.g. .1f or .3g.",
        show_default="4 significant digits",
    ),
]
QuietOpt = Annotated[
    bool, typer.Option("--quiet", "-q", help="Print only warnings and errors (on stderr).")
]
VerboseOpt = Annotated[
    bool,
    typer.Option(
        "--verbose", "-v", help="Also print the wall time of each phase of the command (stderr)."
    ),
]
JsonOpt = Annotated[
    bool,
    typer.Option(
        "--json",
        help="Print the summary as one JSON document on stdout (NaN as null); everything "
        "else goes to stderr.",
    ),
]
