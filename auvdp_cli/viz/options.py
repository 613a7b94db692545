"""How figures are written: file formats, resolution and look.

Three looks (:data:`STYLES`):

* ``default``: screen sizes, fonts of 10 pt (8 pt for legends and annotations), a title
  over each figure, PNG at 150 dpi;
* ``paper``: a journal's single column, 3.5 in wide, and ``paper-wide``: a double column,
  7 in wide; every text at 8 pt, no figure titles (the caption says what a figure shows),
  PNG at 300 dpi, TrueType fonts in PDF.

:class:`FigureOptions` holds the formats (``png``, ``pdf``, ``svg``), the dpi and the look
of one command, validated. This module does not import matplotlib, so that the command line
can refuse a bad option before any closed loop runs.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

from auvdp_cli.errors import ConfigError, did_you_mean

#: the file formats a figure can be written in
FORMATS = ("png", "pdf", "svg")
#: the dpi range accepted: beyond it a raster figure is a blur or a giant
DPI_RANGE = (20, 1200)

Column = Literal["screen", "single", "double"]


@dataclass(frozen=True)
class FigureStyle:
    """The look of a figure.

    Attributes
    ----------
    name : str
        As given to ``--style``.
    column : {"screen", "single", "double"}
        Each figure's screen size, or the width of a journal's single (3.5 in) or double
        (7 in) column.
    font_size : float
        Labels, tick labels, panel titles and legends, pt.
    small : float
        Annotations and secondary legends (the heatmap's cell values and marks), pt.
    titles : bool
        Whether a figure has a title over it (a paper's caption says it instead).
    dpi : int
        Default resolution of PNG files (and of the images inside PDF and SVG files).
    """

    name: str
    column: Column
    font_size: float
    small: float
    titles: bool
    dpi: int

    @property
    def width(self) -> float | None:
        """The figure width the style fixes, in, or None (each figure's own)."""
        return {"screen": None, "single": 3.5, "double": 7.0}[self.column]

    def figsize(
        self, screen: tuple[float, float], single: float, double: float
    ) -> tuple[float, float]:
        """A figure's (width, height), in: ``screen`` for the default look, else the
        column's width and the height given for it."""
        if self.column == "screen":
            return screen
        return (3.5, single) if self.column == "single" else (7.0, double)

    def legend_columns(self, entries: int) -> int:
        """Columns of a legend of ``entries`` entries laid out across the figure."""
        widest = 2 if self.column == "single" else 4
        return max(1, min(entries, widest))

    def rc(self) -> dict[str, Any]:
        """The matplotlib rcParams of the look, for ``matplotlib.rc_context``."""
        sizes = {
            key: self.font_size
            for key in (
                "font.size",
                "axes.titlesize",
                "axes.labelsize",
                "xtick.labelsize",
                "ytick.labelsize",
                "legend.fontsize",
                "legend.title_fontsize",
                "figure.titlesize",
            )
        }
        rc: dict[str, Any] = {**sizes, "pdf.fonttype": 42, "ps.fonttype": 42}
        if self.column != "screen":
            rc |= {
                "lines.linewidth": 1.0,
                "axes.linewidth": 0.6,
                "grid.linewidth": 0.5,
                "xtick.major.width": 0.6,
                "ytick.major.width": 0.6,
                "lines.markersize": 4.0,
            }
        return rc


STYLES = {
    "default": FigureStyle("default", "screen", 10.0, 8.0, True, 150),
    "paper": FigureStyle("paper", "single", 8.0, 8.0, False, 300),
    "paper-wide": FigureStyle("paper-wide", "double", 8.0, 8.0, False, 300),
}


def get_style(style: str | FigureStyle) -> FigureStyle:
    """The :class:`FigureStyle` of a name of :data:`STYLES` (or the style itself).

    Raises
    ------
    ConfigError
        For an unknown name.
    """
    if isinstance(style, FigureStyle):
        return style
    if style not in STYLES:
        raise ConfigError([("style", _unknown("style", style, STYLES))])
    return STYLES[style]


@dataclass(frozen=True)
class FigureOptions:
    """How a command writes its figures; validated when made.

    Attributes
    ----------
    formats : tuple of str
        File formats of :data:`FORMATS`, each figure written once per format.
    dpi : int or None
        Resolution of PNG files (and of images in vector files), dots per inch; None: the
        style's (150, 300 for the paper looks).
    style : str
        A name of :data:`STYLES`.
    labels : tuple of (str, str)
        (swept key, axis label) pairs of the sweep figures (``--label KEY=TEXT``).
    tick_format : str or None
        A format spec for the swept values' tick texts (``--tick-format``); None: compact.

    Raises
    ------
    ConfigError
        One problem per bad value: an unknown format or style, no format, a dpi outside
        :data:`DPI_RANGE`, a tick format that formats no number.
    """

    formats: tuple[str, ...] = ("png",)
    dpi: int | None = None
    style: str = "default"
    labels: tuple[tuple[str, str], ...] = ()
    tick_format: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "formats", tuple(dict.fromkeys(self.formats)))
        object.__setattr__(self, "labels", tuple(self.labels))
        problems = [("formats", _unknown("format", f, FORMATS)) for f in self.formats]
        problems += [] if self.formats else [("formats", f"none given; use {_list(FORMATS)}")]
        low, high = DPI_RANGE
        whole = isinstance(self.dpi, int) and not isinstance(self.dpi, bool)
        if self.dpi is not None and not (whole and low <= self.dpi <= high):
            problems.append(("dpi", f"{self.dpi!r} is not a whole number from {low} to {high}"))
        if self.style not in STYLES:
            problems.append(("style", _unknown("style", self.style, STYLES)))
        if self.tick_format is not None:
            problems.append(("tick_format", tick_format_problem(self.tick_format)))
        problems = [(key, msg) for key, msg in problems if msg]
        if problems:
            raise ConfigError(problems)

    @property
    def look(self) -> FigureStyle:
        """The :class:`FigureStyle` named by ``style``."""
        return STYLES[self.style]

    @property
    def resolution(self) -> int:
        """The dpi the files are written at: ``dpi``, or the style's."""
        return self.dpi if self.dpi is not None else self.look.dpi

    def keywords(self) -> dict[str, Any]:
        """``formats``, ``dpi`` and ``style``: the keywords of ``plot_runs``."""
        return {"formats": self.formats, "dpi": self.dpi, "style": self.style}

    def sweep_keywords(self) -> dict[str, Any]:
        """:meth:`keywords`, ``labels`` and ``tick_format``: those of ``plot_sweep``."""
        return self.keywords() | {"labels": dict(self.labels), "tick_format": self.tick_format}

    @classmethod
    def from_cli(
        cls,
        formats: Sequence[str] | None,
        dpi: int | None,
        style: str | None,
        labels: Sequence[str] | None = None,
        tick_format: str | None = None,
    ) -> FigureOptions:
        """The options of ``--format`` (repeatable, each comma-separated), ``--dpi``,
        ``--style``, ``--label KEY=TEXT`` (repeatable) and ``--tick-format``; problems are
        named by the options."""
        pairs = [split_label(item) for item in labels or []]
        bad = [
            ("--label", f"{item!r} is not KEY=TEXT")
            for item, p in zip(labels or [], pairs, strict=True)
            if p is None
        ]
        try:
            options = cls(
                split_formats(formats or ["png"]),
                dpi,
                style or "default",
                tuple(p for p in pairs if p is not None),
                tick_format,
            )
        except ConfigError as exc:
            flags = {
                "formats": "--format",
                "dpi": "--dpi",
                "style": "--style",
                "tick_format": "--tick-format",
            }
            bad = [(flags[key], msg) for key, msg in exc.problems] + bad
        if bad:
            raise ConfigError(bad) from None
        return options


def split_label(item: str) -> tuple[str, str] | None:
    """``"limits.du_max=Δu (N)"`` -> ``("limits.du_max", "Δu (N)")``, split at the first
    ``=`` that is not the `` = `` joining a zip group's keys (``"auxiliary.kp =
    auxiliary.kd=gains"``); None without a key or an ``=``."""
    for i, char in enumerate(item):
        if char == "=" and item[i - 1 : i + 2] != " = ":
            key = item[:i].strip()
            return (key, item[i + 1 :]) if key else None
    return None


def tick_format_problem(spec: str) -> str:
    """'' if ``spec`` is a format spec for numbers (``.1f``, ``.3g``), else why not."""
    try:
        format(1.5, spec)
        format(2, spec)
    except (ValueError, TypeError) as exc:
        return f"{spec!r} is not a format spec for numbers ({exc}); e.g. '.1f' or '.3g'"
    return ""


def split_formats(values: Iterable[str]) -> tuple[str, ...]:
    """``["png,pdf", "SVG"]`` -> ``("png", "pdf", "svg")``: split at commas, trimmed,
    lower-cased, empty items dropped."""
    return tuple(p.strip().lower() for v in values for p in v.split(",") if p.strip())


def _unknown(what: str, value: str, choices: Iterable[str]) -> str:
    """'' if ``value`` is a choice, else a message naming the choices."""
    known = list(choices)
    if value in known:
        return ""
    return f"unknown {what} {value!r}{did_you_mean(value, known)}; use {_list(known)}"


def _list(items: Iterable[str]) -> str:
    *rest, last = list(items)
    return f"{', '.join(rest)} or {last}" if rest else last
