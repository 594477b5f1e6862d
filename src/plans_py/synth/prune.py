"""Ladder steps that cannot fit the demonstrations, told apart without a solver.

Most solver calls of a search are unsat: a program solved by the Karel ladder's one-if sketch first
fails the straight-line sketch and all nine one-loop sketches. For the flat sketches with at most one
control slot, what the demonstrations' actions must look like is easy to state, and checking it takes
microseconds where a solver call takes tens of milliseconds (Rosette: more):

* `Actions(n)` writes one fixed sequence: every demo has the same actions, at most n of them.
* `Actions(n) while c: B Actions(m)` writes prefix, B repeated, suffix: some common prefix of at most n
  actions and common suffix of at most m leave, in every demo, a middle that is a power of one body of
  1..body_max actions, and some condition holds at every loop head and fails at the exit.
* `Actions(n) if p: T else E Actions(m)` writes prefix, a branch, suffix: the middles are at most two
  sequences of at most branch_max actions, and some perception tells them apart where they differ.

`may_fit` is a necessary condition only (where it says True the solver decides), checked against the
sketch semantics of `plans_py.synth.sketches.run_filled`, so skipping a step it rules out changes no
answer: the step was unsat. Other sketches are always asked.
"""

from __future__ import annotations

from collections.abc import Sequence

from plans_py.synth.backend import Demo
from plans_py.synth.sketches import Actions, IfSlot, Sketch, WhileSlot


def may_fit(sketch: Sketch, demos: Sequence[Demo], max_iterations: int | None) -> bool:
    """False only when no filling of `sketch` reproduces every demo (in `run_filled`'s semantics)."""
    if not demos:
        return True  # nothing to rule anything out with
    slots = sketch.slots
    kinds = tuple(type(slot) for slot in slots)
    actions = [d.actions for d in demos]
    if kinds == (Actions,):
        return len(set(actions)) == 1 and len(actions[0]) <= slots[0].max_len
    if kinds == (Actions, WhileSlot, Actions):
        splits = _splits(actions, slots[0].max_len, slots[2].max_len)
        return any(_loop_fits(demos, i, j, slots[1].body_max, max_iterations) for i, j in splits)
    if kinds == (Actions, IfSlot, Actions):
        splits = _splits(actions, slots[0].max_len, slots[2].max_len)
        return any(_if_fits(demos, i, j, slots[1].branch_max) for i, j in splits)
    return True


def _splits(actions: list[tuple[int, ...]], prefix_max: int, suffix_max: int) -> list[tuple[int, int]]:
    """Every (prefix length, suffix length) of a common prefix and suffix that do not overlap in any demo."""
    shortest = min(map(len, actions))
    prefix = _common_prefix(actions, min(prefix_max, shortest))
    suffix = _common_prefix([a[::-1] for a in actions], min(suffix_max, shortest))
    return [(i, j) for i in range(prefix + 1) for j in range(suffix + 1) if i + j <= shortest]


def _common_prefix(sequences: list[tuple[int, ...]], limit: int) -> int:
    length = 0
    while length < limit and len({s[length] for s in sequences}) == 1:
        length += 1
    return length


def _root(word: tuple[int, ...]) -> tuple[int, ...]:
    """The shortest r with word = r^e (word non-empty)."""
    for size in range(1, len(word) + 1):
        if len(word) % size == 0 and word[:size] * (len(word) // size) == word:
            return word[:size]
    raise AssertionError("unreachable: a word is its own root")


def _loop_fits(demos: Sequence[Demo], i: int, j: int, body_max: int, max_iterations: int | None) -> bool:
    middles = [d.actions[i:len(d.actions) - j] for d in demos]
    nonempty = [m for m in middles if m]
    if not nonempty:
        bodies = [1]  # the loop never runs: any body; the condition only has to fail at the head
    else:
        roots = {_root(m) for m in nonempty}
        if len(roots) != 1:
            return False
        root = len(roots.pop())
        # B = root^t with t dividing every middle's exponent; each t sets other loop heads
        bodies = [root * t for t in range(1, body_max // root + 1) if all((len(m) // root) % t == 0 for m in nonempty)]
    for body in bodies:
        runs = [len(m) // body for m in middles]
        if max_iterations is not None:
            # the original's bounded loop exits silently after max_iterations runs: only the count is checked
            if all(k <= max_iterations for k in runs):
                return True
            continue
        if _condition_exists(demos, [([i + body * q for q in range(k)], i + body * k) for k in runs]):
            return True
    return False


def _condition_exists(demos: Sequence[Demo], heads: list[tuple[list[int], int]]) -> bool:
    """Whether one `[not] p` holds at every demo's loop heads and fails at its exit."""
    width = len(demos[0].perceptions[0])
    for percept in range(width):
        for negated in (False, True):
            if all(all(d.perceptions[h][percept] != negated for h in true_at)
                   and d.perceptions[exit_at][percept] == negated
                   for d, (true_at, exit_at) in zip(demos, heads, strict=True)):
                return True
    return False


def _if_fits(demos: Sequence[Demo], i: int, j: int, branch_max: int) -> bool:
    middles = [d.actions[i:len(d.actions) - j] for d in demos]
    distinct = set(middles)
    if len(distinct) > 2 or any(len(m) > branch_max for m in distinct):
        return False
    width = len(demos[0].perceptions[0])
    seen = [d.perceptions[i] for d in demos]
    if len(distinct) == 1:
        if middles[0]:
            return True  # both branches write it: any perception
        # Every demo takes an empty branch, so the other (non-empty) one must never be taken.
        return any(len({s[p] for s in seen}) == 1 for p in range(width))
    first = middles[0]
    return any(all((s[p] == seen[0][p]) == (m == first) for s, m in zip(seen, middles, strict=True))
               for p in range(width))
