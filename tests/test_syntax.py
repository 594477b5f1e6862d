import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plans_py.dsl.ast import Action, If, IfElse, Not, Percept, Program, Repeat, While
from plans_py.dsl.syntax import ParseError, parse, to_ids, to_string
from plans_py.dsl.vocab import KAREL, VIZDOOM


def conditions(vocab):
    base = st.sampled_from(vocab.perception_names).map(Percept)
    return st.recursive(base, lambda inner: inner.map(Not), max_leaves=3)


def programs(vocab):
    actions = st.sampled_from(vocab.actions).map(Action)
    cond = conditions(vocab)

    def extend(blocks):
        return st.one_of(
            st.builds(While, cond, blocks),
            st.builds(Repeat, st.sampled_from(vocab.repeat_counts), blocks),
            st.builds(If, cond, blocks),
            st.builds(IfElse, cond, blocks, blocks),
        )

    stmt = st.recursive(actions, lambda inner: extend(st.lists(inner, min_size=1, max_size=3).map(tuple)),
                        max_leaves=12)
    return st.lists(stmt, min_size=1, max_size=5).map(lambda body: Program(tuple(body)))


@pytest.mark.parametrize("vocab", [KAREL, VIZDOOM], ids=["karel", "vizdoom"])
@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_parse_print_round_trip(vocab, data):
    program = data.draw(programs(vocab))
    text = to_string(program)
    assert parse(text, vocab) == program
    assert to_string(parse(text, vocab)) == text
    assert parse(to_ids(program, vocab), vocab) == program


def test_generated_programs_round_trip(stream_prefix):
    # 200 programs hold every construct of the grammar (WHILE in about a third, REPEAT, IF, IFELSE, not);
    # test_generator.py replays all 2,000.
    programs = stream_prefix(200)
    assert {"WHILE", "REPEAT", "IF", "IFELSE", "not"} <= {word for p in programs for word in p.code.split()}
    for generated in programs:
        assert to_string(parse(generated.code, KAREL)) == generated.code


def test_vizdoom_multi_token_perceptions():
    text = "DEF run m( IFELSE c( not c( ISTHERE Demon c) c) i( ATTACK i) ELSE e( TURN_LEFT e) m)"
    program = parse(text, VIZDOOM)
    assert program.body[0].cond == Not(Percept("ISTHERE Demon"))
    assert to_string(program) == text


@pytest.mark.parametrize(
    ("text", "position", "expected"),
    [
        ("DEF run m( m)", 3, "a statement"),
        ("DEF run m( move", 4, "a statement or 'm)'"),
        ("DEF run m( WHILE c( frontIsClear c) w( move m)", 9, "a statement or 'w)'"),
        ("DEF run m( REPEAT R=20 r( move r) m)", 4, "a repeat count R=0...R=19"),
        ("DEF run m( IF c( move c) i( move i) m)", 5, "a condition"),
        ("run m( move m)", 0, "'DEF'"),
        ("DEF run m( move m) move", 5, "end of program"),
    ],
)
def test_parse_errors_name_position_and_expectation(text, position, expected):
    with pytest.raises(ParseError) as error:
        parse(text, KAREL)
    assert error.value.position == position
    assert expected in str(error.value)


def test_token_ids_out_of_range_are_reported():
    with pytest.raises(ParseError, match="token id"):
        parse([0, 1, 2, 77, 3], KAREL)


def test_vizdoom_tokens_are_not_karel_tokens():
    with pytest.raises(ParseError):
        parse("DEF run m( ATTACK m)", KAREL)
