"""The result record of one closed-loop run: what the simulator returns, the store writes
and reads, and the plots and metrics read. Nothing here reaches into a controller."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np

from auvdp_cli.experiment import arrays
from auvdp_cli.model.allocation import thrust_box
from auvdp_cli.model.vehicle import rotation, wrap_angle

if TYPE_CHECKING:  # optional dependencies (the extra ``xarray``)
    import pandas as pd
    import xarray as xr


@dataclass(frozen=True, repr=False)
class Trajectory:
    """One closed-loop run, sampled at t_k = k dt, k = 0..K.

    Its arrays have three lengths: K+1 (states, at t_0..t_K), K (what each step applied or
    met over [t_k, t_k+1)) and K-1 (the increments ``du``, at t_1..t_K-1);
    :mod:`auvdp_cli.experiment.arrays` names their dimensions and units, and
    :meth:`to_pandas` and :meth:`to_xarray` give them as one table.

    Attributes
    ----------
    name : str
        Controller entry name (the file stem of its run file).
    controller : str
        Controller kind: ``pd``, ``nmpc``, ``inmpc`` or a plug-in's (its name or
        ``module:Class``).
    t : ndarray, shape (K+1,)
        Sample times, s.
    x : ndarray, shape (K+1, 6)
        Plant state [x, y, psi, surge, sway, yaw_rate] (the paper's [x, y, psi, u, v, r]):
        the pose in the inertial frame (psi not wrapped), the velocities in the body frame.
    u : ndarray, shape (K, m)
        Thrusts applied over [t_k, t_k+1), N.
    tau : ndarray, shape (K, 3)
        Generalized force B u, N and N m.
    w : ndarray, shape (K, 3)
        External force, zeros when none.
    fallback : ndarray of bool, shape (K,)
        True where the step applied the auxiliary law instead of a solver result.
    solve_time : ndarray, shape (K,)
        Wall-clock seconds of each step's controller call.
    iterations : ndarray of int, shape (K,)
        Solver iterations of each step (0 for the PD law).
    success : ndarray of bool, shape (K,)
        Solver success of each step (True for the PD law).
    V : ndarray, shape (K+1,)
        Lyapunov function (6) of the error state.
    lyapunov_rate : ndarray, shape (K,)
        dV/dx f(x_k, tau_k): the rate under the applied force, W.
    lyapunov_rate_aux : ndarray, shape (K,)
        dV/dx f(x_k, h(x_k)): the rate under the candidate h(x) = tau_a(x) - R^T w_hat, the
        right-hand side of (4d)/(19f) as the controller enforced it (w_hat = 0: the
        auxiliary law), W.
    target : ndarray, shape (3,)
        DP target pose [x, y, psi].
    config : dict
        The fully resolved scenario (a plain mapping, as in the YAML).
    status : str
        ``"ok"`` or why not.
    metrics : dict
        Scalar metrics of the run (see :mod:`auvdp_cli.experiment.metrics`).
    x_meas : ndarray, shape (K, 6)
        The state the controller was given at t_k (x plus measurement noise); x[:-1] when
        not given.
    u_delivered : ndarray, shape (K, m)
        The thrusts the thrusters produced (u, less any thruster fault); u when not given.
    w_hat : ndarray, shape (K, 3)
        The controller's estimate of a constant external force, target frame (zeros when
        it has none, and when not given).
    h : ndarray, shape (K, 3)
        The candidate h(x_k) = tau_a(x_k) - R(psi_k)^T w_hat the controller used at each
        step, body frame, N and N m (NaN when not given: a file written before it was
        logged).
    backend : ndarray of str, shape (K,)
        What produced each command: ``sqp``, ``ipopt``, ``fallback`` or ``closed-form``
        (``""`` when not given).
    log : str
        What the run's log file holds (``<name>.log`` beside its run file, see
        :func:`auvdp_cli.store.runs.write_run`): for a run its controller failed, the
        status and the traceback; "" for the others, and for a run read from its file.
    """

    name: str
    controller: str
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    tau: np.ndarray
    w: np.ndarray
    fallback: np.ndarray
    solve_time: np.ndarray
    iterations: np.ndarray
    success: np.ndarray
    V: np.ndarray
    lyapunov_rate: np.ndarray
    lyapunov_rate_aux: np.ndarray
    target: np.ndarray
    config: dict[str, Any]
    status: str = "ok"
    metrics: dict[str, float] = field(default_factory=dict)
    x_meas: np.ndarray = None  # type: ignore[assignment]  # filled in by __post_init__
    u_delivered: np.ndarray = None  # type: ignore[assignment]
    w_hat: np.ndarray = None  # type: ignore[assignment]
    h: np.ndarray = None  # type: ignore[assignment]
    backend: np.ndarray = None  # type: ignore[assignment]
    log: str = ""

    def __post_init__(self) -> None:
        if self.x_meas is None:
            object.__setattr__(self, "x_meas", np.array(self.x[:-1]))
        if self.u_delivered is None:
            object.__setattr__(self, "u_delivered", np.array(self.u))
        K = len(self.u)
        defaults = {
            "w_hat": lambda: np.zeros((K, 3)),
            "h": lambda: np.full((K, 3), np.nan),
            "backend": lambda: np.full(K, "", dtype=str),
        }
        for name, default in defaults.items():
            if getattr(self, name) is None:
                object.__setattr__(self, name, default())

    def __repr__(self) -> str:
        """One line: ``Trajectory('inmpc', kind 'inmpc', 31 samples t = 0..3 s, dt 0.1 s, ok)``."""
        t = np.asarray(self.t, dtype=float)
        span = f"t = {t[0]:g}..{t[-1]:g} s" if len(t) else "no time"
        dt = self.config.get("dt", float(t[1] - t[0]) if len(t) > 1 else float("nan"))
        return (
            f"Trajectory({self.name!r}, kind {self.controller!r}, {len(t)} samples {span}, "
            f"dt {dt:g} s, {self.status})"
        )

    def to_pandas(self) -> pd.DataFrame:
        """The run as one table, a row per sample time.

        Returns
        -------
        pandas.DataFrame
            Indexed by ``t`` (t_0..t_K, K+1 rows, s), a column per component: the state
            ``x, y, psi, surge, sway, yaw_rate`` (no column ``u``: the thrusts are
            ``u1..um``) and ``V``; the per-step values (K of them, the row of
            the t_k their period starts from, NaN or <NA> in the last row) ``u1..um``,
            ``u1_delivered..``, ``tau_X, tau_Y, tau_N``, ``w_*``, ``w_hat_*``, ``h_*``,
            ``x_meas..yaw_rate_meas``, ``lyapunov_rate``, ``lyapunov_rate_aux``, ``solve_time``,
            ``iterations`` (Int64), ``success``, ``fallback`` (boolean),
            ``backend`` (string); the increments ``du1..dum`` (K-1 of them, at the row of
            their later sample t_k, k = 1..K-1: <NA> in the first and last rows).
            ``attrs``: ``name``, ``controller``, ``status``, ``units`` (column -> units)
            and ``metrics``. The target pose is ``self.target``.

        Raises
        ------
        ImportError
            Without pandas (the extra ``xarray``: ``pip install -e '.[xarray]'`` in auvdp's
            clone).
        """
        return arrays.to_dataframe(self)

    def to_xarray(self) -> xr.Dataset:
        """The run as an xarray Dataset with named dimensions, the same as
        ``xarray.open_dataset(run_file, engine="h5netcdf")`` reads from its run file.

        Returns
        -------
        xarray.Dataset
            A variable per array of :data:`auvdp_cli.experiment.arrays.ARRAYS`, with
            ``units`` and ``long_name``; dimensions ``t`` (K+1), ``t_input`` (K),
            ``t_increment`` (K-1), ``state``, ``thruster``, ``force``, ``pose``, each with
            its coordinate. ``attrs``: ``name``, ``controller``, ``status``.

        Raises
        ------
        ImportError
            Without xarray (the extra ``xarray``: ``pip install -e '.[xarray]'`` in auvdp's
            clone).
        """
        return arrays.to_dataset(self)

    @property
    def dt(self) -> float:
        """Sampling period delta, s."""
        return float(self.config["dt"])

    @property
    def u_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Thrust limits (u_min, u_max) per thruster, N, shape (m,) each."""
        limits = self.config["limits"]
        box = thrust_box(limits["u_max"], limits.get("u_min"), self.u.shape[1])
        return box.lo, box.hi

    @property
    def du_max(self) -> float:
        """Thrust increment limit Delta u_max, N per sample."""
        return float(self.config["limits"]["du_max"])

    @property
    def error(self) -> np.ndarray:
        """Error state in the target frame, shape (K+1, 6); see :func:`error_state`."""
        return error_state(self.x, self.target)

    @property
    def du(self) -> np.ndarray:
        """Thrust increments u_k - u_{k-1}, k = 1..K-1, shape (K-1, m)."""
        return np.diff(self.u, axis=0)


