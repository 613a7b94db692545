"""What every controller is: a kind built once from its scenario entry, then stepped with
a :class:`StepInput` a sample, reporting a :class:`StepInfo`."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from auvdp_cli.model.allocation import scenario_box
from auvdp_cli.scenario.controllers import ControllerSpec
from auvdp_cli.scenario.kinds import ControllerKind

if TYPE_CHECKING:
    from auvdp_cli.model.vehicle import Vehicle
    from auvdp_cli.scenario.schema import Scenario


@dataclass(frozen=True)
class StepInfo:
    """What one controller step reports besides the thrusts.

    Attributes
    ----------
    solve_time : float
        Wall-clock seconds of the step (for an NMPC the solve, the roll-out of its initial
        guess included when there is no warm start).
    iterations : int
        Solver iterations (0 for a closed-form law).
    success : bool
        Whether the solver reported success (True for a closed-form law).
    fallback : bool
        Whether the step applied the auxiliary law instead of a solver result.
    status : str
        The solver's return status, or ``"closed-form"``.
    h : ndarray of shape (3,)
        The candidate h(x) = tau_a(x) - R(psi)^T w_hat of the step, body frame, N and N m:
        the force whose Lyapunov rate bounds the applied one in (4d)/(19f), and the centre
        of (19e). tau_a(x) of (5) for the PD law and for an NMPC without a force estimate.
    backend : str
        What produced the command: the NLP backend that solved the step (``"sqp"``,
        ``"rti"``, ``"ipopt"``), ``"fallback"`` when the candidate was applied instead,
        ``"closed-form"`` for a control law.
    w_hat : ndarray of shape (3,), optional
        The controller's estimate of a constant external force (target frame) this step
        used, when it has one.
    """

    solve_time: float
    h: np.ndarray
    iterations: int = 0
    success: bool = True
    fallback: bool = False
    status: str = "closed-form"
    backend: str = "closed-form"
    w_hat: np.ndarray | None = None


@dataclass(frozen=True)
class StaticLaw:
    """A controller that is a fixed function of the error state, as a CasADi Function:
    ``u, h = function(e, parameters)``, with e (6,) the error state, u (m,) the thrusts and
    h (3,) what :attr:`StepInfo.h` reports. A closed loop runs such a law compiled, many
    samples in one C call (:mod:`auvdp_cli.experiment.compiled`), instead of calling
    :meth:`Controller.step` a sample.

    Attributes
    ----------
    function : casadi.Function
        (e, parameters) -> (u, h), SX or expandable to it; its code should depend only on
        the vehicle's shape (m), the numbers being in ``parameters``, so that one compiled
        loop serves every gain and limit.
    parameters : ndarray
        The values of its second input.
    """

    function: Any
    parameters: np.ndarray


@dataclass(frozen=True)
class StepInput:
    """What a controller sees at one sample: a frozen record, so that new fields reach every
    kind without changing any kind's signature.

    Attributes
    ----------
    t : float
        The sample time, s.
    x : ndarray of shape (6,)
        The measured state [x, y, psi, surge, sway, yaw_rate] (inertial pose, body
        velocity: the paper's u, v, r).
    e : ndarray of shape (6,)
        The error state to the reference, in the target frame (the target at the origin):
        what the paper's controllers act on.
    reference : ndarray of shape (H + 1, 3)
        The reference pose [x, y, psi] (inertial) now and over the next H samples, H the
        controller's :attr:`Controller.preview`: the fixed target repeated, for DP.
    reference_velocity : ndarray of shape (H + 1, 3)
        The reference's body velocity [u, v, r] over the same samples (zero for DP).
    u_delivered : ndarray of shape (m,)
        The thrust the thrusters delivered over the last sample period, N (zero at the
        first sample): what was commanded, after saturation, lag and faults.
    estimates : mapping of str to ndarray
        Estimates that the scenario provides (a force or a current estimate); none today.
    """

    t: float
    x: np.ndarray
    e: np.ndarray
    reference: np.ndarray
    reference_velocity: np.ndarray
    u_delivered: np.ndarray
    estimates: Mapping[str, np.ndarray] = field(default_factory=dict)

    @classmethod
    def at(cls, e: np.ndarray, m: int, t: float = 0.0, preview: int = 0) -> StepInput:
        """The input of a sample at the error state e with the target at the origin (so
        that x = e) and nothing delivered yet: for a controller stepped by hand."""
        e = np.asarray(e, dtype=float)
        still = np.zeros((preview + 1, 3))
        return cls(t, e, e, still, still, np.zeros(m))


class Controller(ControllerKind):
    """The base of every controller kind, the built-in ones and a plug-in's.

    A kind is one class. ``Spec`` is the pydantic record of its scenario entry's keys (a
    subclass of :class:`~auvdp_cli.scenario.controllers.ControllerSpec`); the kind is built
    as ``Kind(spec, scenario, vehicle)`` (once, before its runs), :meth:`reset` before each
    run and :meth:`step` once a sample. ``colour`` is its lines' colour in the figures
    (None: the next free one); :attr:`preview` the samples of reference it needs beyond the
    current one.
    """

    colour: ClassVar[str | None] = None
    #: whether the paper's conditions (``auvdp check``) speak of this kind
    theory: ClassVar[bool] = False
    #: the NLP backends it runs on, which ``auvdp bench`` times (none: a control law)
    backends: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def reference(cls) -> str:
        """More of the kind's configuration reference, in Markdown, after its keys' table
        (the NMPCs' solver options, say); none by default."""
        return ""

    @classmethod
    def unused_keys(cls, entry: Mapping[str, Any]) -> dict[str, tuple[str, str]]:
        """The scenario keys that do not change the closed loop of this entry (a resolved
        entry, as plain data): the kind only measures its runs against them. Each key maps
        to why and to what to sweep instead. None by default: any key may change it."""
        return {}

    @classmethod
    def residuals(cls, run: Any, scenario: Scenario, spec: ControllerSpec) -> dict[str, np.ndarray]:
        """Per step of a run (a Trajectory), the excess of each constraint the kind imposes
        on its applied input at the measured state (<= 0: held; NaN where it does not
        apply), in the constraint's units; by default ``u``, the thrust box (N)."""
        box = scenario_box(scenario)
        return {"u": np.max(np.maximum(run.u - box.hi, box.lo - run.u), axis=1)}

    def __init__(self, spec: ControllerSpec, scenario: Scenario, vehicle: Vehicle) -> None:
        self.spec, self.name, self.kind = spec, spec.name, spec.kind
        self.preview = 0

    def reset(self) -> None:
        """Forget warm starts and previous commands before a new run."""

    def step(self, inp: StepInput) -> tuple[np.ndarray, StepInfo]:
        """The m thrusts to apply over the next sampling period, N, and what the step
        reports."""
        raise NotImplementedError(f"{type(self).__name__}.step")

    def static_law(self) -> StaticLaw | None:
        """The kind's :meth:`step` as a :class:`StaticLaw`, when it is a fixed function of
        the error state (same thrusts, same h; the closed loop then runs it compiled and
        does not call :meth:`step`); None by default."""
        return None
