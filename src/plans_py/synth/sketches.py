"""Sketches, the cost ladders and the search profiles: the one module that holds them.

A sketch is a program shape: a sequence of slots, each an action block of 0..N actions or one
control-flow statement (an if-else on a positive perception, or a while on a possibly negated
perception) whose bodies are action blocks (the paper's sketches) or, in the nested slots, slot
sequences again (a while, an if or a REPEAT holding control flow). Its cost is the number of
control statements (paper Sec. 4.2: if/while slots; a nested slot counts with what it holds). The
solver tries the sketches of a ladder in order and keeps the first that is satisfiable, so the ladder
order realises both the cost ordering and the paper's heuristics (appendix B): Karel prefers while
over if and the fewest actions before the loop, ViZDoom prefers if.

The paper's two profiles (docs/synthesizer.md):

* `paper` - the ladders and block bounds of the original sketch files (PLANS' `solver.py`,
  `Solver.solve`, for the order; `rosette/karel_synthax/*.rkt` and `rosette/vizdoom_synthax/*.rkt`
  for the bounds; docs/synthesizer.md, "Cost and ladders"), with the DSL's real loop semantics: the
  condition is re-checked before every iteration and the loop runs until it is false. Karel bodies
  are at most 10 actions (the Karel constructs file, `rosette/karel_synthax/constructs.rkt`).
* `plans2020` - the bounds the original code actually ran with (PLANS' `rosette_query_generator.py`
  includes `rosette/vizdoom_synthax/constructs.rkt` for both environments; docs/synthesizer.md,
  "Profiles"): if branches and loop bodies of at most 3 actions and at most 4 loop iterations,
  after which the loop exits silently even if its condition holds.

A third profile, `plans-py`, goes beyond the paper (docs/synthesizer.md, "Program choice" and "Nested
sketches"): the same ladders and semantics as `paper`, but at the first satisfiable ladder step it
asks for several distinct programs (`candidates`), also from the later steps up to `extra_cost` more
if/while, and lets `plans solve --choose` pick among them; where the whole paper ladder is unsat it goes
on with the nested ladder (`nested_ladder`, its `fallback`): the flat combinations the paper ladders
lack, one level of nesting, and for Karel three control statements.

Every profile requires a loop body of at least one action and an if with at least one non-empty
branch: the DSL has no empty block, and such statements would be no-ops anyway.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Union

from plans_py.dsl.ast import Action, If, IfElse, Not, Percept, Program, Repeat, Stmt, While, base_percept
from plans_py.dsl.vocab import Vocabulary, vocabulary
from plans_py.tunables import value


@dataclass(frozen=True)
class Actions:
    """An action block: 0..max_len actions."""

    max_len: int


@dataclass(frozen=True)
class IfSlot:
    """`if p then T else E` with a positive perception p and branches of 0..branch_max actions."""

    branch_max: int


@dataclass(frozen=True)
class WhileSlot:
    """`while [not] p: body` with a body of 1..body_max actions."""

    body_max: int


@dataclass(frozen=True)
class NestedWhileSlot:
    """`while [not] p: body` whose body is a sequence of slots (control flow inside the loop)."""

    body: tuple[Slot, ...]


@dataclass(frozen=True)
class NestedIfSlot:
    """`if p then T else E` with a positive perception p whose branches are sequences of slots."""

    then: tuple[Slot, ...]
    orelse: tuple[Slot, ...]


@dataclass(frozen=True)
class RepeatSlot:
    """`REPEAT c: body`, a count hole over `counts` and a body that is a sequence of slots.

    A REPEAT of plain actions needs no slot (it is an action block); this one holds control flow."""

    counts: tuple[int, ...]
    body: tuple[Slot, ...]

    def __post_init__(self) -> None:
        if not self.counts or any(c < 1 for c in self.counts):
            raise ValueError(f"a REPEAT slot needs positive counts, got {self.counts!r}")


Slot = Union[Actions, IfSlot, WhileSlot, NestedWhileSlot, NestedIfSlot, RepeatSlot]
NESTED_SLOTS = (NestedWhileSlot, NestedIfSlot, RepeatSlot)


def slot_cost(slot: Slot) -> int:
    """The control statements of a slot (if, while, and a REPEAT slot, which holds control flow), nested
    ones included. A REPEAT of plain actions is part of an action block and costs nothing, so every
    sketch of the paper ladders keeps its branching count."""
    if isinstance(slot, Actions):
        return 0
    if isinstance(slot, NestedWhileSlot):
        return 1 + sum(map(slot_cost, slot.body))
    if isinstance(slot, NestedIfSlot):
        return 1 + sum(map(slot_cost, slot.then)) + sum(map(slot_cost, slot.orelse))
    if isinstance(slot, RepeatSlot):
        return 1 + sum(map(slot_cost, slot.body))
    return 1


def slot_nested(slot: Slot) -> bool:
    """Whether a slot holds a slot sequence (the nested sketch language, real loop semantics only)."""
    return isinstance(slot, NESTED_SLOTS)


@dataclass(frozen=True)
class Sketch:
    name: str
    slots: tuple[Slot, ...]

    @property
    def cost(self) -> int:
        """The paper's cost, the number of if/while statements, nested ones and REPEAT slots included."""
        return sum(map(slot_cost, self.slots))

    @property
    def nested(self) -> bool:
        return any(map(slot_nested, self.slots))


