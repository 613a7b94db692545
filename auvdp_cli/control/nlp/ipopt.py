"""The ``ipopt`` backend, the reference: IPOPT on the NLP that :func:`.ocp.transcription`
chains from the same stage functions as the C engine's, every row hard.

The solver keeps its warm start: after a success, the primal solution and the bounds'
multipliers shifted by one stage (the last stage repeated), the rows' multipliers as they
are; after a failure or :meth:`IpoptSolver.reset`, none, and the next solve needs an
initial guess. The warm start stays in CasADi's matrices between steps, since every numpy
conversion costs about as much as a small solve's iteration.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import casadi as ca
import numpy as np

from auvdp_cli.control.nlp.ocp import StageOCP, transcription
from auvdp_cli.control.nlp.solution import Solution

#: IPOPT's options, before a scenario's ``solver_options``
IPOPT: dict[str, object] = {
    "print_level": 0,
    "sb": "yes",
    "max_iter": 200,
    # the scaled NLP's cost is of order one: with IPOPT's default 1e-8 the paper scenario's
    # closed loop (inmpc, other gains) ended 6e-3 rad/s off the one of 1e-12, with 1e-10
    # within 5e-4, as close as sqp's (tests/test_backends.py)
    "tol": 1e-10,
    "bound_relax_factor": 0.0,  # bounds held exactly, not within 1e-8
    "warm_start_init_point": "yes",
}


class IpoptSolver:
    """IPOPT on one controller's NLP of horizon N (see the module docstring)."""

    backend = "ipopt"

    def __init__(self, name: str, ocp: StageOCP, N: int, options: Mapping[str, object]):
        nlp = transcription(ocp, N)
        opts: dict[str, Any] = {"print_time": False, "ipopt": {**IPOPT, **options}}
        self.function = ca.nlpsol(name, "ipopt", nlp.nlp, opts)
        self._bounds = {
            "lbx": ca.DM(nlp.lbw),
            "ubx": ca.DM(nlp.ubw),
            "lbg": ca.DM(nlp.lbg),
            "ubg": ca.DM(nlp.ubg),
        }
        stage = ocp.nz + ocp.nx
        z, lam = ca.SX.sym("z", nlp.lbw.size), ca.SX.sym("lam", nlp.lbw.size)
        shifted = [ca.vertcat(v[stage:], v[-stage:]) for v in (z, lam)]
        self._shift = ca.Function("shift", [z, lam], shifted)
        self._start: dict[str, ca.DM] = {}

    @property
    def warm(self) -> bool:
        """Whether the next solve starts from the previous solution."""
        return bool(self._start)

    def reset(self) -> None:
        """Forget the warm start."""
        self._start = {}

    def solve(self, p: np.ndarray, guess: np.ndarray | None = None) -> Solution:
        """Solve with the step's parameters p, from the warm start or else from ``guess``."""
        if not self._start:
            if guess is None:
                raise ValueError("no warm start: an initial guess is needed")
            self._start = {"x0": ca.DM(guess)}
        result = self.function.call({**self._start, **self._bounds, "p": ca.DM(p)})
        stats = self.function.stats()
        success = bool(stats.get("success", False))
        status = str(stats.get("return_status", ""))
        if not success and status in ("", "Solve_Succeeded"):
            status = str(stats.get("unified_return_status", "failed"))
        iterations = int(stats.get("iter_count", 0))
        x = np.array(result["x"].nonzeros())
        if success and np.all(np.isfinite(x)):
            z, lam_x = self._shift(result["x"], result["lam_x"])
            self._start = {"x0": z, "lam_x0": lam_x, "lam_g0": result["lam_g"]}
            return Solution(x, True, iterations, status, self.backend)
        self.reset()
        return Solution(np.full(x.size, np.nan), False, iterations, status)
