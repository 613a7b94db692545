"""``python -m auvdp_cli``: the ``auvdp`` command."""

from auvdp_cli.cli.app import app

if __name__ == "__main__":  # not in the spawned workers of a sweep
    app(prog_name="auvdp")
