"""The one description of an NMPC's problem: a multiple-shooting OCP stage by stage.

A controller describes its OCP by one *generic stage*, a *first stage* and a *terminal
cost* (:class:`StageOCP`), as CasADi SX functions of the stage's state x, decision z and
parameters (the sampling period, the weights, the gains and the force estimate among
them). Every solver is built from it:

- the C engine (:mod:`.engine`, the ``sqp`` and ``rti`` backends) evaluates
  :func:`compile_stages`: C code for these functions and their derivatives, generated
  once, compiled into the cache of :mod:`auvdp_cli.cache`, keyed by a hash that holds no horizon
  and no dt;
- IPOPT (:mod:`.ipopt`, the reference) solves :func:`transcription`, the NLP of a
  horizon N chained from the same stage functions.

The QP's Hessian is, per stage, the Hessian of the stage's Lagrangian with given
multipliers, made positive definite by :func:`convexified`; with zero multipliers it is
the Hessian of the cost, a weighted least-squares sum sum_k r_k^T W r_k: Gauss-Newton,
2 J^T W J with J the residual's Jacobian (exact for the paper's cost, whose residuals
are linear in the stage's variables without a force estimate).

Rows of the generic stage marked ``soft`` (those that a linearization can make
infeasible, such as (19d) at k >= 1) may be softened by the engine's ``rti`` with an
exact L1 penalty; the NLP as written keeps them hard. The decision vector of a horizon
is ordered ``[z_0, x_1, z_1, ..., x_{N-1}, z_{N-1}, x_N]`` (x_0 is the measured state, a
parameter).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from auvdp_cli import cache


@dataclass(frozen=True)
class StageOCP:
    """min sum_k r_k^T W r_k + r_N^T W_N r_N over a horizon, stage by stage.

    Attributes
    ----------
    name : str
        Prefix of the compiled functions (the controller kind).
    first, stage : casadi.Function
        ``(x, z, par) -> (x_next, r, W, g)``: the next state, the cost residual and its
        weight, and the path rows g, of the first stage (x the measured state) and of
        every later one.
    terminal : casadi.Function
        ``(x, par) -> (r, W)``: the terminal cost's residual and weight.
    lbz, ubz : ndarray
        Bounds of every stage's decision z.
    lbg0, ubg0, lbg, ubg : ndarray
        Bounds of the first stage's rows and of a generic stage's.
    soft : ndarray of bool
        Which rows of a generic stage are softened.
    initial : casadi.Function
        ``(p, theta) -> (x0, par)``: the measured state and the parameters of the stage
        functions from a step's parameters p and the controller's constants theta.
    theta : ndarray
        Those constants.
    """

    name: str
    first: ca.Function
    stage: ca.Function
    terminal: ca.Function
    lbz: np.ndarray
    ubz: np.ndarray
    lbg0: np.ndarray
    ubg0: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    soft: np.ndarray
    initial: ca.Function
    theta: np.ndarray

    @property
    def nx(self) -> int:
        """States per stage."""
        return int(self.stage.size1_in(0))

    @property
    def nz(self) -> int:
        """Decision inputs per stage (without the slacks)."""
        return int(self.stage.size1_in(1))

    @property
    def ns(self) -> int:
        """Slacks per generic stage."""
        return int(np.count_nonzero(self.soft))


@dataclass(frozen=True)
class StageCode:
    """The stage functions of a :class:`StageOCP` and their derivatives, compiled: the
    ``library`` and the name of each function in it, in the order of :data:`CODE_FIELDS`.

    Derivatives, over z for the first stage and over [x; z] for a generic one:
    ``first``: (x, z, par) -> (x_next, B, g, D, q, cost); ``stage``: (x, z, par) ->
    (x_next, A, B, g, C, D, q, cost); ``terminal``: (x, par) -> (q, cost). cost = r^T W r
    and q its gradient.

    Hessians of the stage's Lagrangian cost + lam_x^T x_next + lam_g^T g (with zero
    multipliers, the cost's: Gauss-Newton, W being constant), made positive definite by
    :func:`convexified` and exact: ``first_hessian`` and ``stage_hessian``: (x, z, par,
    lam_x, lam_g) -> (H, H_exact); ``terminal_hessian``: (x, par) -> (H, H_exact).

    Values only: ``first_values`` and ``stage_values``: (x, z, par) -> (x_next, g, cost);
    ``terminal_values``: (x, par) -> cost.

    The step's parameters: ``initial``, :attr:`StageOCP.initial` compiled, (p, theta) ->
    (x0, par), which the engine evaluates in the call that solves the step.
    """

    library: Path
    names: tuple[str, ...]


#: The stage functions of :class:`StageCode`, in the order of :func:`derivative_functions`
#: (and of the engine's function table).
CODE_FIELDS = (
    *(
        f"{kind}{part}"
        for part in ("", "_hessian", "_values")
        for kind in ("first", "stage", "terminal")
    ),
    "initial",
)


def derivative_functions(ocp: StageOCP) -> list[ca.Function]:
    """The functions of :class:`StageCode`, as SX, in the order of :data:`CODE_FIELDS`."""
    x = ca.SX.sym("x", ocp.nx)
    z = ca.SX.sym("z", ocp.nz)
    par = ca.SX.sym("par", ocp.first.size1_in(2))
    lam_x = ca.SX.sym("lam_x", ocp.nx)
    name = ocp.name

    def hessians(lagrangian: Any, v: Any) -> list[Any]:
        exact = ca.hessian(lagrangian, v)[0]
        return [convexified(exact), ca.densify(exact)]

    def gradient(cost: Any, v: Any) -> Any:
        return ca.densify(ca.gradient(cost, v))

    functions: dict[str, ca.Function] = {}
    for kind, stage in (("first", ocp.first), ("stage", ocp.stage)):
        xn, r, W, g = stage(x, z, par)
        lam_g = ca.SX.sym("lam_g", g.numel())
        v = z if kind == "first" else ca.vertcat(x, z)
        cost = ca.bilin(W, r, r)
        lagrangian = cost + ca.dot(lam_x, xn) + ca.dot(lam_g, g)
        wrt = (z,) if kind == "first" else (x, z)
        jac = [ca.densify(ca.jacobian(e, u)) for e in (xn, g) for u in wrt]
        half = len(wrt)
        outputs = [xn, *jac[:half], g, *jac[half:], gradient(cost, v), cost]
        functions[kind] = ca.Function(f"{name}_{kind}", [x, z, par], outputs)
        functions[f"{kind}_hessian"] = ca.Function(
            f"{name}_{kind}_hessian", [x, z, par, lam_x, lam_g], hessians(lagrangian, v)
        )
        functions[f"{kind}_values"] = ca.Function(
            f"{name}_{kind}_values", [x, z, par], [xn, g, cost]
        )
    r, W = ocp.terminal(x, par)
    cost = ca.bilin(W, r, r)
    functions["terminal"] = ca.Function(f"{name}_terminal", [x, par], [gradient(cost, x), cost])
    functions["terminal_hessian"] = ca.Function(
        f"{name}_terminal_hessian", [x, par], hessians(cost, x)
    )
    functions["terminal_values"] = ca.Function(f"{name}_terminal_values", [x, par], [cost])
    p, theta = (ca.SX.sym(n, ocp.initial.size1_in(i)) for i, n in enumerate(("p", "theta")))
    functions["initial"] = ca.Function(f"{name}_initial", [p, theta], ocp.initial.call([p, theta]))
    return [functions[f] for f in CODE_FIELDS]


def convexified(H: Any) -> Any:
    """L L^T of a modified Cholesky factorization of the symmetric part of H, each pivot
    d replaced by max(|d|, EIGEN_FLOOR (1 + |H_jj|)): positive definite, and H itself
    when its pivots are all larger (a symbolic, branch-free per-stage convexification,
    which the compiled stage code carries; no eigen-solver needed)."""
    n = H.size1()
    S = 0.5 * (H + H.T)
    L = [[ca.SX(0) for _ in range(n)] for _ in range(n)]
    for j in range(n):
        d = S[j, j] - sum((L[j][k] ** 2 for k in range(j)), ca.SX(0))
        root = ca.sqrt(ca.fmax(ca.fabs(d), EIGEN_FLOOR * (1 + ca.fabs(S[j, j]))))
        L[j][j] = root
        for i in range(j + 1, n):
            dot = sum((L[i][k] * L[j][k] for k in range(j)), ca.SX(0))
            L[i][j] = (S[i, j] - dot) / root
    factor = ca.vertcat(*[ca.horzcat(*row) for row in L]) if n else ca.SX(0, 0)
    return ca.densify(ca.mtimes(factor, factor.T))


def compile_stages(ocp: StageOCP) -> tuple[StageCode | None, str]:
    """The derivative functions compiled once, or None and why not (no compiler, the
    compiler's message). Cached by what they follow from, the stage functions and this
    module's code (neither N nor dt), so that they are derived only to be compiled."""
    given = cache.serialized([ocp.first, ocp.stage, ocp.terminal, ocp.initial], ocp.name)
    key = "\n".join([given, Path(__file__).read_text(encoding="utf-8")])

    def source() -> str:
        return cache.source_of(derivative_functions(ocp))

    path, problem = cache.library_of(key, source, f"stages-{ocp.name}")
    if path is None:
        return None, problem
    return StageCode(path, tuple(f"{ocp.name}_{field}" for field in CODE_FIELDS)), ""


#: The smallest pivot of a stage's Hessian block in the QP, relative to 1 + |H_jj|.
EIGEN_FLOOR = 1e-8
#: The slacks' weight in the QP's Hessian: keeps it positive definite, tiny against the
#: penalty (the NLP's cost has none).
SLACK_REGULARIZATION = 1e-6


@dataclass(frozen=True)
class Transcription:
    """The NLP of a horizon N chained from a :class:`StageOCP`'s stage functions: min
    f(w, p) s.t. lbw <= w <= ubw, lbg <= g(w, p) <= ubg, with w ordered as the engine's
    iterate and p a step's parameters (the measured state, the force estimate, the
    previous force); the controller's constants are in it.

    ``nlp`` is CasADi's ``{"x": w, "p": p, "f": f, "g": g}`` (SX), its rows ordered
    ``[x_1 - F_0, g_0, x_2 - F_1, g_1, ...]``; every row hard, the soft ones included.
    """

    nlp: dict[str, Any]
    lbw: np.ndarray
    ubw: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray


def transcription(ocp: StageOCP, N: int) -> Transcription:
    """The NLP of horizon N, for IPOPT (see :class:`Transcription`)."""
    nx, nz = ocp.nx, ocp.nz
    w = ca.SX.sym("w", nz + (N - 1) * (nx + nz) + nx)
    p = ca.SX.sym("p", ocp.initial.size1_in(0))
    x, par = ocp.initial(p, ca.DM(ocp.theta))
    rows, lbg, ubg, cost = [], [], [], ca.SX(0)
    for k in range(N):
        start = 0 if k == 0 else nz + (k - 1) * (nx + nz) + nx
        stage, lower, upper = (
            (ocp.first, ocp.lbg0, ocp.ubg0) if k == 0 else (ocp.stage, ocp.lbg, ocp.ubg)
        )
        x_next, r, W, g = stage(x, w[start : start + nz], par)
        x = w[start + nz : start + nz + nx]
        rows += [x - x_next, g]
        lbg += [np.zeros(nx), lower]
        ubg += [np.zeros(nx), upper]
        cost += ca.bilin(W, r, r)
    r, W = ocp.terminal(x, par)
    free = np.full(nx, np.inf)
    lbw = np.concatenate([ocp.lbz, *[np.concatenate([-free, ocp.lbz])] * (N - 1), -free])
    ubw = np.concatenate([ocp.ubz, *[np.concatenate([free, ocp.ubz])] * (N - 1), free])
    nlp = {"x": w, "p": p, "f": cost + ca.bilin(W, r, r), "g": ca.vertcat(*rows)}
    return Transcription(nlp, lbw, ubw, np.concatenate(lbg), np.concatenate(ubg))
