"""The learned program prior: how likely demo2program's generator is to write a given program text.

The synthesizer can find several programs consistent with the kept demonstrations, among them surface
forms of one behaviour (`move move move` vs `REPEAT R=3 r( move r)`, IF vs IFELSE, a negated vs a positive
condition, a loop vs its unrolling); the prior ranks them by `log_prob` (docs/synthesizer.md, "The program
prior"). Two kinds of model, both a product of choices, each estimated from counts:

* `pcfg`: the AST drawn top-down. Each block chooses its statements one at a time (the next statement's
  kind, or the end of the block) given the parent statement, nesting depth, position in the block and the
  previous sibling; an action given its parent and previous sibling; a condition (`not`, or a perception)
  given the statement that tests it and the negations so far; a repeat count given the parent.
* `ngram`: the token sequence of `plans_py.dsl.syntax.to_tokens`, each token given the previous
  `order - 1` tokens, ended by STOP.

Smoothing is the same for both: interpolated absolute discounting (Ney, Essen and Kneser 1994). A table
lists its contexts from most to least specific (its `backoff`, ending in the empty context), and

    P(x | h) = (max(c(h, x) - D, 0) + D * T(h) * P(x | shorter h)) / c(h)

with c(h) the count of context h, T(h) the number of distinct symbols seen after it, and a uniform
distribution over the table's alphabet below the empty context. A context never seen, or seen exactly as
often as its shorter one (then it saw the same choices), passes the shorter context's estimate through
unchanged: interpolating again would only discount unseen symbols once more. Every symbol of the
alphabet keeps a probability > 0 in every context, so `log_prob` is finite for every program of the
vocabulary, unseen productions included.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path

from plans_py.data.dataset import Dataset, DatasetError
from plans_py.dsl.ast import Action, Block, Cond, If, IfElse, Not, Program, Repeat, Stmt, While
from plans_py.dsl.syntax import ParseError, parse, to_ids, to_tokens
from plans_py.dsl.vocab import VOCABULARIES, Vocabulary
from plans_py.formats.prior import CONTEXT_SEPARATOR, EventCounts, PriorError, PriorFile, PriorModel, read_prior
from plans_py.tunables import value

KINDS = ("pcfg", "ngram")
# Recorded with where each was chosen in plans_py.tunables.
DEFAULT_KIND = value("prior.kind")
DISCOUNT = value("prior.discount")  # the usual absolute discount; benchmarks/prior.py measures the model with it
NGRAM_ORDER = value("prior.ngram_order")
# Context values are capped so that deep or long blocks share counts with the deepest/longest seen often.
MAX_DEPTH = value("prior.max_depth")
MAX_POSITION = value("prior.max_position")

STATEMENT_KINDS = ("action", "while", "repeat", "if", "ifelse")
END = "end"  # the statement table's symbol for "this block has no more statements"
NOT = "not"  # the condition table's symbol for one more negation
START = "<s>"  # the previous sibling of a block's first statement; the n-gram's padding
STOP = "</s>"  # the n-gram's symbol after the last token

# One choice of a program: (table name, context values, symbol chosen, symbol impossible here or None).
Event = tuple[str, tuple[str, ...], str, str | None]


# -- the tables each kind of model counts ------------------------------------------------------------


def _table(name: str, alphabet: Iterable[str], backoff: tuple[tuple[str, ...], ...]) -> EventCounts:
    """An empty table whose fields are those of its most specific context (the first of `backoff`)."""
    return EventCounts(name, tuple(alphabet), backoff[0], backoff, ())


def layout(kind: str, vocab: Vocabulary, order: int = NGRAM_ORDER) -> tuple[EventCounts, ...]:
    """The empty tables of a model: what a prior file of this kind and vocabulary must hold."""
    if kind == "pcfg":
        return (
            _table("statement", (*STATEMENT_KINDS, END), (
                ("parent", "depth", "position", "previous"), ("parent", "position", "previous"),
                ("parent", "position"), ("parent",), ())),
            _table("action", vocab.actions, (("parent", "previous"), ("parent",), ())),
            _table("condition", (NOT, *vocab.perception_names), (("statement", "negations"), ("statement",), ())),
            _table("count", (str(n) for n in vocab.repeat_counts), (("parent",), ())),
        )
    if kind == "ngram":
        if order < 1:
            raise ValueError(f"n-gram order {order}: expected >= 1")
        fields = tuple(f"t-{i}" for i in range(order - 1, 0, -1))
        return (_table("token", (*vocab.tokens, STOP), tuple(fields[i:] for i in range(len(fields) + 1))),)
    raise ValueError(f"unknown prior kind {kind!r}; expected one of: {', '.join(KINDS)}")


# -- a program's choices -----------------------------------------------------------------------------


def _kind(stmt: Stmt) -> str:
    return {Action: "action", While: "while", Repeat: "repeat", If: "if", IfElse: "ifelse"}[type(stmt)]


def _block_events(block: Block, parent: str, depth: int) -> Iterator[Event]:
    level = str(min(depth, MAX_DEPTH))
    previous = START
    for position, stmt in enumerate(block):
        # A block is never empty, so its first statement cannot be END: that mass is redistributed.
        yield "statement", (parent, level, str(min(position, MAX_POSITION)), previous), _kind(stmt), (
            END if position == 0 else None)
        if isinstance(stmt, Action):
            yield "action", (parent, previous), stmt.name, None
        elif isinstance(stmt, (While, If)):
            yield from _cond_events(_kind(stmt), stmt.cond)
            yield from _block_events(stmt.body, _kind(stmt), depth + 1)
        elif isinstance(stmt, Repeat):
            yield "count", (parent,), str(stmt.count), None
            yield from _block_events(stmt.body, "repeat", depth + 1)
        else:
            yield from _cond_events("ifelse", stmt.cond)
            yield from _block_events(stmt.then, "then", depth + 1)
            yield from _block_events(stmt.orelse, "else", depth + 1)
        # The previous sibling is the action itself (runs of one action are what REPEAT folds), else its kind.
        previous = stmt.name if isinstance(stmt, Action) else _kind(stmt)
    yield "statement", (parent, level, str(min(len(block), MAX_POSITION)), previous), END, None


def _cond_events(statement: str, cond: Cond) -> Iterator[Event]:
    negations = 0
    while isinstance(cond, Not):
        yield "condition", (statement, str(min(negations, 1))), NOT, None
        negations += 1
        cond = cond.cond
    yield "condition", (statement, str(min(negations, 1))), cond.name, None


def _ngram_events(program: Program, order: int) -> Iterator[Event]:
    tokens = [START] * (order - 1) + to_tokens(program) + [STOP]
    for i in range(order - 1, len(tokens)):
        yield "token", tuple(tokens[i - order + 1 : i]), tokens[i], None


def events(kind: str, program: Program, order: int = NGRAM_ORDER) -> Iterator[Event]:
    """The choices that make `program` under a model of `kind`, in order."""
    if kind == "pcfg":
        return _block_events(program.body, "program", 0)
    if kind == "ngram":
        return _ngram_events(program, order)
    raise ValueError(f"unknown prior kind {kind!r}; expected one of: {', '.join(KINDS)}")


# -- the model ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Levels:
    """One table's counts summed for each of its backoff contexts: context -> (counts, total, distinct)."""

    size: int  # of the alphabet
    discount: float
    views: tuple[tuple[int, ...], ...]  # per backoff context, the indices of its fields in the full context
    levels: tuple[dict[tuple[str, ...], tuple[dict[str, int], int, int]], ...]
    # (context, symbol) -> probability: the synthesizer scores many candidates that share most choices.
    cache: dict[tuple[tuple[str, ...], str], float] = field(default_factory=dict, compare=False, repr=False)

    @classmethod
    def of(cls, table: EventCounts, discount: float) -> _Levels:
        views = tuple(tuple(table.fields.index(name) for name in view) for view in table.backoff)
        sums: list[dict[tuple[str, ...], Counter[str]]] = [{} for _ in views]
        for context, symbol, count in table.counts:
            for view, level in zip(views, sums, strict=True):
                level.setdefault(tuple(context[i] for i in view), Counter())[symbol] += count
        levels = tuple(
            {context: (dict(counts), sum(counts.values()), len(counts)) for context, counts in level.items()}
            for level in sums
        )
        return cls(len(table.alphabet), discount, views, levels)

    def probability(self, context: tuple[str, ...], symbol: str) -> float:
        if (context, symbol) not in self.cache:
            self.cache[context, symbol] = self._estimate(context, symbol)
        return self.cache[context, symbol]

    def _estimate(self, context: tuple[str, ...], symbol: str) -> float:
        discount = self.discount
        p = 1.0 / self.size
        shorter_total = -1
        # From the empty context up to the full one, each seen context interpolating with the shorter one.
        for view, level in zip(reversed(self.views), reversed(self.levels), strict=True):
            seen = level.get(tuple(context[i] for i in view))
            # A context as frequent as its shorter one saw the very same choices (it is a subset of them):
            # interpolating again would only take another discount off unseen symbols (the depth of a
            # top-level block is always 0, so its two statement contexts coincide).
            if seen is not None and seen[1] != shorter_total:
                counts, total, distinct = seen
                p = (max(counts.get(symbol, 0) - discount, 0.0) + discount * distinct * p) / total
                shorter_total = total
        return p


