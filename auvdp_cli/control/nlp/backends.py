"""NLP backends of the NMPCs: SQP with HPIPM (the default), the real-time iteration, and
IPOPT (the reference).

A controller transcribes its NLP once into a :class:`Problem` (variables and constraints
ordered stage by stage, for IPOPT) and describes it stage by stage (a
:class:`.stagewise.StageOCP`, for the other two), and asks :func:`make_solver` for a
solver. Backends:

``sqp``
    CasADi's ``sqpmethod`` with the exact Hessian of the Lagrangian and HPIPM, a
    Riccati-based interior-point QP solver (linear in the horizon), for the subproblems,
    on the scaled NLP assembled around compiled stage code (:mod:`.sqp`). Warm-started, it
    converges in one to three iterations; a step it does not finish within ``max_iter`` is
    applied when its first stage holds the first stage's constraints exactly (or projected
    onto them), with no rescue solver.
``rti``
    The real-time iteration of :mod:`.iteration`: one Gauss-Newton QP a sample (or
    ``max_iter`` of them) from the shifted previous solution, solved by HPIPM, on the same
    stage-wise NLP with the rows that a linearization can make infeasible softened. The
    first stage's constraints are checked exactly before a step is applied (a first stage
    that misses them is projected onto them); a QP that fails outright falls back to h(x).
``ipopt``
    IPOPT on the NLP as written (the first implementation's formulation).

``sqp`` and ``rti`` evaluate C code compiled with the system compiler: the stage
functions and their derivatives, once per controller kind and cached on disk
(:func:`cache_dir`), keyed by a hash of the generated source, which depends on neither
the horizon nor dt (:mod:`.stagewise`); a second horizon, sampling period or sweep point
compiles nothing. Their iteration runs in C (:mod:`.driver`: one call a sample loops over
the stages, fills HPIPM's QP and solves it), compiled once for every controller. Without a
working C compiler (or with ``AUVDP_DRIVER=0``) the Python loops of :mod:`.iteration` and
:mod:`.sqp` run the same NLP instead, the stage functions in CasADi's virtual machine.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from auvdp_cli.control.nlp import driver
from auvdp_cli.control.nlp.cache import COMPILER, cache_dir, compiled_libraries
from auvdp_cli.control.nlp.iteration import StagewiseSolver
from auvdp_cli.control.nlp.solution import Solution
from auvdp_cli.control.nlp.sqp import SQPSolver
from auvdp_cli.control.nlp.stagewise import StageOCP, compile_stages
from auvdp_cli.errors import SolverError

BACKENDS = ("sqp", "rti", "ipopt")
STAGEWISE = ("sqp", "rti")  # the backends on the stage-wise engine (.stagewise)
DEFAULT_BACKEND = "sqp"

_IPOPT: dict[str, object] = {
    "print_level": 0,
    "sb": "yes",
    "max_iter": 200,
    "bound_relax_factor": 0.0,  # bounds (4c)/(19c) held exactly, not within 1e-8
    "warm_start_init_point": "yes",
}


@dataclass(frozen=True)
class Stages:
    """Stage structure of a multiple-shooting OCP, as HPIPM reads it.

    Variables are ordered ``[x_0, u_0, x_1, u_1, ..., x_N, u_N]`` with ``nx[k]`` states and
    ``nu[k]`` inputs at stage k; constraints ``[x_1 - F_0, path_0, x_2 - F_1, path_1, ...,
    path_N]`` with ``ng[k]`` path rows at stage k, each depending on stage k only.
    """

    nx: tuple[int, ...]
    nu: tuple[int, ...]
    ng: tuple[int, ...]

    @property
    def N(self) -> int:
        """Number of intervals."""
        return len(self.nx) - 1

    def options(self) -> dict[str, Any]:
        """The ``N``, ``nx``, ``nu``, ``ng`` options of CasADi's HPIPM plugin."""
        return {"N": self.N, "nx": list(self.nx), "nu": list(self.nu), "ng": list(self.ng)}


@dataclass(frozen=True)
class Problem:
    """min f(z, p) s.t. lbx <= z <= ubx, lbg <= g(z, p) <= ubg, with p = [x(t), theta].

    Attributes
    ----------
    nlp : dict
        CasADi NLP ``{"x": z, "p": p, "f": f, "g": g}`` (SX or MX).
    lbx, ubx, lbg, ubg : ndarray
        Bounds of the decision vector z and of the constraints g.
    stages : Stages
        The stage layout of z and g.
    theta : ndarray
        Values of the parameters after the measured state (weights, scales); may be empty.
    scale : ndarray
        Physical value of each decision variable per unit of z (ones when unscaled).
    """

    nlp: dict[str, Any]
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    stages: Stages
    theta: np.ndarray
    scale: np.ndarray


