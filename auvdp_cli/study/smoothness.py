"""The evidence of docs/explanation/smoothness.md: why both NMPCs of the paper chatter, and
what the rate weight R_delta and the heading weight of configs/smooth.yaml do about it.

Every closed loop here is a scenario's entry with keys overridden through the public
options (``load_scenario(config, overrides)``, :func:`run_controller`,
:func:`make_controller`): no constraint of the paper is removed, since the tool has no
option that removes one. :func:`evidence` gathers the tables as a :class:`SmoothnessEvidence`;
``make results-smoothness`` writes them to docs/data/smoothness.json
(:mod:`auvdp_cli.viz.smoothness` draws the figures from the same runs).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from auvdp_cli.control import StepInput, make_controller
from auvdp_cli.control.incremental import INMPCSpec, derived_limits
from auvdp_cli.control.nmpc import NMPCSpec
from auvdp_cli.experiment.run import run_controller
from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.model.vehicle import vehicle_of
from auvdp_cli.scenario.load import load_scenario
from auvdp_cli.scenario.schema import Scenario

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
PAPER, SMOOTH, BLUEROV2 = (CONFIGS / f"{n}.yaml" for n in ("paper", "smooth", "bluerov2"))
ENTRIES = ("nmpc", "inmpc")  # configs/smooth.yaml's NMPC entries, by name
WINDOW = 150  # samples replayed: the first 15 s, where the paper's runs chatter most
#: the first rate weight tried, the paper's cost otherwise: X and Y as R, yaw 6 R
FIRST_RATE = [0.005, 0.005, 0.3]

Row = dict[str, str]


@dataclass
class SmoothnessEvidence:
    """The tables of docs/explanation/smoothness.md, each a list of rows of text cells
    (header -> cell), and ``metrics[config][kind]``: the metrics of the paper's and the
    smooth runs, for the numbers quoted in prose."""

    variants: list[Row] = field(default_factory=list)
    replay: list[Row] = field(default_factory=list)
    compare: list[Row] = field(default_factory=list)
    bluerov2: list[Row] = field(default_factory=list)
    metrics: dict[str, dict[str, dict[str, Any]]] = field(default_factory=dict)

    def to_json_dict(self) -> dict[str, Any]:
        return asdict(self)


def entry_overrides(kind: str, overrides: Sequence[str]) -> list[str]:
    """``--set`` overrides of the kind's entry: ``R_delta=[...]`` -> ``controllers.nmpc...``."""
    return [f"controllers.{kind}.{o}" for o in overrides]


def loop(config: Path, kind: str, overrides: Sequence[str] = ()) -> Trajectory:
    """One closed loop of the kind's entry of ``config``, its entry's keys overridden."""
    return run_controller(load_scenario(config, entry_overrides(kind, overrides)), kind)


def smooth_Q(kind: str) -> list[list[float]]:
    """The Q of configs/smooth.yaml's entry of the kind, as a matrix."""
    (spec,) = load_scenario(SMOOTH).only([kind]).controllers
    assert isinstance(spec, NMPCSpec)  # smooth.yaml's entries are NMPCs
    Q = np.asarray(spec.Q, dtype=float)
    return (np.diag(Q) if Q.ndim == 1 else Q).tolist()


def variants(kind: str) -> list[tuple[str, Path, list[str]]]:
    """The closed loops of the first table: label, config, overrides of the entry."""
    return [
        ("the paper's formulation", PAPER, []),
        ("IPOPT, tol 1e-11", PAPER, ["solver=ipopt", "solver_options.tol=1e-11"]),
        (f"rate weight alone, R_delta = {FIRST_RATE}", PAPER, [f"R_delta={FIRST_RATE}"]),
        ("heading weight alone, smooth.yaml's Q", PAPER, [f"Q={smooth_Q(kind)}"]),
        ("rate and heading weights (configs/smooth.yaml)", SMOOTH, []),
    ]


def smoothness_cells(m: dict[str, Any]) -> Row:
    """The smoothness columns of a run's metrics, as text."""
    return {
        "settling [s]": f"{m['settling_time']:.1f}",
        "power above f_N/2": f"{m['u_hf_share']:.1%}",
        "sign flips": str(m["du_sign_flips"]),
        "TV [N]": f"{m['u_total_variation']:.0f}",
    }


def held_cell(m: dict[str, Any]) -> str:
    """The violations of u_max, du_max and the contraction, and the fallbacks, as text."""
    held = [m[k] for k in ("u_violations", "du_violations", "contraction_violations")]
    return f"{', '.join(map(str, held))}; {m['fallbacks']}"


HELD = "u, du, contraction violations; fallbacks"


def turn_angles(nu: np.ndarray) -> np.ndarray:
    """Angle, in degrees, between consecutive body velocities nu_k, nu_k+1 (shape (K, 3)):
    the normal of the contraction's half-space nu^T (tau - h(x)) <= 0 turns by as much."""
    a, b = nu[:-1], nu[1:]
    cos = np.sum(a * b, axis=1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1) + 1e-300)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def contraction_active(tr: Trajectory, window: int = WINDOW) -> float:
    """Share of the moving steps of the window whose contraction (4d)/(19f) is active: the
    applied rate within 1e-6 (relative) of its bound dV/dx f(x, h(x))."""
    k = slice(0, window)
    gap = (tr.lyapunov_rate - tr.lyapunov_rate_aux)[k]
    active = np.abs(gap) <= 1e-6 * np.maximum(1.0, np.abs(tr.lyapunov_rate_aux[k]))
    moving = np.linalg.norm(tr.x[k, 3:], axis=1) > 1e-6
    return float(np.mean(active[moving[: len(active)]]))


