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
    """The derivative functions of a :class:`StageOCP`, compiled or in the VM.

    ``first``: (x, z, par, lam_x, lam_g) -> (x_next, B, g, D, H, q, cost) over z;
    ``stage``: (x, z, par, lam_x, lam_g) -> (x_next, A, B, g, C, D, H, q, cost) over
    [x; z]; ``terminal``: (x, par) -> (H, q, cost). cost = r^T W r, q its gradient, H the
    Hessian of the stage's Lagrangian cost + lam_x^T x_next + lam_g^T g (with zero
    multipliers, the cost's Hessian: Gauss-Newton, W being constant).
    ``library`` is the compiled file, None when they run uncompiled.
    """

    first: ca.Function
    stage: ca.Function
    terminal: ca.Function
    library: Any


def derivative_functions(ocp: StageOCP) -> list[ca.Function]:
    """The first-stage, stage and terminal derivative functions, as SX (see
    :class:`StageCode`)."""
    x = ca.SX.sym("x", ocp.nx)
    z = ca.SX.sym("z", ocp.nz)
    par = ca.SX.sym("par", ocp.first.size1_in(2))
    lam_x = ca.SX.sym("lam_x", ocp.nx)
    name = ocp.name

    def quadratic(cost: Any, v: Any, lagrangian: Any) -> list[Any]:
        H = convexified(ca.hessian(lagrangian, v)[0])
        return [H, ca.densify(ca.gradient(cost, v)), cost]

    def cost_of(r: Any, W: Any) -> Any:
        return ca.bilin(W, r, r)

    xn, r, W, g = ocp.first(x, z, par)
    lam_g = ca.SX.sym("lam_g", g.numel())
    jac = [ca.densify(ca.jacobian(e, z)) for e in (xn, g)]
    cost = cost_of(r, W)
    lagrangian = cost + ca.dot(lam_x, xn) + ca.dot(lam_g, g)
    first = ca.Function(
        f"{name}_first",
        [x, z, par, lam_x, lam_g],
        [xn, jac[0], g, jac[1], *quadratic(cost, z, lagrangian)],
    )
    xn, r, W, g = ocp.stage(x, z, par)
    lam_g = ca.SX.sym("lam_g", g.numel())
    parts = [ca.densify(ca.jacobian(e, v)) for e in (xn, g) for v in (x, z)]
    cost = cost_of(r, W)
    lagrangian = cost + ca.dot(lam_x, xn) + ca.dot(lam_g, g)
    stage = ca.Function(
        f"{name}_stage",
        [x, z, par, lam_x, lam_g],
        [xn, *parts[:2], g, *parts[2:], *quadratic(cost, ca.vertcat(x, z), lagrangian)],
    )
    r, W = ocp.terminal(x, par)
    cost = cost_of(r, W)
    terminal = ca.Function(f"{name}_terminal", [x, par], quadratic(cost, x, cost))
    return [first, stage, terminal]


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
        return StageCode(functions[0], functions[1], functions[2], library=None)
    first, stage, terminal = (ca.external(f.name(), str(path)) for f in functions)
    return StageCode(first, stage, terminal, library=path)


