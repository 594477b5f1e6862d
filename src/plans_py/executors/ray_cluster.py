"""The `ray` executor: one Ray actor per worker, on a Ray cluster or on a Ray instance started here.

An actor is one long-lived worker process (like a pool worker): it runs the setup once (a ViZDoom
engine, a Racket worker or a Z3 backend, an open specs file) and keeps it for every item it is given.
Each actor holds at most two items at a time, and an actor that returns a result gets the next item,
so slow items (a solver query that runs to its timeout) never hold up the others.

Functions and items travel by pickle, and results come back the same way; files named in the items
(shards, specs) are opened by the actors, so on a cluster OUT_DIR and the specs must be on storage that
every node mounts at the same path, and plans-py must be installed on every node (docs/scaleout.md).

Where nothing else is said, every process stays tied to this one: a Ray instance started here is shut
down at the end, and a reaper (plans_py/runtime/processes.py) kills its processes if this process is killed
(Ray's head processes die with it by themselves, but its dashboard and runtime-env agents do not). On
a cluster the actors are owned by this process, so Ray ends them when it goes, however it ended.
"""

from __future__ import annotations

import os
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from plans_py.executors import UNKNOWN_WORK, ExecutorError, ExecutorSpec, Work
from plans_py.runtime.processes import cap_workers, kill_when_gone

IN_FLIGHT_PER_ACTOR = 2  # one running, one queued: an actor never waits for the driver to hand it work
WAIT_S = 1.0  # how long one wait for results blocks, so that Ctrl-C and SIGTERM are seen at once
RAY_MISSING = "--executor ray needs the ray package: pip install 'plans-py[ray]' (or pip install ray)"


def cluster_address(spec: ExecutorSpec) -> str:
    """The cluster `spec` joins: its address, else $RAY_ADDRESS, else "local" (an instance started here)."""
    return spec.address or os.environ.get("RAY_ADDRESS") or "local"


def import_ray(spec: ExecutorSpec | None = None):
    """The ray module, or one line saying how to install it. For a Ray instance started here (`spec`
    without an address) Ray is told first to keep to 127.0.0.1: the instance serves this run alone, so
    its servers need not listen on, nor its processes talk over, this machine's network address (Ray's
    switch for machines that run no cluster, read when ray is imported)."""
    if spec is not None and cluster_address(spec) == "local":
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    try:
        import ray
    except ImportError:
        raise ExecutorError(RAY_MISSING) from None
    return ray


class _Worker:
    """The actor: the setup once, then any number of `run` calls."""

    def __init__(self, setup: Callable[..., None] | None, setup_args: Sequence) -> None:
        if setup is not None:
            setup(*setup_args)

    def run(self, function: Callable[..., Any], item: Sequence) -> Any:
        return function(*item)


def _descendants(pid: int) -> list[int]:
    """Every live process below `pid` (from /proc; empty where there is none)."""
    parents: dict[int, int] = {}
    for entry in os.listdir("/proc") if os.path.isdir("/proc") else []:
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            parents[int(entry)] = int(stat.rsplit(")", 1)[1].split()[1])  # "pid (comm) state ppid ..."
        except (OSError, ValueError, IndexError):
            continue
    found, frontier = set(), {pid}
    while frontier:
        frontier = {child for child, parent in parents.items() if parent in frontier} - found
        found |= frontier
    return sorted(found)


def connect(ray, spec: ExecutorSpec):
    """Join the cluster `spec` names, or start a Ray instance here; returns the reaper of an instance
    started here (None otherwise). An existing connection of this process (ray.init done by the caller,
    as the tests do) is used as it is and left open."""
    if ray.is_initialized():
        return None
    address = cluster_address(spec)
    options: dict[str, Any] = {"logging_level": "WARNING"}
    if address == "local":
        # This machine's CPUs, and its loopback address only: the instance serves this run, nobody else.
        options.update(num_cpus=os.cpu_count() or 1, _node_ip_address="127.0.0.1", include_dashboard=False)
    try:
        ray.init(address=address, **options)
    except ConnectionError as error:
        raise ExecutorError(f"--address {address}: no Ray cluster answered ({error}); start one with "
                            "`ray start --head` (docs/scaleout.md)") from None
    if address != "local":
        return None
    return kill_when_gone(_descendants(os.getpid()))


class RayExecutor:
    def __init__(self, spec: ExecutorSpec, workers: int, setup: Callable[..., None] | None,
                 setup_args: Sequence, work: Work = UNKNOWN_WORK) -> None:
        cap_workers(workers)  # a bad count is refused before Ray starts
        ray = self._ray = import_ray(spec)
        self._reaper = connect(ray, spec)
        self._started_here = self._reaper is not None
        # Actors that the cluster has no CPUs for would wait for ever, and so would the items given them.
        # The cluster's resources are one call to the head (the nodes report them), so always known.
        capacity = max(1, int(ray.cluster_resources().get("CPU", 1) // spec.cpus_per_task))
        self.workers = workers = cap_workers(
            workers, work.left, capacity, work=work.what,
            cpus_where=f"workers fit the Ray cluster's CPUs at {spec.cpus_per_task:g} CPU each",
        )
        actor = ray.remote(num_cpus=spec.cpus_per_task, max_restarts=0)(_Worker)
        self._actors = [actor.remote(setup, setup_args) for _ in range(workers)]
        self._pending: dict[Any, tuple[Any, Sequence]] = {}  # object ref -> (actor, item)

    def map_unordered(self, function: Callable[..., Any], items: Iterable[Sequence]) -> Iterator[tuple[Sequence, Any]]:
        ray, pending = self._ray, self._pending
        items = iter(items)
        if pending:
            raise RuntimeError("internal: one map at a time (an abandoned map's items are only cancelled by close)")
        # Every actor's first slot before any actor's second: a few items go to as many actors.
        free = deque(actor for _ in range(IN_FLIGHT_PER_ACTOR) for actor in self._actors)
        while True:
            while free and (item := next(items, None)) is not None:
                actor = free.popleft()
                pending[actor.run.remote(function, item)] = (actor, item)
            if not pending:
                return
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=WAIT_S)
            for ref in ready:
                actor, item = pending.pop(ref)
                free.append(actor)
                yield item, ray.get(ref)

    def close(self, kill: bool) -> None:
        """Kill the actors (their own children, e.g. a ViZDoom engine, go with them) and shut down a Ray
        instance started here. Actors hold nothing worth a graceful stop: every output is written
        atomically or by this process."""
        ray = self._ray
        for actor in self._actors:
            ray.kill(actor, no_restart=True)
        self._actors, self._pending = [], {}
        if self._started_here:
            ray.shutdown()
            self._reaper.release()
