"""The Lyapunov-based NMPC of problem (4), and the shared machinery of problem (19).

The NLP is a multiple-shooting transcription with stage-wise ordered variables
``[z_0, x_1, z_1, x_2, ..., z_{N-1}, x_N]`` (z the decision input of a stage) and
constraints ``[x_1 - F(x_0, z_0), path_0, x_2 - F(x_1, z_1), path_1, ...]``, built once
with the parameters x(t) and w_hat; each step only passes the measured error state, the
force estimate and a warm start. The cost integral (4a) is discretized with the rectangle
rule over the piecewise-constant inputs S(delta):
J = delta sum_k (|x_k|_Q^2 + |tau_k + w_k|_R^2) + |x_N|_P^2.

w_k = R(psi_k)^T w_hat is the body-frame force of an estimate w_hat of a constant
disturbance (:mod:`.observer`), zero unless ``disturbance_estimate`` is set, and then the
paper's NLP exactly. With an estimate, the prediction model carries w_k, R weighs the
force beyond the one that holds the vehicle at rest (tau = -w), and h(x) of the
contraction (4d)/(19f) and of (19e) is shifted to tau_a(x) - w: offset-free DP.

The NLP is written once, stage by stage (:meth:`NMPC.stage_ocp`, a
:class:`.nlp.ocp.StageOCP`), and every backend solves that one description
(:mod:`.nlp.backends`). It is scaled: z in units of an input scale, the objective scaled
to order one, the contraction row divided by |dV/dtau| (the same half-space, but its
coefficients vanish near the target), and the weights, scales and gains of h(x) are
parameters, so that one compiled code serves every weighting, every gain and every limit
(a sweep over kp, kd, du_max or Q compiles nothing new). Problem (4) is solved over the
forces tau = B u: (4) fixes only B u (u and u + s n cost the same for n spanning the null
space of B, which leaves the NLP without isolated solutions), so the decision is tau
within the attainable set {B u : u_min <= u <= u_max} = {tau : g_lo <= G tau <= g_hi}
(its facets, :func:`attainable_set`), and the applied thrusts are the least-norm u with
B u = tau*(0) within the box.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Annotated, Any, ClassVar, Literal, Union

import casadi as ca
import numpy as np
from pydantic import Field, model_validator

from auvdp_cli.control.base import Controller, StepInfo, StepInput
from auvdp_cli.control.nlp import engine
from auvdp_cli.control.nlp.backends import BACKENDS, NLPSolver, make_solver
from auvdp_cli.control.nlp.ocp import StageOCP
from auvdp_cli.control.observer import DisturbanceEstimate, DisturbanceObserver, body_force
from auvdp_cli.model.allocation import (
    LeastNormThrusts,
    attainable_set,
    scenario_box,
)
from auvdp_cli.model.lyapunov import AuxiliaryLaw
from auvdp_cli.model.native import Native
from auvdp_cli.model.vehicle import NTAU, NX, Vehicle
from auvdp_cli.scenario.controllers import ControllerSpec
from auvdp_cli.scenario.schema import Scenario, as_matrix
from auvdp_cli.scenario.values import P6, Q6, R3, Positive, R3Semi, Record, YamlNumber


class Prediction(Record):
    """The NMPC's internal discretization of (3)."""

    method: Literal["rk4", "euler"] = Field(
        "rk4", description="the NMPC's own discretization of (3): `rk4` or `euler`"
    )
    substeps: int = Field(
        1,
        ge=1,
        title="prediction substeps",
        description="integration steps of the prediction per sampling period",
    )