class Horizon:
    """The QP of a horizon N around the stage code, and HPIPM to solve it.

    :attr:`assemble` is an MX function (CasADi's runtime, nothing compiled)
    ``(w, lam, x0, par) -> (H, g, A, lba, uba, lbx, ubx, cost, violation)``: the QP in the
    step dw from the iterate w with the rows' multipliers lam (those of the previous QP;
    zero for Gauss-Newton), the NLP's cost (with the L1 penalty) and the L1 norm of its
    constraint violation at w.
    """

    def __init__(self, ocp: StageOCP, code: StageCode, N: int, penalty: float) -> None:
        self.ocp, self.N = ocp, N
        nx, nz, ns = ocp.nx, ocp.nz, ocp.ns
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
        options: dict[str, Any] = {"error_on_fail": False, "inf": HPIPM_INF, **stages, **_HPIPM}
        self.qp = ca.conic(f"{ocp.name}_qp", "hpipm", sparsity, options)
        keep = np.ones(self.size, dtype=bool)
        for k in range(1, N):
            start = nz + (k - 1) * self.block + nx + nz
            keep[start : start + ns] = False
        self.keep = keep  # the entries of w without the slacks

    def _assemble(self, code: StageCode, penalty: float) -> ca.Function:
        ocp, N = self.ocp, self.N
        nx, nz, ns = ocp.nx, ocp.nz, ocp.ns
        w = ca.MX.sym("w", self.size)
        lam = ca.MX.sym("lam", self.rows)
        x0 = ca.MX.sym("x0", nx)
        par = ca.MX.sym("par", ocp.first.size1_in(2))
        z0, xN = w[:nz], w[self.size - nx :]
        first = code.first(x0, z0, par, lam[:nx], lam[nx : self.rows0])
        soft = [int(i) for i in np.flatnonzero(ocp.soft)]
        hard = [int(i) for i in np.flatnonzero(~ocp.soft)]
        lbg, ubg = ca.DM(ocp.lbg), ca.DM(ocp.ubg)
        lbh, ubh, lbs, ubs = lbg[hard], ubg[hard], lbg[soft], ubg[soft]
        if N > 1:
            mid = ca.reshape(w[nz : self.size - nx], self.block, N - 1)
            X, Z, S = mid[:nx, :], mid[nx : nx + nz, :], mid[nx + nz :, :]
            L = ca.reshape(lam[self.rows0 :], self.rows_k, N - 1)
            nh = len(hard)
            # the multipliers of g in its own order: a soft row's two rows both hold g
            upper, lower = L[nx + nh : nx + nh + ns, :], L[nx + nh + ns :, :]
            ordered = ca.vertcat(L[nx : nx + nh, :], upper + lower)
            perm = np.zeros((ocp.lbg.size, ocp.lbg.size))
            perm[hard + soft, np.arange(ocp.lbg.size)] = 1.0
            lam_g = ca.mtimes(ca.DM(ca.sparsify(ca.DM(perm))), ordered)
            stage = list(code.stage.map(N - 1)(X, Z, par, L[:nx, :], lam_g))
            x_next = ca.horzcat(first[0], stage[0])
            states = ca.horzcat(X, xN)
        else:
            stage = []
            x_next, states = first[0], xN
        defect = states - x_next  # x_{k+1} - F(x_k, z_k), nx x N
        terminal = code.terminal(xN, par)
        rows: list[Any] = []  # A's row blocks, each spanning every column
        lba: list[Any] = []
        uba: list[Any] = []

        def place(block: Any, col: int) -> Any:
            left, right = ca.MX(block.size1(), col), self.size - col - block.size2()
            return ca.horzcat(left, block, ca.MX(block.size1(), right))

        eye = ca.MX(ca.DM.eye(nx))
        # the first stage: columns [z_0, x_1]
        rows.append(place(ca.horzcat(first[1], -eye), 0))
        g0 = first[2]
        rows.append(place(ca.horzcat(first[3], ca.MX(self.ng0, nx)), 0))
        lba += [defect[:, 0], ca.DM(ocp.lbg0) - g0]
        uba += [defect[:, 0], ca.DM(ocp.ubg0) - g0]
        violation = [_excess(g0, ca.DM(ocp.lbg0), ca.DM(ocp.ubg0))]
        gradients = [first[5]]
        hessians = [first[4]]
        cost = first[6] + terminal[2]
        if N > 1:
            sizes = (nx, nz, 1, nx, nz)
            A, B, G, C, D = (ca.horzsplit(e, n) for e, n in zip(stage[1:6], sizes, strict=True))
            qs = ca.horzsplit(stage[7], 1)
            Hs = ca.horzsplit(stage[6], nx + nz)
            reg = ca.MX(SLACK_REGULARIZATION * ca.DM.eye(ns))
            eye_s = ca.MX(ca.DM.eye(ns))
            up, down = -np.inf * ca.DM.ones(ns), np.inf * ca.DM.ones(ns)
            for k in range(N - 1):
                col = nz + k * self.block
                s = S[:, k]
                rows.append(place(ca.horzcat(A[k], B[k], ca.MX(nx, ns), -eye), col))
                gh, gs = G[k][hard], G[k][soft]
                Ch, Dh, Cs, Ds = C[k][hard, :], D[k][hard, :], C[k][soft, :], D[k][soft, :]
                rows.append(place(ca.horzcat(Ch, Dh, ca.MX(len(hard), ns)), col))
                rows.append(place(ca.horzcat(Cs, Ds, -eye_s), col))
                rows.append(place(ca.horzcat(Cs, Ds, eye_s), col))
                lba += [defect[:, k + 1], lbh - gh, up, lbs - gs - s]
                uba += [defect[:, k + 1], ubh - gh, ubs - gs + s, down]
                violation += [_excess(gh, lbh, ubh), _excess(gs - s, up, ubs)]
                violation.append(_excess(gs + s, lbs, down))
                gradients += [qs[k], penalty * ca.MX.ones(ns)]
                hessians.append(ca.diagcat(Hs[k], reg))
            cost += ca.sum2(stage[8]) + penalty * ca.sum1(ca.vec(S))
        gradients.append(terminal[1])
        hessians.append(terminal[0])
        violation.append(ca.sum1(ca.sum2(ca.fabs(defect))))
        outputs = [
            ca.diagcat(*hessians),
            ca.vertcat(*gradients),
            ca.vertcat(*rows),
            ca.vertcat(*lba),
            ca.vertcat(*uba),
            ca.DM(self.lbw) - w,
            ca.DM(self.ubw) - w,
            cost,
            sum(violation[1:], violation[0]),
        ]
        return ca.Function(f"{ocp.name}_qp_data", [w, lam, x0, par], outputs)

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


#: The smallest pivot of a stage's Hessian block in the QP, relative to 1 + |H_jj|.
EIGEN_FLOOR = 1e-8
#: HPIPM's stand-in for an infinite bound: every variable is boxed in its QP, and with the
#: default 1e8 its interior point stalls at the iteration limit; the scaled NLP's steps and
#: rows are below 1e3.
HPIPM_INF = 1e4
#: The slacks' weight in the QP's Hessian: keeps it positive definite, tiny against the
#: penalty (the NLP's cost has none).
SLACK_REGULARIZATION = 1e-6


# HPIPM aims at residuals 1e-8, below the tolerances of the iteration.
_HPIPM: dict[str, object] = {
    "hpipm": {
        "mode": "balance",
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
