"""The evidence of docs/smoothness.md: why both NMPCs of the paper chatter, and what the rate
weight R_delta and the heading weight of configs/smooth.yaml do about it. Prints markdown
tables and draws two figures.

    python tools/smoothness_evidence.py ablations      # closed loops with one cause removed
    python tools/smoothness_evidence.py replay         # the logged steps of results/paper
    python tools/smoothness_evidence.py compare        # results/smooth against results/paper
    python tools/smoothness_evidence.py bluerov2       # the rate weight on the BlueROV2 Heavy
    python tools/smoothness_evidence.py figures        # docs/figures/smoothness_*.png
    python tools/smoothness_evidence.py start          # the start pulse of nmpc, sample by sample
    python tools/smoothness_evidence.py search         # the weights of smooth.yaml: the search

``replay``, ``compare`` and ``figures`` read the run folders of ``auvdp run configs/paper.yaml``,
``auvdp run configs/smooth.yaml`` and ``auvdp sweep configs/smooth-sweep.yaml``
(``make smoothness`` runs all of it but ``search``: 192 closed loops, some 3 minutes). The
ablations change a controller's NLP by overriding its transcription here, in this script: the
tool offers no switch that removes a constraint of the paper, on purpose.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

from auvdp_cli.control.incremental import IncrementalNMPC, derived_limits
from auvdp_cli.control.nmpc import NMPC
from auvdp_cli.experiment.metrics import compute_metrics
from auvdp_cli.experiment.simulate import simulate
from auvdp_cli.model.vehicle import vehicle_of
from auvdp_cli.scenario.load import load_scenario, scenario_from_dict
from auvdp_cli.store.runs import read_run
from auvdp_cli.store.summary import read_summary_csv

ROOT = Path(__file__).resolve().parents[1]
PAPER, SMOOTH = ROOT / "configs" / "paper.yaml", ROOT / "configs" / "smooth.yaml"
RESULTS = ROOT / "results"
FIGURES = ROOT / "docs" / "figures"
WINDOW = 150  # samples replayed: the first 15 s, where the paper's runs chatter most


def _header(*columns: str) -> None:
    """A markdown table's header: the first two columns left-aligned, the rest right."""
    print("| " + " | ".join(columns) + " |")
    print("|" + "|".join("---" if i < 2 else "--:" for i in range(len(columns))) + "|")


def _ablated(kind: str, drop: str) -> type[NMPC]:
    """The kind's controller with one constraint of its NLP left out (``drop``:
    ``contraction``, ``19e``, or ``""`` for none)."""
    base: type[NMPC] = IncrementalNMPC if kind == "inmpc" else NMPC

    class Ablated(base):  # type: ignore[valid-type, misc]
        def _contraction(self, x0: Any, tau0: Any, w0: Any, c: Any) -> None:
            if drop != "contraction":
                super()._contraction(x0, tau0, w0, c)

        def _stage_constraints(self, k: int, x: Any, tau: Any, w: Any, c: Any) -> None:
            if drop == "19e" and isinstance(self, IncrementalNMPC):
                if k == 0:
                    self._contraction(x, tau, w, c)
                c.add(self.vehicle.dynamics(x, tau, w), -self.H, self.H)  # (19d)
                return
            super()._stage_constraints(k, x, tau, w, c)

    return Ablated


#: the first rate weight tried, the paper's cost otherwise: X and Y as R, yaw 6 R
FIRST_RATE = [0.005, 0.005, 0.3]
VARIANTS = [  # label, config, overrides of the controller entry, dropped constraint
    ("the paper's formulation", PAPER, [], ""),
    ("IPOPT, tol 1e-11", PAPER, ["solver=ipopt", "solver_options.tol=1e-11"], ""),
    ("no contraction (4d)/(19f)", PAPER, [], "contraction"),
    ("no (19e)", PAPER, [], "19e"),
    (f"rate weight alone, R_delta = {FIRST_RATE}", PAPER, [f"R_delta={FIRST_RATE}"], ""),
    ("heading weight alone, smooth.yaml's Q", PAPER, ["Q=smooth"], ""),
    ("rate and heading weights (configs/smooth.yaml)", SMOOTH, [], ""),
]
COLUMNS = ["settling_time", "u_hf_share", "du_sign_flips", "u_total_variation", "r_hf_share"]


