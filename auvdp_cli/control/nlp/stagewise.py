"""Stage-wise QPs of multiple-shooting OCPs: compiled stage code that depends on neither the
horizon nor dt, and the QP of any horizon assembled around it for HPIPM.

A controller describes its OCP by one *generic stage*, a *first stage* and a *terminal
cost* (:class:`StageOCP`), as CasADi SX functions of the stage's state x, decision z and
parameters (the sampling period, the weights, the gains and the force estimate among
them). :func:`compile_stages` generates C code for these functions and their
derivatives once, compiles it into the cache of :mod:`.cache`, keyed by a hash that
holds no horizon and no dt, and loads it with ``casadi.external``. :class:`Horizon`
assembles the QP of a horizon N around them: ``Function.map`` over the N - 1 generic
stages (a Map of an external runs in CasADi's runtime: nothing new to compile), the
linearized dynamics in HPIPM's stage-wise structure.

The QP's Hessian is, per stage, the Hessian of the stage's Lagrangian with given
multipliers, made positive definite by :func:`convexified`; with zero multipliers it is
the Hessian of the cost, a weighted least-squares sum sum_k r_k^T W r_k: Gauss-Newton,
2 J^T W J with J the residual's Jacobian (exact for the paper's cost, whose residuals
are linear in the stage's variables without a force estimate). It is positive
semidefinite per stage and positive definite on the inputs whatever the iterate, so
HPIPM never sees an indefinite QP. The gradient is exact, so a fixed point of the
iteration is a KKT point of the NLP.

Rows of the generic stage marked ``soft`` (those that a linearization can make
infeasible, such as (19d) at k >= 1) are softened with an exact L1 penalty rho 1^T s,
s >= 0 a slack per row appended to the stage's decision: lb - s <= g <= ub + s. The first
stage's rows stay hard. Variables are ordered as HPIPM reads them, ``[z_0, x_1, z_1, s_1,
..., x_{N-1}, z_{N-1}, s_{N-1}, x_N]`` (x_0 is the measured state, a parameter).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from auvdp_cli.control.nlp import cache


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
    """The stage functions of a :class:`StageOCP` and their derivatives, compiled or in
    the VM, for the first stage, a generic stage and the terminal cost.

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

    ``library`` is the compiled file, None when they run uncompiled.
    """

    first: ca.Function
    stage: ca.Function
    terminal: ca.Function
    first_hessian: ca.Function
    stage_hessian: ca.Function
    terminal_hessian: ca.Function
    first_values: ca.Function
    stage_values: ca.Function
    terminal_values: ca.Function
    library: Any


#: The fields of :class:`StageCode` that are functions, in the order of
#: :func:`derivative_functions`.
CODE_FIELDS = (
    "first",
    "stage",
    "terminal",
    "first_hessian",
    "stage_hessian",
    "terminal_hessian",
    "first_values",
    "stage_values",
    "terminal_values",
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


def compile_stages(ocp: StageOCP) -> StageCode:
    """The derivative functions compiled once (cached by a hash of their C source, which
    holds neither N nor dt), or uncompiled with a warning when there is no compiler."""
    functions = derivative_functions(ocp)
    path, problem = cache.library(cache.source_of(functions), f"stages-{ocp.name}")
    if path is None:
        warnings.warn(f"{problem}: the stage functions run uncompiled (slower)", stacklevel=3)
        return StageCode(**dict(zip(CODE_FIELDS, functions, strict=True)), library=None)
    loaded = [ca.external(f.name(), str(path)) for f in functions]
    return StageCode(**dict(zip(CODE_FIELDS, loaded, strict=True)), library=path)


class Horizon:
    """The NLP and the QP of a horizon N around the stage code, and HPIPM to solve it.

    MX functions (CasADi's runtime, nothing compiled), each gathering the mapped stage
    outputs in one step per matrix (:class:`_Assembly`):

    - :attr:`assemble` ``(w, lam, x0, par) -> (H, g, A, lba, uba, lbx, ubx, cost,
      violation)``: the QP in the step dw from the iterate w with the rows' multipliers lam
      (those of the previous QP; zero for Gauss-Newton), the NLP's cost (with the L1
      penalty) and the L1 norm of its constraint violation at w;
    - :attr:`derivatives` ``(w, x0, par) -> (cost, q, g, A)``, :attr:`hessians` ``(w, lam,
      x0, par) -> (H, H_exact)`` (convexified and exact) and :attr:`values` ``(w, x0, par)
      -> (cost, g)``: the NLP itself, rows g within [:attr:`lbg`, :attr:`ubg`] (dynamics
      rows F - x_next), for :mod:`.sqp`.

    ``soften=False`` keeps every row hard (no slack), whatever ``StageOCP.soft`` says;
    ``qp_iter_max`` caps HPIPM's iterations a QP.
    """

    def __init__(
        self,
        ocp: StageOCP,
        code: StageCode,
        N: int,
        penalty: float,
        soften: bool = True,
        qp_iter_max: int = 50,
    ) -> None:
        self.ocp, self.N = ocp, N
        self.soft = ocp.soft if soften else np.zeros_like(ocp.soft)  # the rows softened
        nx, nz, ns = ocp.nx, ocp.nz, int(np.count_nonzero(self.soft))
        self.ns = ns
        self.block = nx + nz + ns  # a generic stage's [x_k, z_k, s_k]
        self.size = nz + (N - 1) * self.block + nx
        self.ng0, self.ng = ocp.lbg0.size, ocp.lbg.size + ns
        self.rows0 = nx + self.ng0  # the first stage's rows: dynamics, path
        self.rows_k = nx + self.ng  # a generic stage's
        self.rows = self.rows0 + (N - 1) * self.rows_k
        inf = np.inf
        mid = np.concatenate([np.full(nx, -inf), ocp.lbz, np.zeros(ns)])
        self.lbw = np.concatenate([ocp.lbz, np.tile(mid, N - 1), np.full(nx, -inf)])
        mid = np.concatenate([np.full(nx, inf), ocp.ubz, np.full(ns, inf)])
        self.ubw = np.concatenate([ocp.ubz, np.tile(mid, N - 1), np.full(nx, inf)])
        self.assemble = self._assemble(code, penalty)
        stages = {
            "N": N,
            "nx": [0, *[nx] * N],
            "nu": [nz, *[nz + ns] * (N - 1), 0],
            "ng": [self.ng0, *[self.ng] * (N - 1), 0],
        }
        out = self.assemble.sparsity_out
        sparsity = {"h": out(0), "a": out(2)}
        hpipm = {**_HPIPM["hpipm"], "iter_max": qp_iter_max}  # type: ignore[dict-item]
        options: dict[str, Any] = {"error_on_fail": False, "inf": HPIPM_INF, **stages}
        options["hpipm"] = hpipm
        self.qp_options = options  # HPIPM's, with the stage structure
        self.qp = ca.conic(f"{ocp.name}_qp", "hpipm", sparsity, options)
        keep = np.ones(self.size, dtype=bool)
        for k in range(1, N):
            start = nz + (k - 1) * self.block + nx + nz
            keep[start : start + ns] = False
        self.keep = keep  # the entries of w without the slacks

    def _assemble(self, code: StageCode, penalty: float) -> ca.Function:
        ocp, N = self.ocp, self.N
        nx, nz, ns = ocp.nx, ocp.nz, self.ns
        ng0, ng = self.ng0, ocp.lbg.size
        w = ca.MX.sym("w", self.size)
        lam = ca.MX.sym("lam", self.rows)
        x0 = ca.MX.sym("x0", nx)
        par = ca.MX.sym("par", ocp.first.size1_in(2))
        z0, xN = w[:nz], w[self.size - nx :]
        soft = [int(i) for i in np.flatnonzero(self.soft)]
        hard = [int(i) for i in np.flatnonzero(~self.soft)]
        nh = len(hard)
        first = code.first(x0, z0, par)
        first_h = code.first_hessian(x0, z0, par, lam[:nx], lam[nx : self.rows0])
        first_v = code.first_values(x0, z0, par)
        A, H, H_exact = _Assembly(), _Assembly(), _Assembly()
        # the first stage: rows [x_1 - F_0 (dynamics), g_0], columns [z_0, x_1]
        A.block(A.source(first[1]), nx, nz, 0, 0)
        A.constant(-1.0, range(nx), range(nz, nz + nx))
        A.block(A.source(first[3]), ng0, nz, nx, 0)
        H.block(H.source(first_h[0]), nz, nz, 0, 0)
        H_exact.block(H_exact.source(first_h[1]), nz, nz, 0, 0)
        x1 = w[nz : nz + nx]
        values = [first[0] - x1, first[2]]
        values_only = [first_v[0] - x1, first_v[1]]
        lower = [np.zeros(nx), ocp.lbg0]
        upper = [np.zeros(nx), ocp.ubg0]
        gradients = [first[4]]
        cost, cost_only = first[5], first_v[2]
        if N > 1:
            mid = ca.reshape(w[nz : self.size - nx], self.block, N - 1)
            X, Z, S = mid[:nx, :], mid[nx : nx + nz, :], mid[nx + nz :, :]
            L = ca.reshape(lam[self.rows0 :], self.rows_k, N - 1)
            # the multipliers of g in its own order: a soft row's two rows both hold g
            rows_up, rows_low = L[nx + nh : nx + nh + ns, :], L[nx + nh + ns :, :]
            ordered = ca.vertcat(L[nx : nx + nh, :], rows_up + rows_low)
            perm = np.zeros((ng, ng))
            perm[hard + soft, np.arange(ng)] = 1.0
            lam_g = ca.mtimes(ca.DM(ca.sparsify(ca.DM(perm))), ordered)
            stage = code.stage.map(N - 1)(X, Z, par)
            stage_h = code.stage_hessian.map(N - 1)(X, Z, par, L[:nx, :], lam_g)
            stage_v = code.stage_values.map(N - 1)(X, Z, par)
            following = ca.horzcat(X[:, 1:], xN)  # x_{k+1} of stages 1 .. N-1

            def rows_of(x_next: Any, G: Any) -> Any:
                gs = G[soft, :]
                return ca.vec(ca.vertcat(x_next - following, G[hard, :], gs - S, gs + S))

            values.append(rows_of(stage[0], stage[3]))
            values_only.append(rows_of(stage_v[0], stage_v[1]))
            no = np.full(ns, np.inf)
            lower += [np.zeros(nx), ocp.lbg[hard], -no, ocp.lbg[soft]] * (N - 1)
            upper += [np.zeros(nx), ocp.ubg[hard], ocp.ubg[soft], no] * (N - 1)
            slack_gradient = penalty * ca.MX.ones(ns, N - 1)
            gradients.append(ca.vec(ca.vertcat(stage[6], slack_gradient)))
            slack_cost = penalty * ca.sum1(ca.vec(S))
            cost += ca.sum2(stage[7]) + slack_cost
            cost_only += ca.sum2(stage_v[2]) + slack_cost
            sources = [A.source(stage[i]) for i in (1, 2, 4, 5)]
            h_sources = (H.source(stage_h[0]), H_exact.source(stage_h[1]))
            for k in range(1, N):
                col_x = nz + (k - 1) * self.block  # x_k; z_k and s_k follow
                col_z, col_s = col_x + nx, col_x + nx + nz
                row = self.rows0 + (k - 1) * self.rows_k
                j = k - 1  # the stage's index among the mapped ones
                A.block(sources[0], nx, nx, row, col_x, index=j)
                A.block(sources[1], nx, nz, row, col_z, index=j)
                after = col_x + self.block  # x_{k+1}
                A.constant(-1.0, range(row, row + nx), range(after, after + nx))
                for offset, rows in ((nx, hard), (nx + nh, soft), (nx + nh + ns, soft)):
                    A.block(sources[2], ng, nx, row + offset, col_x, index=j, rows=rows)
                    A.block(sources[3], ng, nz, row + offset, col_z, index=j, rows=rows)
                up = row + nx + nh
                A.constant(-1.0, range(up, up + ns), range(col_s, col_s + ns))
                A.constant(1.0, range(up + ns, up + 2 * ns), range(col_s, col_s + ns))
                slacks = range(col_s, col_s + ns)
                for M, source in zip((H, H_exact), h_sources, strict=True):
                    M.block(source, nx + nz, nx + nz, col_x, col_x, index=j)
                    M.constant(SLACK_REGULARIZATION, slacks, slacks)
        terminal = code.terminal(xN, par)
        terminal_h = code.terminal_hessian(xN, par)
        end = self.size - nx
        H.block(H.source(terminal_h[0]), nx, nx, end, end)
        H_exact.block(H_exact.source(terminal_h[1]), nx, nx, end, end)
        gradients.append(terminal[0])
        cost += terminal[1]
        cost_only += code.terminal_values(xN, par)
        g = ca.vertcat(*values)
        self.lbg, self.ubg = np.concatenate(lower), np.concatenate(upper)
        lbg, ubg = ca.DM(self.lbg), ca.DM(self.ubg)
        shape = (self.size, self.size)
        H_qp, q, A_qp = H.matrix(shape), ca.vertcat(*gradients), A.matrix((self.rows, self.size))
        inputs = [w, lam, x0, par]
        name = ocp.name
        self.values = ca.Function(
            f"{name}_values", [w, x0, par], [cost_only, ca.vertcat(*values_only)]
        )
        self.derivatives = ca.Function(f"{name}_derivatives", [w, x0, par], [cost, q, g, A_qp])
        self.hessians = ca.Function(f"{name}_hessians", inputs, [H_qp, H_exact.matrix(shape)])
        outputs = [
            H_qp,
            q,
            A_qp,
            lbg - g,
            ubg - g,
            ca.DM(self.lbw) - w,
            ca.DM(self.ubw) - w,
            cost,
            _excess(g, lbg, ubg),
        ]
        return ca.Function(f"{name}_qp_data", inputs, outputs)

    # --- the layout -----------------------------------------------------------------

    def from_problem(self, z: np.ndarray) -> np.ndarray:
        """An iterate from a vector without slacks (the transcription's order), slacks 0."""
        w = np.zeros(self.size)
        w[self.keep] = z
        return w

    def shift(self, w: np.ndarray) -> np.ndarray:
        """The iterate one stage later: stage k + 1 moves to k, the last one repeated."""
        nx, nz = self.ocp.nx, self.ocp.nz
        if self.N == 1:
            return w.copy()
        mid = w[nz : self.size - nx].reshape(self.N - 1, self.block)
        last = np.concatenate([w[self.size - nx :], mid[-1, nx:]])
        shifted = np.vstack([mid[1:], last[None, :]])
        return np.concatenate([mid[0, nx : nx + nz], shifted.ravel(), w[self.size - nx :]])

    def shift_multipliers(self, lam: np.ndarray) -> np.ndarray:
        """The rows' multipliers one stage later: the dynamics' of stage 1 move to stage 0
        (the first stage's own rows keep theirs), the last stage's repeated."""
        nx = self.ocp.nx
        if self.N == 1:
            return lam.copy()
        mid = lam[self.rows0 :].reshape(self.N - 1, self.rows_k)
        first = np.concatenate([mid[0, :nx], lam[nx : self.rows0]])
        return np.concatenate([first, mid[1:].ravel(), mid[-1]])


class _Assembly:
    """A sparse MX matrix whose nonzeros are entries of the stage functions' outputs (and
    constants), gathered in one step: the assembled horizon is a handful of MX nodes
    whatever N, not a block per stage.

    :meth:`source` registers an output (a dense matrix, or the ``Function.map`` of N - 1
    of them side by side), :meth:`block` places a block of it, :meth:`constant` places a
    constant on a diagonal, and :meth:`matrix` builds the matrix.
    """

    def __init__(self) -> None:
        self.parts: list[Any] = []
        self.length = 0
        self.rows: list[np.ndarray] = []
        self.cols: list[np.ndarray] = []
        self.entries: list[np.ndarray] = []
        self.constants: list[float] = []

    def source(self, output: Any) -> int:
        """Register an output; its offset in the gathered vector (column-major)."""
        self.parts.append(ca.vec(output))
        offset, self.length = self.length, self.length + output.numel()
        return offset

    def block(
        self,
        offset: int,
        nrow: int,
        ncol: int,
        row: int,
        col: int,
        index: int = 0,
        rows: list[int] | None = None,
    ) -> None:
        """Place the ``index``-th nrow x ncol block of the output at ``offset`` (only its
        ``rows``, in that order, when given) with its top-left corner at (row, col)."""
        taken = np.arange(nrow) if rows is None else np.asarray(rows, dtype=int)
        i, j = np.meshgrid(np.arange(taken.size), np.arange(ncol), indexing="ij")
        self.rows.append((row + i).ravel())
        self.cols.append((col + j).ravel())
        self.entries.append((offset + index * nrow * ncol + j * nrow + taken[i]).ravel())

    def constant(self, value: float, rows: range, cols: range) -> None:
        """The same value at each (rows[p], cols[p])."""
        n = len(rows)
        start = len(self.constants)
        self.constants += [value] * n
        self.rows.append(np.asarray(rows, dtype=int))
        self.cols.append(np.asarray(cols, dtype=int))
        self.entries.append(-1 - np.arange(start, start + n))  # < 0: a constant

    def matrix(self, shape: tuple[int, int]) -> Any:
        """The sparse matrix: nonzeros in CasADi's column-major order."""
        rows, cols = np.concatenate(self.rows), np.concatenate(self.cols)
        entries = np.concatenate(self.entries)
        entries = np.where(entries < 0, self.length - 1 - entries, entries)
        order = np.lexsort((rows, cols))
        sparsity = ca.Sparsity.triplet(
            shape[0], shape[1], rows[order].tolist(), cols[order].tolist()
        )
        gathered = ca.vertcat(*self.parts, ca.DM(self.constants))
        return ca.MX(sparsity, gathered[entries[order].tolist()])


#: The smallest pivot of a stage's Hessian block in the QP, relative to 1 + |H_jj|.
EIGEN_FLOOR = 1e-8
#: HPIPM's stand-in for an infinite bound: every variable is boxed in its QP, and with the
#: default 1e8 its interior point stalls at the iteration limit; the scaled NLP's steps and
#: rows are below 1e3.
HPIPM_INF = 1e4
#: The slacks' weight in the QP's Hessian: keeps it positive definite, tiny against the
#: penalty (the NLP's cost has none).
SLACK_REGULARIZATION = 1e-6


# HPIPM aims at residuals 1e-8, below the tolerances of the iteration. ``speed`` mode (no
# iterative refinement): the real-time iteration uses the QP's primal step and, with the
# exact Hessian only, its multipliers as estimates for the next QP; measured against
# ``balance`` in one process (the paper scenario, N = 5 to 40), up to 27% faster a step,
# lower p99, no fallback, the closed-loop cost within +0.7% (inmpc) and +6.8% (nmpc, still
# a third below IPOPT's). The sqp backend needs exact multipliers and keeps ``balance``.
_HPIPM: dict[str, object] = {
    "hpipm": {
        "mode": "speed",
        "iter_max": 50,
        "res_g_max": 1e-8,
        "res_b_max": 1e-8,
        "res_d_max": 1e-8,
        "res_m_max": 1e-8,
    }
}


def _excess(g: Any, lb: Any, ub: Any) -> Any:
    """sum of max(0, g - ub) + max(0, lb - g) (the L1 violation of lb <= g <= ub)."""
    if g.numel() == 0:
        return ca.MX(0)
    return ca.sum1(ca.fmax(0, g - ub) + ca.fmax(0, lb - g))
