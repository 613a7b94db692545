"""The NLP engine of the ``sqp`` and ``rti`` backends: the stage-wise SQP iteration in C
(``engine.c``, compiled once into the cache of :mod:`auvdp_cli.cache` for every controller, horizon
and dt), behind a typed façade: options records, the C records mirrored as ctypes
structures field for field, named statistics, enums for the codes.

One C call a sample computes the step's parameters (the compiled :attr:`.ocp.StageOCP.initial`),
loops over the stages, evaluates the compiled stage functions of
:mod:`.ocp` through their C symbols, fills HPIPM's OCP QP stage by stage (the HPIPM of the
casadi package), solves it and takes the step. Before the iterate is applied, its z_0 is
checked against the first stage's exact constraints (linear in z_0 at the measured state,
docs/explanation/theory.md), and moved to the nearest point that holds them if it misses
them; only when none exists does the step fail and the controller fall back to h(x).
"""

from __future__ import annotations

import ctypes
import enum
import math
import weakref
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, ClassVar

import casadi as ca
import numpy as np

from auvdp_cli import cache
from auvdp_cli.control.nlp.ocp import SLACK_REGULARIZATION, StageCode, StageOCP, compile_stages
from auvdp_cli.control.nlp.solution import Solution

SOURCE = Path(__file__).with_name("engine.c")


class Hessian(enum.IntEnum):
    """The QP's Hessian: the cost's; the Lagrangian's made positive definite stage by stage
    (``ocp.convexified``); the Lagrangian's, convexified where it fails a Riccati test."""

    GAUSS_NEWTON = 0
    EXACT_CONVEXIFIED = 1
    EXACT = 2


class LineSearch(enum.IntEnum):
    """The step along a QP's direction: full, halved into finite values, or a filter."""

    FULL_STEPS = 0
    FINITE_STEPS = 1
    FILTER = 2


class Outcome(enum.IntEnum):
    """What ``auvdp_solve`` returns (``engine.c``)."""

    SOLVED = 0
    NOT_FINITE = 1
    FIRST_QP_FAILED = 2


class QPMode(enum.IntEnum):
    """HPIPM's modes (its enum hpipm_mode)."""

    SPEED_ABS = 0
    SPEED = 1
    BALANCE = 2
    ROBUST = 3


@dataclass(frozen=True)
class RTIOptions:
    """The ``rti`` backend's options (``solver_options`` of a scenario entry): ``max_iter``
    full QP steps a sample; ``penalty`` rho of the L1 penalty of the softened rows (in the
    scaled objective's units; an exact penalty above the rows' multipliers); ``tol_stage0``
    the tolerance of the first-stage check (in the rows' own units); ``qp_iter_max``
    HPIPM's iterations a QP (a QP stopped there is applied when its first stage holds, else
    projected onto it, and gives no warm start; 20 bounds the step's time in the transient,
    where the warm-started QPs of the paper scenario take 5 to 15); ``qp_tol`` HPIPM's
    tolerance on each of its residuals (stationarity, equalities, inequalities,
    complementarity); ``hessian`` ``gauss-newton`` or ``exact`` (convexified).

    HPIPM runs in ``speed`` mode: the iteration uses the QP's primal step and, with the
    exact Hessian only, its multipliers as estimates for the next QP. Each QP of a warm
    start starts HPIPM's interior-point iteration from the last solved QP's multipliers and
    slacks, shifted by one stage with the iterate (``engine.c``, ``warm_here``): on the
    paper scenario 2.6 to 5.4 iterations a step on average (N = 5 to 40), against 3.8 to
    7.2 from HPIPM's cold start with the same cap and tolerance. Its Riccati recursion is
    the classical one, which needs R + B'PB positive definite (these Hessians, positive
    definite per stage, keep it so; 3-5% faster than the square-root one, the same
    iterations), and the QP boxes only the decisions with a finite bound (none of
    ``nmpc``'s forces: 4-5% of its C call). Each hard row of the QP is divided by its
    largest finite bound (the soft rows stay in their penalty's units): the warm start
    lifts every multiplier and slack below 0.1 to 0.1, which on a row bounded by +-500 in
    its own units put the complementarity of the inactive rows at 0.1 x 500 and cost
    iterations (``nmpc`` 2.5 to 2.7 iterations a step instead of 2.6 to 3.2, ``inmpc`` at
    N = 40 4.6 instead of 5.4).
    """

    max_iter: int = 1
    penalty: float = 1e3
    tol_stage0: float = 1e-7
    qp_iter_max: int = 20
    qp_tol: float = 1e-5
    hessian: str = "gauss-newton"

    backend: ClassVar[str] = "rti"
    hessians: ClassVar[dict[str, Hessian]] = {
        "gauss-newton": Hessian.GAUSS_NEWTON,
        "exact": Hessian.EXACT_CONVEXIFIED,
    }
    softened: ClassVar[bool] = True  # the rows StageOCP.soft marks
    tol: ClassVar[float] = 0.0  # no convergence test
    line_search: ClassVar[LineSearch] = LineSearch.FULL_STEPS
    cold_line_search: ClassVar[LineSearch] = LineSearch.FULL_STEPS
    qp_mode: ClassVar[QPMode] = QPMode.SPEED
    riccati: ClassVar[int] = 0  # classical
    qp_warm_start: ClassVar[int] = 1  # from the shifted last QP's multipliers and slacks
    finite_boxes: ClassVar[int] = 1  # only the decisions with a finite bound boxed
    scale_rows: ClassVar[int] = 1  # each hard row divided by its largest finite bound

    @property
    def max_iter_cold(self) -> int:
        """The iterations of a sample without a warm start: ``max_iter``."""
        return self.max_iter


