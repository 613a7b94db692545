"""An experiment for issue 17, not part of the tool: ``sqp`` on an NLP assembled around
stage code compiled once, against today's ``sqp`` (the NLP unrolled over the horizon and
compiled whole), side by side in one process. It met the build targets and missed the
step-time one, so it was not landed (docs/results.md, "Compiled code and the horizon").

    python tools/experiments/assembled_sqp.py check            # the same NLP as unrolled
    python tools/experiments/assembled_sqp.py build            # cold builds, N = 5 ... 40
    python tools/experiments/assembled_sqp.py build-unrolled   # today's, N = 5, 10
    python tools/experiments/assembled_sqp.py steps            # closed loops, alternating

How the NLP is assembled:
    The NLP of any horizon, assembled from stage functions compiled once: what ``sqp`` (and
    its IPOPT rescue) solve.

    The controller's :class:`~.stagewise.StageOCP` describes one first stage, one generic
    stage and the terminal cost. Each becomes a function ``(x, z, par) -> (cost, x_next, g)``
    (terminal: ``(x, par) -> cost``), generated as C together with the derivatives the NLP
    solvers ask for (forward, reverse, forward-over-reverse, Jacobian), compiled once into the
    cache of :mod:`.cache` and loaded with ``casadi.external``. Nothing in that code, nor in its
    cache key, depends on the horizon N or on dt (a parameter), so a second horizon, or a
    second sampling period, compiles nothing.

    The horizon is assembled around them in CasADi's MX graph, whose size does not depend on
    N either: the decision vector ``[z_0, x_1, z_1, x_2, ..., z_{N-1}, x_N]`` is reshaped into
    N columns ``[z_k; x_k+1]``, the generic stage is ``Function.map``-ped over the columns
    1..N-1, and the constraints come out stage by stage as HPIPM reads them, ``[x_1 - F_0,
    g_0, x_2 - F_1, g_1, ...]``. ``sqpmethod`` and IPOPT then evaluate that graph in CasADi's
    virtual machine, calling the compiled stage code; the dynamics rows enter it linearly
    (x_k+1 - F), which keeps the Hessian of the Lagrangian block-diagonal per stage. It is the
    same NLP as the scaled transcription unrolled (:meth:`auvdp_cli.control.nmpc.NMPC._transcribe`;
    ``tests/test_assembled.py`` compares the two).
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from auvdp_cli.control import make_controller
from auvdp_cli.control.nlp import cache
from auvdp_cli.control.nlp.backends import _IPOPT, Problem, Solver, Stages, _sqp_options
from auvdp_cli.control.nlp.stagewise import StageOCP
from auvdp_cli.experiment.simulate import simulate
from auvdp_cli.scenario.load import load_scenario

PAPER = Path(__file__).resolve().parents[2] / "configs" / "paper.yaml"
ROUNDS = 3


def stage_functions(ocp: StageOCP) -> list[ca.Function]:
    """The first stage, the generic stage and the terminal cost as SX functions
    ``(x, z, par) -> (cost, x_next, g)`` and ``(x, par) -> cost``."""
    x, z = ca.SX.sym("x", ocp.nx), ca.SX.sym("z", ocp.nz)
    par = ca.SX.sym("par", ocp.stage.size1_in(2))
    out = []
    for which, f in (("first", ocp.first), ("stage", ocp.stage)):
        x_next, r, W, g = f(x, z, par)
        out.append(ca.Function(f"{ocp.name}_{which}", [x, z, par], [ca.bilin(W, r, r), x_next, g]))
    r, W = ocp.terminal(x, par)
    out.append(ca.Function(f"{ocp.name}_terminal", [x, par], [ca.bilin(W, r, r)]))
    return out


def compiled_stage_functions(ocp: StageOCP) -> list[ca.Function]:
    """:func:`stage_functions` as externals of a library compiled once per stage code
    (cached), with their derivatives; the SX functions themselves, with a warning, when
    there is no working compiler."""
    functions = stage_functions(ocp)
    derivatives = []
    for f in functions:
        derivatives += [f, f.forward(1), f.reverse(1), f.reverse(1).forward(1), f.jacobian()]
    library, why = cache.library(cache.source_of(derivatives, "auvdp_stages"), "stages")
    if library is None:
        warnings.warn(f"{why}: the NLP's stage functions run uncompiled (slower)", stacklevel=3)
        return functions
    return [ca.external(f.name(), str(library)) for f in functions]


def assemble(
    ocp: StageOCP, N: int, functions: list[ca.Function] | None = None
) -> tuple[dict[str, ca.MX], np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple[int, ...]]:
    """The NLP over N stages: ``(nlp, lbx, ubx, lbg, ubg, ng)``, with ``nlp`` the MX dict
    ``{"x", "p", "f", "g"}`` (p = [the step's parameters, ocp.theta]) and ``ng`` the path
    rows of each stage. Every row of the generic stage is hard (softening is the
    real-time iteration's, not the NLP's)."""
    first, stage, terminal = functions or compiled_stage_functions(ocp)
    nx, nz = ocp.nx, ocp.nz
    p = ca.MX.sym("p", ocp.initial.size1_in(0))
    theta = ca.MX.sym("theta", ocp.theta.size)
    x0, par = ocp.initial(p, theta)
    w = ca.MX.sym("w", (nz + nx) * N)
    columns = ca.reshape(w, nz + nx, N)
    Z, X = columns[:nz, :], columns[nz:, :]  # z_k and x_k+1, k = 0..N-1
    cost, x_next, g0 = first(x0, Z[:, 0], par)
    rows = [X[:, 0] - x_next, g0]
    if N > 1:
        costs, x_nexts, g = stage.map(N - 1)(X[:, : N - 1], Z[:, 1:], ca.repmat(par, 1, N - 1))
        cost += ca.sum2(costs)
        rows.append(ca.vec(ca.vertcat(X[:, 1:] - x_nexts, g)))
    cost += terminal(X[:, N - 1], par)
    nlp = {"x": w, "p": ca.vertcat(p, theta), "f": cost, "g": ca.vertcat(*rows)}
    zeros = np.zeros(nx)
    lbg = np.concatenate([zeros, ocp.lbg0, *[np.concatenate([zeros, ocp.lbg])] * (N - 1)])
    ubg = np.concatenate([zeros, ocp.ubg0, *[np.concatenate([zeros, ocp.ubg])] * (N - 1)])
    free = np.full(nx, np.inf)
    lbx = np.tile(np.concatenate([ocp.lbz, -free]), N)
    ubx = np.tile(np.concatenate([ocp.ubz, free]), N)
    ng = (ocp.lbg0.size, *[ocp.lbg.size] * (N - 1))
    return nlp, lbx, ubx, lbg, ubg, ng


def unrolled_solver(ctrl) -> Solver:  # type: ignore[no-untyped-def]
    """Today's ``sqp``: sqpmethod and its IPOPT rescue on the
    unrolled scaled NLP, their functions generated and compiled whole (cached)."""
    problem, chain = ctrl._problem, []
    options = {"sqp": _sqp_options(problem, {}), "ipopt": {"print_time": False, "ipopt": _IPOPT}}
    for plugin, label in (("sqpmethod", "sqp"), ("ipopt", "ipopt")):
        solver = ca.nlpsol(f"old_{label}", plugin, problem.nlp, options[label])
        functions = [solver.oracle()] + [solver.get_function(f) for f in solver.get_function()]
        library, why = cache.library(cache.source_of(functions), f"unrolled-{plugin}")
        assert library is not None, why
        chain.append((label, ca.nlpsol(f"old_{label}", plugin, str(library), options[label])))
    return Solver("sqp", problem, chain)


def assembled_solver(ctrl) -> Solver:  # type: ignore[no-untyped-def]
    """``sqp`` and its IPOPT rescue on the assembled NLP (nothing compiled but the stages)."""
    ocp, N = ctrl._stage_ocp(), ctrl.horizon
    nlp, lbx, ubx, lbg, ubg, ng = assemble(ocp, N)
    stages = Stages(nx=(0, *[ocp.nx] * N), nu=(*[ocp.nz] * N, 0), ng=(*ng, 0))
    problem = Problem(nlp, lbx, ubx, lbg, ubg, stages, np.asarray(ocp.theta), ctrl._problem.scale)
    rescue: dict[str, Any] = {"print_time": False, "ipopt": _IPOPT}
    chain = [
        ("sqp", ca.nlpsol("new_sqp", "sqpmethod", nlp, _sqp_options(problem, {}))),
        ("ipopt", ca.nlpsol("new_ipopt", "ipopt", nlp, rescue)),
    ]
    return Solver("sqp", problem, chain)


def _controller(kind: str, N: int, backend: str = "sqp"):  # type: ignore[no-untyped-def]
    scenario = load_scenario(
        PAPER, [f"controllers.{kind}.horizon={N}", f"controllers.{kind}.solver={backend}"]
    )
    (spec,) = scenario.only([kind]).controllers
    return make_controller(spec, scenario), scenario


def build(horizons: tuple[int, ...] = (5, 10, 20, 40), unrolled: bool = False) -> None:
    """Cold builds of the nmpc and inmpc solvers (both together), each on an empty cache."""
    label = "unrolled (today's sqp)" if unrolled else "assembled (the experiment)"
    print(f"| N | {label}: nmpc + inmpc [s] | libraries compiled |")
    print("|--:|--:|--:|")
    for N in horizons:
        total, compiled = 0.0, 0
        for kind in ("nmpc", "inmpc"):
            with tempfile.TemporaryDirectory() as folder:
                os.environ["AUVDP_CACHE_DIR"] = folder
                ctrl, _ = _controller(kind, N, "rti")  # scaled, without building an sqp
                before = len(cache.compiled_libraries())
                start = time.perf_counter()
                (unrolled_solver if unrolled else assembled_solver)(ctrl)
                total += time.perf_counter() - start
                compiled += len(cache.compiled_libraries()) - before
        print(f"| {N} | {total:.1f} | {compiled} |")


def check() -> None:
    """The assembled NLP against the unrolled one: bounds, and objective and constraints at
    random points, for both kinds, N = 1 and 4, with and without the rate term."""
    rng = np.random.default_rng(3)
    for kind in ("nmpc", "inmpc"):
        for N in (1, 4):
            for rated in (False, True):
                extra = [f"controllers.{kind}.R_delta=[0.01, 0.02, 0.3]"] if rated else []
                scenario = load_scenario(
                    PAPER,
                    [f"controllers.{kind}.horizon={N}", f"controllers.{kind}.solver=rti", *extra],
                )
                (spec,) = scenario.only([kind]).controllers
                ctrl = make_controller(spec, scenario)
                old, ocp = ctrl._problem, ctrl._stage_ocp()
                nlp, lbx, ubx, lbg, ubg, _ = assemble(ocp, N, stage_functions(ocp))
                same = all(
                    np.array_equal(a, b)
                    for a, b in zip(
                        (lbx, ubx, lbg, ubg), (old.lbx, old.ubx, old.lbg, old.ubg), strict=True
                    )
                )
                new_fg = ca.Function("n", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]])
                old_fg = ca.Function(
                    "o", [old.nlp["x"], old.nlp["p"]], [old.nlp["f"], old.nlp["g"]]
                )
                df = dg = 0.0
                for _ in range(5):
                    z = rng.uniform(-0.8, 0.8, lbx.size)
                    step = np.concatenate(
                        [rng.normal(size=6), [3.0, -2.0, 1.0], [20.0, -10.0, 5.0] if rated else []]
                    )
                    f1, g1 = new_fg(z, np.concatenate([step, ocp.theta]))
                    f2, g2 = old_fg(z, np.concatenate([step, old.theta]))
                    df = max(df, abs(float(f1) - float(f2)) / max(1.0, abs(float(f2))))
                    dg = max(dg, float(np.abs(np.array(g1) - np.array(g2)).max()))
                print(
                    f"{kind} N={N} rated={rated}: bounds equal {same}, objective {df:.1e} "
                    f"(relative), constraints {dg:.1e}"
                )


def steps() -> None:
    head = ["NMPC", "assembled median [ms]", "unrolled median [ms]", "ratio"]
    head += ["ipopt median [ms]", "ipopt / assembled", "ipopt / unrolled"]
    print("| " + " | ".join(head) + " |")
    print("|---|--:|--:|--:|--:|--:|--:|")
    for kind in ("nmpc", "inmpc"):
        ctrl, scenario = _controller(kind, 5)
        new, old = assembled_solver(ctrl), unrolled_solver(ctrl)
        reference, _ = _controller(kind, 5, "ipopt")
        times: dict[str, list[float]] = {"new": [], "old": [], "ipopt": []}
        for _ in range(ROUNDS):
            for label, solver in (("new", new), ("old", old)):
                ctrl.solver = solver
                times[label] += list(simulate(scenario, ctrl).solve_time)
            times["ipopt"] += list(simulate(scenario, reference).solve_time)
        med = {k: 1e3 * float(np.median(v)) for k, v in times.items()}
        print(
            f"| {kind} | {med['new']:.3f} | {med['old']:.3f} | {med['new'] / med['old']:.2f} | "
            f"{med['ipopt']:.2f} | {med['ipopt'] / med['new']:.1f}x | "
            f"{med['ipopt'] / med['old']:.1f}x |"
        )


if __name__ == "__main__":
    commands = {
        "check": check,
        "build": build,
        "build-unrolled": lambda: build((5, 10), True),
        "steps": steps,
    }
    if len(sys.argv) != 2 or sys.argv[1] not in commands:
        sys.exit(f"usage: python {sys.argv[0]} {{{','.join(commands)}}}")
    commands[sys.argv[1]]()
