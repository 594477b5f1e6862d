"""The sketch semantics encoded directly with z3py, in process (no Racket needed).

The same interpreter as plans_py/rosette/worker.rkt: holes are z3 constants shared by every demonstration; a
run over one concrete trace is followed as a *set of positions*, reach[v] being a Boolean term "the run
is at position v" (v actions emitted so far). Positions are concrete, so every perception and action is
read from the trace directly; guards that are certainly false are dropped while building (Python
`False`), which keeps the formula small. The query is written as SMT-LIB text (one `define-fun` per
guard, so sharing is kept), parsed by z3py and solved in process by a one-shot solver with z3's
preprocessing tactics. Every query gets its own z3 context: in z3's shared global context the terms
and symbols of earlier queries change the internal ids (hence the search order, and so the time) of
later ones. A fresh context costs a few ms per query (docs/architecture.md, "Processes, locks and
determinism").

* An action block of length L (a hole in 0..N) moves v to v + L when its first L action holes equal
  the demo's next L actions.
* An if-else reads the concrete perception vector at v and continues with one branch.
* A while loop (real semantics) checks its condition at every visited position: false exits there,
  true runs the body (1..B actions, which must match and fit) and visits a later position. Positions
  only grow, so one pass in increasing v computes all visits: a demo of n actions allows at most
  n + 1 condition checks, a bound that comes from the data. A visit at the end of the trace with the
  condition true reaches nothing, so that filling is infeasible, never silently cut.
* With `max_iterations` (profile plans2020) visits are also indexed by the iteration count and the loop
  exits silently after that many iterations, as the original's bounded loop did.

The query asserts reach[n] after the last slot: the run ends exactly where the demonstration ends.

The answer is the least fitting filling in the canonical order (backend.py): the key's terms are
declared as constants `key0, key1, ...` equal to them, and `_least` descends from z3's first model,
fixing one term at a time at its least value. Excluded fillings (`Query.exclude`) are asserted away
on their effective holes; `Z3Backend.candidates` enumerates on one solver, adding such a blocking
clause after each least filling, so its answers are the least ones in order, as the Rosette
worker's are.
"""

from __future__ import annotations

import time

import z3

from plans_py.synth.backend import PREPROCESSING, Candidates, Demo, Opening, Outcome, Query, open_with_solve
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


