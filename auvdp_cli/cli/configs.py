"""``auvdp configs``: the shipped scenarios (:mod:`auvdp_cli.cli.shipped`), listed, or one
copied out to edit."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from auvdp_cli.cli.command import Command, group
from auvdp_cli.cli.output import reported
from auvdp_cli.cli.shipped import complete, description, shipped, unknown
from auvdp_cli.errors import AuvdpError

app = group(
    "configs",
    short_help="List the shipped scenarios, or copy one out to edit.",
    invoke_without_command=True,
)


@app.callback()
def list_configs(ctx: typer.Context) -> None:
    """List the shipped scenarios, one line each: the name (which run, sweep, check and
    bench take in place of a path) and what it is."""
    if ctx.invoked_subcommand is not None:
        return
    known = shipped()
    width = max(map(len, known), default=0)
    for name, path in known.items():
        typer.echo(f"{name:<{width}}  {description(path)}".rstrip())


@app.command(cls=Command)
def copy(
    name: Annotated[
        str,
        typer.Argument(
            metavar="NAME",
            help="A shipped scenario (auvdp configs lists them).",
            autocompletion=complete,
            show_default=False,
        ),
    ],
    dest: Annotated[
        Optional[Path],
        typer.Argument(
            metavar="DEST",
            help="The file to write, or a folder to write NAME.yaml into; - for stdout.",
            show_default="./NAME.yaml",
        ),
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite DEST if it exists.")] = False,
) -> None:
    """Write a shipped scenario out to a file to edit, comments included."""
    with reported():
        known = shipped()
        if name not in known:
            raise AuvdpError(f"{name}: no shipped scenario of that name{unknown(name, known)}")
        text = known[name].read_text(encoding="utf-8")
        if dest is not None and str(dest) == "-":
            sys.stdout.write(text)
            return
        target = _target(dest, f"{name}.yaml")
        if target.exists() and not force:
            raise AuvdpError(f"{target}: exists; pass --force to overwrite it")
        from auvdp_cli.atomic import write_text

        try:
            write_text(target, text)
        except OSError as exc:
            raise AuvdpError(f"{target}: cannot write it: {exc.strerror or exc}") from None
        typer.echo(f"wrote {target}")


def _target(dest: Path | None, filename: str) -> Path:
    """Where ``copy`` writes: DEST, DEST/filename for a folder, ./filename by default."""
    if dest is None:
        return Path(filename)
    if dest.is_dir():
        return dest / filename
    if not dest.parent.is_dir():
        raise AuvdpError(f"{dest}: no folder {dest.parent} to write it in")
    return dest


@app.command(cls=Command)
def keys(
    kind: Annotated[
        Optional[str],
        typer.Argument(
            metavar="KIND",
            help="An installed kind's name or module:Class; none: list the installed kinds.",
            show_default=False,
        ),
    ] = None,
) -> None:
    """The keys of a controller kind's scenario entry, with their types, defaults and
    meanings (a plug-in's as the built-in ones'); without KIND, the installed kinds."""
    with reported():
        from auvdp_cli.scenario import kinds
        from auvdp_cli.scenario.reference import kind_keys

        if kind is not None:
            try:
                typer.echo(kind_keys(kind).rstrip())
            except kinds.KindError as exc:
                raise AuvdpError(str(exc)) from None
            return
        names = kinds.names()
        width = max(map(len, names), default=0)
        for name in names:
            try:
                origin = kinds.origin(kinds.resolve(name))
            except kinds.KindError as exc:  # an installed entry point that is broken
                typer.echo(f"{name:<{width}}  ({exc})")
                continue
            where = f"{origin['module']}:{origin['class']}"
            version = f" {origin['version']}" if origin["version"] else ""
            typer.echo(f"{name:<{width}}  {where}{version}")