class NMPCSpec(ControllerSpec):
    """Problem (4): thrusts as decision variables, |u_i| <= u_max, contraction (4d)."""

    kind: str = Field(
        description="`nmpc`: problem (4), thrusts as decision variables, |u_i| <= u_max, "
        "contraction (4d)"
    )
    horizon: int = Field(
        5, ge=1, title="N", description="prediction horizon N, samples; the horizon T = N dt"
    )
    Q: Q6 = Field([1e4, 1e4, 1e2, 1e1, 1e1, 1e1], description="6x6 state weight (the paper's)")
    R: R3 = Field(
        [5e-3, 5e-3, 5e-2],
        description="3x3 weight of the generalized force tau (tau = B u for `nmpc`; the paper's)",
    )
    P: P6 = Field(
        [1e3, 1e3, 1e1, 1.0, 1.0, 1.0],
        description="6x6 terminal weight (Q_f of Section V; the paper's)",
    )
    R_delta: R3Semi | None = Field(
        None,
        title="R_Δ",
        description="rate weight: adds dt sum_k |tau_k - tau_k-1|^2 to the cost, over the "
        "horizon, with tau_-1 the force applied at the previous sample (3 diagonal entries or "
        "3x3, may be zero); a remedy for chattering that changes no constraint and no "
        "guarantee (docs/explanation/smoothness.md); a parameter of the compiled code; "
        "none: the paper's cost",
    )
    prediction: Prediction = Field(Prediction(), description="the NMPC's own discretization of (3)")
    solver: Literal["sqp", "rti", "ipopt"] = Field(
        "sqp",
        description="NLP backend: `sqp` (SQP with the exact Hessian and HPIPM), `rti` "
        "(real-time iteration: one Gauss-Newton QP a sample with HPIPM from the shifted "
        "previous solution, the rows a linearization can make infeasible softened), both on "
        "the C engine, or `ipopt` (the reference, every row hard); all three solve the one "
        "stage-wise NLP. `sqp` and `rti` run stage code compiled once whatever the horizon "
        "and dt, and check the first stage's constraints exactly before a step is applied, "
        "with fallback to h(x); without a C compiler they run `ipopt`, with a warning. See "
        "auvdp_cli/control/nlp/backends.py",
    )
    solver_options: dict[str, Annotated[Union[bool, int, float, str], YamlNumber]] = Field(
        default_factory=dict,
        description="options of the backend's solver, e.g. for `ipopt` `{max_iter: 50, tol: "
        "1e-6}`; for `sqp` `max_iter` (iterations a sample, default 4), `max_iter_cold` "
        "(those of a sample without a warm start, with a line search, default 20), `tol`, "
        "`tol_stage0`, `qp_iter_max`, `hessian` (`exact`, `convexified` or `gauss-newton`); "
        "for `rti` `max_iter` (K, the QPs a sample, default 1), `penalty` (the exact L1 weight "
        "of the softened rows, such as (19d) beyond the first stage), `tol_stage0`, "
        "`qp_iter_max`, `hessian` (`gauss-newton` or `exact`) (SQPOptions and RTIOptions in "
        "auvdp_cli/control/nlp/engine.py)",
    )
    disturbance_estimate: DisturbanceEstimate | None = Field(
        None,
        description="offset-free NMPC: `{gain: L, limit: N}` estimates a constant external "
        "force w_hat (target frame) and feeds it to the prediction model and h(x); `{}` turns "
        "it on with the defaults; none: off",
    )
    max_solve_time: Positive | None = Field(
        None,
        title="max solve time [s]",
        description="time budget of a step, s: a solve that takes longer is not applied; the "
        "step applies the auxiliary law and is logged as a fallback",
    )

    @model_validator(mode="after")
    def _solver_options(self) -> NMPCSpec:
        """The engine's options checked with the entry (names, types, ranges), not only
        when its solver is built, after the entries before it have run."""
        if self.solver in engine.OPTIONS:
            try:
                engine.options_of(self.solver, self.solver_options)
            except engine.OptionError as exc:
                key = f"solver_options.{exc.option}" if exc.option else "solver_options"
                raise ValueError(f"{key}: {exc}") from None
        return self


Symbolic = Any  # ca.SX or ca.MX expression