class _Text:
    """SMT-LIB text of one query. Building z3py terms costs a C call per node; text costs a string
    join, and z3 parses the whole query at once. Every intermediate guard gets a `define-fun` name,
    so shared subterms stay shared. Guards that are certainly true/false are Python True/False."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.count = 0

    def declare(self, name: str, sort: str) -> str:
        self.lines.append(f"(declare-const {name} {sort})")
        return name

    def define(self, expr):
        if isinstance(expr, bool) or " " not in expr:
            return expr
        self.count += 1
        name = f"g{self.count}"
        self.lines.append(f"(define-fun {name} () Bool {expr})")
        return name

    def require(self, expr) -> None:
        self.lines.append(f"(assert {'false' if expr is False else 'true' if expr is True else expr})")

    @staticmethod
    def and_(*parts):
        return _junction("and", parts, absorbing=False)

    @staticmethod
    def or_(parts):
        return _junction("or", parts, absorbing=True)

    @staticmethod
    def not_(a):
        return (not a) if isinstance(a, bool) else f"(not {a})"


class _Block:
    """Holes of one action block: a length and max_len action indices."""

    def __init__(self, text: _Text, name: str, min_len: int, max_len: int, num_actions: int) -> None:
        self.text = text
        self.max_len = max_len
        self.min_len = min_len
        self.length = text.declare(f"{name}_len", "Int")
        self.acts = [text.declare(f"{name}_a{j}", "Int") for j in range(max_len)]
        text.require(f"(and (<= {min_len} {self.length}) (<= {self.length} {max_len}))")
        for act in self.acts:
            text.require(f"(and (<= 0 {act}) (< {act} {num_actions}))")
        self.is_len = [f"(= {self.length} {j})" for j in range(max_len + 1)]

    def runs(self, demo: Demo, v: int):
        """(j, guard) for every length j this block can have when it starts at v."""
        n = len(demo.actions)
        top = min(self.max_len, n - v)
        match: list[str] = []
        for j in range(top + 1):
            if j >= self.min_len:
                yield j, self.text.and_(self.is_len[j], *match)
            if j < top:
                match.append(f"(= {self.acts[j]} {demo.actions[v + j]})")

    def step(self, reach: list, demo: Demo) -> list:
        into: list[list] = [[] for _ in reach]
        for v, r in enumerate(reach):
            if r is False:
                continue
            for j, guard in self.runs(demo, v):
                into[v + j].append(self.text.and_(r, guard))
        return [self.text.define(self.text.or_(parts)) for parts in into]

    def equals(self, actions: tuple[int, ...]) -> str:
        """"This block is exactly `actions`": its length and the holes within it (the rest are unused)."""
        holes = self.acts[: len(actions)]
        parts = [f"(= {self.length} {len(actions)})", *(f"(= {h} {a})" for h, a in zip(holes, actions, strict=True))]
        return f"(and {' '.join(parts)})"

    def key(self) -> list[tuple[str, int]]:
        """Its part of the canonical order (backend.py): the length, then each action hole, read as 0
        past the length (unused holes then never tell two fillings apart)."""
        actions = [(f"(ite (> {self.length} {j}) {a} 0)", 0) for j, a in enumerate(self.acts)]
        return [(self.length, self.min_len), *actions]

    def value(self, model: z3.ModelRef) -> tuple[int, ...]:
        length = model.eval(z3.Int(self.length, model.ctx), model_completion=True).as_long()
        return tuple(model.eval(z3.Int(a, model.ctx), model_completion=True).as_long() for a in self.acts[:length])


class _Percept:
    """A perception index hole; `holds(row)` is its value on one concrete perception vector."""

    def __init__(self, text: _Text, name: str, num_perceptions: int) -> None:
        self.text = text
        self.index = text.declare(f"{name}_p", "Int")
        text.require(f"(and (<= 0 {self.index}) (< {self.index} {num_perceptions}))")
        self._cache: dict[tuple[bool, ...], object] = {}

    def holds(self, row: tuple[bool, ...]):
        if row not in self._cache:
            true_at = [f"(= {self.index} {k})" for k, value in enumerate(row) if value]
            self._cache[row] = self.text.define(self.text.or_(true_at))
        return self._cache[row]


class _Encoder:
    def __init__(self, query: Query) -> None:
        self.query = query
        self.text = _Text()
        if query.max_iterations is not None and query.sketch.nested:
            raise ValueError(f"sketch {query.sketch.name}: nested sketches need real loop semantics "
                             f"(profile with max_iterations None), got max_iterations={query.max_iterations}")
        self.holes: list = [self.hole(slot, f"s{s}") for s, slot in enumerate(query.sketch.slots)]
        for demo in query.demos:
            self.encode_demo(demo)
        for filled in query.exclude:
            self.text.require(f"(not {self.equals(filled)})")

    def hole(self, slot: Slot, name: str):
        """The holes of one slot, declared in slot order (flat slots as they always were)."""
        a, p, text = self.query.num_actions, self.query.num_perceptions, self.text
        if isinstance(slot, Actions):
            return _Block(text, name, 0, slot.max_len, a)
        if isinstance(slot, IfSlot):
            then = _Block(text, f"{name}_then", 0, slot.branch_max, a)
            orelse = _Block(text, f"{name}_else", 0, slot.branch_max, a)
            text.require(f"(>= (+ {then.length} {orelse.length}) 1)")
            return (_Percept(text, name, p), then, orelse)
        if isinstance(slot, WhileSlot):
            negated = text.declare(f"{name}_neg", "Bool")
            body = _Block(text, f"{name}_body", 1, slot.body_max, a)
            return (_Percept(text, name, p), negated, body)
        if isinstance(slot, NestedWhileSlot):
            percept, negated = _Percept(text, name, p), text.declare(f"{name}_neg", "Bool")
            body = self.sequence(slot.body, f"{name}_b")
            self.require_statement([(slot.body, body)])
            return (percept, negated, body)
        if isinstance(slot, NestedIfSlot):
            percept = _Percept(text, name, p)
            then, orelse = self.sequence(slot.then, f"{name}_t"), self.sequence(slot.orelse, f"{name}_e")
            self.require_statement([(slot.then, then), (slot.orelse, orelse)])
            return (percept, then, orelse)
        assert isinstance(slot, RepeatSlot)
        count = text.declare(f"{name}_count", "Int")
        text.require(_Text.or_([f"(= {count} {c})" for c in slot.counts]))
        body = self.sequence(slot.body, f"{name}_b")
        self.require_statement([(slot.body, body)])
        return (count, body)

    def sequence(self, slots: tuple[Slot, ...], name: str) -> list:
        return [self.hole(slot, f"{name}{k}") for k, slot in enumerate(slots)]

    def require_statement(self, sequences: list) -> None:
        """At least one of these slot sequences is a non-empty DSL block. A control slot always is
        one statement, so only sequences of action blocks alone need the constraint."""
        if any(not isinstance(slot, Actions) for slots, _ in sequences for slot in slots):
            return
        lengths = [block.length for _, blocks in sequences for block in blocks]
        self.text.require(f"(>= (+ 0 {' '.join(lengths)}) 1)" if lengths else False)

    def equals(self, filled: FilledSketch) -> str:
        """"The holes are `filled`", on the effective holes only (see backend.py)."""
        if filled.sketch.slots != self.query.sketch.slots:
            raise ValueError(f"an excluded filling of {filled.sketch.name} does not fit {self.query.sketch.name}")
        parts: list[str] = []
        for hole, fill in zip(self.holes, filled.fills, strict=True):
            parts += _equal_parts(hole, fill)
        return f"(and {' '.join(parts)})"

    def key(self) -> list[tuple[str, int]]:
        """The canonical order's terms in order, each with its least value (backend.py, "canonical")."""
        return _key_of(self.query.sketch.slots, self.holes)

    def smt2(self) -> str:
        return "\n".join(self.text.lines)

    def encode_demo(self, demo: Demo) -> None:
        n = len(demo.actions)
        reach: list = [True] + [False] * n
        reach = self.run(self.query.sketch.slots, self.holes, reach, demo)
        # The run ends exactly where the demonstration ends.
        self.text.require(reach[n])

    def run(self, slots: tuple[Slot, ...], holes: list, reach: list, demo: Demo) -> list:
        """The reach vector after a slot sequence, from the reach vector before it."""
        for slot, hole in zip(slots, holes, strict=True):
            if isinstance(slot, Actions):
                reach = hole.step(reach, demo)
            elif isinstance(slot, IfSlot):
                reach = self.if_else(hole, reach, demo)
            elif isinstance(slot, WhileSlot):
                reach = self.loop(hole, reach, demo, self.query.max_iterations)
            elif isinstance(slot, NestedIfSlot):
                reach = self.nested_if(slot, hole, reach, demo)
            elif isinstance(slot, NestedWhileSlot):
                reach = self.nested_loop(slot, hole, reach, demo)
            else:
                reach = self.repeat(slot, hole, reach, demo)
        return reach

    def if_else(self, hole, reach: list, demo: Demo) -> list:
        percept, then, orelse = hole
        t = self.text
        holds = [percept.holds(row) for row in demo.perceptions]
        a = then.step([t.and_(r, h) for r, h in zip(reach, holds, strict=True)], demo)
        b = orelse.step([t.and_(r, t.not_(h)) for r, h in zip(reach, holds, strict=True)], demo)
        return [t.define(t.or_([x, y])) for x, y in zip(a, b, strict=True)]

    def conditions(self, percept: _Percept, negated: str, demo: Demo) -> list:
        """A while condition at every position of the trace."""
        conds = []
        for row in demo.perceptions:
            h = percept.holds(row)
            # h is False (no perception true in this row): the condition is just the negation flag.
            conds.append(negated if h is False else self.text.define(f"(xor {h} {negated})"))
        return conds

    def loop(self, hole, reach: list, demo: Demo, bound: int | None) -> list:
        percept, negated, body = hole
        t = self.text
        conds = self.conditions(percept, negated, demo)
        size = len(reach)
        exits: list[list] = [[] for _ in range(size)]

        def iterate(visit: list, v: int, target: list[list]) -> None:
            go = t.and_(visit[v], conds[v])
            if go is False:
                return
            for j, guard in body.runs(demo, v):
                target[v + j].append(t.and_(go, guard))

        if bound is None:
            visit = list(reach)
            incoming: list[list] = [[] for _ in range(size)]
            for v in range(size):
                visit[v] = t.define(t.or_([reach[v], *incoming[v]]))
                exits[v].append(t.and_(visit[v], t.not_(conds[v])))
                iterate(visit, v, incoming)
            return [t.define(t.or_(parts)) for parts in exits]
        visit = list(reach)
        for _ in range(bound):
            following: list[list] = [[] for _ in range(size)]
            for v in range(size):
                exits[v].append(t.and_(visit[v], t.not_(conds[v])))
                iterate(visit, v, following)
            visit = [t.define(t.or_(parts)) for parts in following]
        # The silent exit after `bound` iterations, whatever the condition says.
        return [t.define(t.or_([*parts, x])) for parts, x in zip(exits, visit, strict=True)]

    def nested_if(self, slot: NestedIfSlot, hole, reach: list, demo: Demo) -> list:
        percept, then, orelse = hole
        t = self.text
        holds = [percept.holds(row) for row in demo.perceptions]
        a = self.run(slot.then, then, [t.and_(r, h) for r, h in zip(reach, holds, strict=True)], demo)
        b = self.run(slot.orelse, orelse, [t.and_(r, t.not_(h)) for r, h in zip(reach, holds, strict=True)], demo)
        return [t.define(t.or_([x, y])) for x, y in zip(a, b, strict=True)]

    def nested_loop(self, slot: NestedWhileSlot, hole, reach: list, demo: Demo) -> list:
        """A while whose body is a slot sequence, with real semantics. Positions are visited in
        increasing order; from a visit at v with the condition true, the body (encoded from v alone)
        ends at some w >= v. w > v is a later visit. w = v is an iteration that emitted nothing: the
        state and so the condition are the same again, the DSL loops forever, so that path reaches
        nothing (the filling is infeasible for this demo), never a silent exit. A demo of n actions
        thus allows at most n + 1 condition checks, as in `loop`."""
        percept, negated, body = hole
        t = self.text
        conds = self.conditions(percept, negated, demo)
        size = len(reach)
        incoming: list[list] = [[] for _ in range(size)]
        exits = []
        for v in range(size):
            visit = t.define(t.or_([reach[v], *incoming[v]]))
            exits.append(t.define(t.and_(visit, t.not_(conds[v]))))
            go = t.and_(visit, conds[v])
            if go is False:
                continue
            after = self.run(slot.body, body, [x == v for x in range(size)], demo)
            for w in range(v + 1, size):  # after[v], the zero-action iteration, is dropped
                incoming[w].append(t.and_(go, after[w]))
        return exits

    def repeat(self, slot: RepeatSlot, hole, reach: list, demo: Demo) -> list:
        """REPEAT c: the body applied c times to the reach vector. The body's end depends only on where
        it starts, so a run's positions grow strictly until an iteration emits nothing (then they stay)
        or fails (then it is lost): after n + 1 iterations nothing changes any more, and a count c
        reads the vector after min(c, n + 1) iterations. The body is encoded once per start position
        (where it ends from v alone) and iterations follow these transfers: re-encoding the body for
        every iteration made the formula larger and unsat answers several times slower."""
        count, body = hole
        t = self.text
        n = len(demo.actions)
        size = len(reach)
        transfer: dict[int, list] = {}  # v -> where the body ends when it starts at v (encoded once per v)
        after = [reach]
        for _ in range(min(max(slot.counts), n + 1)):
            into: list[list] = [[] for _ in range(size)]
            for v, r in enumerate(after[-1]):
                if r is False:
                    continue
                if v not in transfer:
                    transfer[v] = self.run(slot.body, body, [x == v for x in range(size)], demo)
                for w in range(v, size):
                    into[w].append(t.and_(r, transfer[v][w]))
            after.append([t.define(t.or_(parts)) for parts in into])
        return [t.define(t.or_([t.and_(f"(= {count} {c})", after[min(c, n + 1)][w]) for c in slot.counts]))
                for w in range(len(reach))]

    def filled(self, model: z3.ModelRef) -> FilledSketch:
        fills = tuple(_value(slot, hole, model) for slot, hole in zip(self.query.sketch.slots, self.holes, strict=True))
        return FilledSketch(self.query.sketch, fills)


