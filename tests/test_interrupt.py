"""Ctrl-C, SIGTERM and the run's time limit (:mod:`auvdp_cli.experiment.interrupt`),
deterministically: no signal is sent but the loop's own alarm; the handler is called where a
signal would arrive."""

from __future__ import annotations

import contextlib
import signal
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from auvdp_cli.cli.app import app
from auvdp_cli.experiment import interrupt
from auvdp_cli.experiment import run as run_module
from tests.conftest import CONFIGS, HANG


def swallowed_signal() -> None:
    """A SIGTERM arriving outside a closed loop, raised where something swallows it (as
    CasADi's Python wrappers can while a controller is being built)."""
    with contextlib.suppress(KeyboardInterrupt):
        interrupt._handler(signal.SIGTERM, None)


def test_inside_a_loop_a_signal_waits_for_the_next_check() -> None:
    interrupt.clear()
    with interrupt.closed_loop():
        interrupt._handler(signal.SIGINT, None)  # noted, not raised: a solver may be running
        assert interrupt.pending()
        with pytest.raises(KeyboardInterrupt):
            interrupt.check()
    assert not interrupt.pending()


def test_a_signal_swallowed_outside_a_loop_stops_the_next_loop() -> None:
    interrupt.clear()
    swallowed_signal()
    assert interrupt.pending()
    with pytest.raises(KeyboardInterrupt), interrupt.closed_loop():
        pytest.fail("the loop must not start")
    assert not interrupt.pending()


def test_run_stops_when_the_signal_is_swallowed_while_building(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The signal lands while nmpc is being built: pd's file stays, nmpc never runs, and
    the command exits 130 (it used to run to the end and exit 0)."""
    real = run_module.make_controller

    def build(spec, scenario, vehicle=None):  # type: ignore[no-untyped-def]
        controller = real(spec, scenario, vehicle)
        if spec.name == "nmpc":
            swallowed_signal()
        return controller

    monkeypatch.setattr(run_module, "make_controller", build)
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["run", str(CONFIGS / "smoke.yaml"), "--out", str(out)])
    assert result.exit_code == 130, result.output
    assert "interrupted" in result.output
    assert sorted(p.name for p in out.iterdir()) == ["pd.h5"]
    assert not interrupt.pending()


def test_a_signal_swallowed_after_the_last_loop_still_exits_130(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = run_module.simulate

    def simulate(*args, **kwargs):  # type: ignore[no-untyped-def]
        traj = real(*args, **kwargs)
        swallowed_signal()
        return traj

    monkeypatch.setattr(run_module, "simulate", simulate)
    out = tmp_path / "out"
    args = ["run", str(CONFIGS / "smoke.yaml"), "--out", str(out), "--only", "pd", "--no-plots"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 130, result.output
    assert not interrupt.pending()


def test_a_loop_past_its_limit_is_stopped_inside_a_call_that_blocks() -> None:
    with pytest.raises(interrupt.TimedOut) as raised, interrupt.closed_loop(0.2):
        time.sleep(HANG)  # a step that never returns
    assert raised.value.args == (0.2,)
    assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)


def test_a_signal_stops_a_step_that_never_reaches_the_next_check() -> None:
    """Noted in a loop, a signal waits for the next check; when the step does not return,
    it is raised GRACE seconds later inside the step, well before the loop's limit."""
    interrupt.clear()
    with pytest.raises(KeyboardInterrupt), interrupt.closed_loop(HANG):
        interrupt._handler(signal.SIGINT, None)
        time.sleep(HANG)  # not TimedOut, after HANG s: KeyboardInterrupt
    assert not interrupt.pending()


def test_a_loop_gives_back_the_alarm_it_found() -> None:
    """Another user of SIGALRM (pytest-timeout's signal method, say) gets its handler and
    what was left of its timer back."""

    def theirs(signum: int, frame: object) -> None:
        pytest.fail("their alarm rang inside the loop")

    previous = signal.signal(signal.SIGALRM, theirs)
    try:
        signal.setitimer(signal.ITIMER_REAL, 100.0)
        with interrupt.closed_loop(50.0):
            assert signal.getsignal(signal.SIGALRM) is not theirs
        left, _ = signal.getitimer(signal.ITIMER_REAL)
        assert 0 < left <= 100.0 and signal.getsignal(signal.SIGALRM) is theirs
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)
