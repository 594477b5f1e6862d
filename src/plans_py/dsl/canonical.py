"""demo2program's canonical form for program accuracy, reproduced exactly (demo2program
`karel_env/dsl/dsl_enum_program.py`, `exact_program_compare_karel`; docs/evaluation.md).

The original maps a program to a flat token list and compares lists with `==`:

* action -> [name]; a statement sequence -> the concatenation (block structure is erased);
* `REPEAT R=n r( A r)` -> canon(A) repeated n times;
* `WHILE c( C c) w( A w)` -> `vocab.canonical_while_unroll` copies (Karel 100, ViZDoom 1000) of
  ['if'] + canon(C) + canon(A);
* `IF c( C c) i( A i)` -> ['if'] + canon(C) + canon(A), with no closing delimiter;
* `IFELSE c( C c) i( A i) ELSE e( B e)` -> canon(A) if canon(A) == canon(B), else
  ['if'] + canon(C) + canon(A) + ['if'] + neg(canon(C)) + canon(B), neg toggling a leading 'not';
* a condition -> its percept's canonical tokens (Karel: [name], but noMarkersPresent ->
  ['not', 'markersPresent']; ViZDoom: ['is_there', X] / ['in_target', X]); each `not c( X c)` toggles a
  leading 'not' of canon(X).

Its false positives (`IF c i( A B i)` equals `IF c i( A i) B`) and misses (swapped IFELSE branches, true
loop identities) are kept on purpose: this is the published metric, not a semantic check (see
`plans_py.evaluate.equivalence` for that).

Nested WHILEs make the flat list huge (100**depth copies), so forms are kept compressed: a `Form`
holds tokens and repetitions of sub-forms, with its flat length and two polynomial hashes of the flat
list. `forms_equal` first compares length and hashes (different hashes prove different lists), then
confirms equal hashes by comparing the flat lists chunk by chunk. The answer is therefore exactly
that of the list comparison, and it is cheap whenever the forms differ.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import cache, lru_cache

from plans_py.dsl.ast import Action, Block, Cond, If, IfElse, Not, Percept, Program, Repeat, While
from plans_py.dsl.vocab import Vocabulary

# Polynomial hashes of the flat list modulo the Mersenne prime 2**61 - 1, with two bases.
_PRIME = (1 << 61) - 1
_BASES = (1_000_003, 911_382_323)
# Repetitions whose flat length is at most this are stored expanded; also the chunk size of the
# flat comparison.
_EXPAND = 256


@cache
def _token_value(token: str) -> int:
    # Any fixed token -> number map works: equal lists hash equal whatever it is, and equal hashes are
    # always confirmed by a flat comparison. crc32 is stable across processes (str hashes are not).
    return zlib.crc32(token.encode()) + 1


def _geometric(ratio: int, count: int) -> int:
    """1 + ratio + ... + ratio**(count - 1) modulo the prime."""
    if ratio % _PRIME == 1:
        return count % _PRIME
    return (pow(ratio, count, _PRIME) - 1) * pow(ratio - 1, _PRIME - 2, _PRIME) % _PRIME


@dataclass(frozen=True, eq=False)
class _Rep:
    """`form` repeated `count` times (count >= 2, flat length > _EXPAND)."""

    count: int
    form: Form


@dataclass(frozen=True, eq=False)
class Form:
    """A compressed canonical token list: `items` are tokens or repetitions, read left to right.

    Compare forms with `forms_equal` (or `==`, which calls it); `tokens()` gives the flat tuple.
    """

    items: tuple[str | _Rep, ...]
    length: int
    hashes: tuple[int, ...]
    _flat: list = field(default_factory=list, repr=False, compare=False)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Form) and forms_equal(self, other)

    def __hash__(self) -> int:
        return hash((self.length, self.hashes))

    def chunks(self) -> Iterator[tuple[str, ...]]:
        """The flat list as consecutive tuples of at most about _EXPAND tokens."""
        if self.length <= _EXPAND:
            yield self.tokens()
            return
        run: list[str] = []
        for item in self.items:
            if isinstance(item, str):
                run.append(item)
                continue
            if run:
                yield tuple(run)
                run = []
            for _ in range(item.count):
                yield from item.form.chunks()
        if run:
            yield tuple(run)

    def tokens(self) -> tuple[str, ...]:
        """The flat canonical list (beware: 100**depth tokens for nested WHILEs)."""
        if self._flat:
            return self._flat[0]
        flat = tuple(token for chunk in self._chunks_uncached() for token in chunk)
        if self.length <= _EXPAND:
            self._flat.append(flat)
        return flat

    def _chunks_uncached(self) -> Iterator[tuple[str, ...]]:
        for item in self.items:
            if isinstance(item, str):
                yield (item,)
            else:
                for _ in range(item.count):
                    yield from item.form.chunks()


EMPTY_HASHES = tuple(0 for _ in _BASES)
EMPTY = Form((), 0, EMPTY_HASHES)


def _item_length_hashes(item: str | _Rep) -> tuple[int, tuple[int, ...]]:
    if isinstance(item, str):
        value = _token_value(item)
        return 1, tuple(value for _ in _BASES)
    inner = item.form
    length = inner.length * item.count
    hashes = tuple(
        h * _geometric(pow(base, inner.length, _PRIME), item.count) % _PRIME
        for h, base in zip(inner.hashes, _BASES, strict=True)
    )
    return length, hashes


def _append(length: int, hashes: tuple[int, ...], part_length: int, part_hashes: tuple[int, ...]
            ) -> tuple[int, tuple[int, ...]]:
    """The length and hashes of a list followed by another: H(ab) = H(a) * base**len(b) + H(b)."""
    pairs = zip(hashes, part_hashes, _BASES, strict=True)
    if part_length == 1:  # a single token, the common case: no pow needed
        return length + 1, tuple((h * base + ph) % _PRIME for h, ph, base in pairs)
    return length + part_length, tuple((h * pow(base, part_length, _PRIME) + ph) % _PRIME for h, ph, base in pairs)


def _make(items: list[str | _Rep]) -> Form:
    length, hashes = 0, EMPTY_HASHES
    for item in items:
        length, hashes = _append(length, hashes, *_item_length_hashes(item))
    return Form(tuple(items), length, hashes)


def concat(*parts: Form | tuple[str, ...]) -> Form:
    """The concatenation of forms and plain token tuples. A form's hashes are reused, not recomputed
    from its items: the hash of a concatenation follows from its parts' (_append)."""
    items: list[str | _Rep] = []
    length, hashes = 0, EMPTY_HASHES
    for part in parts:
        if isinstance(part, Form):
            items.extend(part.items)
            length, hashes = _append(length, hashes, part.length, part.hashes)
        else:
            items.extend(part)
            for token in part:
                length, hashes = _append(length, hashes, *_item_length_hashes(token))
    return Form(tuple(items), length, hashes)