@dataclass(frozen=True)
class SQPOptions:
    """The ``sqp`` backend's options (``solver_options`` of a scenario entry): ``max_iter``
    SQP iterations a sample (full steps, halved only into points where the stage functions
    are not finite); ``max_iter_cold`` those of a sample without a warm start (the first,
    and after a reset: from the roll-out of the candidate, with the filter line search; at
    least ``max_iter``); ``tol`` the tolerance on the scaled NLP's violation and Lagrangian
    gradient (inf-norms); ``tol_stage0`` that of the first-stage check (in the rows' own
    units); ``qp_iter_max`` HPIPM's iterations a QP and ``qp_tol`` its tolerance;
    ``hessian`` ``exact``, ``convexified`` or ``gauss-newton``. Converged or not, the
    iterate warm-starts the next sample.

    HPIPM runs in ``balance`` mode (the convergence test needs the QP's multipliers; in
    ``speed`` mode they stayed inexact on a few steps of the paper scenario's transient,
    which then never converged) with the classical Riccati recursion: the square-root one
    factorizes each cost-to-go P_k by Cholesky, which the exact Hessian does not keep
    positive definite, and its QPs stalled in the transient.
    """

    max_iter: int = 4
    max_iter_cold: int = 20
    tol: float = 1e-6
    tol_stage0: float = 1e-7
    qp_iter_max: int = 30
    qp_tol: float = 1e-8
    hessian: str = "exact"

    backend: ClassVar[str] = "sqp"
    hessians: ClassVar[dict[str, Hessian]] = {
        "exact": Hessian.EXACT,
        "convexified": Hessian.EXACT_CONVEXIFIED,
        "gauss-newton": Hessian.GAUSS_NEWTON,
    }
    softened: ClassVar[bool] = False  # the NLP as written
    penalty: ClassVar[float] = 0.0
    line_search: ClassVar[LineSearch] = LineSearch.FINITE_STEPS
    cold_line_search: ClassVar[LineSearch] = LineSearch.FILTER
    qp_mode: ClassVar[QPMode] = QPMode.BALANCE
    riccati: ClassVar[int] = 0  # classical
    qp_warm_start: ClassVar[int] = 0  # HPIPM's cold start
    finite_boxes: ClassVar[int] = 0  # every decision boxed, the infinite bounds masked
    scale_rows: ClassVar[int] = 0  # the rows as written


