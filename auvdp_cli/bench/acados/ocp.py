"""The NMPCs' stage-wise OCP as an acados OCP, and a solver with the interface the NMPCs
step (the peer side of ``auvdp bench --peer``; it imports acados, so it runs only in
``.venv-acados``, never in the core's process).

The OCP is the one the ``rti`` backend solves, taken from the controller itself
(:meth:`auvdp_cli.control.nmpc.NMPC.stage_ocp`, a :class:`StageOCP`): the same scaled
decision z, the same parameters ``par = [w_hat, theta, dt]``, the same discrete dynamics
(the prediction model's integrator), the same least-squares cost and the same rows.
Nothing of the vehicle is typed again here. The mapping:

- dynamics: ``disc_dyn_expr`` = the stage's x_next (integrator ``DISCRETE``);
- cost: ``LINEAR_LS`` (the residual's Jacobians at the build's parameters; the residual is
  affine in (x, z) without a force estimate) or ``NONLINEAR_LS`` with the residual r, both
  with the weight 2 W (acados weighs 0.5 |r|_W^2; W holds only constants, so it is
  evaluated once), terminal likewise;
- rows: this acados has no ``con_h_expr_0``, so ``con_h_expr`` holds a generic stage's
  rows *and* the rows only the first stage has (the contraction (4d)/(19f)), the latter
  multiplied by a parameter that is 1 at stage 0 and 0 elsewhere: at stage 0 they have
  their bounds (upper bound 0 for the contraction), elsewhere they are the row 0 within
  the wide bound :data:`WIDE` (rather than the contraction row itself within a wide
  bound: its normalisation by |dV/dtau| would put coefficients of order 1/|v| into the
  QP at predicted states; the two were not compared);
- a first-stage row with one entry in z, such as (19e) (tau(0) - h(x(0)) within
  Delta tau_max), is the stage-0 box of that entry instead, recomputed from x(0) each step
  (the row is affine in z, so the box is exact);
- the generic stage's soft rows ((19d) at k >= 1) are hard by default (as acados written
  by hand); with the option ``soft`` they are soft with the L1 weight of ``rti`` (its
  ``penalty``), and, as acados has no stage-0 slack dimensions of their own, stage 0
  carries the same slacks with the weight :data:`STAGE0_PENALTY`, an exact penalty far
  above the rows' multipliers; the applied input is checked against the exact rows anyway;
- the QP's settings (HPIPM's mode, tolerances, iterations, the Levenberg-Marquardt term)
  and acados' Python interface (ctypes or Cython) are options
  (:data:`auvdp_cli.bench.peer.OPTIONS`), their defaults the fastest formulation found
  without a failed QP (docs/how-to/acados-peer.md).

Each step is checked as ``rti`` checks its own: the first stage's decision z_0 must satisfy
the first stage's bounds and rows (evaluated anew, within ``tol_stage0``), since acados
reports status 0 also for a QP stopped at its iteration limit. A step that fails the check,
or ends with a status other than 0 (converged) or 2 (SQP at its iteration limit, whose
iterate still counts when its first stage holds), is a failure: the controller applies
h(x), and the next step starts from the rolled-out candidate again, on a reset acados
(a failed QP can leave NaN multipliers behind, which made every later QP fail).
"""

from __future__ import annotations

import os
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from acados.acados_template import AcadosModel, AcadosOcp, AcadosOcpSolver

from auvdp_cli.bench.peer import OPTIONS
from auvdp_cli.control.nlp.ocp import StageOCP
from auvdp_cli.control.nlp.solution import Solution

#: The bound of a row at the stages where it does not apply (acados has no mask).
WIDE = 1e5
#: The L1 weight of the soft rows' slacks at stage 0, where they stand for hard rows.
STAGE0_PENALTY = 1e7
#: Their quadratic weight (keeps the QP's slack block positive definite).
SLACK_REGULARIZATION = 1e-6

