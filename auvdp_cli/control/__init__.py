"""The controllers: each kind one class (:class:`Controller`), found by the name or the
``module:Class`` that a scenario entry gives (:mod:`auvdp_cli.scenario.kinds`) and built by
one factory."""

from __future__ import annotations

import contextlib

from auvdp_cli.control.base import Controller, StepInfo, StepInput
from auvdp_cli.errors import AuvdpError, ConfigError
from auvdp_cli.model.vehicle import Vehicle, vehicle_of
from auvdp_cli.scenario import kinds
from auvdp_cli.scenario.controllers import ControllerSpec
from auvdp_cli.scenario.schema import Scenario


def kind_named(kind: str) -> type[Controller]:
    """The class of a kind by the name or ``module:Class`` an entry gives.

    Raises
    ------
    KindError
        If it names no controller kind, or one that does not subclass :class:`Controller`.
    """
    cls = kinds.resolve(kind)
    if not issubclass(cls, Controller):
        raise kinds.KindError(f"kind {kind!r} does not subclass auvdp_cli.control.Controller")
    return cls


def kind_of(spec: ControllerSpec) -> type[Controller]:
    """The class of the kind an entry names."""
    try:
        return kind_named(spec.kind)
    except kinds.KindError as exc:
        raise ConfigError([(f"controllers.{spec.name}.kind", str(exc))]) from None


def make_controller(
    spec: ControllerSpec, scenario: Scenario, vehicle: Vehicle | None = None
) -> Controller:
    """Build the controller a scenario entry describes (its solver is built here, once),
    for the scenario's vehicle unless another nominal model is given."""
    cls = kind_of(spec)
    try:
        return cls(spec, scenario, vehicle or vehicle_of(scenario))
    except AuvdpError:
        raise
    except Exception as exc:  # a plug-in's bug: one line, not a traceback
        problem = f"{spec.kind} could not be built: {type(exc).__name__}: {exc}"
        raise ConfigError([(f"controllers.{spec.name}", problem)]) from None


def logged_entry(controller: Controller) -> ControllerSpec:
    """The scenario entry that a run of ``controller`` logs: its spec, with as its kind the
    class's ``module:Class`` should the spec's kind not find the controller's class (an
    object its caller built, in a notebook say), so that the run's scenario loads again
    wherever that module can be imported."""
    spec, cls = controller.spec, type(controller)
    with contextlib.suppress(kinds.KindError):
        if kinds.resolve(spec.kind) is cls:
            return spec
    return spec.model_copy(update={"kind": f"{cls.__module__}:{cls.__qualname__}"})


__all__ = [
    "Controller",
    "StepInfo",
    "StepInput",
    "kind_named",
    "kind_of",
    "logged_entry",
    "make_controller",
]