def repeat(form: Form, count: int) -> Form:
    """`form` repeated `count` times (count 0 gives the empty form)."""
    if count <= 0 or form.length == 0:
        return EMPTY
    if count == 1:
        return form
    if form.length * count <= _EXPAND:
        return _make(list(form.tokens() * count))
    return _make([_Rep(count, form)])


def forms_equal(a: Form, b: Form) -> bool:
    """Exactly `a.tokens() == b.tokens()`, without building the flat lists when they differ."""
    if a is b:
        return True
    if a.length != b.length or a.hashes != b.hashes:
        return False
    if a.length <= _EXPAND:
        return a.tokens() == b.tokens()
    # Equal hashes: confirm. Same structure is the cheap, common case (e.g. `REPEAT R=1` wrappers).
    return _same_structure(a, b) or _streams_equal(a.chunks(), b.chunks())


def _same_structure(a: Form, b: Form) -> bool:
    if len(a.items) != len(b.items):
        return False
    for x, y in zip(a.items, b.items, strict=True):
        if isinstance(x, str) or isinstance(y, str):
            if x != y:
                return False
        elif x.count != y.count or not forms_equal(x.form, y.form):
            return False
    return True


def _streams_equal(xs: Iterator[tuple[str, ...]], ys: Iterator[tuple[str, ...]]) -> bool:
    x: tuple[str, ...] = ()
    y: tuple[str, ...] = ()
    while True:
        if not x:
            x = next(xs, ())
        if not y:
            y = next(ys, ())
        if not x or not y:
            return not x and not y
        n = min(len(x), len(y))
        if x[:n] != y[:n]:
            return False
        x, y = x[n:], y[n:]