@dataclass(frozen=True)
class Profile:
    name: str
    ladders: dict[str, tuple[Sketch, ...]]
    # None: the DSL's real loop semantics. An int: the original's bounded loop, which runs the body
    # at most this many times and then exits silently.
    max_iterations: int | None
    # Whether every returned program is re-checked with the dsl interpreter. Only meaningful with
    # real loop semantics: a plans2020 program may rely on the silent exit.
    verify_with_dsl: bool
    # Distinct programs asked for at the first satisfiable ladder step (1: the first model, as the
    # paper), and `extra_candidates` more from every later step whose cost is at most `extra_cost`
    # above that step's.
    candidates: int = 1
    extra_cost: int = 0
    extra_candidates: int = 0
    # Programs asked for, beyond those found, from the widest sketch of every shape found (the last
    # step of that shape in the part: the Karel one-loop family's `0_if_1_while_length_20`), whose
    # looser block bounds hold programs the first satisfiable step of the shape cannot write, such as
    # a loop after a longer prefix. 0: not asked.
    widest_candidates: int = 0
    # The weight of the generator's log-likelihood against the prior's log-probability in `--choose
    # posterior` and `bayes` (plans_py.synth.choice): 1 is Bayes' rule; below 1 tempers the likelihood,
    # whose -k log q grows with the k seen demos while the prior's errors do not shrink.
    likelihood_weight: float = 1.0
    # `--choose bayes`: its own likelihood weight, and the accuracies whose expected sum it maximises
    # (plans_py.synth.choice.METRICS).
    bayes_likelihood_weight: float = 1.0
    bayes_metrics: tuple[str, ...] = ("execution", "program", "sequence")
    # Sketches tried, in their order, only after every step of `ladders` is unsat (or timed out) on a
    # filter step: plans-py's nested ladder. They come last in `ladder(env)`; candidates are collected
    # within the part (`part(env, step)`) of the first satisfiable step, never across the two.
    fallback: dict[str, tuple[Sketch, ...]] = field(default_factory=dict)

    def ladder(self, env: str) -> tuple[Sketch, ...]:
        """Every sketch in the order tried: the ladder, then the fallback."""
        return self._ladder(env) + self.fallback.get(env, ())

    def parts(self, env: str) -> tuple[range, ...]:
        """The steps of `ladder(env)` split into its parts, in order: the ladder's, then the fallback's
        (only where the profile has one for `env`)."""
        size = len(self._ladder(env))
        fallback = len(self.fallback.get(env, ()))
        return (range(size), range(size, size + fallback)) if fallback else (range(size),)

    def part(self, env: str, step: int) -> range:
        """The steps of `ladder(env)` in the same part as `step`: the ladder's, or the fallback's."""
        return next(part for part in self.parts(env) if step in part)

    def _ladder(self, env: str) -> tuple[Sketch, ...]:
        try:
            return self.ladders[env]
        except KeyError:
            raise ValueError(
                f"profile {self.name!r} has no ladder for environment {env!r}; expected one of: "
                f"{', '.join(sorted(self.ladders))}"
            ) from None


