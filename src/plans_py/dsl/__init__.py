"""The demo2program program language: AST, token syntax, semantics, canonical form."""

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
from plans_py.dsl.semantics import Budget, Crash, Execution, Status, consistent, execute, replay
from plans_py.dsl.syntax import ParseError, parse, to_ids, to_string, to_tokens
from plans_py.dsl.vocab import KAREL, VIZDOOM, Vocabulary, vocabulary

__all__ = [
    "Action", "Block", "Budget", "Cond", "Crash", "Execution", "If", "IfElse", "KAREL", "Not",
    "ParseError", "Percept", "Program", "Repeat", "Status", "Stmt", "VIZDOOM", "Vocabulary", "While",
    "consistent", "execute", "parse", "replay", "to_ids", "to_string", "to_tokens", "vocabulary",
]