# -- the demo2program rules ----------------------------------------------------------------------------


def _percept_tokens(name: str, vocab: Vocabulary) -> tuple[str, ...]:
    if vocab.name == "karel":
        # demo2program's Karel canonicaliser rewrites noMarkersPresent as not(markersPresent).
        return ("not", "markersPresent") if name == "noMarkersPresent" else (name,)
    if vocab.name == "vizdoom":
        kind, _, actor = name.partition(" ")
        renamed = {"ISTHERE": "is_there", "INTARGET": "in_target"}
        if kind not in renamed or not actor:
            raise ValueError(f"ViZDoom canonical form: unsupported perception {name!r}")
        return (renamed[kind], actor)
    raise ValueError(f"no canonical form is defined for the {vocab.name!r} vocabulary")


def _toggle_not(tokens: tuple[str, ...]) -> tuple[str, ...]:
    return tokens[1:] if tokens[:1] == ("not",) else ("not", *tokens)


def _cond(cond: Cond, vocab: Vocabulary) -> tuple[str, ...]:
    if isinstance(cond, Not):
        return _toggle_not(_cond(cond.cond, vocab))
    if isinstance(cond, Percept):
        return _percept_tokens(cond.name, vocab)
    raise TypeError(f"not a condition: {cond!r}")


def _block(block: Block, vocab: Vocabulary) -> Form:
    return concat(*(_stmt(stmt, vocab) for stmt in block))


# Surface forms of one program share most of their statements (a rewrite changes one place), and
# forms are immutable: a statement's form is computed once and shared. Equal statements (frozen
# dataclasses compared by value) have equal forms, so the cache cannot change an answer.
@lru_cache(maxsize=1 << 15)
def _stmt(stmt, vocab: Vocabulary) -> Form:
    if isinstance(stmt, Action):
        return concat((stmt.name,))
    if isinstance(stmt, Repeat):
        return repeat(_block(stmt.body, vocab), stmt.count)
    if isinstance(stmt, While):
        guarded = concat(("if",), _cond(stmt.cond, vocab), _block(stmt.body, vocab))
        return repeat(guarded, vocab.canonical_while_unroll)
    if isinstance(stmt, If):
        return concat(("if",), _cond(stmt.cond, vocab), _block(stmt.body, vocab))
    if isinstance(stmt, IfElse):
        then, orelse = _block(stmt.then, vocab), _block(stmt.orelse, vocab)
        if forms_equal(then, orelse):
            return then  # the condition disappears
        cond = _cond(stmt.cond, vocab)
        return concat(("if",), cond, then, ("if",), _toggle_not(cond), orelse)
    raise TypeError(f"not a statement: {stmt!r}")


def canonical(program: Program, vocab: Vocabulary) -> Form:
    """The compressed canonical form of `program`."""
    return _block(program.body, vocab)


def canonical_form(program: Program, vocab: Vocabulary) -> tuple[str, ...]:
    """demo2program's flat canonical token list (huge for nested WHILEs; prefer `program_equal`)."""
    return canonical(program, vocab).tokens()


def program_equal(a: Program, b: Program, vocab: Vocabulary) -> bool:
    """demo2program's program accuracy criterion: equal canonical forms."""
    return a == b or forms_equal(canonical(a, vocab), canonical(b, vocab))


def canonical_classes(programs: list[Program], vocab: Vocabulary) -> list[list[int]]:
    """Indices of `programs` grouped by equal canonical form, in order of first appearance."""
    buckets: dict[tuple[int, tuple[int, ...]], list[tuple[Form, list[int]]]] = {}
    classes: list[list[int]] = []
    for index, program in enumerate(programs):
        form = canonical(program, vocab)
        bucket = buckets.setdefault((form.length, form.hashes), [])
        for representative, members in bucket:
            if forms_equal(representative, form):
                members.append(index)
                break
        else:
            members = [index]
            bucket.append((form, members))
            classes.append(members)
    return classes
