"""NLP backends of the NMPCs: SQP with HPIPM (the default), the real-time iteration, and
IPOPT (the reference).

A controller transcribes its NLP once into a :class:`Problem` (variables and constraints
ordered stage by stage) and asks :func:`make_solver` for a :class:`Solver`. Backends:

``sqp``
    CasADi's ``sqpmethod`` with the exact Hessian of the Lagrangian and HPIPM, a
    Riccati-based interior-point QP solver (linear in the horizon), for the subproblems,
    on the scaled NLP. Warm-started, it converges in one to three iterations. The exact
    Hessian can be indefinite (then a QP may have no minimizer HPIPM finds): a step the SQP
    does not finish within ``max_iter`` iterations is solved again by IPOPT on the same
    scaled NLP, from the same start, before the controller falls back to the auxiliary law.
``rti``
    The real-time iteration of :mod:`.iteration`: one Gauss-Newton QP a sample (or
    ``max_iter`` of them) from the shifted previous solution, solved by HPIPM, built from
    the stage-wise description of the scaled NLP (:mod:`.stagewise`), whose compiled code
    depends on neither the horizon nor dt. The first stage's constraints are checked
    exactly before a step is applied (a first stage that misses them is projected onto
    them); a QP that fails outright falls back to h(x), with no rescue.
``ipopt``
    IPOPT on the NLP as written (the first implementation's formulation).

``sqp`` evaluates the NLP's functions as C code compiled with the system compiler once
per problem and cached on disk (:func:`cache_dir`), keyed by a hash of the generated
source: a second build of the same problem, in this process or another, loads the cached
library (:mod:`.cache`); that code is the whole horizon unrolled, so it grows with N.
Without a working C compiler it runs in CasADi's virtual machine.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from auvdp_cli.control.nlp import cache
from auvdp_cli.control.nlp.cache import COMPILER, cache_dir, compiled_libraries
from auvdp_cli.control.nlp.iteration import StagewiseSolver
from auvdp_cli.control.nlp.solution import Solution
from auvdp_cli.control.nlp.stagewise import StageOCP, compile_stages
from auvdp_cli.errors import SolverError

BACKENDS = ("sqp", "rti", "ipopt")
STAGEWISE = ("rti",)  # the backends on the stage-wise engine (.stagewise)
DEFAULT_BACKEND = "sqp"

_IPOPT: dict[str, object] = {
    "print_level": 0,
    "sb": "yes",
    "max_iter": 200,
    "bound_relax_factor": 0.0,  # bounds (4c)/(19c) held exactly, not within 1e-8
    "warm_start_init_point": "yes",
}

_SQP: dict[str, object] = {
    "max_iter": 6,  # warm-started, it converges in 1 to 3; beyond, IPOPT takes over
    "tol_pr": 1e-6,  # the scaled NLP: objective of order 1 to 100, inputs within [-1, 1]
    "tol_du": 1e-6,
    "print_header": False,
    "print_iteration": False,
    "print_status": False,
}
# HPIPM aims at residuals 1e-8, below the SQP tolerances (its defaults are too loose for
# the multipliers); the SQP iteration checks the NLP's own optimality either way.
_HPIPM: dict[str, object] = {
    "mode": "speed",
    "iter_max": 30,
    "res_g_max": 1e-8,
    "res_b_max": 1e-8,
    "res_d_max": 1e-8,
    "res_m_max": 1e-8,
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
    """A chain of CasADi NLP solvers for one :class:`Problem`; the first success wins.

    The solver keeps its warm start: after a success, the primal-dual solution shifted by
    one stage (the last stage repeated); after a failure or :meth:`reset`, none, and the
    next solve needs an initial guess. The warm start stays in CasADi's matrices between
    steps, since every numpy conversion costs about as much as a small solve's iteration.

    When the first solver fails twice in a row, the next solves skip it (1, then 2, 4, ...
    up to :attr:`MAX_SKIP` of them while it keeps failing): a hard stretch, such as the
    first seconds of a long horizon, then costs the second solver only. A single failure
    skips nothing, since the warm start the rescue leaves usually lets the first solver
    succeed on the next step.

    Attributes
    ----------
    backend : str
        The backend name.
    chain : list of (str, casadi.Function)
        The solvers tried in order, with their names.
    rescues : int
        Solves that a later solver of the chain completed.
    """

    MAX_SKIP = 32

    def __init__(self, backend: str, problem: Problem, chain: list[tuple[str, ca.Function]]):
        self.backend = backend
        self.chain = chain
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
        self._skip = 0  # solves left that start at the second solver
        self._backoff = 0  # the next skip length after a failure of the first

    @property
    def warm(self) -> bool:
        """Whether the next solve starts from the previous solution."""
        return bool(self._start)

    def reset(self) -> None:
        """Forget the warm start (the back-off from the first solver stays)."""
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
        first = 1 if self._skip > 0 else 0
        self._skip = max(0, self._skip - 1)
        statuses, iterations = [], 0
        for i, (name, function) in enumerate(self.chain[first:], start=first):
            result = function.call(args)
            success, its, status = _outcome(function.stats())
            x = np.array(result["x"].nonzeros())
            success = success and bool(np.all(np.isfinite(x)))
            iterations += its
            statuses.append(f"{name}: {status}" if len(self.chain) > 1 else status)
            if i == 0:
                self._after_first(success)
            if success:
                self.rescues += i > 0
                z, lam_x = self._shift(result["x"], result["lam_x"])
                self._start = {"x0": z, "lam_x0": lam_x, "lam_g0": result["lam_g"]}
                return Solution(x, True, iterations, "; ".join(statuses), name, i > 0)
        self.reset()
        return Solution(np.full(x.size, np.nan), False, iterations, "; ".join(statuses))

    def _after_first(self, success: bool) -> None:
        """Back off from the first solver after two failures in a row, doubling while it
        keeps failing."""
        if len(self.chain) == 1:
            return
        if success:
            self._backoff = 0
        else:
            self._skip = self._backoff
            self._backoff = min(max(1, 2 * self._backoff), self.MAX_SKIP)


def _outcome(stats: Mapping[str, Any]) -> tuple[bool, int, str]:
    """(success, iterations, status) from a CasADi solver's stats.

    ``success`` is the flag to trust: when its QP fails, ``sqpmethod`` reports
    ``success=False`` but leaves ``return_status`` at the previous solve's value, so the
    unified status is shown instead in that case.
    """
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
        A stage-wise NLP (IPOPT's, and the rescue's of ``sqp``).
    options : mapping
        Options of the backend's own solver: ``sqpmethod`` options, IPOPT options, or
        those of :mod:`.iteration` for ``rti``; ``max_iter`` also bounds the rescue of
        ``sqp``.
    stages : StageOCP, optional
        The same NLP stage by stage, which ``rti`` needs.

    Raises
    ------
    SolverError
        If the backend is unknown or CasADi refuses the problem or an option.
    """
    options = dict(options)
    try:
        if backend == "ipopt":
            opts: dict[str, Any] = {"print_time": False, "ipopt": {**_IPOPT, **options}}
            return Solver(
                backend, problem, [("ipopt", ca.nlpsol(name, "ipopt", problem.nlp, opts))]
            )
        if backend == "sqp":
            sqp = _nlpsol(name, "sqpmethod", problem, _sqp_options(problem, options))
            cap = {"max_iter": options["max_iter"]} if "max_iter" in options else {}
            rescue_opts = {"print_time": False, "ipopt": {**_IPOPT, **cap}}
            rescue = _nlpsol(f"{name}_rescue", "ipopt", problem, rescue_opts)
            return Solver(backend, problem, [("sqp", sqp), ("ipopt", rescue)])
        if backend == "rti":
            if stages is None:
                raise SolverError(f"controller {name!r}: the rti backend needs the stages")
            code = compile_stages(stages)
            return StagewiseSolver(stages, code, problem.stages.N, options)
    except (RuntimeError, ValueError) as exc:
        raise SolverError(
            f"controller {name!r}: cannot build the {backend} solver: {exc}"
        ) from None
    raise SolverError(f"unknown NLP backend {backend!r}; known: {', '.join(BACKENDS)}")


