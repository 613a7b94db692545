"""The stage-wise SQP iteration in C (``driver.c``), for the ``rti`` and ``sqp`` backends.

One C call a sample: the loop over the stages evaluates the compiled stage functions of
:mod:`.stagewise` (through their C symbols), fills HPIPM's OCP QP stage by stage, solves
it and takes the step; ``sqp`` adds the convergence test (constraint violation and
Lagrangian gradient below ``tol``), with full steps, halved only into points where the
stage functions are not finite. HPIPM is the one CasADi ships (its library and headers in
the casadi package). Nothing of it depends on the horizon or the controller: ``driver.c``
is compiled once into the cache of :mod:`.cache` and serves every controller, horizon and
dt.

The Python loops of :mod:`.iteration` and :mod:`.sqp` remain for a machine without a C
compiler (the stage functions then run in CasADi's virtual machine); the tests check that
both give the same steps.
"""

from __future__ import annotations

import ctypes
import os
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from auvdp_cli.control.nlp import cache, iteration, sqp
from auvdp_cli.control.nlp.iteration import StagewiseSolver
from auvdp_cli.control.nlp.solution import Solution
from auvdp_cli.control.nlp.stagewise import (
    CODE_FIELDS,
    SLACK_REGULARIZATION,
    StageCode,
    StageOCP,
)

SOURCE = Path(__file__).with_name("driver.c")
#: The environment variable that, set to 0, runs the Python loops of :mod:`.iteration` and
#: :mod:`.sqp` instead of the driver (they are what runs without a C compiler)
PORTABLE = "AUVDP_DRIVER"
#: HPIPM's tolerance on its residuals (stationarity, equalities, inequalities,
#: complementarity), below the iteration's
QP_TOLERANCE = 1e-8
#: HPIPM's modes (enum hpipm_mode)
MODES = {"speed_abs": 0, "speed": 1, "balance": 2, "robust": 3}
#: HPIPM's Riccati recursion per backend, 1 square-root (the default of every mode), 0
#: classical. The square-root recursion factorizes each cost-to-go P_k by Cholesky;
#: ``sqp``'s exact Hessian passes the convexity test (R + B'PB positive definite) with P_k
#: that are not, and its QPs then stalled: in the paper scenario's transient they ran to
#: the cap of 30 iterations with the stationarity residual stuck at 1e-5 to 1e-4, as large
#: as the residual of HPIPM's own linear solves (docs/results.md). ``rti``'s Hessians
#: (Gauss-Newton, or convexified per stage) keep the default.
RICCATI = {"sqp": 0, "rti": 1}
#: the Hessian codes of ``auvdp_solve``
_HESSIAN_CODES = {
    ("rti", "gauss-newton"): 0,
    ("rti", "exact"): 1,  # the Lagrangian's with the last QP's multipliers, convexified
    ("sqp", "gauss-newton"): 0,
    ("sqp", "convexified"): 1,
    ("sqp", "exact"): 2,
}
_STATS = 12  # see auvdp_solve
#: auvdp_solve's ``backtrack``: full steps (rti), a step halved into finite values (sqp from
#: a warm start), the filter line search (sqp from a start that is no warm start)
_FULL_STEPS, _FINITE_STEPS, _FILTER = 0, 1, 2
_double_p = ctypes.POINTER(ctypes.c_double)

_libraries: dict[Path, tuple[ctypes.CDLL | None, str]] = {}  # per cache folder


def library() -> tuple[ctypes.CDLL | None, str]:
    """The compiled driver (from the cache or compiled now), or None and why."""
    key = cache.cache_dir()
    if key not in _libraries:
        folder = Path(ca.__file__).parent
        flags = (
            f"-I{folder / 'include'}",
            f"-L{folder}",
            f"-Wl,-rpath,{folder}",
            "-lhpipm",
            "-lblasfeo",
        )
        path, problem = cache.library(SOURCE.read_text(), "driver", flags)
        lib = None if path is None else _declare(ctypes.CDLL(str(path)))
        _libraries[key] = (lib, problem)
    return _libraries[key]


def _declare(lib: ctypes.CDLL) -> ctypes.CDLL:
    vp, i, d = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
    lib.auvdp_create.restype = vp
    lib.auvdp_create.argtypes = [i] * 7 + [vp, vp, vp, d, d, vp, i, i, d, i]
    lib.auvdp_solve.restype = i
    lib.auvdp_solve.argtypes = [vp, vp, vp, vp, i, i, d, i, d, vp, vp]
    lib.auvdp_shift.argtypes = [vp, vp]
    lib.auvdp_reset_multipliers.argtypes = [vp]
    lib.auvdp_free.argtypes = [vp]
    lib.auvdp_nearest.argtypes = [i, i, vp, vp, vp]
    return lib