Options = RTIOptions | SQPOptions
OPTIONS: dict[str, type[RTIOptions] | type[SQPOptions]] = {"rti": RTIOptions, "sqp": SQPOptions}


#: The valid values of each numeric option: (">=" or ">", bound), finite; an option out of
#: its range would leave the solver nothing to do (``qp_iter_max = 0``: no QP iteration)
RANGES: dict[str, tuple[str, float]] = {
    "max_iter": (">=", 0),  # 0: no iteration, every step falls back to h(x), counted so
    "max_iter_cold": (">=", 0),
    "penalty": (">", 0.0),
    "tol": (">", 0.0),
    "tol_stage0": (">", 0.0),
    "qp_iter_max": (">=", 1),
    "qp_tol": (">", 0.0),
}


def valid_values(kind: type[RTIOptions] | type[SQPOptions], name: str) -> str:
    """An option's valid values, as the reference shows them."""
    if name == "hessian":
        return " or ".join(f"`{h}`" for h in kind.hessians)
    sign, bound = RANGES[name]
    return (
        f"{'an integer' if isinstance(getattr(kind, name), int) else 'a number'} {sign} {bound:g}"
    )


def options_of(backend: str, given: Mapping[str, object]) -> Options:
    """The backend's options from a scenario's ``solver_options``.

    Raises
    ------
    ValueError
        For an unknown option, a value of the wrong type or out of its range
        (:data:`RANGES`), or an unknown Hessian.
    """
    kind = OPTIONS[backend]
    names = [f.name for f in fields(kind)]
    unknown = sorted(set(given) - set(names))
    if unknown:
        known = ", ".join(names)
        option = unknown[0] if len(unknown) == 1 else ""
        raise OptionError(f"unknown {backend} options {unknown}; known: {known}", option)
    values: dict[str, Any] = {}
    for name, value in given.items():
        default = getattr(kind, name)
        if isinstance(default, str):
            values[name] = str(value)
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            values[name] = _in_range(backend, name, value, type(default))
        else:
            raise OptionError(f"{backend} option {name}: a number, not {value!r}", name)
    options = kind(**values)
    if options.hessian not in kind.hessians:
        choices = ", ".join(kind.hessians)
        raise OptionError(f"hessian {options.hessian!r}: use one of {choices}", "hessian")
    return options


class OptionError(ValueError):
    """An option the backend refuses; ``option`` names it ("" for several)."""

    def __init__(self, message: str, option: str = "") -> None:
        super().__init__(message)
        self.option = option


def _in_range(backend: str, name: str, value: float, kind: type) -> Any:
    sign, bound = RANGES[name]
    held = math.isfinite(value) and (value >= bound if sign == ">=" else value > bound)
    if kind is int and held and value != int(value):
        held = False
    if not held:
        wanted = f"{'an integer' if kind is int else 'a finite number'} {sign} {bound:g}"
        raise OptionError(f"{backend} option {name}: {value!r} is not {wanted}", name)
    return kind(value)


# --- the C records, field for field ---------------------------------------------------------

_vp, _int, _dbl = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
_dp, _ip, _lp = ctypes.POINTER(_dbl), ctypes.POINTER(_int), ctypes.POINTER(ctypes.c_longlong)


class _Config(ctypes.Structure):
    _fields_ = [
        *[(n, _int) for n in ("N", "nx", "nz", "ng0", "ng", "ns", "npar")],
        ("functions", _vp),
        ("bounds", _dp),
        ("soft", _ip),
        *[(n, _dbl) for n in ("penalty", "slack_regularization")],
        ("work", _lp),
        *[(n, _int) for n in ("qp_mode", "qp_iter_max")],
        ("qp_tol", _dbl),
        ("riccati", _int),
        *[(n, _int) for n in ("np", "ntheta")],
        ("theta", _dp),
        ("warm_start", _int),
        ("finite_boxes", _int),
        ("scale_rows", _int),
    ]


