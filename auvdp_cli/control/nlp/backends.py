"""The NLP backends of the NMPCs, all built from one :class:`.ocp.StageOCP`: ``sqp`` (the
default: SQP with the exact Hessian and HPIPM) and ``rti`` (the real-time iteration), both
on the C engine of :mod:`.engine`, and ``ipopt``, the reference (:mod:`.ipopt`). Without
a working C compiler there is no ``sqp`` or ``rti``: the controller runs ``ipopt``, with a
warning, and its steps report that backend. docs/explanation/solvers.md tells more.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Protocol

import numpy as np

from auvdp_cli.control.nlp import engine
from auvdp_cli.control.nlp.ipopt import IpoptSolver
from auvdp_cli.control.nlp.ocp import StageOCP
from auvdp_cli.control.nlp.solution import Solution
from auvdp_cli.errors import AuvdpWarning, SolverError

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
    """The backend's solver of the OCP over horizon N, its CasADi functions named ``name``;
    ``options`` IPOPT's, or those of :class:`.engine.SQPOptions` or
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
                f"{problem}: no C engine, so {name} runs ipopt, not {backend}",
                AuvdpWarning,
                stacklevel=2,
            )
            options = {}
        return IpoptSolver(name, ocp, N, options)
    except (RuntimeError, ValueError) as exc:
        raise SolverError(
            f"controller {name!r}: cannot build the {backend} solver: {exc}"
        ) from None
