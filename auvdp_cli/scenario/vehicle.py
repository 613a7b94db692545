"""The ``vehicle`` section of a scenario: a preset, and keys that override its numbers.

The model class is the paper's (eqs. (1)-(3)) or Fossen's 3-DOF model: an inertia M (rigid
body plus added mass), diagonal or a full symmetric matrix; linear damping, diagonal or a full
matrix; diagonal quadratic damping; C(v) built from M (or none); and tau = B u for any number
m >= 3 of thrusters with rank B = 3. ``B`` is given as a 3 x m matrix, or computed from
``thrusters`` geometry: column i is [cos a_i, sin a_i, x_i sin a_i - y_i cos a_i].

The presets' numbers live here and nowhere else (``docs/reference/vehicles/`` gives their sources).
A loaded scenario carries the resolved vehicle: a run file reruns from its own config.
"""

from __future__ import annotations

import copy
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from auvdp_cli.scenario.values import Finite, NonNegative, Positive

#: The presets, by name: mass (diag of M), linear and quadratic damping (surge, sway, yaw,
#: as positive numbers) and the thrust configuration matrix B (3 x m).
PRESETS: dict[str, dict[str, Any]] = {
    "falcon": {  # Saab SeaEye Falcon: docs/reference/vehicles/falcon.md
        "mass": [283.6, 593.2, 29.0],
        "linear_damping": [26.9, 35.8, 3.5],
        "quadratic_damping": [241.3, 503.8, 76.9],
        "B": [
            [0.7974, 0.8643, 0.8127, 0.8270],
            [0.6032, 0.5029, -0.5824, -0.5610],
            [0.2945, -0.3302, -0.2847, 0.3505],
        ],
    },
    # von Benzon et al. 2022, Table A1: docs/reference/vehicles/bluerov2-heavy.md
    "bluerov2-heavy": {
        "mass": [19.86, 20.62, 0.592],
        "linear_damping": [13.7, 0.0, 0.0],
        "quadratic_damping": [141.0, 217.0, 1.5],
        "B": [
            [-0.7071, -0.7071, 0.7071, 0.7071],
            [0.7071, -0.7071, 0.7071, -0.7071],
            [0.1888, -0.1888, -0.1888, 0.1888],
        ],
    },
    # MSS supply.m (Fossen, Sagatun and Sorensen 1996): docs/reference/vehicles/supply.md;
    # the thrusters of the Python Vehicle Simulator's supply.py
    "supply": {
        "mass": [[6.7644e6, 0.0, 0.0], [0.0, 1.13412e7, -3.40157e7], [0.0, -3.40157e7, 4.45238e9]],
        "linear_damping": [
            [7.7071e4, 0.0, 0.0],
            [0.0, 2.54679e5, -2.03416e6],
            [0.0, -6.72585e5, 3.85007e8],
        ],
        "quadratic_damping": [0.0, 0.0, 0.0],
        "coriolis": "none",
        "thrusters": [
            *(
                {"x": x, "y": 0.0, "angle": 90.0, "time_constant": 1.0}
                for x in (30.0, 22.0, -22.0, -30.0)
            ),
            {"x": -38.1, "y": 8.0, "angle": 0.0, "time_constant": 1.0},
            {"x": -38.1, "y": -8.0, "angle": 0.0, "time_constant": 1.0},
        ],
    },
    # MSS initCS2.m: docs/reference/vehicles/cybership2.md; the propellers and the bow
    # tunnel thruster, the first three columns of its T (the rudders are left out)
    "cybership2": {
        "mass": [[25.8, 0.0, 0.0], [0.0, 33.8, 1.0115], [0.0, 1.0115, 2.76]],
        "linear_damping": [[2.0, 0.0, 0.0], [0.0, 7.0, 0.1], [0.0, 0.1, 0.5]],
        "quadratic_damping": [0.0, 0.0, 0.0],
        "coriolis": "none",
        "B": [[1.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.075, -0.075, 0.465]],
    },
}
Preset = Literal["falcon", "bluerov2-heavy", "supply", "cybership2"]
Diag3 = Annotated[list[Positive], Field(min_length=3, max_length=3)]
Damping3 = Annotated[list[NonNegative], Field(min_length=3, max_length=3)]
Row3 = Annotated[list[Finite], Field(min_length=3, max_length=3)]
Matrix3 = Annotated[list[Row3], Field(min_length=3, max_length=3)]


