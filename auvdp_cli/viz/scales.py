"""Vertical scales that show what a run did: a row of panels scaled to its data, its limits
in view only when the data come within reach of them, and force axes read against zero."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from matplotlib.axes import Axes

#: the data reach their limits when their peak is at least this fraction of the nearer one
REACH = 0.25
MARGIN = 0.08  # of the span, above and below


def extent(values: Iterable[np.ndarray]) -> tuple[float, float]:
    """(min, max) over the finite entries of all arrays and zero."""
    finite = [a[np.isfinite(a)] for a in (np.asarray(v, dtype=float) for v in values)]
    finite = [a for a in finite if a.size]
    lo = min([0.0, *(float(a.min()) for a in finite)])
    hi = max([0.0, *(float(a.max()) for a in finite)])
    return lo, hi


def row_range(
    values: Iterable[np.ndarray], low: float, high: float
) -> tuple[tuple[float, float], bool]:
    """The y-range of a row of panels, and whether its limits are in it.

    Parameters
    ----------
    values : iterable of ndarray
        What the row draws.
    low, high : float
        The limits of the row (``low`` < 0 < ``high``), e.g. -du_max and du_max.

    Returns
    -------
    (float, float), bool
        The data and zero with a margin; with the limits too when the data's peak reaches
        :data:`REACH` of the nearer limit (then True). Data far inside their limits (a PD
        law's 1 N increments against +-100 N) keep their own scale rather than a flat line
        along the middle of the band.
    """
    lo, hi = extent(values)
    reach = max(-lo, hi) >= REACH * min(-low, high)
    if reach:
        lo, hi = min(lo, low), max(hi, high)
    if hi - lo <= 0:  # nothing but zeros: a small range around them
        hi, lo = 0.05 * high, 0.05 * low
    pad = MARGIN * (hi - lo)
    return (lo - pad, hi + pad), reach


def include_zero(ax: Axes, values: Iterable[np.ndarray]) -> None:
    """Set the y-range of ``ax`` to its data and zero, with a margin: a force is read
    against zero, and a constant one is a line at its height, not across the middle of
    an axis a few newtons tall. All zeros: the autoscaled range is kept."""
    lo, hi = extent(values)
    if hi > lo:
        pad = MARGIN * (hi - lo)
        ax.set_ylim(lo - pad, hi + pad)