def ablations() -> None:
    """Closed loops of the paper scenario, one candidate cause removed at a time."""
    _header(
        "NMPC",
        "variant",
        "settling [s]",
        "power above f_N/2",
        "sign flips",
        "TV [N]",
        "yaw rate power above f_N/2",
    )
    for kind in ("nmpc", "inmpc"):
        for label, config, overrides, drop in VARIANTS:
            if drop == "19e" and kind != "inmpc":
                continue
            if overrides == ["Q=smooth"]:  # the Q of smooth.yaml's entry, nothing else of it
                (entry,) = load_scenario(SMOOTH).only([kind]).controllers
                overrides = [f"Q={np.asarray(entry.Q, dtype=float).tolist()}"]
            scenario = load_scenario(config, [f"controllers.{kind}.{o}" for o in overrides])
            (spec,) = scenario.only([kind]).controllers
            controller = _ablated(kind, drop)(spec, scenario, vehicle_of(scenario))
            m = compute_metrics(simulate(scenario, controller))
            cells = [f"{m['settling_time']:.1f}", f"{m['u_hf_share']:.1%}"]
            cells += [
                str(m["du_sign_flips"]),
                f"{m['u_total_variation']:.0f}",
                f"{m['r_hf_share']:.1%}",
            ]
            print(f"| {kind} | {label} | " + " | ".join(cells) + " |")


def _turn(nu: np.ndarray) -> np.ndarray:
    """Angle, in degrees, between consecutive body velocities nu_k, nu_k+1: the normal of
    the contraction's half-space nu^T (tau - h(x)) <= 0 turns by as much."""
    a, b = nu[:-1], nu[1:]
    cos = np.sum(a * b, axis=1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1) + 1e-300)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def replay() -> None:
    """The logged steps of the paper's NMPCs: which constraints are active, how far the
    contraction's half-space turns between samples, and whether a tight IPOPT solve of the
    same NLP at the logged states gives the logged forces (so that the chattering is the
    NLP's solution, not the solver's error)."""
    _header(
        "NMPC",
        "run",
        "contraction active",
        "(19e) active in N",
        "half-space turn per sample, median [deg]",
        "tight re-solve: max abs(tau - logged) [N]",
    )
    for kind in ("nmpc", "inmpc"):
        for folder in ("paper", "smooth"):
            run = read_run(RESULTS / folder / f"{kind}.h5")
            k = slice(0, WINDOW)
            gap = (run.lyapunov_rate - run.lyapunov_rate_aux)[k]
            active = np.abs(gap) <= 1e-6 * np.maximum(1.0, np.abs(run.lyapunov_rate_aux[k]))
            moving = np.linalg.norm(run.x[k, 3:], axis=1) > 1e-6
            turn = float(np.median(_turn(run.x[: WINDOW + 1, 3:][1:])))
            band = "-"
            if kind == "inmpc":
                scenario = scenario_from_dict(run.config)
                (spec,) = scenario.controllers
                _, dtau = derived_limits(spec, scenario, vehicle_of(scenario))
                band = f"{np.mean(np.abs(run.tau[k, 2] - run.h[k, 2]) >= dtau * (1 - 1e-6)):.0%}"
            worst = _resolve(run, kind) if folder == "paper" else float("nan")
            resolve = "-" if np.isnan(worst) else f"{worst:.2g}"
            print(
                f"| {kind} | {folder} | {np.mean(active[moving[: len(active)]]):.0%} | {band} | "
                f"{turn:.0f} | {resolve} |"
            )


