"""Child processes that die with their parent, and signals that end a run in order.

Every process a `plans` command starts (pool workers, the dataset writer, Racket workers and their z3,
the stages of `plans reproduce`) must end when the command ends, including when it is killed with
SIGKILL, which runs no cleanup at all. On Linux the kernel does it for us: a child that calls
prctl(PR_SET_PDEATHSIG, SIGKILL) is killed when its parent exits. The call is made *in the child*
(pool initializer, Popen's preexec_fn, or the z3 launcher below), and the child then checks that its
parent is still the one it was started by: if the parent died between fork and prctl the signal
would never come. (The kernel sends it when the parent *thread* that forked the child exits, so
children are started from the main thread or from threads that live as long as the process.)

In the parent, `install_signal_handlers` (called by the CLI at start) turns SIGTERM into
`Terminated`, a KeyboardInterrupt, so that `kill PID` takes the same orderly path as Ctrl-C (pools
cancelled, workers and their process groups killed, outputs left valid), and resets SIGINT to
Python's handler, because a command started in the background of a shell script inherits SIGINT
ignored and could not be interrupted otherwise.

An exception raised by a signal handler surfaces in whatever Python code runs next, and some code is
run by the interpreter in places that cannot pass an exception on: the functions registered to run
around `os.fork` (logging's, for one, in every pool start), finalisers and `__del__` methods. There
Python prints "Exception ignored in ..." and drops it, and the signal is lost. So starting processes
is done under `signals_deferred()`, which holds SIGTERM and SIGINT back until the start is over and
then raises them; anything swallowed elsewhere is sent again (`_resend_swallowed`); and a forked child
drops the parent's SIGTERM handler at once (it has no orderly path of its own to take).

`cap_workers` is the one place that decides how many workers a command starts: never more than the
CPUs they can run on, nor than the pieces of work left, with a warning line saying why.

Run as a script (`python -S processes.py PROGRAM ARGS...`) it is the launcher that gives PROGRAM the
parent-death signal of its process group leader: Rosette starts z3 itself, out of our reach, so the
Racket worker is given a small shell script that execs this (see synth/rosette_backend.py). The
script part uses the standard library only and runs without site-packages.

Run as `python -S processes.py --reap PID...` it is the reaper of `kill_when_gone`: the vizdoom
library starts its engine process itself, so a worker that is SIGKILLed would leave the engine
running. The reaper holds the read end of a pipe from the worker; when the worker is gone, however
it ended, the kernel closes the write end and the reaper kills the engine.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator, Sequence

PR_SET_PDEATHSIG = 1  # from <linux/prctl.h>


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that it unwinds like Ctrl-C."""


def _prctl_pdeathsig() -> bool:
    """Ask the kernel to SIGKILL this process when its parent exits; False where that is unavailable."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def die_with_parent(parent_pid: int) -> None:
    """In a child: be killed when `parent_pid` exits, and die now if it already has."""
    _prctl_pdeathsig()
    if os.getppid() != parent_pid:
        # The parent died before prctl took effect: nobody would ever send the signal.
        os.kill(os.getpid(), signal.SIGKILL)


def child_preexec(parent_pid: int | None = None, new_session: bool = False) -> Callable[[], None]:
    """A Popen `preexec_fn` that ties the child to this process (and optionally starts a session, so
    that the child and everything it starts can be killed as one process group)."""
    parent = os.getpid() if parent_pid is None else parent_pid

    def preexec() -> None:
        if new_session:
            os.setsid()
        die_with_parent(parent)

    return preexec


def pool_initializer(parent_pid: int, initializer: Callable[..., None] | None, *args) -> None:
    """ProcessPoolExecutor initializer: tie the worker to the parent, then run `initializer(*args)`.
    Workers also drop the parent's SIGTERM handler: the parent kills them, they need no orderly path."""
    die_with_parent(parent_pid)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if initializer is not None:
        initializer(*args)


def pool_kwargs(initializer: Callable[..., None] | None = None, initargs: Sequence = ()) -> dict:
    """`initializer=` and `initargs=` for a ProcessPoolExecutor whose workers die with this process."""
    return {"initializer": pool_initializer, "initargs": (os.getpid(), initializer, *initargs)}


def kill_pool(pool) -> None:
    """Stop a ProcessPoolExecutor now: drop queued work and SIGKILL its workers (whatever they were
    doing is lost, which is safe because every output is written atomically or append-only)."""
    # `_processes` is the executor's own map of worker processes (stable since Python 3.8); without
    # killing them the interpreter's exit would wait for the running tasks to finish. It is read before
    # shutdown: the executor's management thread may clear it once shut down, and a worker missed that
    # way goes on writing its shard while the caller cleans up.
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        with contextlib.suppress(Exception):
            process.kill()
    for process in processes:
        with contextlib.suppress(Exception):
            process.join(5)