class Solver:
    """A CasADi NLP solver for one :class:`Problem` (the ``ipopt`` backend).

    The solver keeps its warm start: after a success, the primal-dual solution shifted by
    one stage (the last stage repeated); after a failure or :meth:`reset`, none, and the
    next solve needs an initial guess. The warm start stays in CasADi's matrices between
    steps, since every numpy conversion costs about as much as a small solve's iteration.

    Attributes
    ----------
    backend : str
        The backend name.
    function : casadi.Function
        The nlpsol.
    rescues : int
        Always 0: there is no rescue solver.
    """

    def __init__(self, backend: str, problem: Problem, function: ca.Function):
        self.backend = backend
        self.function = function
        self.rescues = 0
        self._theta = np.asarray(problem.theta, dtype=float)
        self._bounds = {
            "lbx": ca.DM(problem.lbx),
            "ubx": ca.DM(problem.ubx),
            "lbg": ca.DM(problem.lbg),
            "ubg": ca.DM(problem.ubg),
        }
        stage = problem.stages.nu[0] + problem.stages.nx[1]
        z = ca.SX.sym("z", problem.lbx.size)
        lam = ca.SX.sym("lam", problem.lbx.size)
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
        """Solve with the step's parameters p (the measured state, the force estimate),
        from the warm start or else from ``guess``."""
        if not self._start:
            if guess is None:
                raise ValueError("no warm start: an initial guess is needed")
            self._start = {"x0": ca.DM(guess)}
        args: dict[str, Any] = {**self._start, **self._bounds}
        args["p"] = np.concatenate([p, self._theta])
        result = self.function.call(args)
        success, iterations, status = _outcome(self.function.stats())
        x = np.array(result["x"].nonzeros())
        if success and np.all(np.isfinite(x)):
            z, lam_x = self._shift(result["x"], result["lam_x"])
            self._start = {"x0": z, "lam_x0": lam_x, "lam_g0": result["lam_g"]}
            return Solution(x, True, iterations, status, self.backend)
        self.reset()
        return Solution(np.full(x.size, np.nan), False, iterations, status)


def _outcome(stats: Mapping[str, Any]) -> tuple[bool, int, str]:
    """(success, iterations, status) from a CasADi solver's stats (the unified status when
    the solver's own is empty or claims success on a failure)."""
    success = bool(stats.get("success", False))
    status = str(stats.get("return_status", ""))
    if not success and status in ("", "Solve_Succeeded"):
        status = str(stats.get("unified_return_status", "failed"))
    return success, int(stats.get("iter_count", 0)), status


# --- building ------------------------------------------------------------------------


def make_solver(
    backend: str,
    name: str,
    problem: Problem,
    options: Mapping[str, object],
    stages: StageOCP | None = None,
) -> Solver | StagewiseSolver:
    """The backend's solver of ``problem``.

    Parameters
    ----------
    backend : {"sqp", "rti", "ipopt"}
    name : str
        Name of the CasADi functions.
    problem : Problem
        The NLP as transcribed (IPOPT's).
    options : mapping
        Options of the backend's own solver: IPOPT options, or those of :mod:`.sqp` and
        :mod:`.iteration`.
    stages : StageOCP, optional
        The same NLP stage by stage, which ``sqp`` and ``rti`` need.

    Raises
    ------
    SolverError
        If the backend is unknown or CasADi refuses the problem or an option.
    """
    options = dict(options)
    try:
        if backend == "ipopt":
            opts: dict[str, Any] = {"print_time": False, "ipopt": {**_IPOPT, **options}}
            return Solver(backend, problem, ca.nlpsol(name, "ipopt", problem.nlp, opts))
        if backend in STAGEWISE:
            if stages is None:
                raise SolverError(f"controller {name!r}: the {backend} backend needs the stages")
            code = compile_stages(stages)
            N = problem.stages.N
            compiled = driver.make(backend, stages, code, N, options)
            if compiled is not None:
                return compiled
            kind = SQPSolver if backend == "sqp" else StagewiseSolver
            return kind(stages, code, N, options)
    except (RuntimeError, ValueError) as exc:
        raise SolverError(
            f"controller {name!r}: cannot build the {backend} solver: {exc}"
        ) from None
    raise SolverError(f"unknown NLP backend {backend!r}; known: {', '.join(BACKENDS)}")


__all__ = [
    "BACKENDS",
    "COMPILER",
    "DEFAULT_BACKEND",
    "STAGEWISE",
    "Problem",
    "Solution",
    "Solver",
    "Stages",
    "cache_dir",
    "compiled_libraries",
    "make_solver",
]