def _resolve(run: Any, kind: str) -> float:
    """Largest difference between the logged force and a cold IPOPT solve (tol 1e-11, the
    NLP as written) at each logged state of the window."""
    scenario = load_scenario(
        PAPER, [f"controllers.{kind}.solver=ipopt", f"controllers.{kind}.solver_options.tol=1e-11"]
    )
    (spec,) = scenario.only([kind]).controllers
    vehicle = vehicle_of(scenario)
    controller = (IncrementalNMPC if kind == "inmpc" else NMPC)(spec, scenario, vehicle)
    e = run.error[:-1]
    worst = 0.0
    for step in range(WINDOW):
        controller.reset()
        u, info = controller.step(e[step])
        if info.fallback:
            continue
        worst = max(worst, float(np.abs(vehicle.B_matrix @ u - run.tau[step]).max()))
    return worst


def compare() -> None:
    """The issue's targets: each NMPC of configs/smooth.yaml against the same NMPC of
    configs/paper.yaml, from the logged thrusts of results/smooth and results/paper."""
    _header(
        "NMPC",
        "sign flips paper -> smooth",
        "power above f_N/2",
        "TV [N]",
        "settling [s]",
        "max abs(u) [N]",
        "max abs(du) [N]",
        "u, du, contraction violations; fallbacks; IPOPT rescues",
    )
    for kind in ("nmpc", "inmpc"):
        a = read_run(RESULTS / "paper" / f"{kind}.h5").metrics
        b = read_run(RESULTS / "smooth" / f"{kind}.h5").metrics
        print(
            f"| {kind} | {a['du_sign_flips']} -> {b['du_sign_flips']} "
            f"({a['du_sign_flips'] / max(b['du_sign_flips'], 1):.0f}x fewer) | "
            f"{a['u_hf_share']:.1%} -> {b['u_hf_share']:.1%} | "
            f"{a['u_total_variation']:.0f} -> {b['u_total_variation']:.0f} "
            f"({b['u_total_variation'] / a['u_total_variation']:.1%}) | "
            f"{a['settling_time']:.1f} -> {b['settling_time']:.1f} "
            f"({b['settling_time'] / a['settling_time'] - 1:+.1%}) | "
            f"{b['max_abs_u']:.0f} | {b['max_abs_du']:.0f} | "
            f"{b['u_violations']}, {b['du_violations']}, {b['contraction_violations']}; "
            f"{b['fallbacks']}; {b['rescues']} |"
        )


def bluerov2() -> None:
    """The same rate weights on the second vehicle, configs/bluerov2.yaml (scaled by 1, 100
    and 1000: its forces are some 10 times smaller, the cost's weights the same)."""
    from auvdp_cli.experiment.run import run_controller

    _header(
        "NMPC",
        "R_delta",
        "settling [s]",
        "power above f_N/2",
        "sign flips",
        "TV [N]",
        "u, du, contraction violations; fallbacks",
    )
    config = ROOT / "configs" / "bluerov2.yaml"
    for kind in ("nmpc", "inmpc"):
        for weights in (None, [0.005, 0.005, 0.3], [0.5, 0.5, 30.0], [5.0, 5.0, 300.0]):
            overrides = [] if weights is None else [f"controllers.{kind}.R_delta={weights}"]
            m = run_controller(load_scenario(config, overrides), kind).metrics
            violations = [m[k] for k in ("u_violations", "du_violations", "contraction_violations")]
            print(
                f"| {kind} | {weights or 'none (the paper)'} | {m['settling_time']:.1f} | "
                f"{m['u_hf_share']:.1%} | {m['du_sign_flips']} | {m['u_total_variation']:.0f} | "
                f"{', '.join(map(str, violations))}; {m['fallbacks']} |"
            )


