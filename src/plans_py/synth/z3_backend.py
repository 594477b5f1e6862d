"""The sketch semantics encoded directly with z3py, in process (no Racket needed).

The same interpreter as rosette/worker.rkt, written against z3 terms: holes are z3 constants shared by
every demonstration; a run over one concrete trace is followed as a *set of positions*, reach[v]
being a Boolean term "the run is at position v" (v actions emitted so far). Positions are concrete,
so every perception and action is read from the trace directly; guards that are certainly false are
dropped while building (Python `False`), which keeps the formula small.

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
"""

from __future__ import annotations

import time

import z3

from plans_py.synth.backend import Demo, Outcome, Query
from plans_py.synth.sketches import (
    Actions,
    BlockFill,
    Fill,
    FilledSketch,
    IfFill,
    IfSlot,
    WhileFill,
    WhileSlot,
)


def _and(*parts):
    """Conjunction that folds Python constants: False absorbs, True disappears."""
    terms = []
    for part in parts:
        if part is False:
            return False
        if part is not True:
            terms.append(part)
    if not terms:
        return True
    return terms[0] if len(terms) == 1 else z3.And(*terms)


def _or(a, b):
    if a is True or b is True:
        return True
    if a is False:
        return b
    if b is False:
        return a
    return z3.Or(a, b)


def _not(a):
    return (not a) if isinstance(a, bool) else z3.Not(a)


class _Block:
    """Holes of one action block: a length and max_len action indices."""

    def __init__(self, name: str, min_len: int, max_len: int, num_actions: int, constraints: list) -> None:
        self.max_len = max_len
        self.min_len = min_len
        self.length = z3.Int(f"{name}_len")
        self.acts = [z3.Int(f"{name}_a{j}") for j in range(max_len)]
        self.is_len = [self.length == j for j in range(max_len + 1)]
        constraints.append(z3.And(self.length >= min_len, self.length <= max_len))
        for act in self.acts:
            constraints.append(z3.And(act >= 0, act < num_actions))
        self._eq: dict[tuple[int, int], z3.BoolRef] = {}

    def act_is(self, j: int, action: int) -> z3.BoolRef:
        key = (j, action)
        if key not in self._eq:
            self._eq[key] = self.acts[j] == action
        return self._eq[key]

    def runs(self, demo: Demo, v: int):
        """(j, guard) for every length j this block can have when it starts at v."""
        n = len(demo.actions)
        match = True
        for j in range(0, min(self.max_len, n - v) + 1):
            if j >= self.min_len:
                yield j, _and(self.is_len[j], match)
            if j < min(self.max_len, n - v):
                match = _and(match, self.act_is(j, demo.actions[v + j]))

    def step(self, reach: list, demo: Demo) -> list:
        out: list = [False] * len(reach)
        for v, r in enumerate(reach):
            if r is False:
                continue
            for j, guard in self.runs(demo, v):
                out[v + j] = _or(out[v + j], _and(r, guard))
        return out

    def value(self, model: z3.ModelRef) -> tuple[int, ...]:
        length = model.eval(self.length, model_completion=True).as_long()
        return tuple(model.eval(a, model_completion=True).as_long() for a in self.acts[:length])


class _Percept:
    """A perception index hole; `holds(row)` is its value on one concrete perception vector."""

    def __init__(self, name: str, num_perceptions: int, constraints: list) -> None:
        self.index = z3.Int(f"{name}_p")
        constraints.append(z3.And(self.index >= 0, self.index < num_perceptions))
        self._cache: dict[tuple[bool, ...], object] = {}

    def holds(self, row: tuple[bool, ...]):
        if row not in self._cache:
            true_at = [self.index == k for k, value in enumerate(row) if value]
            self._cache[row] = z3.Or(true_at) if len(true_at) > 1 else (true_at[0] if true_at else False)
        return self._cache[row]


