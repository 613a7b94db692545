"""Making and writing figures in a :class:`~auvdp_cli.viz.options.FigureStyle`: pyplot-free
Agg figures (nothing is shown, no global registry keeps them alive), written atomically once
per file format."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import matplotlib as mpl
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from auvdp_cli.atomic import atomic_path
from auvdp_cli.viz.options import FigureOptions, FigureStyle, get_style


@contextmanager
def styled(look: FigureStyle) -> Iterator[None]:
    """The look's rcParams while a figure is built: a text's size is fixed when it is made
    (ticks made later, when the figure is drawn, copy the first tick's)."""
    with mpl.rc_context(look.rc()):  # type: ignore[arg-type]  # keys checked by matplotlib
        yield


@contextmanager
def drawing(
    style: str | FigureStyle, screen: tuple[float, float], single: float, double: float
) -> Iterator[tuple[Figure, FigureStyle]]:
    """A new figure in a look, and the look, while the block builds it under
    :func:`styled`; sized ``screen`` (width, height) in the default look, else the
    column's width by ``single`` or ``double`` (height), in."""
    look = get_style(style)
    with styled(look):
        yield new_figure(look.figsize(screen, single, double), look), look


def new_figure(figsize: tuple[float, float], look: FigureStyle) -> Figure:
    """A pyplot-free figure with an Agg canvas and the constrained layout (which leaves
    room for legends placed outside the axes)."""
    fig = Figure(figsize=figsize, dpi=look.dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, folder: Path, stem: str, options: FigureOptions) -> list[Path]:
    """Write ``folder/stem.<format>`` for each format of ``options``, atomically, then
    clear the figure (its artists go now, not at the next garbage collection).

    Returns
    -------
    list of Path
        The files written, in the order of ``options.formats``.
    """
    folder.mkdir(parents=True, exist_ok=True)
    if fig.canvas is None or not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    paths = []
    with styled(options.look):
        for fmt in options.formats:
            path = folder / f"{stem}.{fmt}"
            with atomic_path(path) as tmp:
                fig.savefig(tmp, dpi=options.resolution, format=fmt)
            paths.append(path)
    fig.clear()
    return paths