class Thruster(BaseModel):
    """One horizontal thruster: its position in the body frame and its direction."""

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True)

    x: Finite = Field(description="position forward of the origin, m (body frame)")
    y: Finite = Field(description="position to starboard of the origin, m (body frame)")
    angle: Finite = Field(
        description="direction of positive thrust, degrees from the surge axis towards starboard"
    )
    time_constant: NonNegative = Field(
        0.0,
        description="first-order lag of the thrust on its command, s (the plant's; 0: none)",
    )


def thruster_matrix(thrusters: list[Thruster]) -> np.ndarray:
    """B, shape (3, m): column i is [cos a_i, sin a_i, x_i sin a_i - y_i cos a_i]."""
    a = np.radians([t.angle for t in thrusters])
    x, y = np.array([t.x for t in thrusters]), np.array([t.y for t in thrusters])
    return np.vstack([np.cos(a), np.sin(a), x * np.sin(a) - y * np.cos(a)])


class VehicleSpec(BaseModel):
    """The vehicle: a preset (default the paper's Falcon) whose numbers any key below
    replaces. ``B`` and ``thrusters`` are mutually exclusive."""

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True)

    preset: Preset = Field(
        "falcon",
        description="`falcon` (the paper's Saab SeaEye Falcon), `bluerov2-heavy`, `supply` (MSS's "
        "offshore supply vessel, 76 m) or `cybership2` (NTNU's 1:70 model ship); the keys "
        "below override the preset's numbers",
    )
    mass: Diag3 | Matrix3 = Field(
        PRESETS["falcon"]["mass"],
        description="M, rigid body plus added mass: its diagonal m - X_udot, m - Y_vdot, "
        "I_z - N_rdot (kg, kg, kg m^2), or the 3 x 3 matrix of Fossen's 3-DOF model, "
        "symmetric positive definite; default: the preset's",
    )
    linear_damping: Damping3 | Matrix3 = Field(
        PRESETS["falcon"]["linear_damping"],
        description="X_u, Y_v, N_r as positive numbers (N s/m, N s/m, N m s), or the 3 x 3 "
        "linear damping matrix D (need not be symmetric; D + D^T positive semidefinite); "
        "default: the preset's",
    )
    coriolis: Literal["from-mass", "none"] = Field(
        "from-mass",  # the preset's (none for supply and cybership2, linear DP models)
        description="`from-mass`: C(v) built from M (skew-symmetric, P-2); `none`: no "
        "Coriolis and centripetal terms (a linear low-speed DP model)",
    )
    quadratic_damping: Damping3 = Field(
        PRESETS["falcon"]["quadratic_damping"],
        description="X_u|u|, Y_v|v|, N_r|r| as positive numbers (N s^2/m^2, N s^2/m^2, "
        "N m s^2); default: the preset's",
    )
    B: list[list[Finite]] | None = Field(
        None,
        description="3 x m thrust configuration matrix, tau = B u (rows surge, sway, yaw); "
        "default: the preset's, unless `thrusters` is given",
    )
    thrusters: Annotated[list[Thruster], Field(min_length=3)] | None = Field(
        None,
        description="one `{x, y, angle}` per thruster (m, m, degrees), B computed from the "
        "geometry; instead of `B`",
    )

    @model_validator(mode="before")
    @classmethod
    def _from_preset(cls, data: Any) -> Any:
        """Fill the keys the scenario leaves out (or sets to null) from the preset."""
        if not isinstance(data, dict):
            return data
        name = data.get("preset", "falcon")
        preset = PRESETS.get(name) if isinstance(name, str) else None
        if preset is None:
            return data  # the Literal names the presets
        out = dict(data)
        for key in ("mass", "linear_damping", "quadratic_damping"):
            if out.get(key) is None:
                out[key] = copy.deepcopy(preset[key])
        if out.get("coriolis") is None:
            out["coriolis"] = preset.get("coriolis", "from-mass")
        if out.get("B") is None and out.get("thrusters") is None:
            if "B" in preset:
                out["B"] = [list(row) for row in preset["B"]]
            else:
                out["thrusters"] = [dict(t) for t in preset["thrusters"]]
        return out

    @model_validator(mode="after")
    def _check(self) -> VehicleSpec:
        if self.B is not None and self.thrusters is not None:
            raise ValueError(
                "give either B or thrusters, not both (set the other to null, e.g. "
                "--set vehicle.B=null)"
            )
        if self.B is not None:
            lengths = {len(row) for row in self.B}
            if len(self.B) != 3 or len(lengths) != 1:
                raise ValueError(
                    "B: expected 3 rows (surge, sway, yaw) of one length m, the number of "
                    f"thrusters; got {len(self.B)} rows of lengths {sorted(lengths)}"
                )
            if lengths.pop() < 3:
                raise ValueError("B: expected at least 3 thrusters (columns)")
        _check_mass(self.mass_matrix)
        _check_damping(self.damping_matrix)
        B = self.B_matrix
        rank = int(np.linalg.matrix_rank(B))
        if rank < 3:
            given = "the thrusters' geometry gives" if self.thrusters is not None else "B has"
            raise ValueError(
                f"{given} rank {rank} < 3: the thrusters cannot produce every direction of "
                "(surge, sway, yaw) force"
            )
        return self

    @property
    def mass_matrix(self) -> np.ndarray:
        """M, shape (3, 3), from ``mass``."""
        return _square(self.mass)

    @property
    def damping_matrix(self) -> np.ndarray:
        """The linear damping D, shape (3, 3), from ``linear_damping``."""
        return _square(self.linear_damping)

    @property
    def B_matrix(self) -> np.ndarray:
        """B, shape (3, m), from ``B`` or from the ``thrusters`` geometry."""
        if self.thrusters is not None:
            return thruster_matrix(self.thrusters)
        return np.array(self.B, dtype=float)

    @property
    def time_constants(self) -> tuple[float, ...]:
        """Each thruster's lag, s (all 0 for a vehicle given by ``B``)."""
        if self.thrusters is None:
            return (0.0,) * self.n_thrusters
        return tuple(float(t.time_constant) for t in self.thrusters)

    @property
    def n_thrusters(self) -> int:
        """m, the number of thrusters."""
        if self.thrusters is not None:
            return len(self.thrusters)
        return len(self.B[0]) if self.B else 0