def _equal_parts(hole, fill: Fill) -> list[str]:
    """The conjuncts of "this slot's holes are `fill`" (flat fills as they always were)."""
    if isinstance(fill, BlockFill):
        return [hole.equals(fill.actions)]
    if isinstance(fill, IfFill):
        percept, then, orelse = hole
        return [f"(= {percept.index} {fill.percept})", then.equals(fill.then), orelse.equals(fill.orelse)]
    if isinstance(fill, WhileFill):
        percept, negated, body = hole
        return [f"(= {percept.index} {fill.percept})", negated if fill.negated else f"(not {negated})",
                body.equals(fill.body)]
    if isinstance(fill, NestedWhileFill):
        percept, negated, body = hole
        return [f"(= {percept.index} {fill.percept})", negated if fill.negated else f"(not {negated})",
                *_sequence_parts(body, fill.body)]
    if isinstance(fill, NestedIfFill):
        percept, then, orelse = hole
        return [f"(= {percept.index} {fill.percept})", *_sequence_parts(then, fill.then),
                *_sequence_parts(orelse, fill.orelse)]
    count, body = hole
    return [f"(= {count} {fill.count})", *_sequence_parts(body, fill.body)]


def _sequence_parts(holes: list, fills: tuple[Fill, ...]) -> list[str]:
    return [part for hole, fill in zip(holes, fills, strict=True) for part in _equal_parts(hole, fill)]