def resolve_gap(tr: Trajectory, scenario: Scenario, kind: str, window: int = WINDOW) -> float:
    """Largest difference, N, between the logged force and a cold IPOPT solve (tol 1e-11,
    the NLP as written) at each logged state of the window."""
    tight = load_scenario(
        PAPER, entry_overrides(kind, ["solver=ipopt", "solver_options.tol=1e-11"])
    ).only([kind])
    (spec,) = tight.controllers
    vehicle = vehicle_of(tight)
    controller = make_controller(spec, tight, vehicle)
    e = tr.error[:-1]
    worst = 0.0
    for step in range(window):
        controller.reset()
        u, info = controller.step(StepInput.at(e[step], vehicle.n_thrusters))
        if not info.fallback:
            worst = max(worst, float(np.abs(vehicle.B_matrix @ u - tr.tau[step]).max()))
    return worst


def replay_row(kind: str, label: str, tr: Trajectory, config: Path) -> Row:
    """One row of the replay table: the logged first 15 s of a run."""
    scenario = load_scenario(config).only([kind])
    band = "-"
    (spec,) = scenario.controllers
    if isinstance(spec, INMPCSpec):  # (19e)'s band
        _, dtau = derived_limits(spec, scenario, vehicle_of(scenario))
        near = np.abs(tr.tau[:WINDOW, 2] - tr.h[:WINDOW, 2]) >= dtau * (1 - 1e-6)
        band = f"{np.mean(near):.0%}"
    gap = resolve_gap(tr, scenario, kind) if config == PAPER else None
    turn = np.median(turn_angles(tr.x[1 : WINDOW + 1, 3:]))
    return {
        "NMPC": kind,
        "run": label,
        "contraction active": f"{contraction_active(tr):.0%}",
        "(19e) active in N": band,
        "half-space turn per sample, median [deg]": f"{turn:.0f}",
        "tight re-solve: max abs(tau - logged) [N]": "-" if gap is None else f"{gap:.2g}",
    }


def compare_row(kind: str, a: dict[str, Any], b: dict[str, Any]) -> Row:
    """configs/smooth.yaml's run (b) against configs/paper.yaml's (a)."""
    return {
        "NMPC": kind,
        "sign flips paper -> smooth": f"{a['du_sign_flips']} -> {b['du_sign_flips']}",
        "power above f_N/2": f"{a['u_hf_share']:.1%} -> {b['u_hf_share']:.1%}",
        "TV [N]": f"{a['u_total_variation']:.0f} -> {b['u_total_variation']:.0f}",
        "settling [s]": f"{a['settling_time']:.1f} -> {b['settling_time']:.1f}",
        "max abs(u) [N]": f"{b['max_abs_u']:.0f}",
        "max abs(du) [N]": f"{b['max_abs_du']:.0f}",
        HELD: held_cell(b),
    }


def bluerov2_rows(kind: str) -> list[Row]:
    """The rate weight on the BlueROV2 Heavy (configs/bluerov2.yaml), scaled by 1, 100, 1000."""
    out = []
    for weights in (None, FIRST_RATE, [0.5, 0.5, 30.0], [5.0, 5.0, 300.0]):
        m = loop(BLUEROV2, kind, [] if weights is None else [f"R_delta={weights}"]).metrics
        head = {"NMPC": kind, "R_delta": str(weights or "none (the paper)")}
        out.append(head | smoothness_cells(m) | {HELD: held_cell(m)})
    return out


def evidence(
    kinds: Sequence[str] = ENTRIES, replay: bool = True
) -> tuple[SmoothnessEvidence, dict[str, dict[str, Trajectory]]]:
    """Every table, and the paper's and the smooth runs by config and kind (for the
    figures). ``replay=False`` leaves out the tight re-solves (the slowest part)."""
    ev = SmoothnessEvidence()
    runs: dict[str, dict[str, Trajectory]] = {"paper": {}, "smooth": {}}
    for kind in kinds:
        for label, config, overrides in variants(kind):
            tr = loop(config, kind, overrides)
            if not overrides:
                runs["paper" if config == PAPER else "smooth"][kind] = tr
            ev.variants.append({"NMPC": kind, "variant": label} | smoothness_cells(tr.metrics))
        for name, config in (("paper", PAPER), ("smooth", SMOOTH)):
            ev.metrics.setdefault(name, {})[kind] = runs[name][kind].metrics
            if replay:
                ev.replay.append(replay_row(kind, name, runs[name][kind], config))
        ev.compare.append(
            compare_row(kind, runs["paper"][kind].metrics, runs["smooth"][kind].metrics)
        )
        ev.bluerov2 += bluerov2_rows(kind)
    return ev, runs
