"""One joint change of the keys a user tunes that makes every condition of the paper hold
*together* (``auvdp check``'s fix), or the plain statement that none exists and which other
key would have to move.

The conditions of :mod:`auvdp_cli.analysis.conditions` share their keys: raising H for
(32) raises the left side of (21), lowering the gains for (12) moves the ROA radius and so
Lambda in (21). A fix per condition contradicts the others; this module solves for all of
them at once. The keys it tunes, z = (kp, kd, H, dtau_max, tau_max, du_max):

- every condition of the report as a ratio lhs / rhs <= 1, with "(21) bound" (the closed
  form sqrt6 Lambda_F of (29), an upper bound on Lambda) standing for (21): it guarantees
  (21) and is a function of (kp, kd) through the ROA radius; (17) is (12) again;
- the physical bounds du_max <= 2 u_max (no increment of a thrust within +-u_max can exceed
  it: a larger du_max makes (18) vacuous), 0 < dtau_max <= tau_max, and tau_max <= u_max /
  ||B+|| (which is (11));
- the gains and dtau_max within :data:`FACTOR` of their current values (dtau_max: of the
  smaller of it and tau_max): a gain 1000 times smaller satisfies every condition but is
  no controller, and dtau_max -> 0 makes (19e) the PD law itself. H, tau_max and du_max
  need no such bound: the conditions and the physical bounds hold them (H only from
  below, where (32) does; a larger H is a looser (19d), still the same controller);
- the smallest relative change: minimize sum_i |log(z_i / z_i0)| (sparse: it moves few
  keys), as an NLP in log variables with slacks, solved by CasADi's IPOPT.

The weights Q, R, P and R_delta appear in no condition: no change of them can help.

The NLP is solved twice: once to find which keys move, then with the others fixed at their
current values and every condition that involves a moved key held with a relative margin
:data:`MARGIN`, so that the values rounded to 4 significant digits still satisfy it. The
result is then *verified*: the report is recomputed with the overrides applied (with the
sampled Lambda too), and only a change under which every condition holds is called a fix.

When no change of the tuned keys exists within those bounds, the same NLP with the
sampling period delta free (the tuned keys free again) gives the largest dt for which one
exists, and with u_max free the u_max nearest to the current one (every thrust limit scaled
alike); each comes with the change of the tuned keys it needs, verified in the same way.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from auvdp_cli.analysis.conditions import Report, check_scenario, inmpc_entry, rounded
from auvdp_cli.analysis.quantities import SQRT2
from auvdp_cli.errors import ConfigError
from auvdp_cli.scenario.load import scenario_from_dict, set_path
from auvdp_cli.scenario.schema import Scenario

#: the gains and dtau_max stay within this factor of their current values
FACTOR = 10.0
#: relative margin kept on each condition a moved key enters, for rounding to 4 digits
MARGIN = 2e-3
#: the note on the weights, printed with every fix
WEIGHTS_NOTE = "the weights Q, R, P and R_delta enter no condition: no change of them helps"

#: the NLP's variables, in order: the tuned keys, then the sampling period and u_max
KEYS = ("kp", "kd", "H", "dtau_max", "tau_max", "du_max", "delta", "u_max")
TUNED = KEYS[:6]
_FACTORED = ("kp", "kd", "dtau_max")
#: which keys each constraint of :func:`_ratios` involves (for the margin of the 2nd solve)
_INVOLVES = (
    {"tau_max", "u_max"},  # (11)
    {"kp", "kd", "u_max"},  # (12)
    {"kp", "kd", "u_max", "dtau_max", "H", "delta", "du_max"},  # (21) bound
    {"kp", "kd", "tau_max"},  # (31)
    {"kp", "kd", "H"},  # (32)
    {"du_max", "u_max"},  # du_max <= 2 u_max
    {"dtau_max", "tau_max"},  # dtau_max <= tau_max
)
#: a key moved when its log changed by more than this (the first that works)
_MOVED = (1e-3, 1e-6)
#: how far (relative) below the largest dt, or beyond the nearest u_max, a change is tried
_BACKOFF = (0.01, 0.05, 0.2)


@dataclass(frozen=True)
class Change:
    """New values of some keys, and whether the report recomputed with them holds.

    Attributes
    ----------
    overrides : dict of str to float or list of float
        ``--set`` paths and values, e.g. ``{"controllers.inmpc.H": 1600.0}``.
    before, after : dict of str to float
        The moved keys in the paper's names (``kp``, ``H``, ``dt``, ...): the scalar the
        conditions used, and the new one.
    verified : bool
        Every condition holds in the report recomputed with ``overrides``.
    entry : dict of str to float or None
        The inmpc entry to add, ``{"H": ..., "dtau_max": ...}``, when the scenario has
        none (its keys are then not among ``overrides``).
    """

    overrides: dict[str, Any]
    before: dict[str, float]
    after: dict[str, float]
    verified: bool
    entry: dict[str, float] | None = None

    def sets(self) -> list[str]:
        """The overrides as ``KEY=VALUE`` items of ``--set``."""
        return [f"{key}={_yaml(value)}" for key, value in self.overrides.items()]


@dataclass(frozen=True)
class Fix:
    """The joint fix of a report.

    Attributes
    ----------
    holds : bool
        Every condition holds already: nothing to change.
    change : Change or None
        The smallest relative change of the tuned keys that makes every condition hold
        together; None when none exists within the bounds (see the module docstring).
    why : str
        Why there is none ("" when there is one, or nothing to fix).
    dt : Change or None
        Without a change: the largest sampling period for which one exists (rounded down,
        with a little room below the limit), with the change of the tuned keys it needs.
    dt_limit : float or None
        That largest dt, s, unrounded.
    u_max : Change or None
        Without a change: the u_max nearest to the current one for which one exists.
    u_max_limit : float or None
        That u_max, N, unrounded.
    factor, margin : float
        :data:`FACTOR` and :data:`MARGIN`.
    note : str
        :data:`WEIGHTS_NOTE`.
    """

    holds: bool
    change: Change | None = None
    why: str = ""
    dt: Change | None = None
    dt_limit: float | None = None
    u_max: Change | None = None
    u_max_limit: float | None = None
    factor: float = FACTOR
    margin: float = MARGIN
    note: str = WEIGHTS_NOTE

    def to_json_dict(self) -> dict[str, Any]:
        """Plain data: the fields, each change with its ``sets``."""
        data = asdict(self)
        for key in ("change", "dt", "u_max"):
            change = getattr(self, key)
            if change is not None:
                data[key]["sets"] = change.sets()
        return data


# --- the joint fix ---------------------------------------------------------------------


def joint_fix(
    scenario: Scenario, report: Report | None = None, controller: str | None = None
) -> Fix:
    """The joint fix of the scenario's report (:func:`check_scenario`, computed if not
    given): see the module docstring. Some IPOPT solves of an 8-variable NLP (a few ms
    each) and one report per change found (the sampled Lambda: a few hundred ms)."""
    report = report or check_scenario(scenario, controller=controller)
    if not report.violated:
        return Fix(holds=True)
    problem = _Problem.of(scenario, report, controller)
    change = problem.change({})
    if change is not None:
        return Fix(holds=False, change=change)
    dt_limit, dt = problem.largest_dt()
    u_limit, u_max = problem.nearest_u_max()
    return Fix(
        holds=False,
        why=problem.why(),
        dt=dt,
        dt_limit=dt_limit,
        u_max=u_max,
        u_max_limit=u_limit,
    )


#: the conditions among the NLP's ratios (the others are the physical bounds)
_CONDITIONS = ("(11)", "(12)", "(21) bound", "(31)", "(32)")


@dataclass(frozen=True)
class _Problem:
    """The NLP's data for one scenario, and how its solutions become overrides."""

    scenario: Scenario
    controller: str | None
    entry: str | None  # the inmpc entry's name, None: there is none
    follows: Mapping[str, bool]  # dtau_max follows du_max, tau_max follows u_max
    z0: Mapping[str, float]  # the current values of KEYS
    data: np.ndarray  # b_plus, x0_norm, m_underbar, d_bar
    gains: Mapping[str, float | list[float]] = field(default_factory=dict)  # as configured

    @classmethod
    def of(cls, scenario: Scenario, report: Report, controller: str | None) -> _Problem:
        q = report.quantities
        spec = inmpc_entry(scenario, controller)
        follows = {
            "dtau_max": spec is None or spec.dtau_max is None,
            "tau_max": spec is None or spec.tau_max is None,
        }
        z0 = {k: q[k] for k in KEYS}
        data = np.array([q["b_plus"], q["x0_norm"], q["m_underbar"], q["d_bar"]])
        gains = {"kp": scenario.auxiliary.kp, "kd": scenario.auxiliary.kd}
        return cls(scenario, controller, spec.name if spec else None, follows, z0, data, gains)

    # the questions

    def change(self, pinned: Mapping[str, float]) -> Change | None:
        """The smallest change of the tuned keys with ``pinned`` (delta, u_max) fixed at
        the given values (the current ones if not given), verified; None if none."""
        lb, ub = self._bounds(pinned)
        weights = np.array([1.0 if k in TUNED else 0.0 for k in KEYS])
        z0 = self._log0(pinned)
        first = _solve(self.data, z0, lb, ub, weights, self._upper(), z0)
        if first is None:
            return None
        for threshold in _MOVED:  # keys moved by less than 0.1% stay, if the rest can do it
            moved = {k for i, k in enumerate(KEYS) if abs(first[i] - z0[i]) > threshold}
            moved |= set(pinned)
            lb2, ub2 = lb.copy(), ub.copy()
            for i, k in enumerate(KEYS):
                if k not in moved:
                    lb2[i] = ub2[i] = z0[i]
            upper = self._upper(margin_on=moved)
            second = _solve(self.data, z0, lb2, ub2, weights, upper, first)
            if second is not None:
                index = {k: i for i, k in enumerate(KEYS)}
                after = {
                    k: self._rounded(k, math.exp(second[index[k]])) for k in KEYS if k in moved
                }
                return self._verified(after | dict(pinned))
        return None

    def largest_dt(self) -> tuple[float | None, Change | None]:
        """The largest delta for which a change exists, and that change at a delta a
        little below it; (None, None) if no delta helps."""
        lb, ub = self._bounds({})
        i = KEYS.index("delta")
        lb[i] -= math.log(1e6)
        cost = np.zeros(len(KEYS))
        cost[i] = -1.0
        z0 = self._log0({})
        found = _solve(self.data, z0, lb, ub, np.zeros(len(KEYS)), self._upper(), z0, cost)
        if found is None:
            return None, None
        limit = math.exp(found[i])
        for backoff in _BACKOFF:
            dt = float(rounded(limit * (1 - backoff), up=False, digits=3))
            change = self.change({"delta": dt})
            if change is not None and change.verified:
                return limit, change
        return limit, None

    def nearest_u_max(self) -> tuple[float | None, Change | None]:
        """The u_max nearest to the current one (within a factor 1e6) for which a change
        exists, and that change at a u_max a little beyond it; (None, None) if none."""
        lb, ub = self._bounds({})
        i = KEYS.index("u_max")
        lb[i], ub[i] = lb[i] - math.log(1e6), ub[i] + math.log(1e6)
        weights = np.zeros(len(KEYS))
        weights[i] = 1.0
        z0 = self._log0({})
        found = _solve(self.data, z0, lb, ub, weights, self._upper(), z0)
        if found is None:
            return None, None
        limit = math.exp(found[i])
        up = limit > self.z0["u_max"]
        for backoff in _BACKOFF:
            u_max = limit * (1 + backoff) if up else limit * (1 - backoff)
            change = self.change({"u_max": float(rounded(u_max, up=up))})
            if change is not None and change.verified:
                return limit, change
        return limit, None

    def why(self) -> str:
        """Why no change of the tuned keys exists: the smallest set of conditions that
        cannot hold together within the bounds (with the physical bounds always)."""
        lb, ub = self._bounds({})
        weights = np.array([1.0 if k in TUNED else 0.0 for k in KEYS])
        z0 = self._log0({})
        bounds = (
            f"kp, kd and dtau_max within a factor {FACTOR:g} of their values, du_max <= "
            f"{max(2 * self.z0['u_max'], self.z0['du_max']):g} N, dtau_max <= tau_max"
        )
        _, ratios = _nlp()
        now = np.asarray(ratios(z0, self.data)).ravel()  # a subset the current keys hold: no
        inside = bool(np.all((lb <= z0) & (z0 <= ub)))  # solve needed
        for size in range(1, len(_CONDITIONS) + 1):
            for subset in itertools.combinations(_CONDITIONS, size):
                upper = self._upper(only=subset)
                if inside and np.all(now <= upper):
                    continue
                if _solve(self.data, z0, lb, ub, weights, upper, z0) is None:
                    which = " and ".join(subset)
                    verb = "cannot hold" if size == 1 else "cannot hold together"
                    return f"{which} {verb} for any change of the tuned keys ({bounds})"
        return f"no change of the tuned keys ({bounds}) makes every condition hold together"

    # the pieces

    def _log0(self, pinned: Mapping[str, float]) -> np.ndarray:
        return np.log([pinned.get(k, self.z0[k]) for k in KEYS])

    def _bounds(self, pinned: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the log variables: the factored keys within FACTOR, the others in a
        wide box (the constraints bound them), delta and u_max fixed (at the value
        ``pinned`` gives, else the current one)."""
        lb, ub = np.empty(len(KEYS)), np.empty(len(KEYS))
        for i, k in enumerate(KEYS):
            z = math.log(pinned.get(k, self.z0[k]))
            spread = 0.0 if k in ("delta", "u_max") else math.log(1e6)
            if k in _FACTORED:
                spread = math.log(FACTOR)
            if k == "dtau_max":  # one above tau_max (following a large du_max) counts as it
                z = math.log(min(self.z0[k], self.z0["tau_max"]))
            lb[i], ub[i] = z - spread, z + spread
        return lb, ub

    def _upper(
        self, margin_on: set[str] | None = None, only: tuple[str, ...] | None = None
    ) -> np.ndarray:
        """Upper bounds of the ratios: 1, less MARGIN where a key of ``margin_on`` enters;
        du_max's bound is the larger of 2 u_max and the current du_max (a fix does not
        raise it past 2 u_max, nor lowers one the scenario already set above); with
        ``only``, the conditions not named are left out (their bound infinite)."""
        upper = np.ones(len(_INVOLVES))
        upper[5] = max(1.0, self.z0["du_max"] / (2 * self.z0["u_max"]))
        if margin_on is not None:
            upper -= [MARGIN if keys & margin_on else 0.0 for keys in _INVOLVES]
        if only is not None:
            for j, eq in enumerate(_CONDITIONS):
                if eq not in only:
                    upper[j] = np.inf
        return upper

    def _rounded(self, key: str, value: float) -> float:
        """4 significant digits: the gains and dtau_max down (smaller is safe in every
        condition; a value at its factor bound stays on it), the others to the nearest
        (the margin covers them)."""
        if key in _FACTORED:
            return float(rounded(value * (1 + 1e-7), up=False))
        return float(f"{value:.4g}")

    def _verified(self, after: dict[str, float]) -> Change:
        """The overrides of the new values, and the report recomputed with them."""
        # a key that follows a moved one is given explicitly, at its value (rounded down)
        for follower, leader in (("dtau_max", "du_max"), ("tau_max", "u_max")):
            if self.follows[follower] and leader in after and follower not in after:
                after[follower] = float(rounded(self.z0[follower], up=False))
        overrides: dict[str, Any] = {}
        entry: dict[str, float] = {}
        for key, value in after.items():
            if key in ("H", "dtau_max", "tau_max") and self.entry is None:
                entry[key] = value
            else:
                overrides |= self._overrides(key, value)
        names = {"delta": "dt"}
        return Change(
            overrides=overrides,
            before={names.get(k, k): self.z0[k] for k in after},
            after={names.get(k, k): v for k, v in after.items()},
            verified=self._holds(overrides, entry),
            entry=entry or None,
        )

    def _overrides(self, key: str, value: float) -> dict[str, Any]:
        """The ``--set`` paths and values of one key's new value."""
        if key in ("kp", "kd"):  # diagonal gains keep their shape, scaled
            gain = self.gains[key]
            if isinstance(gain, list):
                scale = value / max(gain)
                return {f"auxiliary.{key}": [float(rounded(g * scale, up=False)) for g in gain]}
            return {f"auxiliary.{key}": value}
        if key in ("H", "dtau_max", "tau_max"):
            return {f"controllers.{self.entry}.{key}": value}
        if key == "du_max":
            return {"limits.du_max": value}
        if key == "delta":
            return {"dt": value}
        # u_max, the inner symmetric bound: every thrust limit scaled alike
        limits = self.scenario.limits
        scale = value / self.z0["u_max"]
        found: dict[str, Any] = {"limits.u_max": _scaled(limits.u_max, scale)}
        if limits.u_min is not None:
            found["limits.u_min"] = _scaled(limits.u_min, scale)
        return found

    def _holds(self, overrides: dict[str, Any], entry: dict[str, float]) -> bool:
        """Whether every condition holds with the overrides (and the entry added)."""
        data = self.scenario.to_dict()
        if entry:
            data["controllers"].append({"kind": "inmpc", **entry})
        try:
            for key, value in overrides.items():
                set_path(data, key, value)
            scenario = scenario_from_dict(data)
        except ConfigError:  # e.g. a dt past the ceiling of samples
            return False
        return not check_scenario(scenario, controller=self.controller).violated


