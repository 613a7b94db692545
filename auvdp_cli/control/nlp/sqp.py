"""The ``sqp`` backend: SQP on the stage-wise NLP of :mod:`.stagewise`, in Python (CasADi's
``sqpmethod``): what runs without a C compiler; with one, :mod:`.driver` runs the same
iteration in C.

The same NLP as the real-time iteration (:mod:`.iteration`) with its rows hard (the
paper's NLP as written), built from the same compiled stage code, which depends on
neither the horizon nor dt: nothing of the horizon is compiled. CasADi's ``sqpmethod``
iterates from the shifted previous solution until the scaled NLP's KKT conditions hold
(``tol``) or for ``max_iter`` iterations, its QPs solved by HPIPM. It evaluates the NLP
through functions assembled around the stage code (``jac_fg``: the cost, its gradient,
the rows and their Jacobian; ``hess_lag``: the Hessian of the Lagrangian, block by block
from the stage code; the values alone for its line search), so no derivative is taken
through the horizon at run time.

The Hessian is exact by default: warm-started, the iteration converges in one to three
iterations (quadratically). It can be indefinite on the null space of the dynamics, at
long horizons in the first seconds of the paper scenario; HPIPM's Riccati recursion then
stalls, the QP stops at its iteration limit, and the step is inexact. ``hessian:
convexified`` makes every stage block positive definite instead (the construction the
``rti`` backend uses); docs/results.md has what each costs.

A step that ends unconverged is still applied when its first stage satisfies the first
stage's constraints exactly (docs/theory.md, "Real-time iteration": at the measured state
they are linear in z_0, so any iterate that satisfies them gives the guarantees), else
projected onto them as in the real-time iteration; only if that fails does the
controller fall back to h(x). There is no rescue by another solver. Converged or not, the
iterate warm-starts the next sample, which goes on from it.

A sample without a warm start (the first, and after a reset) starts from the roll-out of
the candidate, far from the solution, and gets ``max_iter_cold`` iterations: full steps
from there can diverge (the paper scenario's first step at N = 20 did, and applied thrusts
752 N from IPOPT's), so the C loop then takes a filter line search and sqpmethod
its own merit line search (:data:`COLD_LINE_SEARCH`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import casadi as ca
import numpy as np

from auvdp_cli.control.nlp.iteration import StagewiseSolver
from auvdp_cli.control.nlp.solution import Solution
from auvdp_cli.control.nlp.stagewise import StageCode, StageOCP

#: The options (``solver_options`` of a scenario entry) and their defaults: ``max_iter``
#: SQP iterations a sample, ``max_iter_cold`` those of a sample without a warm start (the
#: first, and after a reset: from the roll-out of the candidate, with a line search; see
#: :func:`cold_iterations`), ``tol`` the tolerance on the scaled NLP's primal infeasibility and
#: Lagrangian gradient (inf-norms), ``tol_stage0`` that of the first-stage check (in the
#: rows' own units), ``qp_iter_max`` HPIPM's iterations a QP, and ``hessian``
#: (:data:`HESSIANS`).
OPTIONS: dict[str, float | str] = {
    "max_iter": 4,
    "max_iter_cold": 20,
    "tol": 1e-6,
    "tol_stage0": 1e-7,
    "qp_iter_max": 30,
    "hessian": "exact",
}
#: ``exact``: the Hessian of the Lagrangian as it is; ``convexified``: each stage block
#: made positive definite (``stagewise.convexified``); ``gauss-newton``: the cost's.
HESSIANS = ("exact", "convexified", "gauss-newton")
#: The steps of sqpmethod's merit line search an iteration in a sample without a warm start
#: (the Python loop's cold start; warm samples keep sqpmethod's default). With its default,
#: the paper scenario's first step at N = 20 applied thrusts 683 N from IPOPT's; with 10,
#: IPOPT's at N = 20 and 40 (the C loop takes a filter line search instead).
COLD_LINE_SEARCH = 10
#: HPIPM's options in the SQP. ``balance`` rather than ``speed``: the SQP's convergence
#: test needs the QP's multipliers, and in ``speed`` mode they stay inexact on a few steps
#: of the paper scenario's transient, which then never converge (5 of the first 50 at
#: N = 5, 10 N off IPOPT's forces); ``iter_max`` is the option ``qp_iter_max``.
HPIPM: dict[str, object] = {
    "mode": "balance",
    "res_g_max": 1e-8,
    "res_b_max": 1e-8,
    "res_d_max": 1e-8,
    "res_m_max": 1e-8,
}


class SQPSolver(StagewiseSolver):
    """The ``sqp`` backend of one controller (see the module docstring), with the
    interface of :class:`.iteration.StagewiseSolver`, whose first-stage projection it
    shares. Its rows are not softened: converged, it solves the paper's NLP as written.

    The warm start, the bounds and the parameters stay in CasADi's matrices between
    steps, and the first-stage check is one function call: every numpy conversion costs
    about as much as a small QP's iteration.

    Raises
    ------
    ValueError
        For an unknown option or Hessian.
    """

    backend = "sqp"
    defaults = OPTIONS
    hessians = HESSIANS
    soften = False

    def __init__(
        self, ocp: StageOCP, code: StageCode, N: int, options: Mapping[str, object]
    ) -> None:
        super().__init__(ocp, code, N, options)
        h = self.horizon
        self.sqp = _sqpmethod(self, self.max_iter)
        #: the solver of a sample without a warm start (max_iter_cold iterations)
        cold = cold_iterations(self.max_iter, self.opts["max_iter_cold"])
        self.sqp_cold = _sqpmethod(self, cold, COLD_LINE_SEARCH)
        self._bounds = {
            "lbx": ca.DM(h.lbw),
            "ubx": ca.DM(h.ubw),
            "lbg": ca.DM(h.lbg),
            "ubg": ca.DM(h.ubg),
        }
        self._after = _after_function(self)
        self._start: dict[str, ca.DM] = {}

    @property
    def warm(self) -> bool:
        """Whether the next solve starts from the previous solution."""
        return bool(self._start)

    def reset(self) -> None:
        """Forget the warm start and the multipliers."""
        super().reset()
        self._start = {}

    def solve(self, p: np.ndarray, guess: np.ndarray | None = None) -> Solution:
        """One sample at the step's parameters p, from the warm start or else from
        ``guess`` (both in the transcription's order, see :class:`.backends.Problem`)."""
        sqp = self.sqp
        if not self._start:
            if guess is None:
                raise ValueError("no warm start: an initial guess is needed")
            self._start = {"x0": ca.DM(self.horizon.from_problem(np.asarray(guess, float)))}
            sqp = self.sqp_cold
        start, params = self._start, ca.DM(p)
        result = sqp.call({**start, **self._bounds, "p": params})
        stats = sqp.stats()
        its, status = int(stats.get("iter_count", 0)), str(stats.get("return_status", ""))
        if its == 0 and not stats.get("success", False):  # nothing solved (max_iter 0)
            self.reset()
            return self._failure(0, f"{status} (no iteration)")
        z = result["x"]
        excess, finite, *shifted = self._after(params, z, result["lam_x"], result["lam_g"])
        if float(finite) == 0.0 and float(excess) <= self.opts["tol_stage0"]:
            # converged or not, the iterate warm-starts the next sample: unconverged, it
            # is still nearer the solution than a roll-out, and the next sample goes on
            self._start = dict(zip(("x0", "lam_x0", "lam_g0"), shifted, strict=True))
            return Solution(np.array(z.nonzeros())[self.horizon.keep], True, its, status, "sqp")
        # the iterate misses the first stage's rows or is not finite (a step into NaN
        # dynamics): the next sample starts from a roll-out, and this one applies the
        # iterate projected onto those rows, else the start projected
        self.reset()
        x0, par = self.ocp.initial(p, self._theta)
        for candidate, note in ((z, "projected"), (start["x0"], "the start projected")):
            w = np.array(candidate.nonzeros())
            z0 = self.nearest_stage0(w[: self.ocp.nz], x0, par)
            if z0 is not None:
                w[: self.ocp.nz] = z0
                return Solution(w[self.horizon.keep], True, its, f"{status}, {note}", "sqp")
        return self._failure(its, f"{status}: the first stage's rows fail")


def cold_iterations(max_iter: int, max_iter_cold: float) -> int:
    """The SQP iterations of a sample without a warm start: ``max_iter_cold``, at least
    ``max_iter``, and none when ``max_iter`` is 0."""
    return max(max_iter, int(max_iter_cold)) if max_iter > 0 else 0


def _after_function(solver: SQPSolver) -> ca.Function:
    """(p, w, lam_x, lam_g) -> (excess, finite, w, lam_x and lam_g one stage later), in one
    call: ``excess`` is :attr:`.StagewiseSolver.stage0_excess` of z_0 (w's first entries)
    at the measured state, ``finite`` 0 when every entry of w is finite (else NaN), and the
    shift is :meth:`.Horizon.shift` and :meth:`.Horizon.shift_multipliers` as index maps."""
    ocp, h = solver.ocp, solver.horizon
    p = ca.SX.sym("p", ocp.initial.size1_in(0))
    w, lam_x, lam_g = ca.SX.sym("w", h.size), ca.SX.sym("lam_x", h.size), ca.SX.sym("g", h.rows)
    x0, par = ocp.initial(p, ca.DM(ocp.theta))
    w_index = h.shift(np.arange(h.size, dtype=float)).astype(int).tolist()
    g_index = h.shift_multipliers(np.arange(h.rows, dtype=float)).astype(int).tolist()
    outputs = [
        solver.stage0_excess(x0, w[: ocp.nz], par),
        0 * ca.sum1(w),
        w[w_index],
        lam_x[w_index],
        lam_g[g_index],
    ]
    return ca.Function("after", [p, w, lam_x, lam_g], outputs)


def _sqpmethod(solver: SQPSolver, max_iter: int, max_iter_ls: int | None = None) -> ca.Function:
    """``sqpmethod`` on the horizon's NLP, its functions assembled around the stage
    code, for up to ``max_iter`` iterations (and ``max_iter_ls`` steps of its line search
    an iteration, when given)."""
    ocp, h, hessian = solver.ocp, solver.horizon, solver.hessian
    w = ca.MX.sym("w", h.size)
    p = ca.MX.sym("p", ocp.initial.size1_in(0))  # the step's; theta is a constant here
    lam_f = ca.MX.sym("lam_f")  # sqpmethod's objective multiplier: always 1
    lam_g = ca.MX.sym("lam_g", h.rows)
    x0, par = ocp.initial(p, ca.DM(ocp.theta))
    cost, q, g, A = h.derivatives(w, x0, par)
    multipliers = ca.MX(h.rows, 1) if hessian == "gauss-newton" else lam_g
    convexified, exact = h.hessians(w, multipliers, x0, par)
    H = exact if hessian == "exact" else convexified
    f_only, g_only = h.values(w, x0, par)
    options: dict[str, Any] = {
        "qpsol": "hpipm",
        "qpsol_options": {
            **h.qp_options,
            "hpipm": {**HPIPM, "iter_max": int(solver.opts["qp_iter_max"])},
        },
        "hessian_approximation": "exact",
        "jac_fg": ca.Function("jac_fg", [w, p], [cost, q, g, A]),
        "hess_lag": ca.Function("hess_lag", [w, p, lam_f, lam_g], [H]),
        "max_iter": max_iter,
        "tol_pr": solver.opts["tol"],
        "tol_du": solver.opts["tol"],
        "no_nlp_grad": True,  # no derivative of the NLP taken through the horizon
        "calc_lam_p": False,
        "print_header": False,
        "print_iteration": False,
        "print_status": False,
        "print_time": False,
        # a line-search trial point far out can make the dynamics NaN; the line search
        # rejects it, and the warning would only clutter the terminal
        "show_eval_warnings": False,
    }
    if max_iter_ls is not None:
        options["max_iter_ls"] = max_iter_ls
    nlp = {"x": w, "p": p, "f": f_only, "g": g_only}  # for the line search
    return ca.nlpsol(f"{ocp.name}_sqp", "sqpmethod", nlp, options)


__all__ = ["HESSIANS", "OPTIONS", "SQPSolver", "cold_iterations"]