def figures() -> None:
    """Beside the paper's Fig. 3: the thrust increments of both NMPCs, paper formulation
    against the rate weight; and the trade-off of the sweep over the rate weight."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex=True, layout="constrained")
    for row, kind in enumerate(("nmpc", "inmpc")):
        for col, folder in enumerate(("paper", "smooth")):
            run = read_run(RESULTS / folder / f"{kind}.h5")
            ax = axes[row, col]
            t = run.t[1 : len(run.du) + 1]
            for i in range(run.du.shape[1]):
                ax.plot(t, run.du[:, i], lw=0.8, label=f"$\\Delta u_{i + 1}$")
            ax.axhspan(-run.du_max, run.du_max, color="0.9", zorder=0)
            ax.set_xlim(0, 20)
            ax.set_ylim(-1.6 * run.du_max, 1.6 * run.du_max)
            ax.set_ylabel(f"{kind}: $\\Delta u$ [N]")
            name = "paper's cost" if folder == "paper" else "smooth.yaml: rate and heading weights"
            m = run.metrics
            ax.text(
                0.98,
                0.04,
                f"{name}\n{m['du_sign_flips']} sign flips, TV {m['u_total_variation']:.0f} N",
                transform=ax.transAxes,
                ha="right",
                va="bottom",
                fontsize=8,
                bbox={"fc": "white", "ec": "0.7"},
            )
    for ax in axes[1]:
        ax.set_xlabel("t [s]")
    axes[0, 1].legend(loc="upper right", fontsize=8, ncol=4)
    fig.savefig(FIGURES / "smoothness_increments.png", dpi=150)

    rows = read_summary_csv(RESULTS / "smooth-sweep" / "summary.csv")
    fig, ax = plt.subplots(figsize=(6, 4), layout="constrained")
    _header("NMPC", "s", "R_delta", "settling [s]", "TV [N]", "power above f_N/2", "sign flips")
    for kind, marker in (("nmpc", "o"), ("inmpc", "s")):
        mine = sorted(
            (r for r in rows if r["kind"] == kind), key=lambda r: r[f"controllers.{kind}.R_delta.2"]
        )
        ts = [r["settling_time"] for r in mine]
        tv = [r["u_total_variation"] for r in mine]
        (line,) = ax.plot(tv, ts, marker=marker, label=f"{kind}: s {FIRST_RATE}, the paper's Q")
        m = read_run(RESULTS / "smooth" / f"{kind}.h5").metrics
        ax.plot(
            m["u_total_variation"],
            m["settling_time"],
            marker="*",
            ms=12,
            ls="none",
            color=line.get_color(),
            label=f"{kind}: configs/smooth.yaml",
        )
        for r in mine:
            s = r[f"controllers.{kind}.R_delta.2"] / 0.3
            weights = ", ".join(f"{r[f'controllers.{kind}.R_delta.{i}']:g}" for i in range(3))
            ax.annotate(
                f"s={s:g}",
                (r["u_total_variation"], r["settling_time"]),
                fontsize=7,
                xytext=(3, 3),
                textcoords="offset points",
            )
            print(
                f"| {kind} | {s:g} | [{weights}] | {r['settling_time']:.1f} | "
                f"{r['u_total_variation']:.0f} | {r['u_hf_share']:.1%} | "
                f"{int(r['du_sign_flips'])} |"
            )
    ax.set_xscale("log")
    ax.set_xlabel("total variation of the worst thrust [N] (log)")
    ax.set_ylabel("settling time [s]")
    ax.legend(fontsize=8)
    fig.savefig(FIGURES / "smoothness_tradeoff.png", dpi=150)


# --- the weights of configs/smooth.yaml: the start pulse of nmpc, and the search ------------


def _loop(config: Path, kind: str, overrides: list[str]) -> Any:
    """One closed loop of the kind's entry of config, its entry's keys overridden."""
    from auvdp_cli.experiment.run import run_controller

    scenario = load_scenario(config, [f"controllers.{kind}.{o}" for o in overrides])
    return run_controller(scenario, kind)


def _meets(m: dict[str, Any], paper: dict[str, Any], kind: str) -> bool:
    """The issue's targets against the paper formulation's metrics: 10x fewer sign flips, at
    most 5% of the power above half Nyquist, 30% of the total variation, settling within 10%,
    every constraint held and no fallback."""
    return bool(
        m["du_sign_flips"] * 10 <= paper["du_sign_flips"]
        and m["u_hf_share"] <= 0.05
        and m["u_total_variation"] <= 0.3 * paper["u_total_variation"]
        and m["settling_time"] <= 1.1 * paper["settling_time"]
        and m["u_violations"] == m["contraction_violations"] == m["fallbacks"] == 0
        and (kind != "inmpc" or m["du_violations"] == 0)
    )


def _weights(p: np.ndarray) -> list[str]:
    """Overrides of an NMPC entry of paper.yaml for p = [R_delta (3), heading weight of Q]."""
    (spec,) = load_scenario(PAPER).only(["nmpc"]).controllers
    Q = list(np.diag(np.asarray(spec.Q, dtype=float)) if np.ndim(spec.Q) == 2 else spec.Q)
    Q[2] = p[3]
    return [
        "R_delta=[" + ", ".join(f"{w:.3g}" for w in p[:3]) + "]",
        "Q=[" + ", ".join(f"{w:.4g}" for w in Q) + "]",
    ]


def _smooth_weights(kind: str) -> np.ndarray:
    """[R_delta (3), heading weight of Q] of the kind's entry of configs/smooth.yaml."""
    (spec,) = load_scenario(SMOOTH).only([kind]).controllers
    Q = np.asarray(spec.Q, dtype=float)
    return np.array([*np.diag(_as_matrix(spec.R_delta)), np.diag(_as_matrix(Q))[2]])


