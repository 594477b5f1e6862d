"""The Rosette 4 backend: persistent `racket worker.rkt` processes answering S-expression queries.

Python builds each query as an S-expression (sexpdata), writes it as one line to a worker's stdin and
reads one answer line back: (sat FILL ...), (unsat) or (error "message"). The worker is started once
and reused, so Racket's and Rosette's start-up is paid once per worker, not per query. Every query has
a timeout: a worker that does not answer in time is killed (with its z3 child) and replaced.

The z3 binary: `z3_path` if given, else $PLANS_Z3, else the `z3` installed by the z3-solver package
beside the Python interpreter, else `z3` on PATH, else Rosette's own. Where that z3 knows the parameter
`tactic.default_tactic` (z3 4.8.9 and later; `z3 -pm:tactic` lists it), the worker sets it to the
preprocessing the z3 backend runs (`PREPROCESSING`). Candidates are asked in one query with a (limit N)
field, so the formula is built and sent once and every further filling costs one blocking clause.

The Racket files ship inside the package (plans_py/rosette/, package data), so an installed plans-py
finds them without a source checkout; `raco test src/plans_py/rosette` runs their own tests.
"""

from __future__ import annotations

import contextlib
import functools
import os
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from importlib import resources
from pathlib import Path

import sexpdata

from plans_py.runtime.processes import child_preexec, launcher_script
from plans_py.synth.backend import PREPROCESSING, Candidates, Demo, Opening, Outcome, Query
from plans_py.synth.sketches import (
    Actions,
    BlockFill,
    Fill,
    FilledSketch,
    IfFill,
    IfSlot,
    NestedIfFill,
    NestedIfSlot,
    NestedWhileFill,
    NestedWhileSlot,
    RepeatFill,
    RepeatSlot,
    Slot,
    WhileFill,
    WhileSlot,
)

# racket needs real files: the package is installed as files (never zipped), so the resource is a path.
ROSETTE_DIR = Path(str(resources.files("plans_py") / "rosette"))
WORKER = ROSETTE_DIR / "worker.rkt"  # the fast encoding every query goes to
CHECK = ROSETTE_DIR / "check.rkt"  # a plain interpreter, the tests' independent check of WORKER
STARTUP_TIMEOUT_S = 120.0
INSTALL_HINT = "install Racket (`apt-get install racket`) and Rosette 4 (`raco pkg install rosette`)"


class RosetteUnavailable(ValueError):
    """Racket or Rosette is missing or the worker cannot start; the message says how to fix it.
    (A ValueError, so that the CLI shows it as one line.)"""


def find_z3(z3_path: str | None = None) -> str | None:
    """The z3 binary to give Rosette, or None for Rosette's own."""
    for candidate in (z3_path, os.environ.get("PLANS_Z3")):
        if candidate:
            if not Path(candidate).is_file():
                raise RosetteUnavailable(f"z3 binary {candidate!r} does not exist")
            return str(candidate)
    beside = Path(sys.executable).parent / "z3"
    if beside.is_file():
        return str(beside)
    return shutil.which("z3")


TACTIC_VARIABLE = "PLANS_ROSETTE_Z3_TACTIC"
TACTIC_CHOICES = ("preprocess", "default")


