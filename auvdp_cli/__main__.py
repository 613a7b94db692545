"""``python -m auvdp_cli``: the ``auvdp`` command."""

from auvdp_cli.cli import app

app(prog_name="auvdp")