class _Iteration(ctypes.Structure):
    _fields_ = [
        *[(n, _int) for n in ("hessian", "max_iter")],
        ("tol", _dbl),
        ("line_search", _int),
    ]


class Statistics(ctypes.Structure):
    """What one sample's iteration reports: the fields of ``auvdp_stats`` (``engine.c``
    says what each is): QPs solved, HPIPM's status and iterations, convergence, the
    violation, stationarity and cost, the first stage's excess, convexified QPs, where the
    Riccati test last failed."""

    _fields_ = [
        *[(n, _int) for n in ("iterations", "qp_status", "qp_iterations", "converged")],
        *[(n, _dbl) for n in ("violation", "stationarity", "cost", "stage0_excess")],
        *[(n, _int) for n in ("convexified", "bad_stage", "bad_input")],
    ]


_libraries: dict[Path, tuple[ctypes.CDLL | None, str]] = {}  # per cache folder


def library() -> tuple[ctypes.CDLL | None, str]:
    """The compiled engine (from the cache or compiled now), or None and why."""
    key = cache.cache_dir()
    if key not in _libraries:
        folder = Path(ca.__file__).parent
        include = folder / "include"
        flags = (f"-I{include}", f"-L{folder}", f"-Wl,-rpath,{folder}", "-lhpipm", "-lblasfeo")
        path, problem = cache.library(SOURCE.read_text(), "engine", flags)
        lib = None if path is None else _declare(ctypes.CDLL(str(path)))
        _libraries[key] = (lib, problem)
    return _libraries[key]


def _declare(lib: ctypes.CDLL) -> ctypes.CDLL:
    lib.auvdp_create.restype = _vp
    lib.auvdp_create.argtypes = [ctypes.POINTER(_Config)]
    lib.auvdp_solve.restype = _int
    lib.auvdp_solve.argtypes = [_vp, _vp, _vp, _vp, ctypes.POINTER(_Iteration), _vp, _vp]
    lib.auvdp_step.restype = _int
    lib.auvdp_step.argtypes = [_vp] * 8
    lib.auvdp_shift.argtypes = [_vp, _vp]
    lib.auvdp_reset_multipliers.argtypes = [_vp]
    lib.auvdp_free.argtypes = [_vp]
    lib.auvdp_stage0_excess.restype = _dbl
    lib.auvdp_stage0_excess.argtypes = [_vp, _vp, _vp, _vp]
    return lib


