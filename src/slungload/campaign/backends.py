"""Where runs execute: a local process pool (default) or a Dask distributed cluster.

Both call ``on_row(row)`` in the parent as each run finishes, in completion order.

Local pool: at most ``workers`` runs are in flight, so when a worker process dies
(``BrokenProcessPool``: killed, out of memory, a crash in compiled code) only those runs are
lost; rows already received are never lost or recomputed. Each lost run is flown again alone
in a fresh one-process pool, so a death is pinned on the run that caused it, not on its
bystanders; after ``max_retries`` deaths alone it is recorded as ``worker_died``. A pool that
breaks before returning anything is followed by a probe task: if a fresh worker cannot even
run that, the campaign stops with :class:`WorkerStartError` rather than recording every run as
a worker death.

Dask: each run is one task, ``retries=max_retries``; the scheduler reschedules the tasks of a
worker that dies (``distributed.scheduler.allowed-failures``) and reports ``KilledWorker`` when
it gives up, which is recorded as ``worker_died``.
"""
from __future__ import annotations

import functools
import multiprocessing
import os
import uuid
from collections import deque
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Callable

from slungload.campaign.execute import execute_run, worker_died_row
from slungload.campaign.plan import RunSpec
from slungload.scenario.spec import Scenario


def default_mp_context() -> str:
    """'forkserver' where it exists (no fork of a threaded parent), else 'spawn'."""
    methods = multiprocessing.get_all_start_methods()
    return "forkserver" if "forkserver" in methods else "spawn"


class WorkerStartError(RuntimeError):
    """Worker processes die before running anything: a set-up problem, not a bad run."""


def _die_with_parent(parent_pid: int) -> None:
    """Worker initializer: end this worker as soon as the campaign's parent process is gone.

    A forkserver worker's parent is the forkserver, not the campaign, and it blocks on a queue
    whose other end it holds itself: without this, a SIGKILLed campaign leaves its workers
    (and, through them, the forkserver and the resource tracker) running for ever. A daemon
    thread waits on a pidfd of the parent (Linux >= 5.3), else polls it once a second.
    """
    import threading

    def watch():
        try:
            fd = os.pidfd_open(parent_pid)
        except (AttributeError, OSError):
            fd = None
        if fd is not None:
            import select

            select.select([fd], [], [])  # readable once the parent has exited
        else:
            import time

            while True:
                try:
                    os.kill(parent_pid, 0)
                except ProcessLookupError:
                    break
                except PermissionError:
                    pass
                time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="die-with-parent", daemon=True).start()


def _worker_init(parent_pid: int, batch: str | None) -> None:
    """Worker initializer: :func:`_die_with_parent`, and (``batch``: the parent announces) the one
    compile line of the batch (``kernel_cache.announce_compiles``: said by the first process of
    the batch that compiles)."""
    _die_with_parent(parent_pid)
    if batch is None:
        return
    try:
        from slungload.kernel_cache import announce_compiles

        announce_compiles(batch=batch)
    except Exception:  # a courtesy message never stops a worker
        pass


def _pool(ctx, workers: int) -> ProcessPoolExecutor:
    from slungload.kernel_cache import worker_batch

    return ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init,
                               initargs=(os.getpid(), worker_batch()))


def _probe(payload) -> int:
    return os.getpid()  # reaching here proves the worker started and could unpickle the payload


def _workers_can_start(ctx, payload) -> bool:
    pool = _pool(ctx, 1)
    try:
        pool.submit(_probe, payload).result(timeout=120)
        return True
    except BrokenProcessPool:
        return False
    finally:
        _terminate(pool)


def _terminate(pool: ProcessPoolExecutor) -> None:
    """Stop a pool now, running tasks included, so an interrupt leaves no process behind."""
    processes = list(getattr(pool, "_processes", {}).values())  # no public API before 3.14
    pool.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        if p.is_alive():
            p.terminate()
    for p in processes:
        p.join(timeout=5)


