"""Where the independent pieces of a long job run: worker processes on this machine, or a Ray cluster.

`plans generate` makes shards and `plans solve` solves programs; each piece depends only on its own
description (a shard index, a program id), never on which worker runs it or when, so the pieces can go
anywhere. An `Executor` maps a function over such descriptions and yields each result as soon as it
is known; what the caller does with the results (a shard recorded in shard order, a solution line
appended) stays in the caller, in this process, so the output files are the same for any executor
and any number of workers.

* `local` (executors/local.py): a process pool on this machine, or this process itself for one
  worker; the workers die with this process (plans_py/runtime/processes.py).
* `ray` (executors/ray_cluster.py): one Ray actor per worker, on a cluster (`address`) or on a Ray
  instance started here for the run. Needs the optional `ray` package (`pip install 'plans-py[ray]'`).

The guarantees are those of plans_py/runtime/processes.py: an interrupted or failed run (Ctrl-C, SIGTERM, an
exception, or a caller that stops early) cancels what is queued and kills its workers, and what it has
written stays valid for a resume. docs/scaleout.md has the measured costs and how to start a cluster.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

KINDS = ("local", "ray")


class ExecutorError(ValueError):
    """An executor that cannot be used as asked (a bad setting, ray missing, no cluster at the address)."""


@dataclass(frozen=True)
class ExecutorSpec:
    """What the user asked for (`--executor`, `--address`, `--cpus-per-task`, or the [executor] table)."""

    kind: str = "local"
    # Ray only: the cluster to join ("auto", "HOST:6379", "ray://HOST:10001"); None joins $RAY_ADDRESS
    # where it is set, else starts a Ray instance on this machine for the run.
    address: str | None = None
    cpus_per_task: float = 1.0  # Ray only: CPUs reserved for each worker (actor)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ExecutorError(f"executor kind is {self.kind!r}; expected one of: {', '.join(KINDS)}")
        if isinstance(self.cpus_per_task, bool) or not isinstance(self.cpus_per_task, int | float) \
                or not self.cpus_per_task > 0:
            raise ExecutorError(f"cpus_per_task is {self.cpus_per_task!r}; expected a number > 0")
        if self.kind == "local" and (self.address is not None or self.cpus_per_task != 1):
            raise ExecutorError("an address and cpus_per_task are settings of the ray executor; "
                                "give kind 'ray' (--executor ray) or leave them out")

    def options(self) -> tuple[str, ...]:
        """The command-line options that ask for this executor (cli/executor_options.py)."""
        if self.kind == "local":
            return ()
        address = ("--address", self.address) if self.address else ()
        cpus = ("--cpus-per-task", f"{self.cpus_per_task:g}") if self.cpus_per_task != 1 else ()
        return ("--executor", self.kind, *address, *cpus)

    def describe(self) -> str:
        if self.kind == "local":
            return "local"
        return f"ray (address {self.address or 'auto/local'}, {self.cpus_per_task:g} CPU per task)"


LOCAL = ExecutorSpec()


class Executor(Protocol):
    workers: int  # how many pieces run at once

    def map_unordered(self, function: Callable[..., Any], items: Iterable[Sequence]) -> Iterator[tuple[Sequence, Any]]:
        """`function(*item)` for every item (pulled lazily, so `items` may be endless), yielding
        `(item, result)` in the order they finish. A caller that stops iterating early leaves the rest
        to be cancelled when the executor is closed."""
        ...


@dataclass(frozen=True)
class Work:
    """How much work an executor is opened for, so that it starts no more workers than can have some
    (plans_py.runtime.processes.cap_workers): `left` pieces (None: not known), described as `what`."""

    left: int | None = None
    what: str = "pieces of work left"


UNKNOWN_WORK = Work()


@contextlib.contextmanager
def open_executor(
    spec: ExecutorSpec, workers: int, setup: Callable[..., None] | None = None, setup_args: Sequence = (),
    mp_context=None, work: Work = UNKNOWN_WORK,
) -> Iterator[Executor]:
    """An executor with at most `workers` workers, each of which first runs `setup(*setup_args)` (open a
    specs file, start a solver) and keeps what it made for all the items it is given. Fewer are started
    where there are fewer CPUs (this machine's, or the Ray cluster's) or less `work` left, with a warning
    line. Closed on exit: on a normal exit the workers are stopped; on an exception (Ctrl-C included)
    they are killed at once."""
    if spec.kind == "local":
        from plans_py.executors.local import LocalExecutor

        executor: Any = LocalExecutor(workers, setup, setup_args, mp_context, work)
    else:
        from plans_py.executors.ray_cluster import RayExecutor

        executor = RayExecutor(spec, workers, setup, setup_args, work)
    try:
        yield executor
    except BaseException:
        executor.close(kill=True)
        raise
    executor.close(kill=False)
