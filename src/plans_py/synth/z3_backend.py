"""The sketch semantics encoded directly with z3py, in process (no Racket needed).

Holes are z3 constants shared by every demonstration. For each demonstration the position between
two slots (how many actions were emitted so far) is an integer variable; since the trace is concrete,
each slot is encoded by a case split on its entry position v = 0..n:

* an action block of length L matches actions[v : v + L];
* an if-else reads the concrete perception vector at v and continues with one branch;
* a while loop gets one Boolean `visit_v` per trace position ("the condition is checked at v"):
  visit_v holds iff the loop is entered at v or an iteration started at v - L_body with the condition
  true. Where a visited position has the condition true the body must match there (and fit in the
  trace); where it is false the loop exits. Every iteration emits at least one action, so a demo of
  n actions allows at most n + 1 condition checks: the unrolling bound comes from the data, and a
  loop that would still run at the end of the trace makes the filling infeasible (no silent cap).
* with `max_iterations` (profile plans2020) visits are also indexed by the iteration count and the
  loop exits silently after that many iterations, as the original's bounded loop did.
"""

from __future__ import annotations

import time

import z3

from plans_py.synth.backend import Demo, Outcome, Query
from plans_py.synth.sketches import (
    Actions,
    BlockFill,
    FilledSketch,
    Fill,
    IfFill,
    IfSlot,
    WhileFill,
    WhileSlot,
)


class _Block:
    """Holes of one action block: a length and max_len action indices."""

    def __init__(self, name: str, min_len: int, max_len: int, num_actions: int, constraints: list) -> None:
        self.max_len = max_len
        self.length = z3.Int(f"{name}_len")
        self.acts = [z3.Int(f"{name}_a{j}") for j in range(max_len)]
        constraints.append(z3.And(self.length >= min_len, self.length <= max_len))
        for act in self.acts:
            constraints.append(z3.And(act >= 0, act < num_actions))

    def matches(self, demo: Demo, v: int) -> z3.BoolRef:
        """The block, started at position v, emits the demo's next actions and fits in the trace."""
        n = len(demo.actions)
        room = n - v
        parts = [self.length <= room] if room < self.max_len else []
        for j in range(min(self.max_len, room)):
            parts.append(z3.Implies(self.length > j, self.acts[j] == demo.actions[v + j]))
        return z3.And(parts) if parts else z3.BoolVal(True)

    def value(self, model: z3.ModelRef) -> tuple[int, ...]:
        length = model.eval(self.length, model_completion=True).as_long()
        return tuple(model.eval(a, model_completion=True).as_long() for a in self.acts[:length])