class Engine:
    """The ``rti`` or ``sqp`` backend of one controller, horizon N, on the C engine.

    :meth:`solve` runs one sample from the warm start (the previous iterate shifted by one
    stage, with its multipliers) or, after :meth:`reset`, from a given initial guess, in
    the layout of :class:`.ocp.Transcription`. :attr:`statistics` are the last sample's.
    """

    def __init__(
        self, ocp: StageOCP, code: StageCode, N: int, options: Options, lib: ctypes.CDLL
    ) -> None:
        self.backend, self.ocp, self.N, self.options = options.backend, ocp, N, options
        self.size = ocp.nz + (N - 1) * (ocp.nx + ocp.nz) + ocp.nx
        self._lib = lib
        self._code = ctypes.CDLL(str(code.library))  # kept open: the engine calls into it
        symbols = [getattr(self._code, name) for name in code.names]
        functions = (_vp * len(symbols))(*[ctypes.cast(s, _vp) for s in symbols])
        work = np.zeros(4, dtype=np.int64)
        for name in code.names:
            sizes = [ctypes.c_longlong() for _ in range(4)]
            getattr(self._code, f"{name}_work")(*map(ctypes.byref, sizes))
            work = np.maximum(work, [s.value for s in sizes])
        # auvdp_create copies what the arrays hold
        bounds = np.concatenate(
            [ocp.lbz, ocp.ubz, ocp.lbg0, ocp.ubg0, ocp.lbg, ocp.ubg], dtype=float
        )
        soft = np.flatnonzero(ocp.soft & options.softened).astype(np.int32)
        work = np.ascontiguousarray(work + 1, dtype=np.int64)
        theta = np.ascontiguousarray(ocp.theta, dtype=float)
        npar = ocp.first.size1_in(2)
        config = _Config(
            N=N, nx=ocp.nx, nz=ocp.nz, ng0=ocp.lbg0.size, ng=ocp.lbg.size, ns=soft.size,
            npar=npar, functions=ctypes.cast(functions, _vp),
            bounds=bounds.ctypes.data_as(_dp), soft=soft.ctypes.data_as(_ip),
            penalty=options.penalty, slack_regularization=SLACK_REGULARIZATION,
            work=work.ctypes.data_as(_lp), qp_mode=options.qp_mode,
            qp_iter_max=options.qp_iter_max, qp_tol=options.qp_tol, riccati=options.riccati,
            np=ocp.initial.size1_in(0), ntheta=theta.size, theta=theta.ctypes.data_as(_dp),
            warm_start=options.qp_warm_start, finite_boxes=options.finite_boxes,
            scale_rows=options.scale_rows,
        )  # fmt: skip
        pointer = lib.auvdp_create(ctypes.byref(config))
        if not pointer:
            raise RuntimeError("the C engine could not allocate its memory")
        self._pointer = pointer
        weakref.finalize(self, lib.auvdp_free, pointer)
        hessian, tol = options.hessians[options.hessian], options.tol
        self._warm_iteration = _Iteration(hessian, options.max_iter, tol, options.line_search)
        cold = max(options.max_iter, options.max_iter_cold) if options.max_iter > 0 else 0
        self._cold_iteration = _Iteration(hessian, cold, tol, options.cold_line_search)
        self._nearest = Nearest(ocp)
        # a step's arrays, made once and passed to C by address: p (copied in), x0 and par
        # (written by C), the iterate w (in place) and its step dw
        self._p = np.zeros(ocp.initial.size1_in(0))
        self._x0, self._par = np.zeros(ocp.nx), np.zeros(npar)
        self._w, self._dw = np.zeros(self.size), np.zeros(self.size)
        self._warm = False
        self.statistics = Statistics()
        self.projected = False  # whether the last sample's z_0 was projected
        arrays = [a.ctypes.data for a in (self._p, self._x0, self._par, self._w)]
        stats_at, dw_at = ctypes.addressof(self.statistics), self._dw.ctypes.data
        self._step_args = {
            warm: (pointer, *arrays, ctypes.addressof(iteration), dw_at, stats_at)
            for warm, iteration in ((True, self._warm_iteration), (False, self._cold_iteration))
        }
        self._at = (pointer, self._x0.ctypes.data, self._par.ctypes.data, self._w.ctypes.data)

    @property
    def warm(self) -> bool:
        """Whether the next solve starts from the previous solution."""
        return self._warm

    @property
    def start(self) -> np.ndarray | None:
        """The iterate the next solve starts from (a copy), None without a warm start."""
        return self._w.copy() if self._warm else None

    def reset(self) -> None:
        """Forget the warm start and the multipliers."""
        self._warm = False
        self._lib.auvdp_reset_multipliers(self._pointer)

    def solve(self, p: np.ndarray, guess: np.ndarray | None = None) -> Solution:
        """One sample at the step's parameters p, from the warm start or else from
        ``guess``: one C call (``auvdp_step``) computes x0 and the stage functions'
        parameters from p and solves."""
        warm, w, stats = self._warm, self._w, self.statistics
        if not warm:
            if guess is None:
                raise ValueError("no warm start: an initial guess is needed")
            w[:] = guess
        self._p[:] = p
        outcome = Outcome(self._lib.auvdp_step(*self._step_args[warm]))
        iteration = self._warm_iteration if warm else self._cold_iteration
        status, self.projected = self._status(outcome), False
        if outcome is Outcome.NOT_FINITE:
            self.reset()
            return self._failure(stats.iterations, status)
        if iteration.max_iter == 0:  # nothing solved
            self.reset()
            return self._failure(0, f"{status} (no iteration)")
        tol_stage0 = self.options.tol_stage0
        if math.isfinite(stats.stage0_excess) and stats.stage0_excess > tol_stage0:
            self.projected = self._nearest(self._x0, self._par, w)
        if self.projected:
            stats.stage0_excess = self._lib.auvdp_stage0_excess(*self._at)
            status += ", projected"
        if not stats.stage0_excess <= tol_stage0:  # NaN fails this test
            self.reset()
            return self._failure(stats.iterations, f"{status}: the first stage's rows fail")
        z = w.copy()
        # sqp: converged or not, the iterate warm-starts the next sample, which goes on
        # from it; rti: an unfinished QP gives no warm start; a projected z_0 or a failed
        # first QP: the next sample starts from a roll-out
        keep = self.backend == "sqp" or stats.qp_status == 0
        if outcome is Outcome.SOLVED and not self.projected and keep:
            self._lib.auvdp_shift(self._pointer, self._at[3])
            self._warm = True
        else:
            self.reset()
        return Solution(z, True, stats.iterations, status, self.backend)

    def _status(self, outcome: Outcome) -> str:
        stats = self.statistics
        if outcome is Outcome.NOT_FINITE:
            return "stage functions not finite"
        if outcome is Outcome.FIRST_QP_FAILED:
            return f"QP failed: HPIPM {stats.qp_status}, the start"
        if self.backend == "sqp" and stats.converged:
            return "converged"
        if self.backend == "sqp":
            return f"max_iter reached (HPIPM {stats.qp_status})"
        return f"HPIPM {stats.qp_status}"

    def _failure(self, iterations: int, status: str) -> Solution:
        return Solution(np.full(self.size, np.nan), False, iterations, status)