@dataclass
class _Constraints:
    """Rows g of the NLP with their bounds, gathered while transcribing."""

    g: list[Symbolic] = field(default_factory=list)
    lb: list[float] = field(default_factory=list)
    ub: list[float] = field(default_factory=list)
    soft: list[bool] = field(default_factory=list)

    def add(self, expr: Symbolic, lb: Any, ub: Any, soft: bool = False) -> None:
        """Rows ``lb <= expr <= ub``; a bound is a number or one per row. ``soft`` rows
        may be softened by an exact penalty (the stage-wise backends; not the first
        stage's)."""
        n = expr.numel()
        self.g.append(expr)
        self.lb += list(np.broadcast_to(np.asarray(lb, dtype=float), (n,)))
        self.ub += list(np.broadcast_to(np.asarray(ub, dtype=float), (n,)))
        self.soft += [soft] * n


#: Stages of the roll-out a C call (the paper's horizon): its code holds no horizon.
ROLLOUT_CHUNK = 5


class NMPC(Controller):
    """Problem (4): the forces over the horizon decide within the attainable set of the
    thrusts u_min <= u <= u_max (4c), the contraction (4d).

    Subclasses change the decisions' bounds (:meth:`_input_bound`) and scale
    (:meth:`_input_scale`), the stage constraints (:meth:`_stage_constraints`), how the
    first force becomes thrusts (:meth:`_thrusts`), and the candidate solution.
    """

    Spec: ClassVar[type[ControllerSpec]] = NMPCSpec
    colour = "blue"
    code_name: ClassVar[str] = "nmpc"  # of the NLP's functions and compiled code
    spec: NMPCSpec
    theory = True
    backends = BACKENDS

    @classmethod
    def reference(cls) -> str:
        """The ``solver_options`` of the engine's backends: each option's default and valid
        values (checked when the scenario loads)."""
        parts = []
        for backend, options in engine.OPTIONS.items():
            rows = [
                f"| `{f.name}` | `{getattr(options, f.name)!r}` | "
                f"{engine.valid_values(options, f.name)} |"
                for f in dataclasses.fields(options)
            ]
            head = "| option | default | valid values |\n|---|---|---|"
            parts.append(f"`solver_options` of `solver: {backend}`:\n\n{head}\n" + "\n".join(rows))
        ipopt = "`solver: ipopt` takes IPOPT's own options, which IPOPT checks."
        return "\n\n".join([*parts, ipopt]) + "\n"

    @classmethod
    def unused_keys(cls, entry: Mapping[str, Any]) -> dict[str, tuple[str, str]]:
        """``limits.du_max``: (4) never imposes it."""
        why = f"{entry['name']} ({entry['kind']}) only measures its increments against it"
        return {"limits.du_max": (why, "sweep it for inmpc entries (--only inmpc)")}

    @classmethod
    def residuals(cls, run: Any, scenario: Scenario, spec: ControllerSpec) -> dict[str, np.ndarray]:
        """The thrust box (4c) and ``contraction``, the excess of dV/dx f(x, tau) over
        dV/dx f(x, h(x)) (4d)/(19f) with the h(x) the step reported (W; NaN on fallback
        steps, which apply h(x))."""
        gap = np.where(run.fallback, np.nan, run.lyapunov_rate - run.lyapunov_rate_aux)
        return {**super().residuals(run, scenario, spec), "contraction": gap}

    def __init__(self, spec: NMPCSpec, scenario: Scenario, vehicle: Vehicle) -> None:
        super().__init__(spec, scenario, vehicle)
        self.vehicle = vehicle
        self.dt = scenario.dt
        self.box = scenario_box(scenario)
        self.law = AuxiliaryLaw(vehicle, scenario.auxiliary)
        # what a step evaluates outside the NLP, made once: the least-norm thrusts, a zero
        # force (tau_a(x) is the law's one C call: AuxiliaryLaw.tau)
        self._least_norm = LeastNormThrusts(vehicle, self.box)
        self._no_force = np.zeros(NTAU)
        self.horizon = self.preview = spec.horizon
        self.backend = spec.solver
        self.nz = NTAU  # a stage decides the force tau, in input-scale units
        self.predict = vehicle.discretize(
            scenario.dt, spec.prediction.substeps, spec.prediction.method
        )
        estimate = spec.disturbance_estimate
        self.observer = (
            None
            if estimate is None
            else DisturbanceObserver(estimate, vehicle, self.predict, scenario.dt)
        )
        self.rated = spec.R_delta is not None  # the rate term, see :meth:`stage_ocp`
        self._tau_prev = np.zeros(NTAU)
        self.unit = self._input_scale()  # newtons per unit of z
        self.ocp = self.stage_ocp()
        self._roll = self._rollout_function()
        self._roll_values = np.concatenate(
            [[self.dt, self.unit], self.law.gains, self._candidate_values()]
        )
        self.solver: NLPSolver = make_solver(
            self.backend,
            f"{self.code_name}_{self.name}",
            self.ocp,
            self.horizon,
            spec.solver_options,
        )
        self.reset()

    # --- the parts (19) changes ------------------------------------------------------

    def _input_bound(self) -> tuple[np.ndarray, np.ndarray]:
        """Box of every decision force: none (the attainable set's rows instead)."""
        return np.full(NTAU, -np.inf), np.full(NTAU, np.inf)

    def _input_scale(self) -> float:
        """Unit of the scaled inputs: u_bar / ||B+||_inf (u_bar the inner symmetric bound of
        the box), a force every direction attains."""
        return self.box.inner / self.vehicle.b_plus

    def _stage_constraints(
        self, k: int, x: Symbolic, tau: Symbolic, w: Symbolic, c: _Constraints
    ) -> None:
        """Stage k's constraints beyond the dynamics: the attainable set of the forces (4c)
        and the contraction (4d) at k = 0; w is the force estimate in the body frame (zero
        without an estimate)."""
        G, g_lo, g_hi = attainable_set(self.vehicle, self.box)
        c.add(ca.mtimes(ca.DM(G), tau), g_lo, g_hi)
        if k == 0:
            self._contraction(x, tau, w, c)

    def _thrusts(self, z0: np.ndarray) -> np.ndarray:
        """Thrusts to apply from the first decision force (N)."""
        return self._least_norm(z0)

    def _candidate_numbers(self) -> tuple[ca.DM, ca.DM, ca.DM]:
        """The gains' diagonals and :meth:`_candidate_values`, the numbers of
        :meth:`_candidate_of` for this controller."""
        kp, kd = self.law.gains[:3], self.law.gains[3:]
        return ca.DM(kp), ca.DM(kd), ca.DM(self._candidate_values())

    def _candidate(self, x: Any, w: Any) -> Any:
        """The candidate as a decision at x: :meth:`_candidate_of` at this controller's
        numbers (w: the body-frame force estimate, zero without one)."""
        return self._candidate_of(x, w, *self._candidate_numbers())

    def _candidate_input(self, x: np.ndarray, w: np.ndarray) -> np.ndarray:
        """:meth:`_candidate` at numbers, as an array."""
        return np.asarray(self._candidate(ca.DM(x), ca.DM(w)), dtype=float).ravel()

    def _fallback_thrusts(self, x: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Thrusts of the candidate, applied when the solve fails."""
        thrusts = self._candidate_thrusts_of(ca.DM(x), ca.DM(w), *self._candidate_numbers())
        return np.asarray(thrusts, dtype=float).ravel()

    # --- transcription ---------------------------------------------------------------

    def _contraction(self, x0: Symbolic, tau0: Symbolic, w0: Symbolic, c: _Constraints) -> None:
        """(4d)/(19f): dV/dx f(x(0), tau(0), w) <= dV/dx f(x(0), h(x(0)), w) with the shifted
        h(x) = tau_a(x) - w of an estimate w (the paper's (4d) for w = 0). The force enters f
        as tau + w, so the right-hand side is dV/dx f(x(0), tau_a(x(0)), 0)."""
        kp = self._gains[0]
        gap = self.law.rate_of(x0, tau0 + w0, kp) - self.law.rate_of(x0, self._tau_a(x0), kp)
        # gap is affine in tau(0): divided by its gradient's norm
        x, tau = ca.SX.sym("x", NX), ca.SX.sym("tau", NTAU)
        slope = ca.Function("slope", [x, tau], [ca.jacobian(self.law.rate(x, tau), tau)])
        grad = slope(x0, ca.DM.zeros(NTAU))  # v^T M M^-1 = v^T: free of the gains
        c.add(gap / ca.sqrt(ca.sumsqr(grad) + 1e-12), -ca.inf, 0.0)

    def _weights(self) -> list[np.ndarray]:
        """Q, R, P, and R_delta when the cost has the rate term, as matrices."""
        weights = [
            as_matrix(self.spec.Q, NX),
            as_matrix(self.spec.R, NTAU),
            as_matrix(self.spec.P, NX),
        ]
        if self.spec.R_delta is not None:
            weights.append(as_matrix(self.spec.R_delta, NTAU))
        return weights

    def _theta(self) -> np.ndarray:
        """Parameters of the scaled form: objective scale, input scale, Q, R, P (and
        R_delta), and the gains of h(x) (diagonals of K_p and K_d)."""
        weights = self._weights()
        Q, P = weights[0], weights[2]
        objective = 1.0 / max(1.0, self.dt * self.horizon * np.abs(Q).max() + np.abs(P).max())
        flat = [m.ravel("F") for m in weights]
        return np.concatenate([[objective, self._input_scale()], *flat, self.law.gains])

    def _tau_a(self, x: Symbolic) -> Symbolic:
        """tau_a(x) of (5) in the NLP, the gains parameters (:meth:`stage_ocp`)."""
        return self.law.tau_a_of(x, *self._gains)

    def _symbolic_weights(self, theta: Symbolic) -> list[Symbolic]:
        """Q, R, P (and R_delta): slices of theta."""
        out, start = [], 2
        for n in (NX, NTAU, NX, NTAU)[: 4 if self.rated else 3]:
            out.append(ca.reshape(theta[start : start + n * n], n, n))
            start += n * n
        return out

    def stage_ocp(self) -> StageOCP:
        """The scaled NLP as one generic stage, a first stage and the terminal cost: the
        one description every backend solves (:mod:`.nlp.ocp`).

        The stage functions take x_k = [x; p], z_k, and the parameters [w_hat, theta, dt]:
        dt and every weight, gain and scale are parameters, so that the compiled code
        depends on neither the horizon nor the sampling period. The cost integral (4a)
        discretized with the rectangle rule is the least-squares sum f_scale dt (|x|_Q^2 +
        |tau + w|_R^2 + |tau - tau_prev|_R_delta^2) + f_scale |x_N|_P^2; the first stage
        carries (4d) or (19e)-(19f), and (19d) beyond it is soft.

        With the rate term (``R_delta`` set), tau_-1 is the previously applied force (a
        parameter); to keep the cost stage-wise, as HPIPM needs, each predicted state
        carries the previous stage's force: x_k+1 is followed by p_k+1 = tau_k (in
        input-scale units), and p_0 = tau_-1. No constraint of (4)/(19) changes.
        """
        values = self._theta()
        n_p = NTAU if self.rated else 0
        x, z = ca.SX.sym("x", NX + n_p), ca.SX.sym("z", self.nz)
        par = ca.SX.sym("par", NTAU + values.size + 1)
        w_hat, theta, dt = par[:NTAU], par[NTAU:-1], par[-1]
        Q, R, P, *rate = self._symbolic_weights(theta)
        self._gains = (theta[-6:-3], theta[-3:])
        f_scale, z_scale = theta[0], theta[1]
        prediction = self.spec.prediction
        F = self.vehicle.sampled(prediction.substeps, prediction.method)
        xk, pk = x[:NX], x[NX:]
        tau = z_scale * z
        w = body_force(w_hat, xk[2])
        x_next = ca.vertcat(F(xk, tau, w, dt), tau / z_scale if self.rated else ca.SX(0, 1))
        residual, weights = [xk, tau + w], [Q, R]
        if self.rated:
            residual.append(tau - z_scale * pk)
            weights.append(rate[0])
        r, W = ca.vertcat(*residual), f_scale * dt * ca.diagcat(*weights)
        functions, bounds = [], []
        for k in (0, 1):
            c = _Constraints()
            self._stage_constraints(k, xk, tau, w, c)
            g = ca.vertcat(*c.g) if c.g else ca.SX(0, 1)
            functions.append(ca.Function(f"stage{k}", [x, z, par], [x_next, r, W, g]))
            bounds.append((np.array(c.lb), np.array(c.ub), np.array(c.soft, dtype=bool)))
        terminal = ca.Function("terminal", [x, par], [xk, f_scale * P])
        lo, hi = (b / self.unit for b in self._input_bound())
        p = ca.SX.sym("p", NX + NTAU + n_p)
        constants = ca.SX.sym("constants", values.size + 1)
        x0 = ca.vertcat(p[:NX], p[NX + NTAU :] / constants[1])
        initial = ca.Function(
            "initial", [p, constants], [x0, ca.vertcat(p[NX : NX + NTAU], constants)]
        )
        return StageOCP(
            name=f"{self.code_name}{'_rated' if self.rated else ''}",
            first=functions[0],
            stage=functions[1],
            terminal=terminal,
            lbz=lo,
            ubz=hi,
            lbg0=bounds[0][0],
            ubg0=bounds[0][1],
            lbg=bounds[1][0],
            ubg=bounds[1][1],
            soft=bounds[1][2],
            initial=initial,
            theta=np.concatenate([values, [self.dt]]),
        )

    # --- stepping --------------------------------------------------------------------

    def reset(self) -> None:
        """Forget the warm start, the force estimate and the previous force (the thrusters
        start idle: tau_-1 = 0)."""
        self.solver.reset()
        self._tau_prev = np.zeros(NTAU)
        if self.observer is not None:
            self.observer.reset()

    def _rollout(self, x: np.ndarray, w_hat: np.ndarray) -> np.ndarray:
        """Initial guess: the candidate solution (13)/(33), the auxiliary law rolled out
        from x, in the NLP's layout and scale (C calls of :meth:`_rollout_function`, a
        chunk of ``ROLLOUT_CHUNK`` stages each, the last state of one the start of the next).
        """
        chunks, x_at = [], slice(NTAU, NTAU + NX)  # x_(k+1) within a stage's block
        for _ in range(-(-self.horizon // ROLLOUT_CHUNK)):
            blocks = self._roll(x, w_hat, self._roll_values).reshape(ROLLOUT_CHUNK, -1)
            chunks.append(blocks)
            x = blocks[-1, x_at]
        return np.concatenate(chunks)[: self.horizon].ravel()

    def _rollout_function(self) -> Native:
        """(x, w_hat, r) -> ``ROLLOUT_CHUNK`` stages of the roll-out: one stage, z_k = h(x_k)
        with w_k = R(psi_k)^T w_hat and x_(k+1) = F(x_k, tau(z_k), w_k), accumulated by
        ``mapaccum`` and compiled (:class:`~auvdp_cli.model.native.Native`). The numbers are
        in r (dt, the input scale, the gains, :meth:`_candidate_values`): its code holds the
        vehicle and the kind, and serves every horizon, gain, limit and dt."""
        x, w_hat = ca.SX.sym("x", NX), ca.SX.sym("w_hat", NTAU)
        r = ca.SX.sym("r", 8 + self._candidate_values().size)
        dt, unit, kp, kd, c = r[0], r[1], r[2:5], r[5:8], r[8:]
        w = body_force(w_hat, x[2])
        tau = self._candidate_of(x, w, kp, kd, c)
        spec = self.spec.prediction
        x_next = self.vehicle.sampled(spec.substeps, spec.method)(x, tau, w, dt)
        z = tau / unit
        block = ca.vertcat(z, x_next, z) if self.rated else ca.vertcat(z, x_next)
        stage = ca.Function("candidate_stage", [x, w_hat, r], [x_next, block])
        x0, w0, r0 = ca.MX.sym("x", NX), ca.MX.sym("w_hat", NTAU), ca.MX.sym("r", r.numel())
        n = ROLLOUT_CHUNK
        _, blocks = stage.mapaccum(n)(x0, ca.repmat(w0, 1, n), ca.repmat(r0, 1, n))
        return Native(ca.Function("candidate_rollout", [x0, w0, r0], [ca.vec(blocks)]), ("-O2",))

    def _candidate_values(self) -> np.ndarray:
        """The numbers of :meth:`_candidate_of`: B+, B (column-major) and the thrust box."""
        v, box = self.vehicle, self.box
        return np.concatenate(
            [v.B_pinv.ravel(order="F"), v.B_matrix.ravel(order="F"), box.lo, box.hi]
        )

    def _candidate_thrusts_of(
        self, x: Symbolic, w: Symbolic, kp: Symbolic, kd: Symbolic, c: Symbolic
    ) -> Symbolic:
        """The theorem's feasible candidate at x, h(x) = B+ (tau_a(x) - w) (13), as thrusts
        within the box, the gains and :meth:`_candidate_values` given (symbols or
        numbers)."""
        m = self.vehicle.n_thrusters
        B_pinv = ca.reshape(c[: NTAU * m], m, NTAU)
        lo, hi = c[2 * NTAU * m : 2 * NTAU * m + m], c[2 * NTAU * m + m :]
        u = ca.mtimes(B_pinv, self.law.tau_a_of(x, kp, kd) - w)
        return ca.fmin(ca.fmax(u, lo), hi)

    def _candidate_of(
        self, x: Symbolic, w: Symbolic, kp: Symbolic, kd: Symbolic, c: Symbolic
    ) -> Symbolic:
        """The candidate as a decision: the force of its thrusts (N)."""
        m = self.vehicle.n_thrusters
        B = ca.reshape(c[NTAU * m : 2 * NTAU * m], NTAU, m)
        return ca.mtimes(B, self._candidate_thrusts_of(x, w, kp, kd, c))

    def step(self, inp: StepInput) -> tuple[np.ndarray, StepInfo]:
        """Solve the NLP at the error state inp.e (6,); thrusts of the first stage.

        The solver starts from its previous solution shifted by one stage, or after a
        reset (or a failure) from the rolled-out candidate.
        """
        e = np.asarray(inp.e, dtype=float)
        observer = self.observer
        w_hat = self._no_force if observer is None else observer.update(e)
        start = time.perf_counter()  # the solve's time includes its start
        guess = None if self.solver.warm else self._rollout(e, w_hat)
        p = np.concatenate([e, w_hat, self._tau_prev] if self.rated else [e, w_hat])
        sol = self.solver.solve(p, guess)
        elapsed = time.perf_counter() - start
        status, budget = sol.status, self.spec.max_solve_time
        late = budget is not None and elapsed > budget  # too late to apply: the candidate
        if late:
            status = f"over the time budget ({elapsed:.3g} s > {budget:g} s)"
        fallback = late or not sol.success
        w = self._no_force if observer is None else body_force(w_hat, e[2])  # R^T 0 = 0
        u = self._fallback_thrusts(e, w) if fallback else self._thrusts(sol.x[:NTAU] * self.unit)
        self._tau_prev = self.vehicle.B_matrix @ u
        if observer is not None:
            observer.applied(e, self._tau_prev)
        tau_a = self.law.tau(e)
        info = StepInfo(
            solve_time=elapsed,
            h=tau_a if observer is None else tau_a - w,  # w = 0 without an estimate
            iterations=sol.iterations,
            success=sol.success,
            fallback=fallback,
            status=status,
            backend="fallback" if fallback else sol.solver,
            w_hat=None if observer is None else w_hat,
        )
        return u, info
