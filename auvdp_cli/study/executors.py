"""Where sweep points run: in this process, in a pool of local processes, or on a Dask
cluster. Each worker builds its CasADi solvers itself (CasADi objects do not cross
processes); results come back to the caller, which writes the files."""

from __future__ import annotations

import contextlib
import dataclasses
import multiprocessing
import os
import signal
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from multiprocessing.connection import Connection, wait
from multiprocessing.context import SpawnContext
from typing import Any

from auvdp_cli.errors import AuvdpError
from auvdp_cli.study.grid import Outcome, Point
from auvdp_cli.study.sweep import Executor, run_point


def inline(points: Sequence[Point]) -> Iterator[Outcome]:
    """Run the points one after another in this process (``--workers 1``)."""
    for p in points:
        yield run_point(p.run_id, p.config)


#: how often a point is tried whose worker process dies under it
TRIES = 2

#: what runs a point in a worker: run_point, or a stand-in of the same signature (a
#: module-level function: spawned workers import it by name)
Call = Callable[[str, dict[str, Any]], Outcome]


def _ignore_sigint() -> None:
    """Workers leave Ctrl-C to the parent, which stops them; no traceback from each."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _serve(conn: Connection, call: Call) -> None:
    """A worker's life: take a point, send its outcome back, until told to stop (None) or
    the parent is gone (the pipe closes)."""
    _ignore_sigint()
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        run_id, config = task
        try:
            outcome = call(run_id, config)
        except Exception as exc:  # run_point never raises; a stand-in might
            outcome = Outcome(run_id, None, f"error: {type(exc).__name__}: {exc}")
        conn.send(outcome)


def _died(exitcode: int | None, tries: int) -> str:
    """The status of a point whose worker process died under it (on each of its tries)."""
    if exitcode is not None and exitcode < 0:
        try:
            how = f"signal {-exitcode}, {signal.Signals(-exitcode).name}"
        except ValueError:
            how = f"signal {-exitcode}"
    else:
        how = f"exit code {exitcode}"
    again = f", on each of its {tries} tries (each in a fresh worker)" if tries > 1 else ""
    return f"error: the worker process died ({how}) while running this point{again}"


class _Worker:
    """One spawned process of the pool and the point it is running (None: idle)."""

    def __init__(self, ctx: SpawnContext, call: Call) -> None:
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_serve, args=(child, call), daemon=True)
        self.process.start()
        child.close()  # the worker's end: its death then reads as the end of the pipe
        self.point: Point | None = None
        self.stopped = False

    def give(self, point: Point) -> None:
        self.point = point
        with contextlib.suppress(OSError):  # it died meanwhile: its sentinel tells
            self.conn.send((point.run_id, point.config))

    def stop(self) -> None:
        """End the process (an idle one is asked to; a busy one gets SIGTERM, SIGKILL if it
        lingers) and reap it: no zombie left. Once only."""
        if self.stopped:
            return
        if self.point is None and self.process.is_alive():
            self.give_up()
            self.process.join(5)
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(5)
        if self.process.is_alive():
            self.process.kill()
        self.process.join()
        self.stopped = True
        self.conn.close()
        self.process.close()

    def give_up(self) -> None:
        with contextlib.suppress(OSError):
            self.conn.send(None)


def local_pool(workers: int, call: Call = run_point) -> Executor:
    """A pool of ``workers`` processes (spawned: a clean interpreter each), each running
    one point at a time with ``call`` (:func:`~auvdp_cli.study.sweep.run_point`).

    A worker process that dies under a point (killed by a signal, out of memory, a crash
    in native code, an ``os._exit``) is replaced by a fresh one, and its point is tried
    once more there (:data:`TRIES` in all); only if that worker dies too does the point
    fail, saying so (``error: the worker process died (signal 9, SIGKILL) while running
    this point, on each of its 2 tries (...)``). A worker runs one point at a time, so the
    point of a dead worker is known for sure and the other points never pay for it.
    Outcomes come as they finish; Ctrl-C (or an error) stops every worker.
    """

    def execute(points: Sequence[Point]) -> Iterator[Outcome]:
        if not points:
            return
        ctx = multiprocessing.get_context("spawn")
        queue = deque(points)
        tries: dict[str, int] = {}
        pool: list[_Worker] = []

        def start() -> None:
            worker = _Worker(ctx, call)
            pool.append(worker)
            worker.give(queue.popleft())

        try:
            while queue and len(pool) < workers:
                start()
            while pool:
                busy: dict[Any, _Worker] = {w.conn: w for w in pool}
                busy |= {w.process.sentinel: w for w in pool}
                ready = {busy[r] for r in wait(list(busy))}
                for worker in [w for w in pool if w in ready]:  # in pool order
                    outcome = _received(worker)
                    point = worker.point
                    if outcome is not None:
                        worker.point = None
                        if queue:
                            worker.give(queue.popleft())
                        else:
                            worker.stop()
                            pool.remove(worker)
                        retries = tries.get(outcome.run_id, 0)  # workers that died under it
                        yield dataclasses.replace(outcome, retries=retries) if retries else outcome
                        continue
                    exitcode = _dead(worker)
                    if exitcode is None:
                        continue  # not dead: a spurious wake-up
                    worker.stop()
                    pool.remove(worker)
                    if point is None:
                        continue
                    tries[point.run_id] = tries.get(point.run_id, 0) + 1
                    if tries[point.run_id] < TRIES:
                        queue.appendleft(point)  # once more, in a fresh worker
                    else:
                        yield Outcome(point.run_id, None, _died(exitcode, tries[point.run_id]))
                    if queue:
                        start()
        finally:  # on Ctrl-C or an error: stop the running points too
            for worker in pool:
                worker.stop()

    return execute


def _received(worker: _Worker) -> Outcome | None:
    """The outcome a worker sent, if it sent one (None: it has not, or it died)."""
    point = worker.point
    if point is None:
        return None
    try:
        if not worker.conn.poll():
            return None
        outcome = worker.conn.recv()
    except (EOFError, OSError):
        return None
    except Exception as exc:  # sent, but not readable here
        return Outcome(point.run_id, None, f"error: cannot read the worker's result: {exc}")
    if not isinstance(outcome, Outcome):  # a stand-in's mistake: the worker waits on
        return Outcome(point.run_id, None, f"error: the worker sent {type(outcome).__name__}")
    return outcome


def _dead(worker: _Worker) -> int | None:
    """The exit code of a worker that ended (negative: the signal), None if it lives."""
    worker.process.join(1)  # its pipe closed: it is ending, reap it
    return worker.process.exitcode


def dask(scheduler: str | None, workers: int) -> Executor:
    """Points as tasks on a Dask distributed cluster at ``scheduler`` (``tcp://host:port``),
    or on a LocalCluster of ``workers`` single-threaded processes when no address is given.

    A worker lost mid-task (killed, out of memory, its machine gone) costs no point: the
    scheduler runs the task again on another worker, up to
    ``distributed.scheduler.allowed-failures`` times (3 by default); a task that dies with
    every worker it is given (``KilledWorker``) is a failed point, with a row saying so,
    and the others go on. Tasks are also submitted with ``retries=1``: one that raises is
    run once more (:func:`~auvdp_cli.study.sweep.run_point` itself never raises, so this
    covers what fails around it, such as its arguments not unpickling on a worker).
    """
    try:
        from dask.distributed import Client, KilledWorker, LocalCluster, as_completed
    except ImportError:
        raise AuvdpError(
            "the dask executor needs dask.distributed: pip install 'auvdp[dask]'"
        ) from None

    def execute(points: Sequence[Point]) -> Iterator[Outcome]:
        if not points:
            return
        cluster = None
        if scheduler is None:
            cluster = LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
            )
        try:
            client = Client(scheduler if scheduler else cluster, timeout="10s")
        except (OSError, TimeoutError) as exc:
            if cluster is not None:
                cluster.close()
            raise AuvdpError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        keys = {f"auvdp-{p.run_id}": p.run_id for p in points}
        futures = [
            client.submit(
                run_point, p.run_id, p.config, key=f"auvdp-{p.run_id}", pure=False, retries=1
            )
            for p in points
        ]
        try:
            for future in as_completed(futures):
                try:
                    outcome = future.result()
                except KilledWorker as exc:
                    why = f"error: every Dask worker that ran this point died: {exc}"
                    outcome = Outcome(keys[future.key], None, why)
                yield outcome
        finally:
            client.cancel(futures)
            client.close()
            if cluster is not None:
                cluster.close()

    return execute


def make_executor(kind: str, workers: int | None, scheduler: str | None) -> Executor:
    """The executor of ``--executor`` (``local`` or ``dask``) with ``--workers``."""
    n = workers or os.cpu_count() or 1
    if kind == "local":
        return inline if n == 1 else local_pool(n)
    if kind == "dask":
        return dask(scheduler, n)
    raise AuvdpError(f"unknown executor {kind!r}: use local or dask")