def _as_matrix(w: Any) -> np.ndarray:
    """A weight given as its diagonal or as a matrix, as a matrix."""
    w = np.asarray(w, dtype=float)
    return np.diag(w) if w.ndim == 1 else w


def _power(s: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Per column of s, the power above half Nyquist and the whole power, as
    :func:`auvdp_cli.experiment.smoothness.high_frequency_share` counts them."""
    s = s - s.mean(axis=0)
    power = np.abs(np.fft.rfft(s, axis=0)) ** 2
    power[1 : (len(s) + 1) // 2] *= 2
    f = np.fft.rfftfreq(len(s), dt)
    return power[f > 0.25 / dt].sum(axis=0), power.sum(axis=0)


def start() -> None:
    """The start of nmpc: where its power above half Nyquist is, and the first samples of
    tau with the contraction's bound on its component along the velocity v, v^T tau <=
    v^T h(x) (the rate dV/dx f depends on tau through v^T tau alone)."""
    from auvdp_cli.experiment.metrics import settling_time
    from auvdp_cli.experiment.smoothness import high_frequency_share

    rate = _smooth_weights("nmpc")[:3].tolist()
    runs = [
        ("paper", PAPER, []),
        (f"R_delta = {FIRST_RATE}", PAPER, [f"R_delta={FIRST_RATE}"]),
        ("smooth.yaml's R_delta, the paper's Q", PAPER, [f"R_delta={rate}"]),
        ("smooth.yaml", SMOOTH, []),
    ]
    trajectories = [(label, _loop(config, "nmpc", o)) for label, config, o in runs]
    _header(
        "nmpc",
        "power above f_N/2",
        "from t = 0.5 s",
        "thrusters' shares of it",
        "force axes' own shares (X, Y, N)",
        "settling [s]: position, heading, both",
    )
    for label, tr in trajectories:
        tol = tr.config["metrics"]
        position = settling_time(tr.t, tr.error, tol["settle_position"], np.inf)
        heading = settling_time(tr.t, tr.error, np.inf, tol["settle_heading"])
        hi, _ = _power(tr.u, tr.dt)
        axis_hi, axis_all = _power(tr.tau, tr.dt)
        shares = ", ".join(f"{x:.0%}" for x in hi / hi.sum())
        own = ", ".join(f"{x:.0%}" for x in axis_hi / axis_all)
        print(
            f"| {label} | {tr.metrics['u_hf_share']:.1%} | "
            f"{high_frequency_share(tr.u[5:], tr.dt):.1%} | {shares} | {own} | "
            f"{position:.1f}, {heading:.1f}, {tr.metrics['settling_time']:.1f} |"
        )
    print()
    _header("nmpc", "k", "tau_k [N]", "v_k", "v^T tau_k / abs(v) [N]", "bound v^T h / abs(v) [N]")
    for label, tr in trajectories:
        for k in range(5):
            v = tr.x[k, 3:]
            n = np.linalg.norm(v)
            along, bound = (
                ("-", "- (v = 0: void)")
                if n == 0
                else (
                    f"{v @ tr.tau[k] / n:.1f}",
                    f"{v @ tr.h[k] / n:.1f}",
                )
            )
            tau = ", ".join(f"{x:.0f}" for x in tr.tau[k])
            vel = ", ".join(f"{x:.2f}" for x in v)
            print(f"| {label} | {k} | [{tau}] | [{vel}] | {along} | {bound} |")


SEARCH = 80  # random weightings of each of the two searches


def search() -> None:
    """How the weights of configs/smooth.yaml were found, for nmpc against paper.yaml:
    (a) R_delta alone, log-uniform random, the paper's Q: none meets every target, the
    Pareto front of power above half Nyquist against settling time; (b) R_delta with the
    heading weight of Q; (c) the neighbourhood of smooth.yaml's weights, both NMPCs
    (each weight by 0.8 and 1.25 in turn, and six joint draws within those factors)."""
    rng = np.random.default_rng(15)

    def draw(lo: list[float], hi: list[float]) -> np.ndarray:
        return np.exp(rng.uniform(np.log(lo), np.log(hi)))

    paper = {kind: _loop(PAPER, kind, []).metrics for kind in ("nmpc", "inmpc")}
    searches = [
        ("(a) R_delta alone", [1e-3, 1e-3, 1e-2, 1e2], [2.0, 2.0, 10.0, 1e2]),
        ("(b) R_delta and the heading weight", [0.1, 0.05, 0.3, 1e2], [1.0, 0.5, 5.0, 3e3]),
    ]
    for name, lo, hi in searches:
        rows = []
        for _ in range(SEARCH):
            p = draw(lo, hi)
            m = _loop(PAPER, "nmpc", _weights(p)).metrics
            rows.append((p, m, _meets(m, paper["nmpc"], "nmpc")))
        print(f"{name}: {sum(r[2] for r in rows)} of {len(rows)} weightings meet every target")
        print()
        _header("R_delta", "heading weight", "power above f_N/2", "settling [s]", "flips", "TV [N]")
        best = np.inf  # the Pareto front: settling time falling with the share rising
        for p, m, ok in sorted(rows, key=lambda r: r[1]["u_hf_share"]):
            if m["settling_time"] < best:
                best = m["settling_time"]
                met = " (all met)" if ok else ""
                print(
                    f"| [{', '.join(f'{w:.3g}' for w in p[:3])}] | {p[3]:.3g} | "
                    f"{m['u_hf_share']:.1%} | {m['settling_time']:.1f}{met} | "
                    f"{m['du_sign_flips']} | {m['u_total_variation']:.0f} |"
                )
        print()
    print("(c) the neighbourhood of configs/smooth.yaml's weights")
    print()
    _header("NMPC", "weights", "meet every target", "settling [s]", "power above f_N/2")
    for kind in ("nmpc", "inmpc"):
        centre = _smooth_weights(kind)
        points = [centre]
        points += [
            centre * np.where(np.arange(4) == i, f, 1.0) for i in range(4) for f in (0.8, 1.25)
        ]
        points += [centre * draw([0.8] * 4, [1.25] * 4) for _ in range(6)]
        ms = [_loop(PAPER, kind, _weights(p)).metrics for p in points]
        ok = sum(_meets(m, paper[kind], kind) for m in ms)
        t = [m["settling_time"] for m in ms]
        hf = [m["u_hf_share"] for m in ms]
        print(
            f"| {kind} | [{', '.join(f'{w:.3g}' for w in centre[:3])}], {centre[3]:.3g}, "
            f"each x0.8..1.25 | {ok} of {len(ms)} | {min(t):.1f} to {max(t):.1f} | "
            f"{min(hf):.1%} to {max(hf):.1%} |"
        )


if __name__ == "__main__":
    commands = {
        "ablations": ablations,
        "replay": replay,
        "compare": compare,
        "bluerov2": bluerov2,
        "figures": figures,
        "start": start,
        "search": search,
    }
    if len(sys.argv) != 2 or sys.argv[1] not in commands:
        sys.exit(f"usage: python {sys.argv[0]} {{{','.join(commands)}}}")
    commands[sys.argv[1]]()