def karel_ladder(body_max: int) -> tuple[Sketch, ...]:
    """The Karel order of PLANS' `solver.py` (`Solver.solve`, default heuristics) with the block bounds
    of its `rosette/karel_synthax/` sketch files."""
    loop = WhileSlot(body_max)
    return (
        Sketch("0_if_0_while", (Actions(20),)),
        *(Sketch(f"0_if_1_while_length_{n}", (Actions(n), loop, Actions(20 - n))) for n in range(8)),
        Sketch("0_if_1_while_length_20", (Actions(20), loop, Actions(12))),
        Sketch("1_if_0_while", (Actions(20), IfSlot(body_max), Actions(20))),
        Sketch("0_if_2_while", (Actions(10), loop, Actions(10), loop, Actions(10))),
    )


def vizdoom_ladder(body_max: int = 3) -> tuple[Sketch, ...]:
    """The ViZDoom order of PLANS' `solver.py` (`Solver.solve`, "prefer if") with the block bounds of
    its `rosette/vizdoom_synthax/` sketch files."""
    block = Actions(3)
    return (
        Sketch("0_if_0_while", (block,)),
        Sketch("1_if_0_while", (block, IfSlot(body_max), block)),
        Sketch("0_if_1_while", (block, WhileSlot(body_max), block)),
        Sketch("2_if_0_while", (block, IfSlot(body_max), block, IfSlot(body_max), block)),
    )


@dataclass(frozen=True)
class NestedBounds:
    """The action bounds of one environment's nested ladder and the cost it stops at (docs/synthesizer.md,
    "Nested sketches")."""

    outer: int  # a top-level block of a cost-2 sketch
    branch: int  # an if branch / while body of a flat cost-2 sketch
    inner: int  # a block inside a nested slot's body
    inner_branch: int  # an if branch / while body inside a nested slot's body
    triple: int  # a top-level block of a cost-3 sketch
    triple_branch: int  # a flat if branch / while body of a cost-3 sketch
    max_cost: int  # the most control statements a sketch of the ladder holds


# The bounds and where they were chosen are recorded in plans_py.tunables (docs/synthesizer.md, "Nested
# sketches", gives the reasons): Karel's cover the ground truth that the paper ladder lacks and are kept
# tight, ViZDoom's are its paper bounds and its ladder stops at cost 2.
NESTED_BOUNDS = {
    env: NestedBounds(**value(f"search.nested_bounds.{env}"), max_cost=value(f"search.nested_max_cost.{env}"))
    for env in ("karel", "vizdoom")
}