class _Handle:
    """The C driver of one horizon, freed with the object."""

    def __init__(self, lib: ctypes.CDLL, pointer: int) -> None:
        self.lib, self.pointer = lib, pointer

    def __del__(self) -> None:
        if self.pointer:
            self.lib.auvdp_free(self.pointer)
            self.pointer = 0


class DriverSolver(StagewiseSolver):
    """The ``rti`` or ``sqp`` backend of one controller on the C driver, with the
    interface and options of :class:`.iteration.StagewiseSolver` (``rti``) or
    :class:`.sqp.SQPSolver` (``sqp``): the same NLP, the same first-stage check and
    projection, the same warm start; only the loop runs in C.

    ``rti``: ``max_iter`` full QP steps, the rows that ``StageOCP.soft`` marks softened
    (HPIPM's own slacks, penalty ``penalty``), HPIPM in ``speed`` mode. ``sqp``: up to
    ``max_iter`` iterations until the violation and the Lagrangian gradient are below
    ``tol``, every row hard, full steps from a warm start, HPIPM in ``balance`` mode (the
    convergence test uses its multipliers) with the classical Riccati recursion
    (:data:`RICCATI`); from a start that is no warm start (the roll-out of the candidate),
    up to ``max_iter_cold`` iterations with a filter line search.
    """

    def __init__(
        self,
        ocp: StageOCP,
        code: StageCode,
        N: int,
        options: Mapping[str, object],
        backend: str,
        lib: ctypes.CDLL,
    ) -> None:
        self.backend = backend
        self.defaults = sqp.OPTIONS if backend == "sqp" else iteration.OPTIONS
        self.hessians = sqp.HESSIANS if backend == "sqp" else iteration.HESSIANS
        self.soften = backend == "rti"
        self._configure(ocp, options)
        assert code.library is not None
        self.N = N
        self._code = ctypes.CDLL(str(code.library))
        symbols = [getattr(self._code, f.name()) for f in (getattr(code, c) for c in CODE_FIELDS)]
        fns = (ctypes.c_void_p * len(symbols))(*[ctypes.cast(s, ctypes.c_void_p) for s in symbols])
        work = np.zeros(4, dtype=np.int64)
        for field in CODE_FIELDS:
            sizes = [ctypes.c_longlong() for _ in range(4)]
            getattr(self._code, f"{getattr(code, field).name()}_work")(*map(ctypes.byref, sizes))
            work = np.maximum(work, [s.value for s in sizes])
        soft = np.flatnonzero(ocp.soft) if self.soften else np.zeros(0, dtype=int)
        self._soft = soft.astype(np.int32)
        bounds = np.concatenate([ocp.lbz, ocp.ubz, ocp.lbg0, ocp.ubg0, ocp.lbg, ocp.ubg])
        self._bounds = np.ascontiguousarray(bounds, dtype=float)
        self._work = work + 1
        mode = MODES["balance" if backend == "sqp" else "speed"]
        pointer = lib.auvdp_create(
            N,
            ocp.nx,
            ocp.nz,
            ocp.lbg0.size,
            ocp.lbg.size,
            soft.size,
            int(ocp.first.size1_in(2)),
            ctypes.cast(fns, ctypes.c_void_p),
            self._bounds.ctypes.data,
            self._soft.ctypes.data,
            float(self.opts.get("penalty", 0.0)),
            SLACK_REGULARIZATION,
            self._work.ctypes.data,
            mode,
            int(self.opts["qp_iter_max"]),
            QP_TOLERANCE,
            RICCATI[backend],
        )
        if not pointer:
            raise RuntimeError("the C driver could not allocate its memory")
        self._handle = _Handle(lib, pointer)
        self._lib = lib
        self._fns = fns  # kept alive with the driver
        self.size = ocp.nz + (N - 1) * (ocp.nx + ocp.nz) + ocp.nx
        self._w: np.ndarray | None = None
        self._dw = np.zeros(self.size)
        self._stats = np.zeros(_STATS)
        self._code_hessian = _HESSIAN_CODES[(backend, self.hessian)]
        self._tol = self.opts.get("tol", 0.0)  # sqp's; rti has no convergence test
        self._backtrack = _FINITE_STEPS if backend == "sqp" else _FULL_STEPS
        #: sqp from a start that is no warm start: its iterations and the filter line search
        cold = self.opts.get("max_iter_cold")
        self._cold = None if cold is None else (sqp.cold_iterations(self.max_iter, cold), _FILTER)
        self._initial = ocp.initial

    def reset(self) -> None:
        """Forget the warm start and the multipliers."""
        self._w = None
        self._lib.auvdp_reset_multipliers(self._handle.pointer)

    def solve(self, p: np.ndarray, guess: np.ndarray | None = None) -> Solution:
        """One sample at the step's parameters p, from the warm start or else from
        ``guess`` (both in the transcription's order, see :class:`.backends.Problem`)."""
        max_iter, backtrack = self.max_iter, self._backtrack
        if self._w is None:
            if guess is None:
                raise ValueError("no warm start: an initial guess is needed")
            self._w = np.array(guess, dtype=float)
            max_iter, backtrack = self._cold or (max_iter, backtrack)
        w = self._w
        x0_dm, par_dm = self._initial(p, self._theta)
        x0, par = x0_dm.full().ravel(), par_dm.full().ravel()
        rc = self._lib.auvdp_solve(
            self._handle.pointer,
            x0.ctypes.data,
            par.ctypes.data,
            w.ctypes.data,
            self._code_hessian,
            max_iter,
            self._tol,
            backtrack,
            self.opts["tol_stage0"],
            self._dw.ctypes.data,
            self._stats.ctypes.data,
        )
        its, qp_status, converged, excess, projected = (self._stats[i] for i in (0, 1, 3, 7, 9))
        its = int(its)
        status = self._status(rc, int(qp_status), bool(converged))
        if projected:  # the first stage missed its rows: the C loop projected it onto them
            status += ", projected"
        if rc == 1:
            self.reset()
            return self._failure(its, status)
        if rc == 2:  # the first QP failed: w is still the start; apply it projected
            excess = np.inf
        if its == 0 and not converged:  # nothing solved (max_iter 0)
            self.reset()
            return self._failure(0, f"{status} (no iteration)")
        finished = converged if self.backend == "sqp" else qp_status == 0
        if excess <= self.opts["tol_stage0"]:  # NaN fails this test
            z = w.copy()
            if projected:  # the next sample starts from a roll-out
                self.reset()
            elif finished or self.backend == "sqp":
                # sqp: converged or not, the iterate warm-starts the next sample, which goes
                # on from it; rti: an unfinished QP gives no warm start
                self._lib.auvdp_shift(self._handle.pointer, w.ctypes.data)
            else:
                self.reset()
            return Solution(z, True, its, status, self.backend)
        # the first stage misses its rows (or the first QP failed): the next sample starts
        # from a roll-out, and this one applies the iterate (the start) projected onto them
        self.reset()
        z0 = self.nearest_stage0(w[: self.ocp.nz], x0_dm, par_dm)
        if z0 is None:
            return self._failure(its, f"{status}: the first stage's rows fail")
        z = w.copy()
        z[: self.ocp.nz] = z0
        return Solution(z, True, its, f"{status}, projected", self.backend)

    def _status(self, rc: int, qp_status: int, converged: bool) -> str:
        if rc == 1:
            return "stage functions not finite"
        if rc == 2:
            return f"QP failed: HPIPM {qp_status}, the start"
        if self.backend == "sqp":
            return "converged" if converged else f"max_iter reached (HPIPM {qp_status})"
        return f"HPIPM {qp_status}"

    def _failure(self, iterations: int, status: str) -> Solution:
        return Solution(np.full(self.size, np.nan), False, iterations, status)


def make(
    backend: str, ocp: StageOCP, code: StageCode, N: int, options: Mapping[str, object]
) -> Any:
    """The backend's solver on the C driver, or None without a compiled driver (or stage
    code), or when ``AUVDP_DRIVER=0`` asks for the Python loops (:data:`PORTABLE`)."""
    if code.library is None or os.environ.get(PORTABLE, "1") == "0":
        return None
    lib, problem = library()
    if lib is None:
        warnings.warn(f"{problem}: the {backend} loop runs in Python (slower)", stacklevel=3)
        return None
    return DriverSolver(ocp, code, N, options, backend, lib)


__all__ = ["MODES", "PORTABLE", "RICCATI", "DriverSolver", "library", "make"]