class Nearest:
    """z_0 moved to the nearest point that holds the first stage's bounds and rows, which
    are linear in z_0 at the measured state (docs/explanation/theory.md): the QP
    min |dz|^2 / 2 s.t. lbz <= z_0 + dz <= ubz, lbg0 <= g_0 + D_0 dz <= ubg0, solved
    exactly by DAQP (a dual active-set method, in the CasADi package)."""

    def __init__(self, ocp: StageOCP) -> None:
        x, z = ca.SX.sym("x", ocp.nx), ca.SX.sym("z", ocp.nz)
        par = ca.SX.sym("par", ocp.first.size1_in(2))
        g = ocp.first(x, z, par)[3]
        self.rows = ca.Function("rows", [x, z, par], [g, ca.jacobian(g, z)])
        shape = {"h": ca.Sparsity.dense(ocp.nz, ocp.nz), "a": ca.Sparsity.dense(g.numel(), ocp.nz)}
        # DAQP's own primal tolerance (1e-6 by default) would accept a z_0 that misses a
        # row by less, more than tol_stage0 (1e-7): it holds the rows to 1e-9 instead
        options: dict[str, Any] = {"error_on_fail": False, "daqp": {"primal_tol": 1e-9}}
        self.qp = ca.conic("nearest", "daqp", shape, options)
        self.ocp = ocp

    def __call__(self, x0: np.ndarray, par: np.ndarray, w: np.ndarray) -> bool:
        """Moves w's z_0 in place; False, and w as it was, when no point holds them."""
        ocp, z = self.ocp, w[: self.ocp.nz]
        g, D = (m.full() for m in self.rows(x0, z, par))
        out = self.qp(
            h=np.eye(z.size), g=np.zeros(z.size), a=D, lbx=ocp.lbz - z, ubx=ocp.ubz - z,
            lba=ocp.lbg0 - g.ravel(), uba=ocp.ubg0 - g.ravel(),
        )  # fmt: skip
        if not self.qp.stats()["success"]:
            return False
        z += out["x"].full().ravel()
        return True


def make(ocp: StageOCP, N: int, options: Options) -> tuple[Engine | None, str]:
    """The backend's solver on the C engine, or None and why not (no compiler, the
    compiler's message)."""
    code, problem = compile_stages(ocp)
    lib, problem = library() if code is not None else (None, problem)
    if code is None or lib is None:
        return None, problem
    return Engine(ocp, code, N, options, lib), ""
