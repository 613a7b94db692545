"""The acados peer of ``auvdp bench``: the NMPCs' OCPs solved by acados, in a process and a
virtual environment of their own (``make acados`` creates ``.venv-acados``).

Only :mod:`.__main__` and :mod:`.ocp` import acados, and only the peer's process imports
them; the core's process talks to it through :mod:`auvdp_cli.bench.peer`.
"""
