"""The demo2program token syntax: text or token ids <-> `Program`.

`parse` is a recursive-descent parser of the grammar in the docstrings of demo2program's
`karel_env/dsl/dsl_prob.py` `p_*` functions (the vocabulary supplies the
actions, perceptions and repeat counts); `to_tokens` / `to_string` print a program back, so that
`to_string(parse(s)) == s` for every well-formed, single-spaced program string.

`parse` reads at most MAX_PROGRAM_TOKENS tokens and brackets nested at most MAX_NESTING deep, the DSL's
limits for every program read (solver output, dataset programs): a longer or deeper one is a
`ProgramTooLarge` parse error, found before the text is split into more tokens than the limit.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Sequence

from plans_py.dsl.ast import (
    Action,
    Block,
    Cond,
    If,
    IfElse,
    Not,
    Percept,
    Program,
    Repeat,
    Stmt,
    While,
)
from plans_py.dsl.vocab import Vocabulary

# The most tokens a program may have. demo2program's generators write at most 50 (Karel) and 32
# (ViZDoom) tokens (data_info `max_program_length`), and the synthesizer writes somewhat longer ones:
# the longest program its ladders can hold is 73 tokens (Karel `1_if_0_while` of the paper profile,
# every block full, plans_py.synth.sketches), and `--choose` may pick a surface form of a candidate
# (plans_py.dsl.rewrites), the longest measured 432 tokens (the nested `repeat{if}` of plans-py at R=19,
# unfolded). 1024 is more than twice that, and small enough that reading a program costs nothing.
MAX_PROGRAM_TOKENS = 1024
# The most brackets (`m(`, `w(`, `r(`, `i(`, `e(`, `c(`) open at once. The generators nest at most 4
# statements (plus `m(` and a condition's two), the synthesizer's deepest sketch 2, and a rewrite adds
# one level at a time. Every walk over a program (this parser, the canonical form, the interpreters,
# printing, AST equality) recurses a few Python frames per level: at 64 levels that stays hundreds of
# frames below Python's default recursion limit of 1000. 1024 tokens alone would let about 250 REPEATs
# nest, three parser frames each, too close to that limit.
MAX_NESTING = 64
_TOKEN = re.compile(r"\S+")  # what str.split() splits on, found one token at a time


class ParseError(ValueError):
    """A program that does not follow the grammar; names the token position and what was expected."""

    def __init__(self, position: int, expected: str, found: str | None) -> None:
        self.position = position
        self.expected = expected
        self.found = found
        where = "end of program" if found is None else f"{found!r}"
        super().__init__(f"token {position}: expected {expected}, found {where}")


class ProgramTooLarge(ParseError):
    """A program beyond the DSL's limits (MAX_PROGRAM_TOKENS, MAX_NESTING): refused unread."""

    def __init__(self, position: int, problem: str) -> None:
        self.position, self.expected, self.found = position, problem, None
        ValueError.__init__(self, f"token {position}: {problem}")


def _too_long() -> ProgramTooLarge:
    return ProgramTooLarge(
        MAX_PROGRAM_TOKENS,
        f"the program has more than {MAX_PROGRAM_TOKENS} tokens, the most the DSL reads "
        "(plans_py.dsl.syntax.MAX_PROGRAM_TOKENS)",
    )


