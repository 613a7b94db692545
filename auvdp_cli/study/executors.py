"""Where sweep points run: in this process, in a pool of local processes, or on a Dask
cluster. Each worker builds its CasADi solvers itself (CasADi objects do not cross
processes); results come back to the caller, which writes the files."""

from __future__ import annotations

import multiprocessing
import os
import signal
from collections.abc import Iterator, Sequence

from auvdp_cli.errors import AuvdpError
from auvdp_cli.study.sweep import Executor, Outcome, Point, run_point


def inline(points: Sequence[Point]) -> Iterator[Outcome]:
    """Run the points one after another in this process (``--workers 1``)."""
    for p in points:
        yield run_point(p.run_id, p.config)


def _call(args: tuple[str, dict]) -> Outcome:  # type: ignore[type-arg]
    return run_point(*args)


def _ignore_sigint() -> None:
    """Workers leave Ctrl-C to the parent, which stops them; no traceback from each."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def local_pool(workers: int) -> Executor:
    """A pool of ``workers`` processes (spawned: a clean interpreter each)."""

    def execute(points: Sequence[Point]) -> Iterator[Outcome]:
        if not points:
            return
        ctx = multiprocessing.get_context("spawn")
        pool = ctx.Pool(min(workers, len(points)), initializer=_ignore_sigint)
        try:
            yield from pool.imap_unordered(_call, [(p.run_id, p.config) for p in points])
            pool.close()
        finally:
            pool.terminate()  # on Ctrl-C or an error: stop the running points too
            pool.join()

    return execute


def dask(scheduler: str | None, workers: int) -> Executor:
    """Points as tasks on a Dask distributed cluster at ``scheduler`` (``tcp://host:port``),
    or on a LocalCluster of ``workers`` single-threaded processes when no address is given.
    """
    try:
        from dask.distributed import Client, LocalCluster, as_completed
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
        futures = [
            client.submit(run_point, p.run_id, p.config, key=f"auvdp-{p.run_id}", pure=False)
            for p in points
        ]
        try:
            for future in as_completed(futures):
                yield future.result()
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