# -- how many workers --------------------------------------------------------------------------------


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity mask, which taskset and container cpusets narrow),
    not merely the machine's count."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def cap_workers(requested: int, work_left: int | None = None, cpus: int | None = None, *,
                asked: str = "--workers", work: str = "pieces of work left",
                cpus_where: str = "CPUs this process may use") -> int:
    """How many workers to start for `requested`: at most `cpus` (None: no bound known) and at most
    `work_left` (None: unknown), at least 1. A cap is reported on stderr in one line saying why: more
    workers than CPUs only queue for them (and with the solver, their timeouts run while they wait),
    and a worker without work costs its start (a process, an engine, a Racket and a z3) for nothing."""
    if requested < 1:
        raise ValueError(f"{asked} is {requested}; expected a number >= 1")
    if work_left is not None and work_left < 1:
        return 1  # nothing will run: no warning about workers that would have had nothing to do
    bounds = [(max(1, bound), f"{bound} {what}") for bound, what in ((cpus, cpus_where), (work_left, work))
              if bound is not None]
    workers = min([requested, *(bound for bound, _ in bounds)])
    if workers < requested:
        why = "; ".join(reason for bound, reason in bounds if bound == workers)
        print(f"warning: {asked} {requested} capped at {workers} ({why})", file=sys.stderr)
    return workers


# -- signals ------------------------------------------------------------------------------------------


_EXCEPTIONS: dict[int, type[BaseException]] = {signal.SIGTERM: Terminated, signal.SIGINT: KeyboardInterrupt}


class _Deferral(threading.local):
    """Main-thread state of `signals_deferred` (a forked child starts afresh, see `_in_forked_child`)."""

    depth = 0
    pending: int | None = None


_DEFERRAL = _Deferral()
_INSTALLED: list[bool] = []


def _on_signal(signum: int, frame) -> None:
    if _DEFERRAL.depth:
        _DEFERRAL.pending = _DEFERRAL.pending or signum  # the first one asked decides how the run ends
        return
    raise _EXCEPTIONS[signum]()


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """Hold SIGTERM and SIGINT back while the body runs (it starts processes: forking runs code whose
    exceptions Python drops), then raise the first one that came. Only the main thread, where Python
    runs signal handlers, defers; elsewhere this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _DEFERRAL.depth += 1
    try:
        yield
    finally:
        _DEFERRAL.depth -= 1
        if not _DEFERRAL.depth and _DEFERRAL.pending is not None:
            signum, _DEFERRAL.pending = _DEFERRAL.pending, None
            raise _EXCEPTIONS[signum]()  # replaces an exception in flight: the stop asked for wins


def _in_forked_child() -> None:
    """After os.fork, in the child (a pool worker): no orderly path of its own, so SIGTERM kills it
    (the parent's handler would raise in the middle of the worker's start or its exit); and no
    deferral inherited from the parent's start of it."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _DEFERRAL.depth, _DEFERRAL.pending = 0, None


_previous_unraisablehook = sys.unraisablehook


def _resend_swallowed(unraisable) -> None:
    """sys.unraisablehook: a Terminated or KeyboardInterrupt that Python dropped (raised by our handler
    inside a finaliser or a fork hook, outside any `signals_deferred`) is not printed but sent again,
    from another thread a moment later, so that it is raised where the main thread can unwind."""
    for signum, kind in _EXCEPTIONS.items():
        if type(unraisable.exc_value) is kind:
            again = threading.Timer(0.05, os.kill, (os.getpid(), signum))
            again.daemon = True  # never holds up the interpreter's exit
            again.start()
            return
    _previous_unraisablehook(unraisable)


def install_signal_handlers() -> None:
    """At CLI start, in the main thread: SIGTERM -> Terminated, SIGINT -> KeyboardInterrupt (even when
    the shell started us with SIGINT ignored), neither of them lost while processes start."""
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    if not _INSTALLED:  # hooks cannot be unregistered: once per process
        _INSTALLED.append(True)
        os.register_at_fork(after_in_child=_in_forked_child)
        sys.unraisablehook = _resend_swallowed


def run_child(command: Sequence[str], grace_s: float = 10.0,
              output: Callable[[str, str], None] | None = None) -> int:
    """Run `command` (e.g. one stage of `plans reproduce`) tied to this process; returns its exit code.
    If this process is interrupted or terminated, the child gets SIGTERM (its own orderly shutdown),
    then SIGKILL after `grace_s` seconds. With `output`, the child's stdout and stderr are read through
    pipes, shown on this process's own, and given as they come to `output("stdout" | "stderr", text)`."""
    process = None
    readers: list = []
    try:
        # A signal during the start is raised once the child exists, so that it is stopped in order too.
        with signals_deferred():
            if output is None:
                process = subprocess.Popen(list(command), preexec_fn=child_preexec())
            else:
                # Through a pipe a Python child would hold its stdout back until it exits.
                env = {**os.environ, "PYTHONUNBUFFERED": "1"}
                process = subprocess.Popen(list(command), preexec_fn=child_preexec(), stdout=subprocess.PIPE,
                                           stderr=subprocess.PIPE, env=env)
        if output is not None:
            readers = [_relay(process.stdout, "stdout", output), _relay(process.stderr, "stderr", output)]
        code = process.wait()
    except BaseException:
        if process is None:
            raise
        with contextlib.suppress(ProcessLookupError):
            process.send_signal(signal.SIGTERM)
        try:
            process.wait(grace_s)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        raise
    finally:
        for reader in readers:
            # A grandchild that outlived the child may hold the pipe open: its output is not waited for.
            reader.join(grace_s)
    return code