def _square(value: list[float] | list[list[float]]) -> np.ndarray:
    """A 3 x 3 matrix from its diagonal or from its rows."""
    a = np.array(value, dtype=float)
    return np.diag(a) if a.ndim == 1 else a


def _check_mass(M: np.ndarray) -> None:
    """M symmetric positive definite: the paper's property P-1 (and V of (6) a norm)."""
    asymmetry = np.abs(M - M.T).max()
    if asymmetry > 1e-12 * np.abs(M).max():
        i, j = np.unravel_index(np.argmax(np.abs(M - M.T)), M.shape)
        raise ValueError(
            f"mass: M must be symmetric, but M[{i + 1}][{j + 1}] = {M[i, j]:g} and "
            f"M[{j + 1}][{i + 1}] = {M[j, i]:g}"
        )
    smallest = float(np.linalg.eigvalsh(M)[0])
    if not smallest > 0:
        raise ValueError(
            f"mass: M must be positive definite (property P-1 of the paper's proof, "
            f"m_underbar > 0); its smallest eigenvalue is {smallest:.4g}"
        )


def _check_damping(D: np.ndarray) -> None:
    """D + D^T positive semidefinite: the damping dissipates, v^T D v >= 0 (P-4)."""
    smallest = float(np.linalg.eigvalsh(D + D.T)[0])
    if smallest < -1e-12 * np.abs(D).max():
        raise ValueError(
            "linear_damping: D + D^T must be positive semidefinite (the damping's passivity, "
            f"v^T D v >= 0, property P-4 of the paper's proof); its smallest eigenvalue is "
            f"{smallest:.4g}"
        )
