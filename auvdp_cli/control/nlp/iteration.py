"""The real-time iteration (the ``rti`` backend) on the stage-wise QPs of :mod:`.stagewise`,
in Python: what runs without a C compiler; with one, :mod:`.driver` runs the same
iteration in C, and these options and this first-stage check are its.

From the previous solution shifted by one stage, K full SQP steps a sample (the option
``max_iter``, default 1: one QP per sample), each one QP that HPIPM solves.
The step is applied when its first-stage decision satisfies the first stage's bounds and
rows exactly, evaluated again at the new point rather than taken from the QP: at the
measured state those constraints are linear in z_0 (docs/theory.md, "Real-time
iteration"), so any iterate that satisfies its QP's stage-0 rows satisfies them, whether
the iteration has converged or not. Otherwise (a QP that HPIPM did not finish can miss
them) the nearest point that holds them is applied: a QP in z_0 alone, exact by that
linearity (:meth:`StagewiseSolver.nearest_stage0`), checked again; only if none is found
does the step fail and the controller fall back to h(x). There is no rescue. A QP that
HPIPM did not finish gives no warm start: the next sample starts again from the candidate
rolled out.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import casadi as ca
import numpy as np

from auvdp_cli.control.nlp.solution import Solution
from auvdp_cli.control.nlp.stagewise import Horizon, StageCode, StageOCP

#: The options (``solver_options`` of a scenario entry) and their defaults: ``max_iter``
#: QPs a sample, ``penalty`` rho of the L1 penalty of the softened rows (in the scaled
#: objective's units; an exact penalty above the rows' multipliers), ``tol_stage0`` the
#: tolerance of the first-stage check (in the rows' own units), ``qp_iter_max`` HPIPM's
#: iterations a QP, and ``hessian``. A QP stopped at ``qp_iter_max`` is still applied
#: when its first stage holds, else projected onto it (and gives no warm start): 8 bounds
#: the step's time in the transient, where HPIPM takes 15 to 50 iterations, and keeps the
#: closed-loop cost within 3% of IPOPT's (docs/results.md).
OPTIONS: dict[str, float | str] = {
    "max_iter": 1,
    "penalty": 1e3,
    "tol_stage0": 1e-7,
    "qp_iter_max": 8,
    "hessian": "gauss-newton",
}
#: ``gauss-newton``: the least-squares cost's Hessian, positive semidefinite by
#: construction; ``exact``: the stage Lagrangians' Hessians with the previous QP's
#: multipliers, each block made positive definite (see ``stagewise.convexified``).
HESSIANS = ("gauss-newton", "exact")


class StagewiseSolver:
    """The ``rti`` backend of one controller, with the interface of
    :class:`.backends.Solver` (:meth:`solve`, :attr:`warm`, :meth:`reset`,
    :attr:`rescues`).

    Parameters
    ----------
    ocp : StageOCP
    code : StageCode
        Its compiled stage functions.
    N : int
        The horizon.
    options : mapping
        See :data:`OPTIONS`.

    Raises
    ------
    ValueError
        For an unknown option or Hessian.
    """

    backend = "rti"
    defaults = OPTIONS
    hessians: tuple[str, ...] = HESSIANS
    soften = True  # the rows that StageOCP.soft marks are softened

    def __init__(
        self, ocp: StageOCP, code: StageCode, N: int, options: Mapping[str, object]
    ) -> None:
        self._configure(ocp, options)
        penalty = self.opts.get("penalty", 0.0)  # only softened rows have one
        qp_iter_max = int(self.opts["qp_iter_max"])
        self.horizon = Horizon(ocp, code, N, penalty, self.soften, qp_iter_max)
        self._w: np.ndarray | None = None
        self._lam = np.zeros(self.horizon.rows)

    def _configure(self, ocp: StageOCP, options: Mapping[str, object]) -> None:
        """The options, and the first stage's check and projection."""
        unknown = sorted(set(options) - set(self.defaults))
        if unknown:
            known = ", ".join(self.defaults)
            raise ValueError(f"unknown {self.backend} options {unknown}; known: {known}")
        opts = {**self.defaults, **options}
        self.hessian = str(opts.pop("hessian"))
        if self.hessian not in self.hessians:
            known = ", ".join(self.hessians)
            raise ValueError(f"hessian {self.hessian!r}: use one of {known}")
        self.opts = {k: float(v) for k, v in opts.items()}  # type: ignore[arg-type]
        self.max_iter = int(self.opts["max_iter"])
        self.ocp = ocp
        self.rescues = 0  # no rescue solver: always 0
        self._theta = ca.DM(ocp.theta)
        x, z, par = (ca.SX.sym(n, ocp.first.size1_in(i)) for i, n in enumerate("xzp"))
        rows = ocp.first(x, z, par)[3]
        excess = ca.vertcat(
            ca.DM(ocp.lbz) - z, z - ca.DM(ocp.ubz), ca.DM(ocp.lbg0) - rows, rows - ca.DM(ocp.ubg0)
        )
        #: (x0, z_0, par) -> the largest excess of z_0 over the first stage's bounds and
        #: rows (<= 0: they hold; NaN when z_0 is not finite: fmax drops a NaN, the sum
        #: carries it)
        self.stage0_excess = ca.Function(
            "stage0_excess", [x, z, par], [ca.mmax(excess) + 0 * ca.sum1(z)]
        )
        self._jac0 = ca.Function("jac0", [x, z, par], [rows, ca.jacobian(rows, z)])
        self._nearest = _nearest_qp(ocp.nz, rows.numel())

    @property
    def warm(self) -> bool:
        """Whether the next solve starts from the previous solution."""
        return self._w is not None

    def reset(self) -> None:
        """Forget the warm start and the multipliers."""
        self._w = None
        self._lam = np.zeros(self.horizon.rows)

    def solve(self, p: np.ndarray, guess: np.ndarray | None = None) -> Solution:
        """One sample at the step's parameters p, from the warm start or else from
        ``guess`` (both in the transcription's order, see :class:`.backends.Problem`)."""
        if self._w is None:
            if guess is None:
                raise ValueError("no warm start: an initial guess is needed")
            w = self.horizon.from_problem(np.asarray(guess, dtype=float))
        else:
            w = self._w
        x0, par = self.ocp.initial(p, self._theta)
        iterate, its, status, finished = self._iterate(w, x0, par)
        if iterate is None:
            self.reset()
            return self._failure(its, status)
        w = iterate
        if not self.stage0_holds(w[: self.ocp.nz], x0, par):
            self.reset()
            z0 = self.nearest_stage0(w[: self.ocp.nz], x0, par)
            if z0 is None:
                return self._failure(its, f"{status}: the first stage's rows fail")
            w[: self.ocp.nz] = z0
            return Solution(w[self.horizon.keep], True, its, f"{status}, projected", self.backend)
        if finished:
            self._w = self.horizon.shift(w)
            self._lam = self.horizon.shift_multipliers(self._lam)
        else:  # unfinished: its first stage is exact, the rest no warm start
            self.reset()
        return Solution(w[self.horizon.keep], True, its, status, self.backend)

    def _iterate(
        self, w: np.ndarray, x0: Any, par: Any
    ) -> tuple[np.ndarray | None, int, str, bool]:
        """``max_iter`` full QP steps from w: (the iterate, None on a failed QP; the
        QPs solved; the status; whether the last QP finished, so the iterate may warm-start
        the next sample)."""
        if self.max_iter < 1:
            return None, 0, "no QP (max_iter 0)", False
        status = "no QP"
        for its in range(1, self.max_iter + 1):
            dw, status = self._qp(w, x0, par)
            if dw is None:
                return None, its, f"QP failed: {status}", False
            w = w + dw
        return w, self.max_iter, f"HPIPM {status}", status == "0"

    def stage0_holds(self, z0: np.ndarray, x0: Any, par: Any) -> bool:
        """Whether z_0 satisfies the first stage's bounds and rows within ``tol_stage0``,
        evaluated at z_0 itself (x0 and par as ``StageOCP.initial`` gives them)."""
        return bool(float(self.stage0_excess(x0, z0, par)) <= self.opts["tol_stage0"])

    def nearest_stage0(self, z_qp: np.ndarray, x0: Any, par: Any) -> np.ndarray | None:
        """The point nearest z_qp that satisfies the first stage's bounds and rows, checked
        again with :meth:`stage0_holds`; None if there is none (or it is not found).

        At the measured state those rows are linear in z_0 (docs/theory.md), so they are
        r(z) = r(z_qp) + J (z - z_qp) exactly, and the point is the solution of a QP in the
        nz entries of z_0: min |dz|^2 s.t. lbg0 <= r + J dz <= ubg0, lbz <= z_qp + dz <= ubz.
        """
        if not np.all(np.isfinite(z_qp)):
            return None
        ocp = self.ocp
        r, J = (m.full() for m in self._jac0(x0, z_qp, par))
        r = r.ravel()
        result = self._nearest(
            h=ca.DM.eye(ocp.nz),
            a=J,
            lba=ocp.lbg0 - r,
            uba=ocp.ubg0 - r,
            lbx=ocp.lbz - z_qp,
            ubx=ocp.ubz - z_qp,
        )
        z0 = z_qp + result["x"].full().ravel()
        return z0 if self.stage0_holds(z0, x0, par) else None

    def _qp(self, w: np.ndarray, x0: Any, par: Any) -> tuple[np.ndarray | None, str]:
        """The QP step at w: (dw, HPIPM's status), dw None when it is not finite; keeps
        the QP's multipliers for the next exact Hessian."""
        lam = self._lam if self.hessian == "exact" else np.zeros(self.horizon.rows)
        data = self.horizon.assemble(w, lam, x0, par)
        keys = ("h", "g", "a", "lba", "uba", "lbx", "ubx")
        result = self.horizon.qp.call(dict(zip(keys, data[:7], strict=True)))
        dw = result["x"].full().ravel()
        status = str(self.horizon.qp.stats().get("return_status", ""))
        multipliers = result["lam_a"].full().ravel()
        if not (np.all(np.isfinite(dw)) and np.all(np.isfinite(multipliers))):
            return None, status or "not finite"
        self._lam = multipliers
        return dw, status

    def _failure(self, iterations: int, status: str) -> Solution:
        return Solution(np.full(int(self.horizon.keep.sum()), np.nan), False, iterations, status)


def _nearest_qp(nz: int, rows: int) -> ca.Function:
    """CasADi's own active-set QP solver (``qrqp``) for the dense nz-variable projection of
    :meth:`StagewiseSolver.nearest_stage0`."""
    structure = {"h": ca.Sparsity.dense(nz, nz), "a": ca.Sparsity.dense(rows, nz)}
    options = {"print_iter": False, "print_header": False, "print_info": False}
    return ca.conic("nearest_stage0", "qrqp", structure, {"error_on_fail": False, **options})