class _Encoder:
    def __init__(self, query: Query) -> None:
        self.query = query
        self.constraints: list = []
        self.holes: list = []
        a, p = query.num_actions, query.num_perceptions
        for s, slot in enumerate(query.sketch.slots):
            name = f"s{s}"
            if isinstance(slot, Actions):
                self.holes.append(_Block(name, 0, slot.max_len, a, self.constraints))
            elif isinstance(slot, IfSlot):
                then = _Block(f"{name}_then", 0, slot.branch_max, a, self.constraints)
                orelse = _Block(f"{name}_else", 0, slot.branch_max, a, self.constraints)
                self.constraints.append(then.length + orelse.length >= 1)
                self.holes.append((_Percept(name, p, self.constraints), then, orelse))
            else:
                negated = z3.Bool(f"{name}_neg")
                body = _Block(f"{name}_body", 1, slot.body_max, a, self.constraints)
                self.holes.append((_Percept(name, p, self.constraints), negated, body))
        for demo in query.demos:
            self.encode_demo(demo)

    def encode_demo(self, demo: Demo) -> None:
        n = len(demo.actions)
        reach: list = [True] + [False] * n
        for slot, hole in zip(self.query.sketch.slots, self.holes, strict=True):
            if isinstance(slot, Actions):
                reach = hole.step(reach, demo)
            elif isinstance(slot, IfSlot):
                reach = self.if_else(hole, reach, demo)
            else:
                reach = self.loop(hole, reach, demo, self.query.max_iterations)
        if reach[n] is False:
            self.constraints.append(z3.BoolVal(False))
        elif reach[n] is not True:
            self.constraints.append(reach[n])

    def if_else(self, hole, reach: list, demo: Demo) -> list:
        percept, then, orelse = hole
        holds = [percept.holds(row) for row in demo.perceptions]
        a = then.step([_and(r, h) for r, h in zip(reach, holds, strict=True)], demo)
        b = orelse.step([_and(r, _not(h)) for r, h in zip(reach, holds, strict=True)], demo)
        return [_or(x, y) for x, y in zip(a, b, strict=True)]

    def loop(self, hole, reach: list, demo: Demo, bound: int | None) -> list:
        percept, negated, body = hole
        conds = []
        for row in demo.perceptions:
            h = percept.holds(row)
            # h is False (no perception true in this row): the condition is just the negation flag.
            conds.append(negated if h is False else z3.Xor(h, negated))
        out: list = [False] * len(reach)

        def iterate(visit: list, v: int, target: list) -> None:
            go = _and(visit[v], conds[v])
            if go is False:
                return
            for j, guard in body.runs(demo, v):
                target[v + j] = _or(target[v + j], _and(go, guard))

        if bound is None:
            visit = list(reach)
            for v in range(len(reach)):
                out[v] = _or(out[v], _and(visit[v], _not(conds[v])))
                iterate(visit, v, visit)
            return out
        visit = list(reach)
        for _ in range(bound):
            following: list = [False] * len(reach)
            for v in range(len(reach)):
                out[v] = _or(out[v], _and(visit[v], _not(conds[v])))
                iterate(visit, v, following)
            visit = following
        # The silent exit after `bound` iterations, whatever the condition says.
        return [_or(o, x) for o, x in zip(out, visit, strict=True)]

    def filled(self, model: z3.ModelRef) -> FilledSketch:
        fills: list[Fill] = []
        for slot, hole in zip(self.query.sketch.slots, self.holes, strict=True):
            if isinstance(slot, Actions):
                fills.append(BlockFill(hole.value(model)))
            elif isinstance(slot, IfSlot):
                percept, then, orelse = hole
                index = model.eval(percept.index, model_completion=True).as_long()
                fills.append(IfFill(index, then.value(model), orelse.value(model)))
            else:
                assert isinstance(slot, WhileSlot)
                percept, negated, body = hole
                index = model.eval(percept.index, model_completion=True).as_long()
                neg = z3.is_true(model.eval(negated, model_completion=True))
                fills.append(WhileFill(index, neg, body.value(model)))
        return FilledSketch(self.query.sketch, tuple(fills))


class Z3Backend:
    """In-process z3: no worker processes, the timeout is z3's own."""

    name = "z3"

    def solve(self, query: Query, timeout_s: float) -> Outcome:
        start = time.perf_counter()
        try:
            encoder = _Encoder(query)
            solver = z3.Solver()
            solver.set("timeout", max(1, int(timeout_s * 1000)))
            solver.add(*encoder.constraints)
            answer = solver.check()
            if answer == z3.sat:
                filled = encoder.filled(solver.model())
                return Outcome("sat", filled, time.perf_counter() - start)
            if answer == z3.unsat:
                return Outcome("unsat", None, time.perf_counter() - start)
            reason = solver.reason_unknown()
            status = "timeout" if reason in ("timeout", "canceled") else "error"
            return Outcome(status, None, time.perf_counter() - start, f"z3: {reason}")
        except z3.Z3Exception as error:
            return Outcome("error", None, time.perf_counter() - start, f"z3: {error}")

    def describe(self) -> dict:
        return {"backend": "z3", "z3": z3.get_version_string(), "in_process": True}

    def close(self) -> None:
        pass
