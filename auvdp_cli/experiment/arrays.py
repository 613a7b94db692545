"""The named arrays of a run: their dimensions, units and meaning, in one table
(:data:`ARRAYS`) that the run file (``auvdp-run/3``, :mod:`auvdp_cli.store.runs`), its
reference (``docs/reference/run-format.md``) and the tables of :class:`Trajectory` (``to_pandas``,
``to_xarray``) all read.

Three time axes, as the arrays have three lengths:

* ``t``: t_k, k = 0..K (K+1 samples): the states, V;
* ``t_input``: t_k, k = 0..K-1 (K): what a step decided or met over [t_k, t_k+1): thrusts,
  forces, the measurement, the solver's record;
* ``t_increment``: t_k, k = 1..K-1 (K-1): the increments u_k - u_{k-1}.

In a DataFrame they are aligned on ``t``: a per-step value sits at the row of the t_k it
starts from (the last row holds NaN), an increment at the row of its later sample (the
first and last rows hold NaN).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

if TYPE_CHECKING:  # pandas and xarray are optional: imported where they are used
    import pandas as pd
    import xarray as xr

#: what to install for the tables
EXTRA = (
    "pip install xarray h5netcdf pandas, or the extra xarray: pip install -e '.[xarray]' in "
    "auvdp's clone (make install has it)"
)

#: the state's labels: the pose, then the body velocities by name, not by the paper's
#: symbols u, v, r: ``u`` is the thrust vector in every interface (``Trajectory.u``, the
#: ``u`` dataset, the columns ``u1..um``, ``u_max``); the labels of ``auvdp-run/3``
STATE = ("x", "y", "psi", "surge", "sway", "yaw_rate")
STATE_UNITS = ("m", "m", "rad", "m/s", "m/s", "rad/s")
FORCE = ("X", "Y", "N")
FORCE_UNITS = ("N", "N", "N m")
POSE = ("x", "y", "psi")


@dataclass(frozen=True)
class Dim:
    """A dimension of the run's arrays and its coordinate."""

    name: str
    long_name: str
    units: str = ""


DIMS = {
    d.name: d
    for d in (
        Dim("t", "sample time t_k = k dt, k = 0..K", "s"),
        Dim("t_input", "start t_k of the sample period [t_k, t_k+1), k = 0..K-1", "s"),
        Dim("t_increment", "time t_k of the increment u_k - u_(k-1), k = 1..K-1", "s"),
        Dim(
            "state",
            "state component: x y psi (inertial pose), surge sway yaw_rate (body "
            "velocities u v r of the paper)",
        ),
        Dim("thruster", "thruster i = 1..m, the column of B", "1"),
        Dim("force", "force component: X Y (surge, sway force), N (yaw moment)"),
        Dim("pose", "pose component: x y psi"),
    )
}
#: the units of a labelled dimension's columns
_COLUMN_UNITS = {"state": STATE_UNITS, "force": FORCE_UNITS, "pose": ("m", "m", "rad")}
#: the DataFrame row of a time axis' first sample
_FIRST_ROW = {"t": 0, "t_input": 0, "t_increment": 1}


@dataclass(frozen=True)
class Array:
    """One array of a run.

    Attributes
    ----------
    name : str
        The :class:`Trajectory` attribute, the dataset of the run file, the variable of
        ``to_xarray``.
    dims : tuple of str
        Its dimensions (keys of :data:`DIMS`), time first.
    long_name : str
        What it is.
    units : str
        Its units ("1": a count or a flag, "": text); "" for an array along ``state``,
        ``force`` or ``pose``, whose columns have their own (:func:`column_units`).
    column : str
        The pattern of its DataFrame columns, ``{c}`` a label of the second dimension;
        "" for the labels themselves (2-D) or the name (a time series).
    """

    name: str
    dims: tuple[str, ...]
    long_name: str
    units: str = ""
    column: str = ""

    def columns(self, m: int) -> list[str]:
        """Its DataFrame columns (``m``: number of thrusters)."""
        if len(self.dims) == 1:
            return [self.column or self.name]
        return [(self.column or "{c}").format(c=c) for c in labels(self.dims[1], m)]