def nested_ladder(env: str) -> tuple[Sketch, ...]:
    """The sketches `plans-py` tries after the paper ladder is unsat (its `fallback`), in cost order.

    The cost rule (`Sketch.cost`): a sketch costs its number of control statements, if, while and
    REPEAT slots (a REPEAT that holds control flow), wherever they stand; nesting itself costs nothing,
    so a while holding an if costs 2, as an if after a while does. A REPEAT of actions alone is part of
    an action block and costs nothing, which keeps every paper sketch at its paper cost (at most 2), so
    the ladder starts at cost 2 with what the paper ladders lack:

    * cost 2, flat: the pairs missing from the paper ladder (Karel: while + if, if + while, if + if;
      ViZDoom: if + while, while + if, while + while);
    * cost 2, one level of nesting: a while holding a while or an if, an if whose then or else branch
      holds one, a REPEAT holding one (each body: block, statement, block);
    * cost 3 (Karel only): the eight flat triples, a while holding a statement before or after a flat
      while, and a while holding two statements (two whiles, or a while and an if in either order).

    Within a cost flat comes before nested and REPEAT last, and Karel tries while before if, ViZDoom if
    before while, as their paper ladders do.
    """
    if env not in NESTED_BOUNDS:
        raise ValueError(f"no nested ladder for environment {env!r}; expected one of: {', '.join(NESTED_BOUNDS)}")
    bounds = NESTED_BOUNDS[env]
    counts = tuple(c for c in vocabulary(env).repeat_counts if c >= 2)  # REPEAT 0 and 1 are no loop at all
    top, inner, triple = Actions(bounds.outer), Actions(bounds.inner), Actions(bounds.triple)
    flat = {"W": WhileSlot(bounds.branch), "I": IfSlot(bounds.branch)}
    in_body = {"W": WhileSlot(bounds.inner_branch), "I": IfSlot(bounds.inner_branch)}
    in_triple = {"W": WhileSlot(bounds.triple_branch), "I": IfSlot(bounds.triple_branch)}
    word = {"W": "while", "I": "if"}
    first, second = ("W", "I") if env == "karel" else ("I", "W")
    doubled = "I" if env == "karel" else "W"  # the paper ladder has the other kind twice

    def body(*kinds: str) -> tuple[Slot, ...]:
        """block, statement, block, ...: a nested slot's body holding flat statements of these kinds."""
        slots: list[Slot] = [inner]
        for kind in kinds:
            slots += [in_body[kind], inner]
        return tuple(slots)

    out = [Sketch(f"{word[x]}_{word[y]}", (top, flat[x], top, flat[y], top))
           for x, y in ((first, second), (second, first), (doubled, doubled))]
    out += [Sketch(f"while{{{word[x]}}}", (top, NestedWhileSlot(body(x)), top)) for x in (first, second)]
    for x in (first, second):
        out.append(Sketch(f"if{{{word[x]}}}", (top, NestedIfSlot(body(x), (inner,)), top)))
        out.append(Sketch(f"if{{}}else{{{word[x]}}}", (top, NestedIfSlot((inner,), body(x)), top)))
    out += [Sketch(f"repeat{{{word[x]}}}", (top, RepeatSlot(counts, body(x)), top)) for x in (first, second)]
    if bounds.max_cost < 3:
        return tuple(out)
    # the triples: fewer statements of the second kind first, then the later it stands the earlier
    triples = itertools.product((first, second), repeat=3)
    for kinds in sorted(triples, key=lambda ks: (ks.count(second), [k == second for k in ks])):
        slots: list[Slot] = [triple]
        for kind in kinds:
            slots += [in_triple[kind], triple]
        out.append(Sketch("_".join(word[k] for k in kinds), tuple(slots)))
    for x in (first, second):
        nested = NestedWhileSlot(body(x))
        out.append(Sketch(f"while{{{word[x]}}}_while", (triple, nested, triple, in_triple["W"], triple)))
        out.append(Sketch(f"while_while{{{word[x]}}}", (triple, in_triple["W"], triple, nested, triple)))
    for x, y in ((first, first), (first, second), (second, first)):
        out.append(Sketch(f"while{{{word[x]}_{word[y]}}}", (triple, NestedWhileSlot(body(x, y)), triple)))
    return tuple(out)


PAPER_KAREL_BODY_MAX = 10  # karel_synthax/constructs.rkt: B = 10
PLANS2020_BODY_MAX = 3  # vizdoom_synthax/constructs.rkt, included for both environments: B = 3
PLANS2020_MAX_ITERATIONS = 4  # L = 3: the body runs at most L + 1 times
# The plans-py profile's settings, each read from its record (plans_py.tunables: the value, the split it
# was chosen on and the command that chose it). The names stay for the code and tests that import them.
PLANS_PY_CANDIDATES = value("search.candidates")
PLANS_PY_EXTRA_COST = value("search.extra_cost")
PLANS_PY_EXTRA_CANDIDATES = value("search.extra_candidates")
PLANS_PY_WIDEST_CANDIDATES = value("search.widest_candidates")
PLANS_PY_LIKELIHOOD_WEIGHT = value("choose.likelihood_weight")
PLANS_PY_BAYES_LIKELIHOOD_WEIGHT = value("choose.bayes.likelihood_weight")
PLANS_PY_BAYES_METRICS = value("choose.bayes.metrics")

