"""The paper's conditions for feasibility, stability and the increment bound (their
a-posteriori check on finished runs is :mod:`auvdp_cli.analysis.check`; the quantities
they are made of, :mod:`auvdp_cli.analysis.quantities`).

Every condition is written ``lhs <= rhs``. ``x(0)`` is the initial *error* from the target,
the gains are scalar, ``K = k I``: gains given as three diagonal entries are replaced by
their largest entry, the conservative choice for every bound here (all grow with the gain,
the radius of the region of attraction shrinks with it).

=============  ===================================================================
``(11)``       tau_max <= u_max / ||B+||_inf                 (Proposition 1)
``(12)``       (kp + sqrt2 kd) ||x(0)||_2 <= u_max / (sqrt2 ||B+||_inf)   (Lemma 1)
``(17)``       ||x(0)||_2 <= u_max / (sqrt2 ||B+||_inf (kp + sqrt2 kd)), the ROA ball
``(21)``       2 ||B+|| dtau_max + Lambda H delta ||B+|| <= du_max   (Theorem 2)
``(21) bound`` the same with Lambda <= sqrt6 Lambda_F of (29)
``(31)``       (sqrt2 kp + 2 kd) ||x(0)||_2 <= tau_max       (Theorem 3)
``(32)``       (d_bar + kd + kp + 1) ||x(0)||_2 / m_underbar <= H   (Theorem 3, (30), (41))
=============  ===================================================================

Lambda, the Lipschitz constant (20) of tau_a in the infinity norm, is taken as the sup (28)
over the ROA ball X of (17). Two values are reported:

- ``lambda_sampled``: the largest ||grad tau_a(x)||_inf (max absolute row sum of CasADi's
  Jacobian of :attr:`AuxiliaryLaw.tau_a`) over seeded random points of X (uniform in the
  ball and on its sphere), refined by a seeded local random search. It estimates (28) from
  below, so "(21)" with it failing means (21) fails for the exact Lambda too.
- ``lambda_F_bound``: sqrt6 Lambda_F of (29) with the paper's bound ||grad tau_a||_F^2 <=
  3 kp^2 + 3 kd^2 + kp^2 (|x| + |y|)^2, whose sup over a ball of radius rho is 3 kp^2 +
  3 kd^2 + 2 kp^2 rho^2 (at |x| = |y| = rho / sqrt2). It bounds Lambda from above, so
  "(21) bound" holding guarantees (21). (With the correct Jacobian, d tau_2 / d psi =
  kp x c + kp y s, the cross terms cancel and ||grad tau_a||_F^2 = 3 kp^2 + 3 kd^2 +
  kp^2 (x^2 + y^2) exactly: the paper's bound is valid, by up to sqrt2 loose.)

Section V's own parameters (configs/paper.yaml: kp = kd = 10, ||x(0)|| = 7.243,
u_max = 500, du_max = 100, tau_max = 318, dtau_max = 31.8, H = 200, delta = 0.1) satisfy
(11) (318 <= 318.1), (12) (174.9 <= 225.0), (17) (7.243 <= 9.318) and (31)
(247.3 <= 318), and violate (32) (1599 > 200: d_bar = 6383 of (30) dominates) and (21)
(3778 > 100 with the sampled Lambda = 117.0; 10420 > 100 with sqrt6 Lambda_F = 328.3).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from decimal import ROUND_CEILING, ROUND_FLOOR, Decimal
from typing import Any

import numpy as np

from auvdp_cli.analysis.quantities import (
    SQRT2,
    damping_bound,
    lambda_f_bound,
    lambda_sampled,
    roa_radius,
)
from auvdp_cli.control.incremental import INMPCSpec, derived_limits
from auvdp_cli.errors import ConfigError, did_you_mean
from auvdp_cli.experiment.trajectory import error_state
from auvdp_cli.model.allocation import scenario_box
from auvdp_cli.model.lyapunov import AuxiliaryLaw
from auvdp_cli.model.vehicle import Vehicle, vehicle_of
from auvdp_cli.scenario.schema import Scenario

#: Relative tolerance of ``lhs <= rhs``.
RELATIVE_TOLERANCE = 1e-9
#: H of (19d) when the scenario has no inmpc entry (the config's default).
DEFAULT_H = 200.0


@dataclass(frozen=True)
class Condition:
    """One condition of the paper, ``lhs <= rhs``.

    Attributes
    ----------
    eq : str
        The equation number, e.g. ``"(11)"``, or ``"(21) bound"``.
    lhs, rhs : float
        Both sides, in the units of the equation (N, N m, or m / rad mixed as in x).
    holds : bool
        ``lhs <= rhs`` up to a relative tolerance of 1e-9.
    meaning : str
        What the condition guarantees, in one sentence. How to make the conditions hold
        together is one joint fix for the whole report: :func:`auvdp_cli.analysis.fix.joint_fix`.
    """

    eq: str
    lhs: float
    rhs: float
    holds: bool
    meaning: str


@dataclass(frozen=True)
class Report:
    """The conditions of a scenario and the quantities they are made of.

    Attributes
    ----------
    quantities : dict of str to float
        ``b_plus``, ``tau_max_bound``, ``tau_max``, ``dtau_max``, ``H``, ``delta``, ``kp``,
        ``kd``, ``u_max``, ``du_max``, ``x0_norm``, ``m_underbar``, ``d0_bar``, ``d_bar``,
        ``lambda_F_bound``, ``lambda_sampled``, ``roa_radius`` (see the module docstring).
    conditions : list of Condition
        In the order (11), (12), (17), (21), (21) bound, (31), (32).
    notes : list of str
        What the conditions assumed of this scenario, once for all of them: diagonal gains
        replaced by their largest entries, an asymmetric thrust box by its inner symmetric
        one, no inmpc entry.
    """

    quantities: dict[str, float]
    conditions: list[Condition] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def condition(self, eq: str) -> Condition:
        """The condition of that equation number, e.g. ``report.condition("(21)")``."""
        for c in self.conditions:
            if c.eq == eq:
                return c
        raise KeyError(eq)

    @property
    def violated(self) -> list[Condition]:
        """The conditions that do not hold."""
        return [c for c in self.conditions if not c.holds]

    def to_json_dict(self) -> dict[str, Any]:
        """Plain data: ``{"quantities": {...}, "conditions": [{"eq", "lhs", "rhs", "holds",
        "meaning"}, ...], "notes": [...]}``."""
        return {
            "quantities": {k: float(v) for k, v in self.quantities.items()},
            "conditions": [asdict(c) for c in self.conditions],
            "notes": list(self.notes),
        }


@dataclass(frozen=True)
class _Setting:
    """What the conditions are computed from (scalar gains, the inmpc entry's limits)."""

    kp: float
    kd: float
    u_max: float
    du_max: float
    tau_max: float
    dtau_max: float
    H: float
    delta: float
    x0: np.ndarray
    notes: list[str]  # what was assumed, once for the report


# --- the conditions --------------------------------------------------------------------


def check_scenario(
    scenario: Scenario,
    vehicle: Vehicle | None = None,
    controller: str | None = None,
    *,
    samples: int = 20000,
    seed: int = 0,
) -> Report:
    """The paper's conditions (11), (12), (17), (21), (31), (32) for a scenario.

    Parameters
    ----------
    scenario : Scenario
        Gains from ``auxiliary``, u_max and du_max from ``limits``, x(0) = the error of
        ``x0`` from ``target``, delta = ``dt``. With asymmetric or per-thruster limits,
        u_max is the inner symmetric bound min_i min(u_max_i, -u_min_i) (the paper's
        conditions assume |u_i| <= u_max); a note in the meanings says so.
    vehicle : Vehicle, optional
        The model (||B+||_inf, m_underbar, damping); default: the scenario's vehicle.
    controller : str, optional
        The inmpc entry whose tau_max, dtau_max and H are checked; default the first inmpc
        entry, or, without one, tau_max = u_max / ||B+||, dtau_max = du_max / (2 ||B+||),
        H = 200.
    samples, seed : int
        Points and seed of the sampled Lipschitz constant ``lambda_sampled``.

    Raises
    ------
    ConfigError
        If ``controller`` names no inmpc entry.
    """
    vehicle = vehicle or vehicle_of(scenario)
    s = _setting(scenario, vehicle, controller)
    b = vehicle.b_plus
    x0_norm = float(np.linalg.norm(s.x0))
    rho = roa_radius(s.kp, s.kd, s.u_max, b)
    d0_bar, d_bar = damping_bound(vehicle, x0_norm)
    q = {
        "b_plus": b,
        "tau_max_bound": s.u_max / b,
        "tau_max": s.tau_max,
        "dtau_max": s.dtau_max,
        "H": s.H,
        "delta": s.delta,
        "kp": s.kp,
        "kd": s.kd,
        "u_max": s.u_max,
        "du_max": s.du_max,
        "x0_norm": x0_norm,
        "m_underbar": vehicle.m_underbar,
        "d0_bar": d0_bar,
        "d_bar": d_bar,
        "lambda_F_bound": lambda_f_bound(s.kp, s.kd, rho),
        "lambda_sampled": lambda_sampled(
            AuxiliaryLaw(vehicle, scenario.auxiliary), rho, samples, seed
        ),
        "roa_radius": rho,
    }
    return Report(quantities=q, conditions=_conditions(q, s), notes=s.notes)


def inmpc_entry(scenario: Scenario, controller: str | None = None) -> INMPCSpec | None:
    """The inmpc entry whose tau_max, dtau_max and H the conditions use: the one named
    ``controller``, else the first (None: the scenario has none).

    Raises
    ------
    ConfigError
        If ``controller`` names no inmpc entry.
    """
    entries = [c for c in scenario.controllers if isinstance(c, INMPCSpec)]
    if controller is None:
        return entries[0] if entries else None
    for spec in entries:
        if spec.name == controller:
            return spec
    names = [c.name for c in entries]
    hint = did_you_mean(controller, names)
    known = ", ".join(names) or "none"
    raise ConfigError(
        [("controller", f"no inmpc entry {controller!r}{hint}; inmpc entries: {known}")]
    )


def _setting(scenario: Scenario, vehicle: Vehicle, controller: str | None) -> _Setting:
    spec = inmpc_entry(scenario, controller)
    kp, kd = _scalar_gain(scenario.auxiliary.kp), _scalar_gain(scenario.auxiliary.kd)
    notes = []
    if np.ndim(scenario.auxiliary.kp) or np.ndim(scenario.auxiliary.kd):
        notes.append(f"diagonal gains: their largest entries kp = {kp:g}, kd = {kd:g} are used")
    limits, box = scenario.limits, scenario_box(scenario)
    if not box.symmetric:
        notes.append(
            f"the thrust limits are not one symmetric box: the conditions use the inner "
            f"symmetric box |u_i| <= {box.inner:g} N"
        )
    if spec is not None:
        tau_max, dtau_max = derived_limits(spec, scenario, vehicle)
        H = spec.H
    else:
        tau_max = box.inner / vehicle.b_plus
        dtau_max = limits.du_max / (2 * vehicle.b_plus)
        H = DEFAULT_H
        notes.append("no inmpc entry: tau_max = u_max/||B+||, dtau_max = du_max/(2||B+||), H = 200")
    return _Setting(
        kp=kp,
        kd=kd,
        u_max=box.inner,
        du_max=limits.du_max,
        tau_max=tau_max,
        dtau_max=dtau_max,
        H=float(H),
        delta=scenario.dt,
        x0=error_state(np.array(scenario.x0), np.array(scenario.target)),
        notes=notes,
    )


def _scalar_gain(gain: float | list[float]) -> float:
    """k of K = k I: the gain, or the largest of its diagonal entries (conservative)."""
    return float(np.max(gain))


def _conditions(q: dict[str, float], s: _Setting) -> list[Condition]:
    b, kp, kd, n0 = q["b_plus"], s.kp, s.kd, q["x0_norm"]
    lhs_21 = 2 * b * s.dtau_max + q["lambda_sampled"] * s.H * s.delta * b
    lhs_21b = 2 * b * s.dtau_max + q["lambda_F_bound"] * s.H * s.delta * b
    lhs_32 = (q["d_bar"] + kd + kp + 1) * n0 / q["m_underbar"]
    rows = [
        ("(11)", s.tau_max, q["tau_max_bound"], _M11),
        ("(12)", (kp + SQRT2 * kd) * n0, s.u_max / (SQRT2 * b), _M12),
        ("(17)", n0, q["roa_radius"], _M17),
        ("(21)", lhs_21, s.du_max, _M21),
        ("(21) bound", lhs_21b, s.du_max, _M21B),
        ("(31)", (SQRT2 * kp + 2 * kd) * n0, s.tau_max, _M31),
        ("(32)", lhs_32, s.H, _M32),
    ]
    return [_condition(*row) for row in rows]


def _condition(eq: str, lhs: float, rhs: float, meaning: str) -> Condition:
    holds = bool(lhs <= rhs + RELATIVE_TOLERANCE * max(abs(lhs), abs(rhs)))
    return Condition(eq=eq, lhs=float(lhs), rhs=float(rhs), holds=holds, meaning=meaning + ".")


_M11 = "Proposition 1: forces within tau_max keep the pseudo-inverse thrusts (10) within u_max"
_M12 = (
    "Lemma 1: the allocated PD law h(x) = B+ tau_a(x) stays within u_max from x(0), so (4) is "
    "recursively feasible and Theorem 1 gives stability"
)
_M17 = "x(0) lies in the region of attraction (17), the ball where (12) holds"
_M21 = (
    "Theorem 2: the thrust increments of (19) stay within du_max, with Lambda the sampled sup "
    "of ||grad tau_a||_inf over the ROA ball (an estimate from below: if this fails, so does "
    "(21))"
)
_M21B = (
    "Theorem 2 with the paper's bound Lambda <= sqrt6 Lambda_F of (29) over the ROA ball (an "
    "upper bound: if this holds, (21) holds)"
)
_M31 = "Theorem 3: the PD law stays within tau_max from x(0), so (19c) admits the candidate (33)"
_M32 = (
    "Theorem 3: the candidate (33) keeps ||f(x, tau)||_inf <= H of (19d), by the bound (41) with "
    "d_bar of (30)"
)


# --- numbers --------------------------------------------------------------------------


def rounded(value: float, up: bool, digits: int = 4) -> str:
    """``value`` to ``digits`` significant digits, rounded up or down, as plain text."""
    d = Decimal(repr(float(value)))
    if d == 0:
        return "0"
    quantum = Decimal(1).scaleb(d.adjusted() - digits + 1)
    r = d.quantize(quantum, rounding=ROUND_CEILING if up else ROUND_FLOOR)
    return format(r.normalize(), "f")
