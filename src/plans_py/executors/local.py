"""The `local` executor: a process pool on this machine, or this process itself for one worker.

The pool's workers die with this process, even on SIGKILL (plans_py/runtime/processes.py). Items are submitted
lazily, at most two per worker ahead, so that an endless stream of items (Karel's candidate blocks)
works and a caller that has what it needs wastes at most that much work.
"""

from __future__ import annotations

import concurrent.futures
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from plans_py.executors import UNKNOWN_WORK, Work
from plans_py.runtime.processes import cap_workers, kill_pool, pool_kwargs, signals_deferred, usable_cpus

IN_FLIGHT_PER_WORKER = 2  # one running, one queued: a worker never waits for this process to hand it work


class LocalExecutor:
    def __init__(self, workers: int, setup: Callable[..., None] | None, setup_args: Sequence, mp_context=None,
                 work: Work = UNKNOWN_WORK) -> None:
        workers = cap_workers(workers, work.left, usable_cpus(), work=work.what)
        self.workers = workers
        self._pending: dict[concurrent.futures.Future, Sequence] = {}
        self._pool: ProcessPoolExecutor | None = None
        if workers == 1:
            # In this process: no pickling, and the setup's state (an engine, a solver) lives here.
            if setup is not None:
                setup(*setup_args)
        else:
            self._pool = ProcessPoolExecutor(workers, mp_context=mp_context, **pool_kwargs(setup, setup_args))

    def map_unordered(self, function: Callable[..., Any], items: Iterable[Sequence]) -> Iterator[tuple[Sequence, Any]]:
        items = iter(items)
        if self._pool is None:
            for item in items:
                yield item, function(*item)
            return
        pool, pending = self._pool, self._pending
        if pending:
            raise RuntimeError("internal: one map at a time (an abandoned map's items are only cancelled by close)")
        while True:
            while len(pending) < IN_FLIGHT_PER_WORKER * self.workers and (item := next(items, None)) is not None:
                # A submit may start workers (fork): a signal then waits until they are started.
                with signals_deferred():
                    pending[pool.submit(function, *item)] = item
            if not pending:
                return
            done, _ = concurrent.futures.wait(pending, return_when=concurrent.futures.FIRST_COMPLETED)
            for future in done:
                yield pending.pop(future), future.result()

    def close(self, kill: bool) -> None:
        """Stop the workers; killed (queued work dropped) when asked or when work is still outstanding,
        which only a caller that stopped early leaves and whose results it does not want."""
        if self._pool is None:
            return
        if kill or self._pending:
            kill_pool(self._pool)
        else:
            self._pool.shutdown()
        self._pending.clear()
