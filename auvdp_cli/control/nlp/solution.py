"""What one solve of an NMPC's NLP returns, whichever the backend."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Solution:
    """What one solve returns: the primal solution and how the solver ended.

    ``x`` is the decision vector in the problem's (scaled) units, NaN after a failure.
    ``solver`` names the solver of the chain that found it (``""`` after a failure), and
    ``rescue`` tells whether that was a later one than the first.
    """

    x: np.ndarray
    success: bool
    iterations: int
    status: str
    solver: str = ""
    rescue: bool = False