def _scaled(value: float | list[float], scale: float) -> float | list[float]:
    """A limit (or one per thruster) times scale, 4 digits, away from zero (safe: the
    inner bound grows to at least the value solved for)."""
    if isinstance(value, list):
        return [float(rounded(v * scale, up=v > 0)) for v in value]
    return float(rounded(value * scale, up=value > 0))


def _yaml(value: Any) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(f"{v:g}" for v in value) + "]"
    return f"{value:.10g}"


# --- the NLP ---------------------------------------------------------------------------


def _ratios(z: Any, data: Any) -> Any:
    """The conditions and physical bounds as ratios lhs / rhs (<= 1 each, in the order of
    :data:`_INVOLVES`), of the log variables z (:data:`KEYS`) and the data (b_plus,
    x0_norm, m_underbar, d_bar)."""
    kp, kd, H, dtau, tau, du, delta, u = (ca.exp(z[i]) for i in range(len(KEYS)))
    b, n0, m, d_bar = (data[i] for i in range(4))
    rho = u / (SQRT2 * b * (kp + SQRT2 * kd))
    lam = math.sqrt(6.0) * ca.sqrt(3 * kp**2 + 3 * kd**2 + 2 * kp**2 * rho**2)
    return ca.vertcat(
        tau * b / u,  # (11)
        (kp + SQRT2 * kd) * n0 * SQRT2 * b / u,  # (12), and (17)
        (2 * b * dtau + lam * H * delta * b) / du,  # (21) bound
        (SQRT2 * kp + 2 * kd) * n0 / tau,  # (31)
        (d_bar + kd + kp + 1) * n0 / (m * H),  # (32)
        du / (2 * u),  # no increment exceeds 2 u_max
        dtau / tau,  # dtau_max <= tau_max
    )