#: The peers and their acados options. ``acados-rti``: one Gauss-Newton QP a sample;
#: ``acados-sqp``: SQP to convergence, exact Hessian with the constraints' curvature left
#: out (``exact_hess_constr = 0``: the stage-0 rows are affine in z_0 at the fixed x(0), so
#: this changes nothing there, and with it the exact Hessian of the normalised contraction
#: stalls the iteration) and mirrored eigenvalues. Both with HPIPM on the partially
#: condensed QP.
MODES: dict[str, dict[str, Any]] = {
    "acados-rti": {
        "nlp_solver_type": "SQP_RTI",
        "hessian_approx": "GAUSS_NEWTON",
    },
    "acados-sqp": {
        "nlp_solver_type": "SQP",
        "hessian_approx": "EXACT",
        "exact_hess_constr": 0,
        "regularize_method": "MIRROR",
        "nlp_solver_max_iter": 20,
        "tol": 1e-6,
    },
}
ACCEPTED = (0, 2)  # converged; SQP at its iteration limit (then checked as every step)


@dataclass(frozen=True)
class Rows:
    """How the first stage's and a generic stage's rows become acados constraints.

    ``h_stage``, ``h_first``: the generic rows (indices into a generic stage's g) and the
    first stage's own rows (into its g) that make up ``con_h_expr``, in that order;
    ``matched``: the first-stage row each generic row is; ``box``: first-stage rows that
    bound one entry of z, that entry in ``box_entry``.
    """

    h_stage: list[int]
    h_first: list[int]
    matched: list[int]
    box: list[int]
    box_entry: list[int]


def classify_rows(ocp: StageOCP, seed: int = 0) -> Rows:
    """Match a generic stage's rows to the first stage's (same values at random points and
    the same bounds) and sort the first stage's own rows into boxes and h rows."""
    rng = np.random.default_rng(seed)
    npar = ocp.first.size1_in(2)
    points = [
        (rng.standard_normal(ocp.nx), rng.standard_normal(ocp.nz), rng.standard_normal(npar))
        for _ in range(3)
    ]
    g0 = np.array([np.asarray(ocp.first(*pt)[3]).ravel() for pt in points])
    g = np.array([np.asarray(ocp.stage(*pt)[3]).ravel() for pt in points])
    matched: list[int] = []
    for j in range(g.shape[1]):
        same = [
            i
            for i in range(g0.shape[1])
            if np.allclose(g0[:, i], g[:, j], rtol=1e-12, atol=1e-12) and i not in matched
        ]
        if not same:
            raise ValueError(f"row {j} of a generic stage is not a row of the first stage")
        matched.append(same[0])
    x, z = ca.SX.sym("x", ocp.nx), ca.SX.sym("z", ocp.nz)
    par = ca.SX.sym("par", npar)
    jac = ca.jacobian(ocp.first(x, z, par)[3], z).sparsity()
    box, entry, h_first = [], [], []
    for i in range(g0.shape[1]):
        if i in matched:
            continue
        cols = [c for r, c in zip(*jac.get_triplet(), strict=True) if r == i]
        if len(cols) == 1:
            box.append(i)
            entry.append(cols[0])
        else:
            h_first.append(i)
    return Rows(list(range(g.shape[1])), h_first, matched, box, entry)