ARRAYS = (
    Array("x", ("t", "state"), "plant state, psi not wrapped"),
    Array("V", ("t",), "Lyapunov function V (6) at the error state", "J"),
    Array("u", ("t_input", "thruster"), "thrusts applied over [t_k, t_k+1)", "N", "u{c}"),
    Array("u_delivered", ("t_input", "thruster"), "thrusts produced (u less any fault)", "N",
          "u{c}_delivered"),
    Array("tau", ("t_input", "force"), "generalized force B u, body frame", column="tau_{c}"),
    Array("w", ("t_input", "force"), "external force over [t_k, t_k+1), body frame (zeros "
          "when none)", column="w_{c}"),
    Array("w_hat", ("t_input", "force"), "the NMPC's estimate of a constant external force, "
          "target frame (zeros without disturbance_estimate)", column="w_hat_{c}"),
    Array("h", ("t_input", "force"), "candidate h(x) = tau_a(x) - R(psi)^T w_hat that the "
          "contraction constraint (4d)/(19f) used (tau_a(x) for pd and without an estimate), "
          "body frame", column="h_{c}"),
    Array("x_meas", ("t_input", "state"), "state the controller was given at t_k (x plus "
          "measurement noise)", column="{c}_meas"),
    Array("lyapunov_rate", ("t_input",), "dV/dx f(x, tau) under the applied force", "W"),
    Array("lyapunov_rate_aux", ("t_input",), "dV/dx f(x, h(x)) under the candidate h: the "
          "right-hand side of (4d)/(19f) as enforced", "W"),
    Array("solve_time", ("t_input",), "wall-clock time of the step's controller call (the "
          "NLP solve); a static law's compiled loop (pd) logs its chunk's time divided by "
          "its samples", "s"),
    Array("iterations", ("t_input",), "solver iterations (0 for pd)", "1"),
    Array("success", ("t_input",), "solver success (true for pd)", "1"),
    Array("fallback", ("t_input",), "the step applied the auxiliary law: the solve failed "
          "or took longer than max_solve_time", "1"),
    Array("backend", ("t_input",), "what produced the applied command: the solver that "
          "solved the step (sqp, ipopt), fallback (the auxiliary law), closed-form (pd)"),
    Array("du", ("t_increment", "thruster"), "thrust increments u_k - u_(k-1) (derived from "
          "u)", "N", "du{c}"),
    Array("target", ("pose",), "DP target pose"),
)  # fmt: skip
#: the arrays that are flags (stored as uint8 in the run file)
FLAGS = ("success", "fallback")


class RunArrays(Protocol):
    """What the tables read of a run (a :class:`Trajectory`), besides the arrays."""

    @property
    def name(self) -> str: ...
    @property
    def controller(self) -> str: ...
    @property
    def status(self) -> str: ...
    @property
    def t(self) -> np.ndarray: ...
    @property
    def u(self) -> np.ndarray: ...
    @property
    def config(self) -> dict[str, Any]: ...
    @property
    def metrics(self) -> dict[str, float]: ...


def labels(dim: str, m: int) -> list[str]:
    """The labels of a dimension's entries (``m``: number of thrusters)."""
    fixed = {"state": STATE, "force": FORCE, "pose": POSE}
    return list(fixed[dim]) if dim in fixed else [str(i) for i in range(1, m + 1)]


def column_units(array: Array, m: int) -> list[str]:
    """The units of each column of an array (one entry for a time series)."""
    last = array.dims[-1]
    if last in _COLUMN_UNITS:
        return list(_COLUMN_UNITS[last])
    return [array.units] * (m if last == "thruster" else 1)