def _key_of(slots: tuple[Slot, ...], holes: list) -> list[tuple[str, int]]:
    """The canonical key's terms of a slot sequence: slot by slot, each slot's holes in the order of its
    fill (a perception index, a negation as 0/1, a REPEAT count, then its blocks or bodies)."""
    terms: list[tuple[str, int]] = []
    for slot, hole in zip(slots, holes, strict=True):
        if isinstance(slot, Actions):
            terms += hole.key()
        elif isinstance(slot, IfSlot):
            percept, then, orelse = hole
            terms += [(percept.index, 0), *then.key(), *orelse.key()]
        elif isinstance(slot, WhileSlot):
            percept, negated, body = hole
            terms += [(percept.index, 0), (f"(ite {negated} 1 0)", 0), *body.key()]
        elif isinstance(slot, NestedWhileSlot):
            percept, negated, body = hole
            terms += [(percept.index, 0), (f"(ite {negated} 1 0)", 0), *_key_of(slot.body, body)]
        elif isinstance(slot, NestedIfSlot):
            percept, then, orelse = hole
            terms += [(percept.index, 0), *_key_of(slot.then, then), *_key_of(slot.orelse, orelse)]
        else:
            count, body = hole
            terms += [(count, min(slot.counts)), *_key_of(slot.body, body)]
    return terms