@dataclass(frozen=True)
class ProgramPrior(PriorModel):
    """A learned distribution over the programs of one vocabulary (the stored model's kind, env, discount
    and tables, checked); see the module docstring."""

    def __post_init__(self) -> None:
        if (problem := layout_problem(self.kind, self.env, self.discount, self.tables)) is not None:
            raise PriorError(f"prior: {problem}")

    @property
    def vocab(self) -> Vocabulary:
        return VOCABULARIES[self.env]

    @property
    def order(self) -> int:
        """The n-gram order (1 + the number of context tokens); 0 for a pcfg."""
        return len(self.tables[0].fields) + 1 if self.kind == "ngram" else 0

    @cached_property
    def _levels(self) -> dict[str, _Levels]:
        return {table.name: _Levels.of(table, self.discount) for table in self.tables}

    def log_prob(self, program: Program) -> float:
        """The natural log of the program's probability; ValueError if it is not of this vocabulary."""
        to_ids(program, self.vocab)  # every action, perception and count must be a token of the vocabulary
        total = 0.0
        for table, context, symbol, impossible in events(self.kind, program, self.order):
            levels = self._levels[table]
            p = levels.probability(context, symbol)
            if impossible is not None:
                p /= 1.0 - levels.probability(context, impossible)
            total += math.log(p)
        return total

    def to_file(self, training: dict, dataset: dict, provenance: dict) -> PriorFile:
        return PriorFile(self, training, dataset, provenance)

    @classmethod
    def load(cls, path: str | Path) -> ProgramPrior:
        """The prior in a `plans prior` file; PriorError names the file and the field at fault."""
        stored = read_prior(path).model
        problem = layout_problem(stored.kind, stored.env, stored.discount, stored.tables)
        if problem is not None:
            raise PriorError(f"{path}: {problem}")
        return cls(stored.kind, stored.env, stored.discount, stored.tables)