PROFILES: dict[str, Profile] = {
    "paper": Profile(
        "paper", {"karel": karel_ladder(PAPER_KAREL_BODY_MAX), "vizdoom": vizdoom_ladder(3)},
        max_iterations=None, verify_with_dsl=True,
    ),
    "plans2020": Profile(
        "plans2020",
        {"karel": karel_ladder(PLANS2020_BODY_MAX), "vizdoom": vizdoom_ladder(PLANS2020_BODY_MAX)},
        max_iterations=PLANS2020_MAX_ITERATIONS, verify_with_dsl=False,
    ),
    "plans-py": Profile(
        "plans-py", {"karel": karel_ladder(PAPER_KAREL_BODY_MAX), "vizdoom": vizdoom_ladder(3)},
        max_iterations=None, verify_with_dsl=True, candidates=PLANS_PY_CANDIDATES, extra_cost=PLANS_PY_EXTRA_COST,
        extra_candidates=PLANS_PY_EXTRA_CANDIDATES, widest_candidates=PLANS_PY_WIDEST_CANDIDATES,
        likelihood_weight=PLANS_PY_LIKELIHOOD_WEIGHT, bayes_likelihood_weight=PLANS_PY_BAYES_LIKELIHOOD_WEIGHT,
        bayes_metrics=PLANS_PY_BAYES_METRICS,
        fallback={env: nested_ladder(env) for env in NESTED_BOUNDS},
    ),
}


def profile(name: str) -> Profile:
    try:
        return PROFILES[name]
    except KeyError:
        raise ValueError(f"unknown profile {name!r}; expected one of: {', '.join(PROFILES)}") from None


# -- filled sketches: the solver's answer ---------------------------------------------------------------


@dataclass(frozen=True)
class BlockFill:
    actions: tuple[int, ...]


@dataclass(frozen=True)
class IfFill:
    percept: int
    then: tuple[int, ...]
    orelse: tuple[int, ...]


@dataclass(frozen=True)
class WhileFill:
    percept: int
    negated: bool
    body: tuple[int, ...]


@dataclass(frozen=True)
class NestedWhileFill:
    """The filling of a NestedWhileSlot: its condition and one fill per body slot."""

    percept: int
    negated: bool
    body: tuple[Fill, ...]


@dataclass(frozen=True)
class NestedIfFill:
    """The filling of a NestedIfSlot: its positive perception and one fill per slot of each branch."""

    percept: int
    then: tuple[Fill, ...]
    orelse: tuple[Fill, ...]


@dataclass(frozen=True)
class RepeatFill:
    """The filling of a RepeatSlot: its count and one fill per body slot."""

    count: int
    body: tuple[Fill, ...]


Fill = Union[BlockFill, IfFill, WhileFill, NestedWhileFill, NestedIfFill, RepeatFill]


def _has_statement(fills: tuple[Fill, ...]) -> bool:
    """Whether a filled slot sequence is a non-empty DSL block: a control statement or an action."""
    return any(not isinstance(fill, BlockFill) or fill.actions for fill in fills)


def _fits_all(slots: tuple[Slot, ...], fills: tuple[Fill, ...]) -> bool:
    return len(slots) == len(fills) and all(map(fits, slots, fills))


def fits(slot: Slot, fill: Fill) -> bool:
    """Whether `fill` is a filling of `slot`: the right kind, within every bound, no empty DSL block."""
    if isinstance(slot, Actions):
        return isinstance(fill, BlockFill) and len(fill.actions) <= slot.max_len
    if isinstance(slot, IfSlot):
        return (isinstance(fill, IfFill) and len(fill.then) <= slot.branch_max
                and len(fill.orelse) <= slot.branch_max and bool(fill.then or fill.orelse))
    if isinstance(slot, WhileSlot):
        return isinstance(fill, WhileFill) and 1 <= len(fill.body) <= slot.body_max
    if isinstance(slot, NestedWhileSlot):
        return isinstance(fill, NestedWhileFill) and _fits_all(slot.body, fill.body) and _has_statement(fill.body)
    if isinstance(slot, NestedIfSlot):
        return (isinstance(fill, NestedIfFill) and _fits_all(slot.then, fill.then)
                and _fits_all(slot.orelse, fill.orelse) and (_has_statement(fill.then) or _has_statement(fill.orelse)))
    return (isinstance(slot, RepeatSlot) and isinstance(fill, RepeatFill) and fill.count in slot.counts
            and _fits_all(slot.body, fill.body) and _has_statement(fill.body))


