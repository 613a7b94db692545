"""The NLP backends of the NMPCs, all built from one :class:`.ocp.StageOCP`.

``sqp`` (the default)
    SQP with the exact Hessian of the Lagrangian and HPIPM, on the C engine
    (:mod:`.engine`). Warm-started, it converges in one to three iterations; a step it does
    not finish within ``max_iter`` is applied when its first stage holds the first stage's
    constraints exactly (or projected onto them).
``rti``
    The real-time iteration on the same engine: one Gauss-Newton QP a sample from the
    shifted previous solution, with the rows that a linearization can make infeasible
    softened, the first stage checked (and projected) as for ``sqp``.
``ipopt``
    IPOPT on the NLP chained from the same stage functions (:mod:`.ipopt`): the reference.

``sqp`` and ``rti`` evaluate C code compiled with the system compiler: the stage
functions and their derivatives, once per controller kind and cached on disk
(:func:`cache_dir`), keyed by a hash of the generated source, which depends on neither
the horizon nor dt; a second horizon, sampling period or sweep point compiles nothing.
The engine itself is compiled once for every controller. Without a working C compiler
there is no ``sqp`` or ``rti``: the controller runs ``ipopt`` instead, with a warning, and
its steps report the backend ``ipopt``.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Protocol

import numpy as np

from auvdp_cli.control.nlp import engine
from auvdp_cli.control.nlp.cache import COMPILER, cache_dir, compiled_libraries
from auvdp_cli.control.nlp.ipopt import IpoptSolver
from auvdp_cli.control.nlp.ocp import StageOCP
from auvdp_cli.control.nlp.solution import Solution
from auvdp_cli.errors import SolverError

BACKENDS = ("sqp", "rti", "ipopt")
DEFAULT_BACKEND = "sqp"


class NLPSolver(Protocol):
    """What every backend's solver is: stepped once a sample, warm-started in between."""

    backend: str

    @property
    def warm(self) -> bool:
        """Whether the next solve starts from the previous solution."""
        ...

    def reset(self) -> None:
        """Forget the warm start."""

    def solve(self, p: np.ndarray, guess: np.ndarray | None = None) -> Solution:
        """One sample at the step's parameters p (the measured state, the force estimate,
        the previous force), from the warm start or else from ``guess`` (the decision
        vector of :class:`.ocp.Transcription`)."""
        ...


def make_solver(
    backend: str, name: str, ocp: StageOCP, N: int, options: Mapping[str, object]
) -> NLPSolver:
    """The backend's solver of the OCP over horizon N.

    Parameters
    ----------
    backend : {"sqp", "rti", "ipopt"}
    name : str
        Name of the CasADi functions.
    ocp : StageOCP
        The problem, stage by stage.
    N : int
        The horizon.
    options : mapping
        The backend's options: IPOPT's, or those of :class:`.engine.SQPOptions` and
        :class:`.engine.RTIOptions`.

    Raises
    ------
    SolverError
        If the backend is unknown or CasADi refuses the problem or an option.
    """
    if backend not in BACKENDS:
        raise SolverError(f"unknown NLP backend {backend!r}; known: {', '.join(BACKENDS)}")
    try:
        if backend in engine.OPTIONS:
            built, problem = engine.make(ocp, N, engine.options_of(backend, options))
            if built is not None:
                return built
            warnings.warn(
                f"{problem}: no C engine, so {name} runs ipopt, not {backend}", stacklevel=2
            )
            options = {}
        return IpoptSolver(name, ocp, N, options)
    except (RuntimeError, ValueError) as exc:
        raise SolverError(
            f"controller {name!r}: cannot build the {backend} solver: {exc}"
        ) from None


__all__ = [
    "BACKENDS",
    "COMPILER",
    "DEFAULT_BACKEND",
    "NLPSolver",
    "Solution",
    "cache_dir",
    "compiled_libraries",
    "make_solver",
]