def check_applies(prior_path: str | Path, specs_path: str | Path) -> None:
    """Refuse a prior learned from another environment's programs than the specs it is to rank programs
    for: its tables hold that environment's tokens, so the first program scored would fail. Meant to run
    before anything is written."""
    from plans_py.formats.specs import Specs

    env = read_prior(prior_path).model.env
    with Specs(specs_path) as specs:
        specs_env = specs.env
    if env != specs_env:
        raise PriorError(
            f"{prior_path}: field 'model.env' is {env!r}, but {specs_path} holds {specs_env} specs (attribute "
            f"'env'); expected a prior made by `plans prior` from a {specs_env} dataset"
        )


def layout_problem(kind: str, env: str, discount: float, tables: tuple[EventCounts, ...]) -> str | None:
    """Why these are not the parts of a model of ours (naming the field), or None if they are."""
    if kind not in KINDS:
        return f"field 'model.kind' is {kind!r}; expected one of: {', '.join(KINDS)}"
    if env not in VOCABULARIES:
        return f"field 'model.env' is {env!r}; expected one of: {', '.join(sorted(VOCABULARIES))}"
    if not 0 < discount < 1:
        return f"field 'model.discount' is {discount!r}; expected a number in (0, 1)"
    order = len(tables[0].fields) + 1 if kind == "ngram" and tables else NGRAM_ORDER
    expected = layout(kind, VOCABULARIES[env], order)
    if len(tables) != len(expected):
        names = ", ".join(table.name for table in expected)
        return f"field 'model.tables' holds {len(tables)} tables; a {kind} prior has {len(expected)} ({names})"
    for i, (table, want) in enumerate(zip(tables, expected, strict=True)):
        for part in ("name", "alphabet", "fields", "backoff"):
            if getattr(table, part) != getattr(want, part):
                return (f"field 'model.tables[{i}].{part}' is {getattr(table, part)!r}; a {kind} prior for "
                        f"{env} has {getattr(want, part)!r}")
        for context, _, _ in table.counts:
            if len(context) != len(want.fields):
                return f"field 'model.tables[{i}].counts': context {context!r} does not have the fields {want.fields!r}"
    return None


def fit(programs: Iterable[Program], vocab: Vocabulary, kind: str = DEFAULT_KIND, *,
        order: int = NGRAM_ORDER, discount: float = DISCOUNT) -> ProgramPrior:
    """Count the choices of `programs` into a prior of `kind` (`order` only matters for an n-gram).

    Pure and deterministic: the counts are sorted, so equal multisets of programs give equal priors."""
    empty = layout(kind, vocab, order)
    counters: dict[str, Counter[tuple[tuple[str, ...], str]]] = {table.name: Counter() for table in empty}
    for program in programs:
        to_ids(program, vocab)  # a program outside the vocabulary is refused, naming the token
        for table, context, symbol, _ in events(kind, program, order):
            if any(CONTEXT_SEPARATOR in value for value in context):
                raise ValueError(f"context value of {table!r} contains {CONTEXT_SEPARATOR!r}: {context!r}")
            counters[table][context, symbol] += 1
    tables = tuple(replace(table, counts=_sorted_counts(counters[table.name])) for table in empty)
    return ProgramPrior(kind, vocab.name, discount, tables)


def _sorted_counts(counter: Counter[tuple[tuple[str, ...], str]]) -> tuple[tuple[tuple[str, ...], str, int], ...]:
    return tuple(sorted((context, symbol, n) for (context, symbol), n in counter.items()))


def split_programs(dataset: Dataset, split: str) -> list[Program]:
    """The ground-truth programs of one split of a dataset, in split order."""
    programs = []
    for program_id in dataset.split(split):
        try:
            programs.append(parse(dataset.program_tokens(program_id), dataset.vocab))
        except ParseError as error:
            raise DatasetError(f"{dataset.path}: group {program_id!r}: field 'program': {error}") from None
    return programs