@dataclass(frozen=True)
class FilledSketch:
    sketch: Sketch
    fills: tuple[Fill, ...]

    def __post_init__(self) -> None:
        if len(self.fills) != len(self.sketch.slots):
            raise ValueError(f"sketch {self.sketch.name}: {len(self.sketch.slots)} slots, {len(self.fills)} fills")
        for slot, fill in zip(self.sketch.slots, self.fills, strict=True):
            if not fits(slot, fill):
                raise ValueError(f"sketch {self.sketch.name}: fill {fill!r} does not fit slot {slot!r}")


def hoist_common_suffix(filled: FilledSketch) -> FilledSketch:
    """Move actions that end both branches of an if into the block after it, where that block has room.

    The solver returns any model of a sketch (no minimality inside a sketch: the original, too, took
    whatever model z3 returned), and it often duplicates a trailing action into both branches.
    Hoisting is exact: the program emits the same actions on every trace, so consistency is unchanged;
    it only gives the shorter program. Inside nested slots it applies to each slot sequence alike.
    """
    return FilledSketch(filled.sketch, _hoist(filled.sketch.slots, filled.fills))


def _hoist(slots: tuple[Slot, ...], fills_in: tuple[Fill, ...]) -> tuple[Fill, ...]:
    fills = [_hoist_inside(slot, fill) for slot, fill in zip(slots, fills_in, strict=True)]
    for i in range(len(slots)):
        fill = fills[i]
        if not isinstance(fill, IfFill) or i + 1 >= len(slots) or not isinstance(slots[i + 1], Actions):
            continue
        then, orelse, after = fill.then, fill.orelse, fills[i + 1].actions
        while (then and orelse and then[-1] == orelse[-1] and len(then) + len(orelse) > 2
               and len(after) < slots[i + 1].max_len):
            after = (then[-1], *after)
            then, orelse = then[:-1], orelse[:-1]
        fills[i] = IfFill(fill.percept, then, orelse)
        fills[i + 1] = BlockFill(after)
    return tuple(fills)


def _hoist_inside(slot: Slot, fill: Fill) -> Fill:
    """The fill with the slot sequences it holds hoisted (flat fills hold none)."""
    if isinstance(slot, NestedWhileSlot):
        return NestedWhileFill(fill.percept, fill.negated, _hoist(slot.body, fill.body))
    if isinstance(slot, NestedIfSlot):
        return NestedIfFill(fill.percept, _hoist(slot.then, fill.then), _hoist(slot.orelse, fill.orelse))
    if isinstance(slot, RepeatSlot):
        return RepeatFill(fill.count, _hoist(slot.body, fill.body))
    return fill


def to_program(filled: FilledSketch, vocab: Vocabulary) -> Program:
    """The DSL program of a filled sketch (an if with an empty then-branch becomes `IF not p`)."""
    body = _statements(filled.fills, vocab)
    if not body:
        raise ValueError(f"sketch {filled.sketch.name}: the filled program is empty (every demo has 0 actions)")
    return Program(tuple(body))