@functools.cache
def _nlp() -> tuple[ca.Function, ca.Function]:
    """The NLP, built once: min w . s + c . z subject to the ratios <= their upper bounds
    and s >= |z - z0|; parameters z0, w, c and the data. And the ratios as a Function."""
    n = len(KEYS)
    z, s = ca.SX.sym("z", n), ca.SX.sym("s", n)
    z0, w, c, data = ca.SX.sym("z0", n), ca.SX.sym("w", n), ca.SX.sym("c", n), ca.SX.sym("d", 4)
    ratios = _ratios(z, data)
    nlp = {
        "x": ca.vertcat(z, s),
        "p": ca.vertcat(z0, w, c, data),
        "f": ca.dot(w, s) + ca.dot(c, z),
        "g": ca.vertcat(ratios, z - z0 - s, z0 - z - s),
    }
    options: dict[str, Any] = {
        "ipopt.print_level": 0,
        "print_time": False,
        "ipopt.sb": "yes",
        "ipopt.tol": 1e-10,
        "ipopt.max_iter": 300,
    }
    solver = ca.nlpsol("joint_fix", "ipopt", nlp, options)
    return solver, ca.Function("ratios", [z, data], [ratios])


def _solve(
    data: np.ndarray,
    z0: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    weights: np.ndarray,
    upper: np.ndarray,
    start: np.ndarray,
    cost: np.ndarray | None = None,
) -> np.ndarray | None:
    """The log variables at the NLP's solution, or None if IPOPT finds none (or one that
    misses a ratio's upper bound by more than 1e-6 relative)."""
    solver, ratios = _nlp()
    n = len(KEYS)
    x0 = np.clip(start, lb, ub)
    cost = np.zeros(n) if cost is None else cost
    result = solver(
        x0=np.concatenate([x0, np.abs(x0 - z0)]),
        p=np.concatenate([z0, weights, cost, data]),
        lbx=np.concatenate([lb, np.zeros(n)]),
        ubx=np.concatenate([ub, np.maximum(ub - lb, 0.0) + np.abs(lb - z0) + np.abs(ub - z0)]),
        lbg=np.full(len(upper) + 2 * n, -np.inf),
        ubg=np.concatenate([upper, np.zeros(2 * n)]),
    )
    z = np.asarray(result["x"]).ravel()[:n]
    if not np.all(np.asarray(ratios(z, data)).ravel() <= upper * (1 + 1e-6)):
        return None
    return z
