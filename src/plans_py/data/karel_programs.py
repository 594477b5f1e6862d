"""demo2program's random Karel program sampler (`dsl_prob.py` `random_tokens`), bit-exact.

Top-down expansion of the grammar of demo2program's `karel_env/dsl/dsl_prob.py`
(`random_tokens`) from `prog`, depth first, left to right.
Every non-terminal expansion draws one `choice` (single-alternative ones too); every `INT` draws
`randint(0, 20)`. A `stmt` deeper than `max_depth` (or nested deeper than `max_nesting`) becomes an
`action`. Children get depth + 1; `while`, `repeat`, `if` and `ifelse` children also nesting + 1.
"""

from __future__ import annotations

from plans_py.data.numpy_draws import WordStream, choice_cdf

# symbol -> (alternatives, probabilities); an alternative is a tuple of symbols and terminals.
GRAMMAR: dict[str, tuple[tuple[tuple[str, ...], ...], tuple[float, ...]]] = {
    "prog": ((("DEF", "run", "m(", "stmt", "m)"),), (1.0,)),
    "stmt": (
        (("while",), ("repeat",), ("stmt_stmt",), ("action",), ("if",), ("ifelse",)),
        (0.10, 0.02, 0.70, 0.16, 0.01, 0.01),
    ),
    "stmt_stmt": ((("stmt", "stmt"),), (1.0,)),
    "while": ((("WHILE", "c(", "cond", "c)", "w(", "stmt", "w)"),), (1.0,)),
    "repeat": ((("REPEAT", "cste", "r(", "stmt", "r)"),), (1.0,)),
    "if": ((("IF", "c(", "cond", "c)", "i(", "stmt", "i)"),), (1.0,)),
    "ifelse": (
        (("IFELSE", "c(", "cond", "c)", "i(", "stmt", "i)", "ELSE", "e(", "stmt", "e)"),),
        (1.0,),
    ),
    "cond": ((("cond_without_not",), ("not", "c(", "cond_without_not", "c)")), (0.9, 0.1)),
    "cond_without_not": (
        (("frontIsClear",), ("leftIsClear",), ("rightIsClear",), ("markersPresent",),
         ("noMarkersPresent",)),
        (0.70, 0.10, 0.10, 0.05, 0.05),
    ),
    "action": (
        (("move",), ("turnRight",), ("turnLeft",), ("pickMarker",), ("putMarker",)),
        (0.70, 0.10, 0.10, 0.05, 0.05),
    ),
    "cste": ((("INT",),), (1.0,)),
}
NESTING_SYMBOLS = frozenset({"while", "repeat", "if", "ifelse"})
INT_RANGE = 20  # R=0 ... R=19, uniform

_CDFS = {symbol: choice_cdf(probs) for symbol, (_, probs) in GRAMMAR.items()}


def sample_program_tokens(stream: WordStream, max_depth: int = 6, max_nesting: int = 4) -> list[str]:
    """One random program as a list of tokens, consuming `stream` as demo2program does."""
    tokens: list[str] = []

    def expand(symbol: str, depth: int, nesting: int) -> None:
        if symbol == "stmt" and (nesting > max_nesting or depth > max_depth):
            symbol = "action"
        alternatives, _ = GRAMMAR[symbol]
        for item in alternatives[stream.choice(_CDFS[symbol])]:
            if item in GRAMMAR:
                expand(item, depth + 1, nesting + 1 if item in NESTING_SYMBOLS else nesting)
            elif item == "INT":
                tokens.append(f"R={stream.randint(INT_RANGE)}")
            else:
                tokens.append(item)

    expand("prog", 0, 0)
    return tokens