def _statements(fills: tuple[Fill, ...], vocab: Vocabulary) -> tuple[Stmt, ...]:
    """The DSL statements of a filled slot sequence (blocks of actions are spliced in)."""

    def acts(indices: tuple[int, ...]) -> tuple[Stmt, ...]:
        return tuple(Action(vocab.actions[i]) for i in indices)

    def branching(cond: Percept, then: tuple[Stmt, ...], orelse: tuple[Stmt, ...]) -> Stmt:
        if not orelse:
            return If(cond, then)
        if not then:
            return If(Not(cond), orelse)
        return IfElse(cond, then, orelse)

    body: list[Stmt] = []
    for fill in fills:
        if isinstance(fill, BlockFill):
            body += acts(fill.actions)
        elif isinstance(fill, RepeatFill):
            body.append(Repeat(fill.count, _statements(fill.body, vocab)))
        elif isinstance(fill, IfFill):
            body.append(branching(Percept(vocab.perception_names[fill.percept]), acts(fill.then), acts(fill.orelse)))
        elif isinstance(fill, NestedIfFill):
            body.append(branching(Percept(vocab.perception_names[fill.percept]), _statements(fill.then, vocab),
                                  _statements(fill.orelse, vocab)))
        else:
            cond = Percept(vocab.perception_names[fill.percept])
            inner = acts(fill.body) if isinstance(fill, WhileFill) else _statements(fill.body, vocab)
            body.append(While(Not(cond) if fill.negated else cond, inner))
    return tuple(body)


class _Stuck(Exception):
    """A run that reads past the trace, emits too many actions or loops forever (run_filled: None)."""


def run_filled(filled: FilledSketch, perceptions, max_iterations: int | None, limit: int) -> tuple[int, ...] | None:
    """The actions a filled sketch emits on a perception trace, in the sketch semantics of a profile.

    Returns None when the run reads past the trace, emits more than `limit` actions, or (a nested
    while whose body emitted no action while its condition holds) loops forever. This is the reference
    the backends are tested against. Nested sketches have real loop semantics only (`max_iterations`
    must be None for them).
    """
    if max_iterations is not None and filled.sketch.nested:
        raise ValueError(f"sketch {filled.sketch.name}: nested sketches need real loop semantics, "
                         f"not max_iterations={max_iterations}")
    out: list[int] = []

    def sense(percept: int) -> bool:
        pos = len(out)
        if pos >= len(perceptions):
            raise _Stuck
        return bool(perceptions[pos][percept])

    def emit(actions: tuple[int, ...]) -> None:
        out.extend(actions)
        if len(out) > limit:
            raise _Stuck

    def run(fills: tuple[Fill, ...]) -> None:
        for fill in fills:
            if isinstance(fill, BlockFill):
                emit(fill.actions)
            elif isinstance(fill, IfFill):
                emit(fill.then if sense(fill.percept) else fill.orelse)
            elif isinstance(fill, NestedIfFill):
                run(fill.then if sense(fill.percept) else fill.orelse)
            elif isinstance(fill, RepeatFill):
                for _ in range(fill.count):
                    run(fill.body)
            elif isinstance(fill, WhileFill):
                iterations = 0
                while sense(fill.percept) != fill.negated:
                    if max_iterations is not None and iterations >= max_iterations:
                        break
                    emit(fill.body)
                    iterations += 1
            else:
                while sense(fill.percept) != fill.negated:
                    before = len(out)
                    run(fill.body)
                    if len(out) == before:  # the same state again: the condition holds forever
                        raise _Stuck

    try:
        run(filled.fills)
    except _Stuck:
        return None
    return tuple(out)


# -- is a program in the search space? ------------------------------------------------------------------


def _normalise(block: tuple[Stmt, ...]) -> tuple[Stmt, ...]:
    """A block with REPEATs of plain actions unrolled, and REPEAT 0 (a no-op) and REPEAT 1 (its body)
    removed; a REPEAT of 2 or more that holds control flow stays (only a RepeatSlot matches it)."""
    out: list[Stmt] = []
    for stmt in block:
        if isinstance(stmt, Repeat):
            inner = _normalise(stmt.body)
            if stmt.count <= 1 or all(isinstance(s, Action) for s in inner):
                out += inner * stmt.count
            else:
                out.append(Repeat(stmt.count, inner))
        else:
            out.append(stmt)
    return tuple(out)


def _action_body(block: tuple[Stmt, ...], vocab: Vocabulary) -> tuple[int, ...] | None:
    flat = _normalise(block)
    if not all(isinstance(s, Action) for s in flat):
        return None
    return tuple(vocab.action_index[s.name] for s in flat)