def coordinates(run: RunArrays) -> dict[str, np.ndarray]:
    """Each dimension's coordinate values: times in s, labels as strings, thrusters 1..m."""
    t = np.asarray(run.t, dtype=float)
    K, m = len(run.u), int(np.asarray(run.u).shape[1])
    coords = {"t": t, "t_input": t[:K], "t_increment": t[1:K]}
    for dim in ("state", "thruster", "force", "pose"):
        coords[dim] = np.arange(1, m + 1) if dim == "thruster" else np.array(labels(dim, m))
    return coords


def value(run: RunArrays, array: Array) -> np.ndarray:
    """The array's values of a run."""
    return np.asarray(getattr(run, array.name))


def to_dataframe(run: RunArrays) -> pd.DataFrame:
    """A run as a DataFrame indexed by ``t`` (K+1 rows); see :meth:`Trajectory.to_pandas`."""
    pd = _optional("pandas", "to_pandas")
    t = coordinates(run)["t"]
    m = int(np.asarray(run.u).shape[1])
    columns: dict[str, Any] = {}
    units: dict[str, str] = {}
    for array in ARRAYS:
        if array.dims[0] not in _FIRST_ROW:
            continue
        start = _FIRST_ROW[array.dims[0]]
        data = value(run, array)
        data = data[:, None] if data.ndim == 1 else data  # (K, columns), K = 0 too
        names = zip(array.columns(m), column_units(array, m), strict=True)
        for j, (column, unit) in enumerate(names):
            series = pd.Series(data[:, j], dtype=_pandas_dtype(array, data))
            series.index = pd.RangeIndex(start, start + len(series))
            columns[column] = series.reindex(pd.RangeIndex(len(t)))
            units[column] = unit
    frame = pd.DataFrame(columns)
    frame.index = pd.Index(t, name="t")
    frame.attrs |= _attrs(run) | {"units": units, "metrics": dict(run.metrics)}
    return frame


def to_dataset(run: RunArrays) -> xr.Dataset:
    """A run as an xarray Dataset with named dimensions; see :meth:`Trajectory.to_xarray`."""
    xr = _optional("xarray", "to_xarray")
    coords = coordinates(run)
    m = int(np.asarray(run.u).shape[1])
    variables = {
        a.name: xr.Variable(a.dims, value(run, a), attrs=array_attrs(a, m)) for a in ARRAYS
    }
    coordinate_vars = {
        name: xr.Variable((name,), values, attrs=dim_attrs(DIMS[name]))
        for name, values in coords.items()
    }
    return xr.Dataset(variables, coords=coordinate_vars, attrs=_attrs(run))


def array_attrs(array: Array, m: int) -> dict[str, str]:
    """``long_name``, ``units`` (comma-separated, one per column, when they differ) and,
    for a labelled second dimension, ``columns`` (its labels, comma-separated)."""
    last = array.dims[-1]
    if last not in _COLUMN_UNITS:
        return {"long_name": array.long_name, "units": array.units}
    return {
        "long_name": array.long_name,
        "units": ", ".join(column_units(array, m)),
        "columns": ", ".join(labels(last, m)),
    }


def dim_attrs(dim: Dim) -> dict[str, str]:
    """The attributes of a dimension's coordinate."""
    return {"long_name": dim.long_name} | ({"units": dim.units} if dim.units else {})


def config_json(run: RunArrays) -> str:
    """The run's resolved scenario as JSON text (keys in the scenario's order)."""
    return json.dumps(run.config)


def _attrs(run: RunArrays) -> dict[str, Any]:
    return {"name": run.name, "controller": run.controller, "status": run.status}


def _pandas_dtype(array: Array, data: np.ndarray) -> str | None:
    """Nullable dtypes, so that the padded rows are <NA> without turning flags to floats."""
    if array.name in FLAGS:
        return "boolean"
    if array.name == "backend":
        return "string"
    return "Int64" if data.dtype.kind in "iu" else None


def _optional(module: str, method: str) -> Any:
    """Import an optional dependency, or say which extra brings it."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise ImportError(
            f"Trajectory.{method}() needs {module}, an optional dependency: {EXTRA}"
            f" (or pip install {module})"
        ) from None
