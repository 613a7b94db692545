"""The figures of docs/explanation/smoothness.md, and the command that writes its evidence:
``python -m auvdp_cli.viz.smoothness --json docs/data/smoothness.json --figures docs/figures
[--sweep docs/data/smooth-sweep.json]`` (``make results-smoothness``)."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from auvdp_cli.experiment.trajectory import Trajectory
from auvdp_cli.study.smoothness import ENTRIES, FIRST_RATE, evidence


def increments_figure(runs: Mapping[str, Mapping[str, Trajectory]], path: Path) -> None:
    """The thrust increments of the first 20 s of both NMPCs: the paper's cost (left)
    against configs/smooth.yaml's (right), the band |Delta u| <= du_max shaded."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex=True, layout="constrained")
    for row, kind in enumerate(ENTRIES):
        for col, folder in enumerate(("paper", "smooth")):
            tr, ax = runs[folder][kind], axes[row, col]
            du, du_max = tr.du, tr.du_max
            for i in range(du.shape[1]):
                ax.plot(tr.t[1 : len(du) + 1], du[:, i], lw=0.8, label=f"$\\Delta u_{i + 1}$")
            ax.axhspan(-du_max, du_max, color="0.9", zorder=0)
            ax.set_xlim(0, 20)
            ax.set_ylim(-1.6 * du_max, 1.6 * du_max)
            ax.set_ylabel(f"{kind}: $\\Delta u$ [N]")
            name = "paper's cost" if folder == "paper" else "smooth.yaml: rate and heading weights"
            m = tr.metrics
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
    fig.savefig(path, dpi=150)
    plt.close(fig)


def tradeoff_figure(
    rows: Sequence[Mapping[str, Any]], smooth: Mapping[str, Mapping[str, Any]], path: Path
) -> None:
    """Settling time against the total variation over the sweep of configs/smooth-sweep.yaml
    (the scale s of R_delta), with configs/smooth.yaml's runs as stars."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4), layout="constrained")
    for kind, marker in zip(ENTRIES, ("o", "s"), strict=True):
        key = f"controllers.{kind}.R_delta.2"
        mine = sorted((r for r in rows if r["kind"] == kind), key=lambda r: r[key])
        tv = [r["u_total_variation"] for r in mine]
        (line,) = ax.plot(
            tv, [r["settling_time"] for r in mine], marker=marker, label=f"{kind}: s {FIRST_RATE}"
        )
        for r in mine:
            ax.annotate(
                f"s={r[key] / FIRST_RATE[2]:g}",
                (r["u_total_variation"], r["settling_time"]),
                fontsize=7,
                xytext=(3, 3),
                textcoords="offset points",
            )
        m = smooth[kind]
        ax.plot(
            m["u_total_variation"],
            m["settling_time"],
            marker="*",
            ms=12,
            ls="none",
            color=line.get_color(),
            label=f"{kind}: configs/smooth.yaml",
        )
    ax.set_xscale("log")
    ax.set_xlabel("total variation of the worst thrust [N] (log)")
    ax.set_ylabel("settling time [s]")
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=150)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m auvdp_cli.viz.smoothness", description=__doc__)
    parser.add_argument("--json", type=Path, required=True, help="the evidence's JSON file")
    parser.add_argument("--figures", type=Path, help="folder of the two figures")
    parser.add_argument("--sweep", type=Path, help="auvdp sweep --json of smooth-sweep.yaml")
    args = parser.parse_args(argv)
    ev, runs = evidence()
    args.json.write_text(json.dumps(ev.to_json_dict(), indent=2) + "\n", encoding="utf-8")
    if args.figures:
        import matplotlib

        matplotlib.use("Agg")
        increments_figure(runs, args.figures / "smoothness_increments.png")
        if args.sweep:
            rows = json.loads(args.sweep.read_text(encoding="utf-8"))["runs"]
            tradeoff_figure(rows, ev.metrics["smooth"], args.figures / "smoothness_tradeoff.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