def fill_for(program: Program, sketch: Sketch, vocab: Vocabulary) -> FilledSketch | None:
    """The filling of `sketch` that is `program` itself (REPEATs of actions unrolled), or None."""
    fills = _match(_normalise(program.body), sketch.slots, vocab)
    if fills is None:
        return None
    try:
        return FilledSketch(sketch, fills)
    except ValueError:
        return None


def _match(stmts: tuple[Stmt, ...], slots: tuple[Slot, ...], vocab: Vocabulary) -> tuple[Fill, ...] | None:
    """Fills of `slots` that spell exactly `stmts` (normalised), or None. An action block takes a run
    of leading actions (the longest that lets the rest match), a control slot one statement."""
    if not slots:
        return () if not stmts else None
    slot, rest = slots[0], slots[1:]
    if isinstance(slot, Actions):
        run = 0
        while run < len(stmts) and isinstance(stmts[run], Action):
            run += 1
        for length in range(min(run, slot.max_len), -1, -1):
            tail = _match(stmts[length:], rest, vocab)
            if tail is not None:
                return (BlockFill(tuple(vocab.action_index[s.name] for s in stmts[:length])), *tail)
        return None
    if not stmts:
        return None
    fill = _control_fill(stmts[0], slot, vocab)
    tail = None if fill is None else _match(stmts[1:], rest, vocab)
    return None if tail is None else (fill, *tail)


def _branches(stmt: If | IfElse) -> tuple[str, tuple[Stmt, ...], tuple[Stmt, ...]]:
    """(perception, then, else) of an if with a positive condition: a negated one swaps the branches."""
    name, negated = base_percept(stmt.cond)
    then, orelse = (stmt.body, ()) if isinstance(stmt, If) else (stmt.then, stmt.orelse)
    return (name, orelse, then) if negated else (name, then, orelse)


def _control_fill(stmt: Stmt, slot: Slot, vocab: Vocabulary) -> Fill | None:
    if isinstance(slot, WhileSlot) and isinstance(stmt, While):
        body = _action_body(stmt.body, vocab)
        name, negated = base_percept(stmt.cond)
        if body is None or not 1 <= len(body) <= slot.body_max:
            return None
        return WhileFill(vocab.perception_index[name], negated, body)
    if isinstance(slot, IfSlot) and isinstance(stmt, (If, IfElse)):
        name, then_stmts, orelse_stmts = _branches(stmt)
        then, orelse = _action_body(then_stmts, vocab), _action_body(orelse_stmts, vocab)
        if then is None or orelse is None:
            return None
        if len(then) > slot.branch_max or len(orelse) > slot.branch_max:
            return None
        return IfFill(vocab.perception_index[name], then, orelse)
    if isinstance(slot, NestedWhileSlot) and isinstance(stmt, While):
        name, negated = base_percept(stmt.cond)
        body = _match(_normalise(stmt.body), slot.body, vocab)
        return None if body is None else NestedWhileFill(vocab.perception_index[name], negated, body)
    if isinstance(slot, NestedIfSlot) and isinstance(stmt, (If, IfElse)):
        name, then_stmts, orelse_stmts = _branches(stmt)
        then = _match(_normalise(then_stmts), slot.then, vocab)
        orelse = _match(_normalise(orelse_stmts), slot.orelse, vocab)
        if then is None or orelse is None:
            return None
        return NestedIfFill(vocab.perception_index[name], then, orelse)
    if isinstance(slot, RepeatSlot) and isinstance(stmt, Repeat) and stmt.count in slot.counts:
        body = _match(stmt.body, slot.body, vocab)
        return None if body is None else RepeatFill(stmt.count, body)
    return None


def in_search_space(program: Program, ladder: tuple[Sketch, ...], vocab: Vocabulary) -> Sketch | None:
    """The first sketch of the ladder that contains `program` itself, or None."""
    for sketch in ladder:
        if fill_for(program, sketch, vocab) is not None:
            return sketch
    return None
