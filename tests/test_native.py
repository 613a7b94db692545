"""The plant's and the PD law's C calls: the CasADi Functions' numbers, bit for bit."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from auvdp_cli.api import load_scenario
from auvdp_cli.model import native
from auvdp_cli.model.lyapunov import AuxiliaryLaw
from auvdp_cli.model.native import Native
from auvdp_cli.model.plant import Plant
from auvdp_cli.model.vehicle import wrap_angle
from tests.conftest import CONFIGS

RNG = np.random.default_rng(29)


def samples(n: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """n random (x, tau, w): states, generalized forces and external forces."""
    return [
        (RNG.normal(size=6) * 3, RNG.normal(size=3) * 200, RNG.normal(size=3) * 20)
        for _ in range(n)
    ]


def test_the_plant_step_is_the_rk4_function_bit_for_bit() -> None:
    scenario = load_scenario(str(CONFIGS / "paper.yaml"))
    plant = Plant(scenario)
    F = plant.vehicle.discretize(scenario.dt, scenario.plant.substeps, "rk4")
    for x, tau, w in samples(50):
        expected = np.asarray(F(x, tau, w)).ravel()
        got = plant._step(x, tau, w, scenario.dt)
        assert np.array_equal(got, expected)


def test_the_law_is_its_casadi_function_bit_for_bit() -> None:
    scenario = load_scenario(str(CONFIGS / "paper.yaml"), ["auxiliary.kp=[3, 4, 5]"])
    law = AuxiliaryLaw(Plant(scenario).vehicle, scenario.auxiliary)
    for x, _, _ in samples(50):
        assert np.array_equal(law.tau(x), np.asarray(law.tau_a(x)).ravel())


def test_without_a_compiler_the_function_itself_is_called(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(native.cache, "compiled", lambda *a, **k: (None, "no C compiler"))
    x = ca.SX.sym("x", 2)
    f = ca.Function("f_no_compiler", [x], [ca.vertcat(x[0] * x[1], ca.sin(x[0]))])
    call = Native(f)
    assert not call.compiled
    assert np.array_equal(call(np.array([2.0, 3.0])), [6.0, np.sin(2.0)])


def test_each_call_returns_its_own_array() -> None:
    x = ca.SX.sym("x", 2)
    call = Native(ca.Function("f_own", [x], [2 * x]))
    a, b = call(np.array([1.0, 2.0])), call(np.array([3.0, 4.0]))
    assert call.compiled and np.array_equal(a, [2.0, 4.0]) and np.array_equal(b, [6.0, 8.0])


def test_one_angle_wraps_as_an_array_of_angles_does() -> None:
    angles = np.concatenate(
        [RNG.normal(size=2000) * 10, np.arange(-9, 10) * np.pi, [0.0, -0.0, np.inf, np.nan]]
    )
    with np.errstate(invalid="ignore"):
        wrapped = wrap_angle(angles)
    one = np.array([wrap_angle(float(a)) for a in angles])
    assert np.array_equal(one, wrapped, equal_nan=True)
    assert np.array_equal(np.signbit(one), np.signbit(wrapped))
    assert wrap_angle(-np.pi) == np.pi and isinstance(wrap_angle(1.0), np.float64)