def _int(model: z3.ModelRef, name: str) -> int:
    return model.eval(z3.Int(name, model.ctx), model_completion=True).as_long()


def _value(slot: Slot, hole, model: z3.ModelRef) -> Fill:
    """The fill of one slot in a model."""
    if isinstance(slot, Actions):
        return BlockFill(hole.value(model))
    if isinstance(slot, (IfSlot, NestedIfSlot)):
        percept, then, orelse = hole
        if isinstance(slot, IfSlot):
            return IfFill(_int(model, percept.index), then.value(model), orelse.value(model))
        return NestedIfFill(_int(model, percept.index), _values(slot.then, then, model),
                            _values(slot.orelse, orelse, model))
    if isinstance(slot, (WhileSlot, NestedWhileSlot)):
        percept, negated, body = hole
        neg = z3.is_true(model.eval(z3.Bool(negated, model.ctx), model_completion=True))
        if isinstance(slot, WhileSlot):
            return WhileFill(_int(model, percept.index), neg, body.value(model))
        return NestedWhileFill(_int(model, percept.index), neg, _values(slot.body, body, model))
    count, body = hole
    return RepeatFill(_int(model, count), _values(slot.body, body, model))


def _values(slots: tuple[Slot, ...], holes: list, model: z3.ModelRef) -> tuple[Fill, ...]:
    return tuple(_value(slot, hole, model) for slot, hole in zip(slots, holes, strict=True))


