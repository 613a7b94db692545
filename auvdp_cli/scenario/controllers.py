"""The controller entries of a scenario: ``pd``, ``nmpc`` (problem (4)) and ``inmpc``
(problem (19)), with the NMPCs' prediction and force estimate; :data:`KINDS` names them."""

from __future__ import annotations

from typing import Annotated, Any, Literal, Union

from pydantic import Field, model_validator

from auvdp_cli.scenario.values import P6, Q6, R3, Positive, R3Semi, Record, SafeName


class Prediction(Record):
    """The NMPC's internal discretization of (3)."""

    method: Literal["rk4", "euler"] = Field(
        "rk4", description="the NMPC's own discretization of (3): `rk4` or `euler`"
    )
    substeps: int = Field(
        1, ge=1, description="integration steps of the prediction per sampling period"
    )


class ControllerSpec(Record):
    """Keys every controller entry has."""

    kind: str = Field(description="the controller: `pd`, `nmpc` or `inmpc` (their keys below)")
    name: SafeName = Field(
        "",
        description="name of the entry, unique among the controllers (letters, digits, "
        "`_ - .`); empty or left out: the kind",
    )

    @model_validator(mode="before")
    @classmethod
    def _default_name(cls, data: Any) -> Any:
        if isinstance(data, dict) and not data.get("name"):
            return {**data, "name": data.get("kind", "")}
        return data


class PDSpec(ControllerSpec):
    """The multivariate nonlinear PD law (5) with allocation (10), saturated to u_max."""

    kind: Literal["pd"] = Field(
        description="`pd`: the multivariate nonlinear PD law (5) with allocation (10), "
        "saturated to u_max"
    )


class DisturbanceEstimate(Record):
    """An estimate w_hat of a constant external force, fed to the NMPC's prediction model
    and h(x) for offset-free DP (see auvdp_cli/control/observer.py)."""

    gain: Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)] = Field(
        0.2, description="observer gain L in (0, 1]; 1: a constant force in one sample"
    )
    limit: Positive | None = Field(
        None, description="clamps each component, |w_hat_i| <= limit, N and N m; none: no clamp"
    )


class NMPCSpec(ControllerSpec):
    """Problem (4): thrusts as decision variables, |u_i| <= u_max, contraction (4d)."""

    kind: Literal["nmpc"] = Field(
        description="`nmpc`: problem (4), thrusts as decision variables, |u_i| <= u_max, "
        "contraction (4d)"
    )
    horizon: int = Field(5, ge=1, description="prediction horizon N, samples; the horizon T = N dt")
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
    solver_options: dict[str, Union[bool, int, float, str]] = Field(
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
        description="time budget of a step, s: a solve that takes longer is not applied; the "
        "step applies the auxiliary law and is logged as a fallback",
    )


class INMPCSpec(NMPCSpec):
    """Problem (19): forces as decision variables with the incremental input constraints."""

    kind: Literal["inmpc"] = Field(  # type: ignore[assignment]
        description="`inmpc`: problem (19), forces as decision variables with the "
        "incremental input constraints"
    )
    H: Positive = Field(200.0, description="bound of (19d), ||f(x, tau)||_inf <= H")
    tau_max: Positive | None = Field(
        None,
        description="|tau_i| <= tau_max (19c); none: u_max / ||B+||_inf (318.1 with the "
        "default limits), eq. (11), following the limits",
    )
    dtau_max: Positive | None = Field(
        None,
        description="|tau_i(t_k) - tau_i(t_k-1)| <= dtau_max (19e); none: du_max / "
        "(2 ||B+||_inf) (31.8 with the default limits), the first term of (21), following "
        "the limits",
    )


Controller = Annotated[Union[PDSpec, NMPCSpec, INMPCSpec], Field(discriminator="kind")]
KINDS: dict[str, type[ControllerSpec]] = {"pd": PDSpec, "nmpc": NMPCSpec, "inmpc": INMPCSpec}
