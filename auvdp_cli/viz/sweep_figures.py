"""Figures of a sweep folder, from its summary rows: heatmaps of a metric over two swept
axes (a panel per controller), or lines over one axis."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from auvdp_cli.atomic import atomic_path
from auvdp_cli.study.sweep import Axis

#: metric -> axis label
SWEEP_METRICS = {"settling_time": "settling time [s]", "max_abs_du": "max |Δu| [N]"}


def plot_sweep(rows: Sequence[dict[str, Any]], axes: Sequence[Axis], out_dir: Path) -> list[Path]:
    """``sweep_<metric>.png`` for each metric of :data:`SWEEP_METRICS`; none if nothing
    was swept. Over more than two axes, the first two are drawn and the others averaged."""
    if not axes or not rows:
        return []
    written = []
    for metric, label in SWEEP_METRICS.items():
        fig = (
            _heatmaps(rows, axes[:2], metric, label)
            if len(axes) >= 2
            else _lines(rows, axes[0], metric, label)
        )
        path = out_dir / f"sweep_{metric}.png"
        FigureCanvasAgg(fig)
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=120, format="png")
        fig.clear()
        written.append(path)
    return written


def _controllers(rows: Sequence[dict[str, Any]]) -> list[str]:
    return list(dict.fromkeys(str(r["name"]) for r in rows))


def _axis_values(axis: Axis) -> list[Any]:
    return [v[0] for v in axis.values]


def _mean(rows: Sequence[dict[str, Any]], metric: str, where: dict[str, Any]) -> float:
    cells = [float(r[metric]) for r in rows if all(_same(r.get(k), v) for k, v in where.items())]
    return float(np.nanmean(cells)) if cells and not np.all(np.isnan(cells)) else float("nan")


def _same(a: Any, b: Any) -> bool:
    try:
        return bool(np.isclose(float(a), float(b)))
    except (TypeError, ValueError):
        return str(a) == str(b)


def _heatmaps(
    rows: Sequence[dict[str, Any]], axes: Sequence[Axis], metric: str, label: str
) -> Figure:
    names = _controllers(rows)
    xs, ys = _axis_values(axes[0]), _axis_values(axes[1])
    grids = {name: _grid(rows, metric, name, axes) for name in names}
    finite = [v for g in grids.values() for v in g.ravel() if np.isfinite(v)]
    low, high = (min(finite), max(finite)) if finite else (0.0, 1.0)
    fig = Figure(figsize=(4.2 * len(names), 3.8), layout="constrained")
    panels = fig.subplots(1, len(names), squeeze=False)[0]
    for ax, name in zip(panels, names, strict=True):
        image = ax.imshow(
            grids[name], origin="lower", aspect="auto", cmap="viridis", vmin=low, vmax=high
        )  # one scale: panels compare
        for (i, j), value in np.ndenumerate(grids[name]):
            light = np.isfinite(value) and value > low + 0.6 * (high - low)
            text = "-" if np.isnan(value) else f"{value:.3g}"
            ax.text(j, i, text, ha="center", va="center", color="k" if light else "w", fontsize=8)
        ax.set_xticks(range(len(xs)), [str(x) for x in xs])
        ax.set_yticks(range(len(ys)), [str(y) for y in ys])
        ax.set_xlabel(axes[0].label)
        ax.set_ylabel(axes[1].label)
        ax.set_title(name)
    fig.colorbar(image, ax=list(panels), label=label)
    fig.suptitle(label)
    return fig


def _grid(
    rows: Sequence[dict[str, Any]], metric: str, name: str, axes: Sequence[Axis]
) -> np.ndarray:
    """Mean of a metric for each (x, y) of the first two axes, shape (len(y), len(x))."""
    (kx, *_), (ky, *_) = axes[0].keys, axes[1].keys
    return np.array(
        [
            [_mean(rows, metric, {"name": name, kx: x, ky: y}) for x in _axis_values(axes[0])]
            for y in _axis_values(axes[1])
        ]
    )


def _lines(rows: Sequence[dict[str, Any]], axis: Axis, metric: str, label: str) -> Figure:
    xs = _axis_values(axis)
    fig = Figure(figsize=(6, 4), layout="constrained")
    ax = fig.subplots()
    numeric = all(isinstance(x, (int, float)) for x in xs)
    positions = xs if numeric else list(range(len(xs)))
    for name in _controllers(rows):
        ys = [_mean(rows, metric, {"name": name, axis.keys[0]: x}) for x in xs]
        ax.plot(positions, ys, marker="o", label=name)
    if not numeric:
        ax.set_xticks(positions, [str(x) for x in xs])
    ax.set_xlabel(axis.label)
    ax.set_ylabel(label)
    ax.grid(alpha=0.3)
    ax.legend()
    return fig
