"""The a-posteriori check of finished runs: the measured side of the paper's conditions.

``auvdp check DIR`` reports, per run, the largest increment against du_max (18), the
largest contraction residual of (4d)/(19f) over the solved steps, whether V of (6)
decreased monotonically, the fraction of fallback steps, and the measured sides of (19d)
and (19e).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from auvdp_cli.analysis.conditions import RELATIVE_TOLERANCE
from auvdp_cli.control import kind_named
from auvdp_cli.experiment.metrics import TOLERANCE
from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.model.lyapunov import AuxiliaryLaw
from auvdp_cli.model.vehicle import Vehicle, vehicle_of_config
from auvdp_cli.scenario.kinds import KindError
from auvdp_cli.scenario.schema import Auxiliary


@dataclass(frozen=True)
class RunCheck:
    """What one finished run shows against the conditions.

    Attributes
    ----------
    name, kind, status : str
        The controller entry, its kind, and the run's status.
    max_abs_du, du_max : float
        Largest increment between consecutive commands and the limit, N.
    du_holds : bool
        (18): max |Delta u_i| <= du_max, with the metrics' relative slack.
    max_contraction_residual : float
        Max of rate - rate_aux over the non-fallback steps, W (NaN if none).
    contraction_holds : bool
        (4d)/(19f) at every solved step, with the metrics' slack.
    V_monotone : bool
        V of (6) never rises by more than 1e-9 relative.
    V_max_rise : float
        Largest rise of V between samples, J.
    fallback_fraction : float
        Share of the steps that applied the auxiliary law.
    max_f_inf : float
        Largest ||f(x_k, tau_k)||_inf: the measured side of (19d).
    max_tau_deviation : float
        Largest ||tau_k - h(x_k)||_inf, N: the measured side of (19e), with the h(x) each
        step reported (tau_a(x) of (5) for files that did not log it).
    theory : bool
        Whether the paper's conditions speak of the run's kind (``Controller.theory``);
        for another kind (a plug-in's) the values are measured, not judged by a theorem.
    residuals : dict of str to float
        The largest excess of each constraint the run's kind imposes at the measured state,
        as the run logged them (its ``residual_*`` metrics; none in older files).
    rows_hold : bool or None
        Whether each of them is within 1e-6 (None without any).
    """

    name: str
    kind: str
    status: str
    max_abs_du: float
    du_max: float
    du_holds: bool
    max_contraction_residual: float
    contraction_holds: bool
    V_monotone: bool
    V_max_rise: float
    fallback_fraction: float
    max_f_inf: float
    max_tau_deviation: float
    theory: bool = True
    residuals: dict[str, float] = field(default_factory=dict)
    rows_hold: bool | None = None

    def to_json_dict(self) -> dict[str, Any]:
        """The fields as plain data."""
        return asdict(self)


#: a kind's own rows hold when their logged excess is at most this, in the rows' units
ROW_TOLERANCE = 1e-6


def check_runs(runs: Sequence[Trajectory]) -> list[RunCheck]:
    """The a-posteriori check of each run, with the vehicle of its own config."""
    return [check_run(r) for r in runs]


def check_run(traj: Trajectory, vehicle: Vehicle | None = None) -> RunCheck:
    """What one run measured against the conditions (see :class:`RunCheck`); the vehicle
    is the run's own unless another is given."""
    vehicle = vehicle or vehicle_of_config(traj.config)
    du = float(np.abs(traj.du).max(initial=0.0))
    solved = ~np.asarray(traj.fallback, dtype=bool)
    residual = traj.lyapunov_rate - traj.lyapunov_rate_aux
    slack = TOLERANCE * np.maximum(1.0, np.abs(traj.lyapunov_rate_aux))
    rise = np.diff(traj.V)
    allowed = RELATIVE_TOLERANCE * np.maximum(np.abs(traj.V[:-1]), np.abs(traj.V[1:]))
    f_inf, tau_dev = _measured_19(traj, vehicle)
    rows = {
        k.removeprefix("residual_"): float(v)
        for k, v in traj.metrics.items()
        if k.startswith("residual_")
    }
    return RunCheck(
        name=traj.name,
        kind=traj.controller,
        status=traj.status,
        max_abs_du=du,
        du_max=traj.du_max,
        du_holds=bool(du <= traj.du_max * (1 + TOLERANCE)),
        max_contraction_residual=float(residual[solved].max()) if solved.any() else math.nan,
        contraction_holds=bool(np.all(residual[solved] <= slack[solved])),
        V_monotone=bool(np.all(rise <= allowed)),
        V_max_rise=float(rise.max(initial=0.0)),
        fallback_fraction=float(np.mean(~solved)) if solved.size else 0.0,
        max_f_inf=f_inf,
        max_tau_deviation=tau_dev,
        theory=_theory(traj.controller),
        residuals=rows,
        rows_hold=all(v <= ROW_TOLERANCE for v in rows.values()) if rows else None,
    )


def _theory(kind: str) -> bool:
    try:
        return kind_named(kind).theory
    except KindError:
        return False


def _measured_19(traj: Trajectory, vehicle: Vehicle) -> tuple[float, float]:
    """max_k ||f(x_k, tau_k)||_inf and max_k ||tau_k - h(x_k)||_inf of a run."""
    n = traj.tau.shape[0]
    if n == 0:
        return 0.0, 0.0
    e = traj.error[:n]
    f = np.asarray(vehicle.dynamics.map(n)(e.T, traj.tau.T, traj.w.T)).T
    h = traj.h
    if not np.all(np.isfinite(h)):  # a file from before h was logged: tau_a(x) of (5)
        law = AuxiliaryLaw(vehicle, Auxiliary.model_validate(traj.config["auxiliary"]))
        h = np.asarray(law.tau_a.map(n)(e.T)).T
    return float(np.abs(f).max()), float(np.abs(traj.tau - h).max())