def default_tactic(z3: str | None) -> str | None:
    """The tactic for z3's `tactic.default_tactic`, or None for z3's own strategy: where
    $PLANS_ROSETTE_Z3_TACTIC is `default` (the strategy of the Rosette results made before 2026-12-21),
    where that z3 lacks the parameter (an old z3 would reject the option and fail every query), or where
    it is Rosette's own z3, whose path we do not know."""
    choice = os.environ.get(TACTIC_VARIABLE) or "preprocess"
    if choice not in TACTIC_CHOICES:
        raise ValueError(f"${TACTIC_VARIABLE} is {choice!r}; expected one of: {', '.join(TACTIC_CHOICES)}")
    if z3 is None or choice == "default":
        return None
    try:
        listing = subprocess.run([z3, "-pm:tactic"], capture_output=True, text=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    return f"(then {' '.join(PREPROCESSING)})" if "default_tactic" in listing else None


def find_racket() -> str:
    racket = shutil.which("racket")
    if racket is None:
        raise RosetteUnavailable(f"`racket` is not on PATH: {INSTALL_HINT}")
    return racket


def rosette_available() -> tuple[bool, str]:
    """(usable?, reason) - for tests and for choosing the default backend."""
    try:
        racket = find_racket()
    except RosetteUnavailable as error:
        return False, str(error)
    try:
        probe = subprocess.run([racket, "-l", "rosette", "-e", "(void)"], capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.SubprocessError) as error:
        return False, f"racket failed to start ({error}): {INSTALL_HINT}"
    if probe.returncode != 0:
        return False, f"Rosette is not installed for {racket}: {INSTALL_HINT}"
    return True, "racket and rosette found"


def encode_query(query: Query, limit: int | None = None) -> str:
    """The query as one S-expression line (perceptions flattened row-major, as 0/1); with `limit`, a
    (limit N) field asks for up to N fillings, one answer line each."""
    s = sexpdata.Symbol
    if query.max_iterations is not None and query.sketch.nested:
        raise ValueError(f"sketch {query.sketch.name}: nested sketches need real loop semantics "
                         f"(profile with max_iterations None), got max_iterations={query.max_iterations}")
    slots = [encode_slot(slot) for slot in query.sketch.slots]
    loop = s("real") if query.max_iterations is None else query.max_iterations
    fields = [s("query"), [s("actions"), query.num_actions], [s("percepts"), query.num_perceptions],
              [s("loop"), loop], [s("sketch"), *slots]]
    rest = []
    if query.exclude:  # only then: a query without exclusions stays the line it always was
        rest.append([s("exclude"), *([encode_fill(fill) for fill in filled.fills] for filled in query.exclude)])
    if limit is not None:
        rest.append([s("limit"), limit])
    # The line is the S-expression of the list of all fields; the demos are its bulk and the same in
    # every query of a filter step, so their text is made once.
    parts = [sexpdata.dumps(field) for field in fields] + [_demos_field(query.demos)]
    return ("(" + " ".join(parts + [sexpdata.dumps(field) for field in rest]) + ")").replace("\n", " ")


@functools.lru_cache(maxsize=16)
def _demos_field(demos: tuple[Demo, ...]) -> str:
    """(demos ((a0 ...) (b0 ...)) ...): each demo's actions and its perceptions flattened row-major, 0/1."""
    rows = [[list(d.actions), [int(b) for row in d.perceptions for b in row]] for d in demos]
    return sexpdata.dumps([sexpdata.Symbol("demos"), *rows])


def encode_slot(slot: Slot) -> list:
    """A slot as the worker reads it in (sketch ...): (block MAX) (if MAX) (while MAX), and the nested
    (while-seq (SLOT ...)) (if-seq (SLOT ...) (SLOT ...)) (repeat (COUNT ...) (SLOT ...))."""
    s = sexpdata.Symbol
    if isinstance(slot, Actions):
        return [s("block"), slot.max_len]
    if isinstance(slot, IfSlot):
        return [s("if"), slot.branch_max]
    if isinstance(slot, WhileSlot):
        return [s("while"), slot.body_max]
    if isinstance(slot, NestedWhileSlot):
        return [s("while-seq"), [encode_slot(x) for x in slot.body]]
    if isinstance(slot, NestedIfSlot):
        return [s("if-seq"), [encode_slot(x) for x in slot.then], [encode_slot(x) for x in slot.orelse]]
    return [s("repeat"), list(slot.counts), [encode_slot(x) for x in slot.body]]


def encode_fill(fill: Fill) -> list:
    """A fill as the worker writes it in a (sat ...) answer, and reads it in (exclude ...)."""
    s = sexpdata.Symbol
    if isinstance(fill, BlockFill):
        return [s("block"), list(fill.actions)]
    if isinstance(fill, IfFill):
        return [s("if"), fill.percept, list(fill.then), list(fill.orelse)]
    if isinstance(fill, WhileFill):
        return [s("while"), fill.percept, int(fill.negated), list(fill.body)]
    if isinstance(fill, NestedWhileFill):
        return [s("while-seq"), fill.percept, int(fill.negated), [encode_fill(x) for x in fill.body]]
    if isinstance(fill, NestedIfFill):
        return [s("if-seq"), fill.percept, [encode_fill(x) for x in fill.then], [encode_fill(x) for x in fill.orelse]]
    return [s("repeat"), fill.count, [encode_fill(x) for x in fill.body]]


class _Malformed(ValueError):
    """An answer line that does not have the protocol's shape (the message says which part)."""


def _show(value) -> str:
    try:
        return sexpdata.dumps(value)
    except Exception:  # an exotic parse result; repr still names it
        return repr(value)


def _index(value, limit: int, what: str) -> int:
    # bool is an int in Python: a #t/#f where an index belongs is malformed, not 1/0.
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < limit:
        raise _Malformed(f"{what} {_show(value)} is not an integer in 0..{limit - 1}")
    return value


def _actions(value, query: Query) -> tuple[int, ...]:
    if not isinstance(value, list):
        raise _Malformed(f"expected a list of actions, got {_show(value)}")
    return tuple(_index(a, query.num_actions, "action") for a in value)


def _negation(value) -> bool:
    """A while's NEG: 0/1 as the worker writes it, or a Racket boolean (#t/#f, read by sexpdata)."""
    if isinstance(value, bool):
        return value
    if isinstance(value, int) and value in (0, 1):
        return bool(value)
    raise _Malformed(f"while negation {_show(value)} is not 0, 1, #t or #f")


_FILL_ARITY = {"block": 2, "if": 4, "while": 4, "while-seq": 4, "if-seq": 4, "repeat": 3}
_NESTED_FILL_SLOT = {"while-seq": NestedWhileSlot, "if-seq": NestedIfSlot, "repeat": RepeatSlot}


def _fill(item, query: Query, slot: Slot | None) -> Fill:
    """One fill of an answer; `slot` is the sketch's slot at that place (None past the last one). A
    nested fill is read along its slot, so the recursion is as deep as the sketch, whatever the line."""
    kind = str(item[0]) if isinstance(item, list) and item and isinstance(item[0], sexpdata.Symbol) else None
    if kind not in _FILL_ARITY:
        raise _Malformed(f"expected a fill (block ...), (if ...), (while ...), (while-seq ...), (if-seq ...) "
                         f"or (repeat ...), got {_show(item)}")
    if len(item) != _FILL_ARITY[kind]:
        raise _Malformed(f"({kind} ...) needs {_FILL_ARITY[kind] - 1} field(s), got {_show(item)}")
    if kind == "block":
        return BlockFill(_actions(item[1], query))
    if kind in _NESTED_FILL_SLOT and not isinstance(slot, _NESTED_FILL_SLOT[kind]):
        raise ValueError(f"fill {_show(item)} does not fit slot {slot!r}")
    if kind == "repeat":
        if isinstance(item[1], bool) or not isinstance(item[1], int):
            raise _Malformed(f"repeat count {_show(item[1])} is not an integer")
        return RepeatFill(item[1], _fills(item[2], slot.body, query))
    percept = _index(item[1], query.num_perceptions, "perception")
    if kind == "if":
        return IfFill(percept, _actions(item[2], query), _actions(item[3], query))
    if kind == "while":
        return WhileFill(percept, _negation(item[2]), _actions(item[3], query))
    if kind == "while-seq":
        return NestedWhileFill(percept, _negation(item[2]), _fills(item[3], slot.body, query))
    return NestedIfFill(percept, _fills(item[2], slot.then, query), _fills(item[3], slot.orelse, query))


def _fills(items, slots: tuple[Slot, ...], query: Query) -> tuple[Fill, ...]:
    """The fills of a nested slot sequence: a list with one fill per slot."""
    if not isinstance(items, list):
        raise _Malformed(f"expected a list of fills, got {_show(items)}")
    if len(items) != len(slots):
        raise ValueError(f"{len(items)} fill(s) {_show(items)} for {len(slots)} slot(s) {slots!r}")
    return tuple(_fill(item, query, slot) for item, slot in zip(items, slots, strict=True))


def decode_answer(text: str, query: Query) -> tuple[str, FilledSketch | None, str | None]:
    """(status, filled sketch, message) of one answer line; never raises: a line that is not a
    well-formed answer to `query` is an `error` with a message that quotes it."""
    quoted = repr(text[:200])
    try:
        # Racket writes booleans as #t/#f; `nil` means nothing in Racket, so it stays a symbol.
        expr = sexpdata.loads(text, true="#t", false="#f", nil=None)
    except Exception as error:  # sexpdata raises several exception types on malformed input
        return "error", None, f"unreadable answer from the Rosette worker: {quoted} ({error})"
    head = str(expr[0]) if isinstance(expr, list) and expr and isinstance(expr[0], sexpdata.Symbol) else ""
    if head == "unsat" and len(expr) == 1:
        return "unsat", None, None
    if head == "error":
        return "error", None, f"racket: {expr[1] if len(expr) > 1 else '?'}"
    if head != "sat":
        return "error", None, f"unexpected answer from the Rosette worker: {quoted}"
    try:
        slots = query.sketch.slots
        fills = tuple(_fill(item, query, slots[i] if i < len(slots) else None) for i, item in enumerate(expr[1:]))
        return "sat", FilledSketch(query.sketch, fills), None
    except _Malformed as error:
        return "error", None, f"malformed Rosette answer {quoted}: {error}"
    except ValueError as error:  # FilledSketch: the fills do not fit the sketch's slots
        return "error", None, f"Rosette model does not fit the sketch: {error}"


def _collected(outcomes: list[Outcome]) -> Candidates:
    """The answer lines of one query (at least one) as candidates: the fillings of the sat lines, and
    the last line's status if it is not sat."""
    found = tuple(o.filled for o in outcomes if o.status == "sat")
    calls = tuple(o.seconds for o in outcomes)
    last = outcomes[-1]
    if not found:
        return Candidates(last.status, (), last.status == "unsat", calls, last.message)
    return Candidates("sat", found, last.status == "unsat", calls, last.message if last.status != "sat" else None)


class _Worker:
    """One racket process; lines in, lines out.

    It runs in a session of its own, so that racket and the z3 it starts are one process group that
    kill() ends at once. Both die with this process even when it is SIGKILLed: racket through the
    parent-death signal set in preexec_fn, z3 (which Rosette starts) through a launcher script that
    sets it too (plans_py/runtime/processes.py)."""

    def __init__(self, racket: str, z3: str | None, launcher: str | None = None, script: Path = WORKER,
                 tactic: str | None = None) -> None:
        # Racket's messages, kept for error reports; closed in kill().
        self.stderr = tempfile.TemporaryFile()  # noqa: SIM115
        z3_arg = launcher or z3 or ""  # "" is Rosette's own z3
        args = [racket, str(script), z3_arg, *([tactic] if tactic else [])]
        try:
            self.process = subprocess.Popen(
                args, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.stderr, start_new_session=True,
                preexec_fn=child_preexec(),
            )
        except OSError as error:
            raise RosetteUnavailable(f"cannot start {racket}: {error}; {INSTALL_HINT}") from None
        self.buffer = b""
        ready = self.readline(time.monotonic() + STARTUP_TIMEOUT_S)
        if ready is None or not ready.startswith("(ready"):
            message = self.stderr_tail()
            self.kill()
            if "collection not found" in message or "rosette" in message and "not found" in message:
                raise RosetteUnavailable(f"Rosette is not installed: {INSTALL_HINT} ({message})")
            raise RosetteUnavailable(f"the Rosette worker {script} did not start: {message or ready!r}")
        self.version = ready

    def readline(self, deadline: float) -> str | None:
        """The next output line, or None at the deadline or when the process ended."""
        fd = self.process.stdout.fileno()
        while b"\n" not in self.buffer:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            ready, _, _ = select.select([fd], [], [], left)
            if not ready:
                return None
            chunk = os.read(fd, 1 << 16)
            if not chunk:
                return None
            self.buffer += chunk
        line, self.buffer = self.buffer.split(b"\n", 1)
        return line.decode()

    def ask(self, line: str, timeout_s: float) -> str | None:
        self.send(line)
        return self.readline(time.monotonic() + timeout_s)

    def send(self, line: str) -> None:
        self.process.stdin.write(line.encode() + b"\n")
        self.process.stdin.flush()

    def alive(self) -> bool:
        return self.process.poll() is None

    def stderr_tail(self) -> str:
        self.stderr.seek(0)
        lines = self.stderr.read().decode(errors="replace").strip().splitlines()
        return lines[0][:300] if lines else ""

    def kill(self) -> None:
        """Kill racket and its z3 child (they share a process group)."""
        if self.process.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.process.pid, signal.SIGKILL)
        self.process.wait()
        for stream in (self.process.stdin, self.process.stdout):
            with contextlib.suppress(OSError):
                stream.close()
        self.stderr.close()


