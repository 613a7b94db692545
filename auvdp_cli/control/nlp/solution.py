"""What one solve of an NMPC's NLP returns, whichever the backend."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Solution:
    """What one solve returns: the primal solution and how the solver ended.

    ``x`` is the decision vector in the problem's (scaled) units, NaN after a failure;
    ``solver`` names the backend that found it (``""`` after a failure).
    """

    x: np.ndarray
    success: bool
    iterations: int
    status: str
    solver: str = ""