@dataclass
class AcadosSolver:
    """One controller's acados solver, with the interface of the NMPC backends' solvers
    (:meth:`solve`, :attr:`warm`, :meth:`reset`).

    Parameters
    ----------
    ocp : StageOCP
        The controller's stage-wise OCP.
    N : int
        The horizon.
    mode : str
        A key of :data:`MODES`.
    folder : Path
        Where acados generates and compiles the solver's code.
    options : dict
        See :data:`OPTIONS`.
    """

    ocp: StageOCP
    N: int
    mode: str
    folder: Path
    options: dict[str, Any] = field(default_factory=dict)
    statuses: Counter[int] = field(default_factory=Counter)
    acados_ms: list[float] = field(default_factory=list)
    wall_ms: list[float] = field(default_factory=list)
    bounds_ms: list[float] = field(default_factory=list)
    qp_iterations: list[int] = field(default_factory=list)
    stage0_misses: int = 0

    def __post_init__(self) -> None:
        unknown = sorted(set(self.options) - set(OPTIONS))
        if unknown:
            raise ValueError(f"unknown acados peer options {unknown}; known: {', '.join(OPTIONS)}")
        self.opts = {**OPTIONS, **self.options}
        self.backend = self.mode
        self.rows = classify_rows(self.ocp)
        self._functions()
        self._par = np.asarray(self.ocp.initial(np.zeros(self._np), self.ocp.theta)[1]).ravel()
        self.solver = self._build()
        self._par_set: np.ndarray | None = None
        self._warm = False

    # --- building ------------------------------------------------------------------

    @property
    def _np(self) -> int:
        return int(self.ocp.initial.size1_in(0))

    def _functions(self) -> None:
        """The check of the first stage, and the data of its box rows, as functions."""
        ocp, rows = self.ocp, self.rows
        x, z = ca.SX.sym("x", ocp.nx), ca.SX.sym("z", ocp.nz)
        par = ca.SX.sym("par", ocp.first.size1_in(2))
        g0 = ocp.first(x, z, par)[3]
        self._g0 = ca.Function("g0", [x, z, par], [g0])
        rows_box = g0[rows.box] if rows.box else ca.SX(0, 1)
        at_zero = ca.substitute(rows_box, z, ca.DM.zeros(ocp.nz))
        slope = ca.vertcat(
            *[ca.jacobian(g0[i], z)[j] for i, j in zip(rows.box, rows.box_entry, strict=True)]
        )
        self._box0 = ca.Function("box0", [x, par], [at_zero, slope if rows.box else ca.SX(0, 1)])

    def _build(self) -> AcadosOcpSolver:
        ocp, rows, N = self.ocp, self.rows, self.N
        x, z = ca.SX.sym("x", ocp.nx), ca.SX.sym("z", ocp.nz)
        par = ca.SX.sym("par", ocp.first.size1_in(2))
        x_next, r, _, g = ocp.stage(x, z, par)
        _, r0, _, g0 = ocp.first(x, z, par)
        origin = (np.zeros(ocp.nx), np.zeros(ocp.nz), self._par)
        weights = [ocp.stage(*origin)[2], ocp.first(*origin)[2]]
        W, W0 = (2 * np.asarray(w) for w in weights)
        r_e, W_e = ocp.terminal(x, par)
        model = AcadosModel()
        model.name = f"{ocp.name}_{self.mode.replace('-', '_')}_N{N}"
        model.x, model.u = x, z
        model.disc_dyn_expr = x_next
        model.cost_y_expr, model.cost_y_expr_0, model.cost_y_expr_e = r, r0, r_e
        first = ca.SX.sym("first")  # 1 at stage 0, 0 elsewhere: a parameter per stage
        model.p = ca.vertcat(par, first)
        h = ca.vertcat(g[rows.h_stage], first * g0[rows.h_first]) if rows.h_first else g
        model.con_h_expr = h
        problem = AcadosOcp()
        problem.model = model
        problem.dims.N = N
        problem.parameter_values = np.append(self._par, 0.0)
        cost = problem.cost
        cost.W, cost.W_0 = W, W0
        cost.W_e = 2 * np.asarray(ca.Function("We", [par], [W_e])(self._par))
        if self.opts["cost"] in ("LINEAR_LS", "auto"):
            self.opts["cost"] = "LINEAR_LS"
            self._linear_cost(cost, x, z, par, r, r0, r_e)
        elif self.opts["cost"] == "NONLINEAR_LS":
            cost.cost_type = cost.cost_type_0 = cost.cost_type_e = "NONLINEAR_LS"
            cost.yref, cost.yref_0 = np.zeros(r.numel()), np.zeros(r0.numel())
            cost.yref_e = np.zeros(r_e.numel())
        else:
            raise ValueError(f"cost {self.opts['cost']!r}: NONLINEAR_LS or LINEAR_LS")
        lo, hi = self._h_bounds(stage0=False)
        c = problem.constraints
        c.lh, c.uh = lo, hi
        c.x0 = np.zeros(ocp.nx)
        bu = self._box_entries()
        if bu:
            c.idxbu = np.array(bu)
            c.lbu, c.ubu = self._path_box(bu)
        soft = [i for i in rows.h_stage if ocp.soft[i]] if self.opts["soft"] else []
        if soft:
            ns = len(soft)
            c.idxsh = np.array(soft)
            c.lsh, c.ush = np.zeros(ns), np.zeros(ns)
            rho = float(self.opts["penalty"])
            cost.zl = cost.zu = rho * np.ones(ns)
            cost.Zl = cost.Zu = SLACK_REGULARIZATION * np.ones(ns)
        so = problem.solver_options
        so.tf = float(N)  # a discrete model: the time grid only labels the stages
        so.integrator_type = "DISCRETE"
        so.qp_solver = "PARTIAL_CONDENSING_HPIPM"
        so.qp_solver_cond_N = int(self.opts["cond_N"] or N)
        so.print_level = 0
        mode = dict(MODES[self.mode])
        if self.opts["max_iter"] is not None and mode["nlp_solver_type"] == "SQP":
            mode["nlp_solver_max_iter"] = int(self.opts["max_iter"])
        for key, value in mode.items():
            setattr(so, key, value)
        self._qp_options(so)
        self.folder.mkdir(parents=True, exist_ok=True)
        # a folder of its own per model: the Cython interface imports it as a package
        problem.code_export_directory = str(self.folder / f"code_{model.name}")
        json_file = str(self.folder / "ocp.json")
        cwd = os.getcwd()
        os.chdir(self.folder)  # acados compiles in, and loads from, the working directory
        try:
            if self.opts["interface"] == "cython":
                solver = _cython_solver(problem, json_file, self.folder)
            else:
                solver = AcadosOcpSolver(problem, json_file=json_file, verbose=False)
        finally:
            os.chdir(cwd)
        if soft:
            ns = len(soft)
            solver.cost_set(0, "zl", STAGE0_PENALTY * np.ones(ns))
            solver.cost_set(0, "zu", STAGE0_PENALTY * np.ones(ns))
        lo0, hi0 = self._h_bounds(stage0=True)
        solver.constraints_set(0, "lh", lo0)
        solver.constraints_set(0, "uh", hi0)
        return solver

    def _linear_cost(
        self, cost: Any, x: ca.SX, z: ca.SX, par: ca.SX, r: ca.SX, r0: ca.SX, r_e: ca.SX
    ) -> None:
        """``LINEAR_LS``: y = Vx x + Vu z with yref = -r(0, 0) at the build's parameters,
        for residuals that are affine in (x, z) there (checked at random points; else a
        ValueError). :meth:`solve` refuses other parameters (a force estimate that moves)."""
        xz = ca.vertcat(x, z)
        nx, rng = x.numel(), np.random.default_rng(1)

        def parts(res: ca.SX) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            lin = ca.Function("lin", [xz, par], [ca.jacobian(res, xz), res])
            J, c = (np.asarray(v, dtype=float) for v in lin(np.zeros(xz.numel()), self._par))
            for _ in range(3):
                pt = rng.standard_normal(xz.numel())
                Jp, rp = (np.asarray(v, dtype=float) for v in lin(pt, self._par))
                if not (np.allclose(Jp, J) and np.allclose(rp.ravel(), J @ pt + c.ravel())):
                    raise ValueError("cost LINEAR_LS: a residual not affine in (x, z)")
            return J[:, :nx], J[:, nx:], -c.ravel()

        cost.cost_type = cost.cost_type_0 = cost.cost_type_e = "LINEAR_LS"
        cost.Vx, cost.Vu, cost.yref = parts(r)
        cost.Vx_0, cost.Vu_0, cost.yref_0 = parts(r0)
        Vx_e, Vu_e, cost.yref_e = parts(ca.vertcat(r_e, ca.SX(0, 1)) + 0 * ca.sum1(z))
        if np.any(Vu_e):
            raise ValueError("cost LINEAR_LS: a terminal residual that depends on z")
        cost.Vx_e = Vx_e

    def _qp_options(self, so: Any) -> None:
        """The QP's knobs of :data:`OPTIONS` (None: acados' default)."""
        opts = self.opts
        if opts["hpipm_mode"] is not None:
            so.hpipm_mode = str(opts["hpipm_mode"])
        if opts["qp_tol"] is not None:
            so.qp_tol = float(opts["qp_tol"])
        if opts["qp_iter_max"] is not None:
            so.qp_solver_iter_max = int(opts["qp_iter_max"])
        if opts["qp_warm_start"] is not None:
            so.qp_solver_warm_start = int(opts["qp_warm_start"])
        if opts["levenberg_marquardt"] is not None:
            so.levenberg_marquardt = float(opts["levenberg_marquardt"])

    def _h_bounds(self, stage0: bool) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of ``con_h_expr``: the first stage's at stage 0, else the generic
        stage's and the wide bound on the first stage's own rows."""
        ocp, rows = self.ocp, self.rows
        if stage0:
            # at stage 0 the generic rows are the first stage's (matched in classify_rows)
            lo_s, hi_s = self._matched_bounds()
            lo_f, hi_f = ocp.lbg0[rows.h_first], ocp.ubg0[rows.h_first]
        else:
            lo_s, hi_s = ocp.lbg[rows.h_stage], ocp.ubg[rows.h_stage]
            lo_f, hi_f = np.full(len(rows.h_first), -WIDE), np.full(len(rows.h_first), WIDE)
        lo, hi = np.concatenate([lo_s, lo_f]), np.concatenate([hi_s, hi_f])
        return np.clip(lo, -WIDE, WIDE), np.clip(hi, -WIDE, WIDE)

    def _matched_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        ocp, rows = self.ocp, self.rows
        return ocp.lbg0[rows.matched], ocp.ubg0[rows.matched]

    def _box_entries(self) -> list[int]:
        finite = np.flatnonzero(np.isfinite(self.ocp.lbz) | np.isfinite(self.ocp.ubz))
        return sorted({*finite.tolist(), *self.rows.box_entry})

    def _path_box(self, bu: list[int]) -> tuple[np.ndarray, np.ndarray]:
        lo = np.clip(self.ocp.lbz[bu], -WIDE, WIDE)
        hi = np.clip(self.ocp.ubz[bu], -WIDE, WIDE)
        return lo, hi

    # --- stepping ------------------------------------------------------------------

    @property
    def warm(self) -> bool:
        """Whether the next solve starts from the previous solution."""
        return self._warm

    def reset(self) -> None:
        """Forget the warm start."""
        self._warm = False

    def solve(self, p: np.ndarray, guess: np.ndarray | None = None) -> Solution:
        """One step at the step's parameters p (measured state, force estimate), from the
        previous solution or else from ``guess`` (the NMPC's rolled-out candidate, in the
        problem's layout ``[z_0, x_1, z_1, ..., x_N]``)."""
        ocp, solver, N = self.ocp, self.solver, self.N
        x0_dm, par_dm = ocp.initial(p, ocp.theta)
        x0, par = np.asarray(x0_dm).ravel(), np.asarray(par_dm).ravel()
        start = time.perf_counter()
        lbu0, ubu0 = self._stage0_box(x0, par)
        boxed = time.perf_counter()
        if not self._warm:
            if guess is None:
                raise ValueError("no warm start: an initial guess is needed")
            solver.reset()  # a failed QP can leave NaN multipliers behind
            self._par_set = None
            self._initialize(x0, guess)
        elif self.opts["shift"]:
            self._shift()
        solver.set(0, "lbx", x0)
        solver.set(0, "ubx", x0)
        if lbu0.size:
            solver.set(0, "lbu", lbu0)
            solver.set(0, "ubu", ubu0)
        if self.opts["cost"] == "LINEAR_LS" and not np.array_equal(par, self._par):
            raise ValueError("cost LINEAR_LS: the parameters moved (a force estimate)")
        if self._par_set is None or not np.array_equal(par, self._par_set):
            for k in range(N + 1):
                solver.set(k, "p", np.append(par, 1.0 if k == 0 else 0.0))
            self._par_set = par
        solver.set(0, "x", x0)
        status = solver.solve()
        self.statuses[status] += 1
        self.acados_ms.append(1e3 * _scalar(solver.get_stats("time_tot")))
        iterations = int(_scalar(solver.get_stats("sqp_iter"))) or 1
        self.qp_iterations.append(int(np.sum(solver.get_stats("qp_iter"))))
        z0 = solver.get(0, "u")
        done = time.perf_counter()
        self.wall_ms.append(1e3 * (done - boxed))
        self.bounds_ms.append(1e3 * (boxed - start))
        held = bool(np.all(np.isfinite(z0))) and self._holds(x0, z0, par, lbu0, ubu0)
        self.stage0_misses += status in ACCEPTED and not held
        success = status in ACCEPTED and held
        self._warm = success
        x = np.full(self._size(), np.nan)
        x[: ocp.nz] = z0
        return Solution(
            x, success, iterations, f"acados status {status}", self.mode if success else ""
        )

    def _size(self) -> int:
        return self.N * ocp_block(self.ocp)

    def _stage0_box(self, x0: np.ndarray, par: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The stage-0 bounds of the boxed entries of z: the path box intersected with the
        first stage's one-entry rows at x(0) (for (19e): h(x(0)) +- Delta tau_max)."""
        bu = self._box_entries()
        if not bu:
            return np.zeros(0), np.zeros(0)
        lo, hi = (np.array(b) for b in self._path_box(bu))
        if self.rows.box:
            at_zero, slope = (np.asarray(v).ravel() for v in self._box0(x0, par))
            for n, (i, j) in enumerate(zip(self.rows.box, self.rows.box_entry, strict=True)):
                a, b = (
                    (self.ocp.lbg0[i] - at_zero[n]) / slope[n],
                    (self.ocp.ubg0[i] - at_zero[n]) / slope[n],
                )
                at = bu.index(j)
                lo[at] = max(lo[at], min(a, b))
                hi[at] = min(hi[at], max(a, b))
        return lo, hi

    def _holds(
        self, x0: np.ndarray, z0: np.ndarray, par: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> bool:
        """Whether z_0 satisfies the first stage's exact bounds and rows at x(0)."""
        tol = float(self.opts["tol_stage0"])
        ocp = self.ocp
        g0 = np.asarray(self._g0(x0, z0, par)).ravel()
        ok = bool(np.all(g0 <= ocp.ubg0 + tol) and np.all(g0 >= ocp.lbg0 - tol))
        ok &= bool(np.all(z0 <= ocp.ubz + tol) and np.all(z0 >= ocp.lbz - tol))
        return ok

    def _initialize(self, x0: np.ndarray, guess: np.ndarray) -> None:
        """Every stage's x and u from a guess in the problem's layout."""
        nz, nx = self.ocp.nz, self.ocp.nx
        blocks = np.asarray(guess, dtype=float).reshape(self.N, nz + nx)
        self.solver.set(0, "x", x0)
        for k in range(self.N):
            self.solver.set(k, "u", blocks[k, :nz])
            self.solver.set(k + 1, "x", blocks[k, nz:])

    def _shift(self) -> None:
        """The previous solution one stage later, the last stage repeated."""
        solver, N = self.solver, self.N
        xs = [solver.get(k, "x") for k in range(N + 1)]
        us = [solver.get(k, "u") for k in range(N)]
        for k in range(N):
            solver.set(k, "x", xs[k + 1])
            solver.set(k, "u", us[min(k + 1, N - 1)])
        solver.set(N, "x", xs[N])

    def clear_log(self) -> None:
        """Forget what was logged of earlier closed loops (statuses, times, misses)."""
        self.statuses.clear()
        for log in (self.acados_ms, self.wall_ms, self.bounds_ms, self.qp_iterations):
            log.clear()
        self.stage0_misses = 0

    def stats(self) -> dict[str, Any]:
        """What acados reported over the run: statuses, time_tot, first-stage misses."""

        def spread(values: list[float]) -> dict[str, float]:
            ms = np.array(values[1:] or values or [np.nan])
            return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99))}

        return {
            "statuses": {str(k): v for k, v in sorted(self.statuses.items())},
            "acados_time_tot_ms": spread(self.acados_ms),
            "acados_wall_ms": spread(self.wall_ms),
            "stage0_box_ms": spread(self.bounds_ms),
            "stage0_misses": self.stage0_misses,
            "qp_iterations": {
                "mean": float(np.mean(self.qp_iterations)) if self.qp_iterations else np.nan,
                "max": int(max(self.qp_iterations or [0])),
            },
            "options": {k: v for k, v in self.opts.items()},
        }


def _cython_solver(problem: AcadosOcp, json_file: str, folder: Path) -> Any:
    """acados' Cython interface to the solver (its setters and getters in compiled code,
    not ctypes): generated, built with ``make ocp_cython`` and imported from ``folder``."""
    AcadosOcpSolver.generate(problem, json_file=json_file)
    AcadosOcpSolver.build(problem.code_export_directory, with_cython=True, verbose=False)
    library = Path(problem.code_export_directory)
    if not list(library.glob("acados_ocp_solver_pyx*.so")):
        raise RuntimeError(
            f"acados' Cython interface was not built in {library} (needs cython in the "
            "peer's environment: `make acados`)"
        )
    sys.path.insert(0, str(folder))
    try:
        return AcadosOcpSolver.create_cython_solver(json_file)
    finally:
        sys.path.remove(str(folder))


def _scalar(value: Any) -> float:
    return float(np.asarray(value, dtype=float).ravel()[0])


def ocp_block(ocp: StageOCP) -> int:
    """Decision entries per stage in the problem's layout: z_k and x_k+1."""
    return ocp.nz + ocp.nx