class RosetteBackend:
    """Rosette 4 through one persistent worker process (one per Python solver process)."""

    name = "rosette"

    def __init__(self, z3_path: str | None = None, script: Path = WORKER) -> None:
        self.racket = find_racket()
        self.script = script  # WORKER; CHECK only in tests
        self.z3 = find_z3(z3_path)
        self.tactic = default_tactic(self.z3)
        self.worker: _Worker | None = None
        self.restarts = 0
        self._launcher_dir: tempfile.TemporaryDirectory | None = None

    def _launcher(self) -> str | None:
        """The z3 launcher script (made once per backend); None for Rosette's own z3, whose path we
        do not know (that z3 still ends when racket closes its pipes, but not during a long check)."""
        if self.z3 is None:
            return None
        if self._launcher_dir is None:
            self._launcher_dir = tempfile.TemporaryDirectory(prefix="plans-z3-")
            path = Path(self._launcher_dir.name) / "z3"
            path.write_text(launcher_script(self.z3))
            path.chmod(0o700)
        return str(Path(self._launcher_dir.name) / "z3")

    def _worker(self) -> _Worker:
        if self.worker is None or not self.worker.alive():
            if self.worker is not None:
                self.worker.kill()
                self.restarts += 1
            self.worker = _Worker(self.racket, self.z3, self._launcher(), self.script, self.tactic)
        return self.worker

    def solve(self, query: Query, timeout_s: float) -> Outcome:
        return self._answers(query, None, timeout_s)[0]

    def candidates(self, query: Query, limit: int, timeout_s: float) -> Candidates:
        """Up to `limit` distinct fillings from one query with a (limit N) field: the worker builds the
        formula once and answers each filling on its own line, the next one after a blocking clause.
        Each line has the full timeout; one that times out or fails ends the enumeration with what was
        found (`complete` false), as `backend.enumerate_candidates` does with separate queries."""
        return _collected(self._answers(query, limit, timeout_s))

    def opening(self, query: Query, limit: int, timeout_s: float) -> Opening:
        """The first answer and its further fillings from one query with a (limit N) field: one formula
        and one round trip, where asking `solve` and then `candidates` makes two (a small saving since
        the worker adds demonstrations as counterexamples: docs/synthesizer.md, "Rosette speed").
        Where the step has more than `limit` fillings, which ones come back differs from the two
        queries' (z3 continues from the first model's search)."""
        outcomes = self._answers(query, limit if limit > 1 else None, timeout_s)
        if outcomes[0].status != "sat" or limit <= 1:
            return Opening(outcomes[0], None)
        return Opening(outcomes[0], _collected(outcomes[1:]))

    def _answers(self, query: Query, limit: int | None, timeout_s: float) -> list[Outcome]:
        """The answer lines of one query, each with its own seconds (from the previous line) and
        timeout: one line without `limit`, else until `limit` fillings or the first line that is not sat."""
        worker = self._worker()  # start-up is not part of the query's time
        wanted = 1 if limit is None else limit
        outcomes: list[Outcome] = []
        start = time.perf_counter()
        try:
            worker.send(encode_query(query, limit))
        except (BrokenPipeError, OSError) as error:
            self._drop(worker)
            return [Outcome("error", None, time.perf_counter() - start, f"the Rosette worker died: {error}")]
        while len(outcomes) < wanted:
            line = worker.readline(time.monotonic() + timeout_s)
            seconds = time.perf_counter() - start
            if line is None:
                crashed = not worker.alive()
                detail = worker.stderr_tail() if crashed else ""
                self._drop(worker)
                if crashed:
                    outcomes.append(Outcome("error", None, seconds, f"the Rosette worker died: {detail}"))
                else:
                    message = f"no answer within {timeout_s:g} s (worker replaced)"
                    outcomes.append(Outcome("timeout", None, seconds, message))
                return outcomes
            status, filled, text = decode_answer(line, query)
            outcomes.append(Outcome(status, filled, seconds, text))
            if status != "sat":
                # The worker stops after (unsat) or (error ...); after a malformed line it may go on
                # writing, and those lines would be read as the next query's answer.
                if status == "error" and not text.startswith("racket:"):
                    self._drop(worker)
                return outcomes
            start = time.perf_counter()
        return outcomes

    def _drop(self, worker: _Worker) -> None:
        worker.kill()
        self.worker = None

    def describe(self) -> dict:
        return {"backend": "rosette", "racket": self.racket, "z3": self.z3 or "rosette's own",
                "z3_default_tactic": self.tactic, "worker": str(self.script)}

    def close(self) -> None:
        if self.worker is not None:
            self.worker.kill()
            self.worker = None
        if self._launcher_dir is not None:
            self._launcher_dir.cleanup()
            self._launcher_dir = None