class _Percept:
    """A perception index hole; `holds(row)` is its value on one concrete perception vector."""

    def __init__(self, name: str, num_perceptions: int, constraints: list) -> None:
        self.index = z3.Int(f"{name}_p")
        constraints.append(z3.And(self.index >= 0, self.index < num_perceptions))
        self._cache: dict[tuple[bool, ...], z3.BoolRef] = {}

    def holds(self, row: tuple[bool, ...]) -> z3.BoolRef:
        if row not in self._cache:
            true_at = [self.index == k for k, value in enumerate(row) if value]
            self._cache[row] = z3.Or(true_at) if true_at else z3.BoolVal(False)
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
        for d, demo in enumerate(query.demos):
            self.encode_demo(d, demo)

    def encode_demo(self, d: int, demo: Demo) -> None:
        n = len(demo.actions)
        slots = self.query.sketch.slots
        positions = [z3.IntVal(0)]
        for s in range(1, len(slots)):
            pos = z3.Int(f"d{d}_pos{s}")
            self.constraints.append(z3.And(pos >= 0, pos <= n))
            positions.append(pos)
        positions.append(z3.IntVal(n))
        for s, slot in enumerate(slots):
            start, end = positions[s], positions[s + 1]
            hole = self.holes[s]
            tag = f"d{d}_s{s}"
            if isinstance(slot, Actions):
                self.block(hole, demo, start, end)
            elif isinstance(slot, IfSlot):
                self.if_else(hole, demo, start, end)
            elif self.query.max_iterations is None:
                self.loop(hole, demo, start, end, tag)
            else:
                self.bounded_loop(hole, demo, start, end, tag, self.query.max_iterations)

    def _entries(self, start, n: int) -> list[int]:
        """Possible entry positions: a concrete start needs no case split."""
        if z3.is_int_value(start):
            return [start.as_long()]
        return list(range(n + 1))

    @staticmethod
    def _at(start, v: int) -> z3.BoolRef:
        return z3.BoolVal(True) if z3.is_int_value(start) else start == v

    def block(self, block: _Block, demo: Demo, start, end) -> None:
        self.constraints.append(end == start + block.length)
        for v in self._entries(start, len(demo.actions)):
            self.constraints.append(z3.Implies(self._at(start, v), block.matches(demo, v)))

    def if_else(self, hole, demo: Demo, start, end) -> None:
        percept, then, orelse = hole
        for v in self._entries(start, len(demo.actions)):
            holds = percept.holds(demo.perceptions[v])
            self.constraints.append(z3.Implies(self._at(start, v), z3.If(
                holds,
                z3.And(end == v + then.length, then.matches(demo, v)),
                z3.And(end == v + orelse.length, orelse.matches(demo, v)),
            )))

    def _condition(self, percept: _Percept, negated, demo: Demo, v: int) -> z3.BoolRef:
        return z3.Xor(percept.holds(demo.perceptions[v]), negated)

    def loop(self, hole, demo: Demo, start, end, tag: str) -> None:
        """Real semantics: the condition is re-checked before every iteration until it is false."""
        percept, negated, body = hole
        n = len(demo.actions)
        visit = [z3.Bool(f"{tag}_visit{v}") for v in range(n + 1)]
        cond = [self._condition(percept, negated, demo, v) for v in range(n + 1)]
        for v in range(n + 1):
            came_from = [z3.And(body.length == step, visit[v - step], cond[v - step])
                         for step in range(1, min(body.max_len, v) + 1)]
            self.constraints.append(visit[v] == z3.Or(self._at(start, v), *came_from))
            self.constraints.append(z3.Implies(z3.And(visit[v], cond[v]), body.matches(demo, v)))
            if v == n:
                # The condition still holds at the end of the trace: the loop would emit more actions.
                self.constraints.append(z3.Implies(visit[v], z3.Not(cond[v])))
            self.constraints.append(z3.Implies(z3.And(visit[v], z3.Not(cond[v])), end == v))

    def bounded_loop(self, hole, demo: Demo, start, end, tag: str, max_iterations: int) -> None:
        """plans2020: at most max_iterations runs of the body, then a silent exit."""
        percept, negated, body = hole
        n = len(demo.actions)
        cond = [self._condition(percept, negated, demo, v) for v in range(n + 1)]
        visit = [[z3.Bool(f"{tag}_visit{t}_{v}") for v in range(n + 1)] for t in range(max_iterations + 1)]
        for v in range(n + 1):
            self.constraints.append(visit[0][v] == self._at(start, v))
        for t in range(max_iterations + 1):
            for v in range(n + 1):
                if t > 0:
                    came_from = [z3.And(body.length == step, visit[t - 1][v - step], cond[v - step])
                                 for step in range(1, min(body.max_len, v) + 1)]
                    self.constraints.append(visit[t][v] == z3.Or(came_from))
                if t < max_iterations:
                    self.constraints.append(z3.Implies(z3.And(visit[t][v], cond[v]), body.matches(demo, v)))
                    self.constraints.append(z3.Implies(z3.And(visit[t][v], z3.Not(cond[v])), end == v))
                else:
                    self.constraints.append(z3.Implies(visit[t][v], end == v))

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