def _relay(pipe, name: str, output: Callable[[str, str], None]):
    """A thread copying `pipe` (a child's stdout or stderr) to this process's stream of that name and
    to `output`, chunk by chunk as it comes (so progress bars move), decoded as UTF-8."""
    import codecs
    import threading

    def relay() -> None:
        decoder = codecs.getincrementaldecoder("utf-8")(errors="replace")
        descriptor = pipe.fileno()
        logging = True
        # The pipe is drained to the end whatever fails here: a child writing into a full pipe that
        # nobody reads would block for ever, and this process with it.
        while True:
            chunk = os.read(descriptor, 65536)
            text = decoder.decode(chunk, final=not chunk)
            if text:
                stream = getattr(sys, name)
                with contextlib.suppress(OSError, ValueError):  # a closed console must not stop the log
                    stream.write(text)
                    stream.flush()
                if logging:
                    try:
                        output(name, text)
                    except Exception as error:  # e.g. the log's disk is full: the child goes on
                        logging = False
                        with contextlib.suppress(OSError, ValueError):
                            stream.write(f"\nwarning: this output is no longer logged ({error})\n")
            if not chunk:
                break
        pipe.close()

    thread = threading.Thread(target=relay, name=f"relay {name}", daemon=True)
    thread.start()
    return thread


def child_pids(name: str, parent: int | None = None) -> list[int]:
    """Live children of `parent` (default: this process) whose executable is called `name` (/proc)."""
    parent = os.getpid() if parent is None else parent
    found = []
    for entry in os.listdir("/proc") if os.path.isdir("/proc") else []:
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as handle:
                # "pid (comm) state ppid ...": comm may hold spaces, so split after its closing bracket.
                fields = handle.read().rsplit(")", 1)[1].split()
            if int(fields[1]) == parent and os.path.basename(os.readlink(f"/proc/{entry}/exe")) == name:
                found.append(int(entry))
        except (OSError, IndexError, ValueError):
            continue  # gone meanwhile, or not ours to read
    return found


class Reaper:
    """Kills `pids` once this process is gone, unless `release()` was called first (a normal close)."""

    def __init__(self, pids: Sequence[int]) -> None:
        self.pids = tuple(pids)
        # A session of its own, so Ctrl-C in the terminal does not end the reaper before the engine.
        self._process = subprocess.Popen(
            [sys.executable, "-S", "-E", os.path.abspath(__file__), "--reap", *map(str, self.pids)],
            stdin=subprocess.PIPE, start_new_session=True,
        )

    def release(self) -> None:
        """The pids ended normally: stop the reaper without killing anything (their numbers may be reused)."""
        with contextlib.suppress(OSError, ValueError):
            self._process.stdin.write(b"release\n")
            self._process.stdin.close()
        with contextlib.suppress(subprocess.TimeoutExpired):
            self._process.wait(5)


def kill_when_gone(pids: Sequence[int]) -> Reaper | None:
    """A reaper for children that a library started out of our reach (None when there are none)."""
    return Reaper(pids) if pids else None


def _reap(pids: list[str]) -> None:
    """The reaper: wait for the pipe from the worker to close; kill `pids` unless it said `release`."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    said = sys.stdin.buffer.read()  # returns at EOF: the worker closed it or is gone
    if b"release" in said:
        return
    for pid in pids:
        with contextlib.suppress(ProcessLookupError, PermissionError, ValueError):
            os.kill(int(pid), signal.SIGKILL)


def launcher_script(program: str) -> str:
    """A /bin/sh script that runs `program` with its arguments, killed when its process group leader
    exits (used for the z3 that Rosette starts inside a Racket worker started with a new session)."""
    import shlex

    return (
        "#!/bin/sh\n"
        f"exec {shlex.quote(sys.executable)} -S -E {shlex.quote(os.path.abspath(__file__))} "
        f"{shlex.quote(program)} \"$@\"\n"
    )


def _launch(argv: list[str]) -> None:
    """The script part: set the parent-death signal, check the parent is the group leader (the Racket
    worker, whose pid is its session's process group id), then become `argv[0]`."""
    _prctl_pdeathsig()
    if os.getppid() != os.getpgrp():
        sys.exit(1)  # the worker is already gone (or we were not started by it): do not start z3
    os.execv(argv[0], argv)


if __name__ == "__main__":
    if sys.argv[1:2] == ["--reap"]:
        _reap(sys.argv[2:])
    else:
        _launch(sys.argv[1:])