def error_state(x: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Error from the DP target, expressed in the target frame.

    Position error R(psi_t)^T (p - p_t), heading error wrapped to (-pi, pi], body
    velocities unchanged. Since R(psi_t)^T R(psi) = R(psi - psi_t), the error obeys the
    same model (3) as the vehicle, with the target at the origin as in the paper.

    Parameters
    ----------
    x : ndarray, shape (6,) or (K, 6)
        States in the inertial frame.
    target : ndarray, shape (3,)
        Target pose [x, y, psi].
    """
    x = np.asarray(x, dtype=float)
    target = np.asarray(target, dtype=float)
    e = np.array(x, copy=True)
    rot_t = _rotation(float(target[2]))[:2, :2]
    if x.shape == (6,):  # one state, a sample of a closed loop: the same sums, sooner
        dx, dy = float(x[0] - target[0]), float(x[1] - target[1])
        e[0] = dx * rot_t[0, 0] + dy * rot_t[1, 0]
        e[1] = dx * rot_t[0, 1] + dy * rot_t[1, 1]
        e[2] = wrap_angle(float(x[2] - target[2]))
        return e
    e[..., 0:2] = (x[..., 0:2] - target[0:2]) @ rot_t  # row vectors: (R^T d)^T = d^T R
    e[..., 2] = wrap_angle(x[..., 2] - target[2])
    return e


@lru_cache(maxsize=64)
def _rotation(psi: float) -> np.ndarray:
    """R(psi), once per target heading (read-only)."""
    rot = np.asarray(rotation(psi))
    rot.setflags(write=False)
    return rot