class _Parser:
    def __init__(self, tokens: Sequence[str], vocab: Vocabulary) -> None:
        self.tokens = list(tokens)
        self.vocab = vocab
        self.pos = 0
        self.depth = 0  # brackets open
        self.actions = set(vocab.actions)
        self.repeat_tokens = {f"R={n}": n for n in vocab.repeat_counts}
        self.statement_starts = self.actions | {"WHILE", "REPEAT", "IF", "IFELSE"}
        # Longest perceptions first so that a multi-token percept is never cut short.
        self.percepts = sorted(vocab.perceptions, key=len, reverse=True)

    def peek(self) -> str | None:
        return self.tokens[self.pos] if self.pos < len(self.tokens) else None

    def expect(self, token: str) -> None:
        found = self.peek()
        if found != token:
            raise ParseError(self.pos, repr(token), found)
        self.pos += 1

    def open(self, opener: str) -> None:
        self.expect(opener)
        self.depth += 1
        if self.depth > MAX_NESTING:
            raise ProgramTooLarge(self.pos - 1, f"brackets nested more than {MAX_NESTING} deep, the most the DSL "
                                  "reads (plans_py.dsl.syntax.MAX_NESTING)")

    def close(self, closer: str) -> None:
        self.expect(closer)
        self.depth -= 1

    def program(self) -> Program:
        for token in ("DEF", "run"):
            self.expect(token)
        body = self.delimited("m(", "m)")
        if self.peek() is not None:
            raise ParseError(self.pos, "end of program", self.peek())
        return Program(body)

    def block(self, closer: str) -> Block:
        stmts = [self.stmt()]
        while self.peek() != closer:
            if self.peek() not in self.statement_starts:
                raise ParseError(self.pos, f"a statement or {closer!r}", self.peek())
            stmts.append(self.stmt())
        return tuple(stmts)

    def stmt(self) -> Stmt:
        token = self.peek()
        if token in self.actions:
            self.pos += 1
            return Action(token)
        if token == "WHILE":
            self.pos += 1
            cond = self.paren_cond()
            return While(cond, self.delimited("w(", "w)"))
        if token == "REPEAT":
            self.pos += 1
            count_token = self.peek()
            if count_token not in self.repeat_tokens:
                choices = f"R={min(self.repeat_tokens.values())}...R={max(self.repeat_tokens.values())}"
                raise ParseError(self.pos, f"a repeat count {choices}", count_token)
            self.pos += 1
            return Repeat(self.repeat_tokens[count_token], self.delimited("r(", "r)"))
        if token == "IF":
            self.pos += 1
            cond = self.paren_cond()
            return If(cond, self.delimited("i(", "i)"))
        if token == "IFELSE":
            self.pos += 1
            cond = self.paren_cond()
            then = self.delimited("i(", "i)")
            self.expect("ELSE")
            return IfElse(cond, then, self.delimited("e(", "e)"))
        raise ParseError(self.pos, "a statement (action, WHILE, REPEAT, IF or IFELSE)", token)

    def delimited(self, opener: str, closer: str) -> Block:
        self.open(opener)
        body = self.block(closer)
        self.close(closer)
        return body

    def paren_cond(self) -> Cond:
        self.open("c(")
        cond = self.cond()
        self.close("c)")
        return cond

    def cond(self) -> Cond:
        if self.peek() == "not":
            self.pos += 1
            return Not(self.paren_cond())
        for percept in self.percepts:
            if tuple(self.tokens[self.pos : self.pos + len(percept)]) == percept:
                self.pos += len(percept)
                return Percept(" ".join(percept))
        raise ParseError(self.pos, "a condition (a perception or 'not')", self.peek())


def tokenize(program: str | Sequence[str] | Sequence[int], vocab: Vocabulary) -> list[str]:
    """Token strings of a program given as text, token strings or token ids; `ProgramTooLarge` beyond
    MAX_PROGRAM_TOKENS, found without splitting more of a text than that."""
    if isinstance(program, str):
        tokens = [match.group() for match in itertools.islice(_TOKEN.finditer(program), MAX_PROGRAM_TOKENS + 1)]
        if len(tokens) > MAX_PROGRAM_TOKENS:
            raise _too_long()
        return tokens
    if len(program) > MAX_PROGRAM_TOKENS:
        raise _too_long()
    tokens: list[str] = []
    for position, item in enumerate(program):
        if isinstance(item, str):
            tokens.append(item)
            continue
        index = int(item)
        if not 0 <= index < vocab.num_tokens:
            raise ParseError(position, f"a token id in 0..{vocab.num_tokens - 1}", str(index))
        tokens.append(vocab.tokens[index])
    return tokens


def parse(program: str | Sequence[str] | Sequence[int], vocab: Vocabulary) -> Program:
    """Parse a whole program `DEF run m( ... m)`; raises `ParseError` naming the failing token."""
    return _Parser(tokenize(program, vocab), vocab).program()


def cond_tokens(cond: Cond) -> list[str]:
    if isinstance(cond, Not):
        return ["not", "c(", *cond_tokens(cond.cond), "c)"]
    return cond.name.split()


def block_tokens(block: Block) -> list[str]:
    out: list[str] = []
    for stmt in block:
        if isinstance(stmt, Action):
            out.append(stmt.name)
        elif isinstance(stmt, While):
            out += ["WHILE", "c(", *cond_tokens(stmt.cond), "c)", "w(", *block_tokens(stmt.body), "w)"]
        elif isinstance(stmt, Repeat):
            out += ["REPEAT", f"R={stmt.count}", "r(", *block_tokens(stmt.body), "r)"]
        elif isinstance(stmt, If):
            out += ["IF", "c(", *cond_tokens(stmt.cond), "c)", "i(", *block_tokens(stmt.body), "i)"]
        elif isinstance(stmt, IfElse):
            out += ["IFELSE", "c(", *cond_tokens(stmt.cond), "c)", "i(", *block_tokens(stmt.then), "i)"]
            out += ["ELSE", "e(", *block_tokens(stmt.orelse), "e)"]
        else:
            raise TypeError(f"not a statement: {stmt!r}")
    return out


def to_tokens(program: Program) -> list[str]:
    return ["DEF", "run", "m(", *block_tokens(program.body), "m)"]


def to_string(program: Program) -> str:
    """The demo2program text form, tokens separated by single spaces."""
    return " ".join(to_tokens(program))


def to_ids(program: Program, vocab: Vocabulary) -> list[int]:
    """Token ids, checking that every token (action, perception, count) exists in `vocab`."""
    ids = []
    for position, token in enumerate(to_tokens(program)):
        if token not in vocab.token_index:
            raise ParseError(position, f"a token of the {vocab.name} vocabulary", token)
        ids.append(vocab.token_index[token])
    return ids
