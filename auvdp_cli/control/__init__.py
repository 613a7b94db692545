"""The controllers of the paper, built by one factory from a scenario's entries."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from auvdp_cli.control.base import Controller, StepInfo
from auvdp_cli.control.incremental import IncrementalNMPC
from auvdp_cli.control.nmpc import NMPC
from auvdp_cli.control.pd import PD
from auvdp_cli.errors import ConfigError, did_you_mean
from auvdp_cli.model.vehicle import Vehicle, vehicle_of
from auvdp_cli.scenario.controllers import ControllerSpec
from auvdp_cli.scenario.schema import Scenario

REGISTRY: dict[str, Callable[[Any, Scenario, Vehicle], Controller]] = {
    "pd": PD,
    "nmpc": NMPC,
    "inmpc": IncrementalNMPC,
}


def make_controller(
    spec: ControllerSpec, scenario: Scenario, vehicle: Vehicle | None = None
) -> Controller:
    """Build the controller a scenario entry describes (its solver is built here, once),
    for the scenario's vehicle unless another nominal model is given."""
    try:
        factory = REGISTRY[spec.kind]
    except KeyError:
        hint = did_you_mean(spec.kind, list(REGISTRY))
        raise ConfigError([("kind", f"unknown controller kind {spec.kind!r}{hint}")]) from None
    return factory(spec, scenario, vehicle or vehicle_of(scenario))


__all__ = ["REGISTRY", "Controller", "StepInfo", "make_controller"]