def _solver(query: Query) -> tuple[_Encoder, z3.Solver, Key]:
    """The query encoded and asserted on a solver of its own, with z3's preprocessing: `z3.Solver()` is
    incremental and skips it, which is about 10x slower on these queries (benchmarks/solver.py). A
    context of its own, dropped with the solver: nothing learnt carries over (see above). Also the
    canonical key, as constants `key{i}` equal to its terms, each with its least value."""
    encoder = _Encoder(query)
    ctx = z3.Context()
    solver = z3.Then(*PREPROCESSING, ctx=ctx).solver()
    terms = encoder.key()
    definitions = "\n".join(f"(declare-const key{i} Int)\n(assert (= key{i} {term}))"
                            for i, (term, _) in enumerate(terms))
    solver.from_string(f"{encoder.smt2()}\n{definitions}")
    return encoder, solver, [(z3.Int(f"key{i}", ctx), least) for i, (_, least) in enumerate(terms)]


def _deadline(solver: z3.Solver, deadline: float) -> bool:
    """Give the next check the time left until `deadline`; False when none is left."""
    left = deadline - time.perf_counter()
    solver.set("timeout", max(1, int(left * 1000)))
    return left > 0


def _check(solver: z3.Solver, deadline: float) -> tuple[str, str | None]:
    if not _deadline(solver, deadline):
        return "timeout", "z3: timeout"
    return _status(solver, solver.check())


Key = list[tuple[z3.ArithRef, int]]  # the canonical key's constants, each with its least value


def _least(solver: z3.Solver, key: Key, deadline: float) -> tuple[str, str | None, z3.ModelRef | None]:
    """The least model in the canonical order, from the sat check just made (backend.py): key term by
    key term, ask for a smaller value until unsat, then fix the term at its least for the terms after
    it. Every fixing and bound is popped at the end, so the solver is as before. Any check that answers
    neither sat nor unsat ends it with that outcome: a model not known to be the least is no answer."""
    model = solver.model()
    solver.push()
    try:
        for term, least in key:
            value = model.eval(term, model_completion=True).as_long()
            while value > least:
                solver.push()
                solver.add(term < value)
                status, message = _check(solver, deadline)
                if status == "sat":
                    model = solver.model()
                    value = model.eval(term, model_completion=True).as_long()
                solver.pop()
                if status == "unsat":
                    break
                if status != "sat":
                    return status, message, None
            solver.add(term == value)
    finally:
        solver.pop()
    return "sat", None, model