def _sqp_options(problem: Problem, options: Mapping[str, object]) -> dict[str, Any]:
    hpipm = {"error_on_fail": False, **problem.stages.options(), "hpipm": dict(_HPIPM)}
    return {"print_time": False, "qpsol": "hpipm", "qpsol_options": hpipm, **_SQP, **options}


# --- compiled functions, cached ------------------------------------------------------


def _nlpsol(name: str, plugin: str, problem: Problem, opts: dict[str, Any]) -> ca.Function:
    """``nlpsol`` whose NLP functions are compiled C, built once per problem and cached."""
    solver = ca.nlpsol(name, plugin, problem.nlp, opts)
    library = _library(solver, plugin)
    return solver if library is None else ca.nlpsol(name, plugin, str(library), opts)


def _source(solver: ca.Function) -> str:
    """C source of the solver's NLP functions (what ``generate_dependencies`` writes)."""
    generator = ca.CodeGenerator("auvdp_nlp", {"with_header": False})
    generator.add(solver.oracle())
    for function in solver.get_function():
        generator.add(solver.get_function(function))
    return str(generator.dump())


def _library(solver: ca.Function, plugin: str) -> Path | None:
    """The compiled library of the solver's NLP functions, from the cache or compiled now;
    None (with a warning) when there is no working compiler."""
    library, problem = cache.library(_source(solver), plugin)
    if library is None:
        warnings.warn(f"{problem}: the {plugin} solver runs uncompiled (slower)", stacklevel=4)
    return library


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