def _pool_pass(pending: deque, ctx, workers: int, task: Callable, on_done, on_idle=None,
               idle_s: float | None = None) -> tuple[list, int]:
    """Run ``task(item)`` for items from ``pending`` on one pool until none are left or it breaks.

    ``pending`` holds (ordinal, item) pairs. Returns the pairs lost to a breakage (in flight
    when a worker died, in ordinal order) and how many results were delivered to
    ``on_done(item, result)``. ``on_idle(items in flight)`` is called when nothing has finished
    for ``idle_s`` seconds.
    """
    pool = _pool(ctx, workers)
    lost: list = []
    delivered = 0
    broken = False
    try:
        inflight: dict = {}
        while (pending or inflight) and not broken:
            while pending and len(inflight) < workers:
                entry = pending.popleft()
                try:
                    inflight[pool.submit(task, entry[1])] = entry
                except BrokenProcessPool:  # broke since the last wait; this item never started
                    pending.appendleft(entry)
                    broken = True
                    break
            done, _ = wait(inflight, timeout=idle_s, return_when=FIRST_COMPLETED)
            if not done and on_idle is not None:
                on_idle([item for f, (_, item) in inflight.items() if f.running()])
            for fut in done:
                entry = inflight.pop(fut)
                if isinstance(fut.exception(), BrokenProcessPool):
                    lost.append(entry)
                    broken = True
                else:
                    on_done(entry[1], fut.result())  # re-raises anything else (an interrupt, an unloadable task)
                    delivered += 1
        if broken:  # every other future of a broken pool fails too, or has finished
            wait(inflight)
            for fut, entry in inflight.items():
                if isinstance(fut.exception(), BrokenProcessPool):
                    lost.append(entry)
                else:
                    on_done(entry[1], fut.result())
                    delivered += 1
    except BaseException:
        _terminate(pool)
        raise
    if broken:
        _terminate(pool)
    else:
        pool.shutdown(wait=True)
    return sorted(lost, key=lambda e: e[0]), delivered


def map_local(task: Callable, items, *, workers: int, on_done: Callable, on_died: Callable,
              max_retries: int = 2, mp_context: str | None = None, on_idle: Callable | None = None,
              idle_s: float | None = None) -> None:
    """Run the picklable ``task(item)`` for every item on a local pool of ``workers`` processes.

    ``on_done(item, result)`` is called in this process as each finishes (completion order).
    When a worker dies, which of the items in flight killed it is unknown, so each of them is
    run again alone, in a one-process pool: a death there is that item's own. An item whose
    worker dies ``max_retries`` times alone is reported to ``on_died(item, detail)``; its
    bystanders simply finish. :class:`WorkerStartError` if no worker can start at all.
    """
    ctx = multiprocessing.get_context(mp_context or default_mp_context())
    pending = deque(enumerate(items))
    try:
        _map_passes(pending, ctx, task, workers=workers, on_done=on_done, on_died=on_died,
                    max_retries=max_retries, on_idle=on_idle, idle_s=idle_s)
    finally:
        from slungload.kernel_cache import release

        release()  # the batch's "compiling" marker (kernel_cache.say_compiling)


def _map_passes(pending, ctx, task, *, workers, on_done, on_died, max_retries, on_idle, idle_s) -> None:
    while pending:
        lost, delivered = _pool_pass(pending, ctx, workers, task, on_done, on_idle, idle_s)
        if lost and not delivered and not _workers_can_start(ctx, task):
            raise WorkerStartError(
                f"worker processes ({ctx.get_start_method()}) die before running anything; their stderr "
                "says why (a runner defined in __main__ of an interactive session or stdin cannot be "
                "loaded by 'spawn'/'forkserver' workers: put it in a module, or pass mp_context='fork')")
        for entry in lost:
            for _ in range(max_retries):
                alone, _ = _pool_pass(deque([entry]), ctx, 1, task, on_done, on_idle, idle_s)
                if not alone:
                    break
            else:
                on_died(entry[1], f"the worker process died on all {1 + max_retries} attempts "
                                  f"({max_retries} of them alone in a fresh worker)")


def run_local(tasks: list[RunSpec], base: Scenario, runner: Callable, keep, spec_hash: str, *,
              workers: int, on_row: Callable[[dict], None], max_retries: int = 2,
              mp_context: str | None = None) -> None:
    """Fly the campaign's ``tasks`` on a local process pool (:func:`map_local`), one row each."""
    map_local(functools.partial(execute_run, base, runner=runner, keep=keep, spec_hash=spec_hash), tasks,
              workers=workers, on_done=lambda run, row: on_row(row),
              on_died=lambda run, detail: on_row(worker_died_row(run, spec_hash, keep, detail)),
              max_retries=max_retries, mp_context=mp_context)


def run_dask(tasks: list[RunSpec], base: Scenario, runner: Callable, keep, spec_hash: str, *,
             client, on_row: Callable[[dict], None], max_retries: int = 2) -> None:
    """Fly ``tasks`` as Dask tasks through ``client`` (a ``distributed.Client``)."""
    from distributed import as_completed
    from distributed.scheduler import KilledWorker

    token = uuid.uuid4().hex[:8]  # keys unique to this call: never reuse a stale result
    futures = {}
    for run in tasks:
        fut = client.submit(execute_run, base, run, runner, keep, spec_hash, pure=False,
                            retries=max_retries, key=f"slungload-{spec_hash[:8]}-{token}-{run.run_id}")
        futures[fut] = run
    try:
        for fut in as_completed(futures):
            run = futures[fut]
            try:
                row = fut.result()
            except KilledWorker as exc:
                row = worker_died_row(run, spec_hash, keep, f"Dask gave up on this run: {exc}")
            on_row(row)
    finally:
        client.cancel(list(futures))