class Z3Backend:
    """In-process z3: no worker processes, the timeout is z3's own. `first_model=True` answers z3's
    first model instead of the least one: not an answer of the query alone, it is there so that
    benchmarks/canonical.py can measure what the canonical answer costs and changes."""

    name = "z3"

    def __init__(self, first_model: bool = False) -> None:
        self.first_model = first_model

    def solve(self, query: Query, timeout_s: float) -> Outcome:
        """The query's least filling in the canonical order; the check and the descent share `timeout_s`."""
        start = time.perf_counter()
        try:
            encoder, solver, key = _solver(query)
            status, message = _check(solver, start + timeout_s)
            model = None
            if status == "sat":
                status, message, model = ("sat", None, solver.model()) if self.first_model else _least(
                    solver, key, start + timeout_s)
            filled = encoder.filled(model) if model is not None else None
            return Outcome(status, filled, time.perf_counter() - start, message)
        except z3.Z3Exception as error:
            return Outcome("error", None, time.perf_counter() - start, f"z3: {error}")

    def candidates(self, query: Query, limit: int, timeout_s: float) -> Candidates:
        """The query's `limit` least fillings in the canonical order, from one solver: the least, then
        after a clause that blocks its effective holes the least of the rest, and so on (each filling,
        its check and descent, has the full timeout)."""
        found: list[FilledSketch] = []
        calls: list[float] = []
        status, message = "sat", None
        start = time.perf_counter()
        try:
            encoder, solver, key = _solver(query)
            while len(found) < limit:
                status, message = _check(solver, start + timeout_s)
                if status == "sat":
                    status, message, model = ("sat", None, solver.model()) if self.first_model else _least(
                        solver, key, start + timeout_s)
                calls.append(time.perf_counter() - start)
                if status != "sat":
                    break
                found.append(encoder.filled(model))
                start = time.perf_counter()
                # the solver's parser still knows the holes' declarations
                solver.from_string(f"(assert (not {encoder.equals(found[-1])}))")
        except z3.Z3Exception as error:
            calls.append(time.perf_counter() - start)
            status, message = "error", f"z3: {error}"
        complete = status == "unsat"
        return Candidates("sat" if found else status, tuple(found), complete, tuple(calls), message)

    def opening(self, query: Query, limit: int, timeout_s: float) -> Opening:
        """`solve`, then `candidates` excluding its filling: building the formula twice costs little
        in-process, and it is how the published z3 results were found."""
        return open_with_solve(self, query, limit, timeout_s)

    def describe(self) -> dict:
        described = {"backend": "z3", "z3": z3.get_version_string(), "in_process": True}
        return {**described, "first_model": True} if self.first_model else described

    def close(self) -> None:
        pass


def _status(solver: z3.Solver, answer: z3.CheckSatResult) -> tuple[str, str | None]:
    """(outcome status, message) of one check."""
    if answer == z3.sat:
        return "sat", None
    if answer == z3.unsat:
        return "unsat", None
    reason = solver.reason_unknown()
    return ("timeout" if reason in ("timeout", "canceled") else "error"), f"z3: {reason}"


def _junction(operator: str, parts, absorbing: bool):
    """`(and ...)` / `(or ...)` of SMT-LIB terms with Python booleans folded in: `absorbing` (False for
    and, True for or) decides the whole, its negation drops out, no term left gives the negation."""
    terms = []
    for part in parts:
        if part is absorbing:
            return absorbing
        if part is not (not absorbing):
            terms.append(part)
    if not terms:
        return not absorbing
    return terms[0] if len(terms) == 1 else f"({operator} {' '.join(terms)})"
