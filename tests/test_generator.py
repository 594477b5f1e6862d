"""The Karel generator against the original's reference values (docs/datasets.md, "Reference values") and itself."""

from plans_py.data.karel_dataset import demo_arrays
from plans_py.dsl.semantics import Budget, execute, replay
from plans_py.dsl.syntax import parse
from plans_py.dsl.vocab import KAREL
from plans_py.envs.karel import KarelWorld

REFERENCE_IDS = [
    ("no_0_prog_len_12_max_s_h_len_9", "DEF run m( move turnRight move move move turnLeft move move m)"),
    ("no_1_prog_len_16_max_s_h_len_10",
     "DEF run m( move move move move turnLeft WHILE c( frontIsClear c) w( move w) m)"),
    ("no_2_prog_len_11_max_s_h_len_8", "DEF run m( move turnRight move move turnLeft move move m)"),
    ("no_3_prog_len_20_max_s_h_len_9",
     "DEF run m( turnLeft turnLeft putMarker move move move WHILE c( not c( frontIsClear c) c) w( turnLeft w) m)"),
    ("no_4_prog_len_12_max_s_h_len_9", "DEF run m( move move move turnRight turnRight move move move m)"),
    ("no_5_prog_len_11_max_s_h_len_8", "DEF run m( move move turnLeft move move move move m)"),
    ("no_6_prog_len_11_max_s_h_len_8", "DEF run m( move move move turnLeft turnLeft move move m)"),
    ("no_7_prog_len_12_max_s_h_len_9", "DEF run m( move move move move putMarker turnRight move move m)"),
    ("no_8_prog_len_21_max_s_h_len_10",
     "DEF run m( move move move turnLeft WHILE c( frontIsClear c) w( WHILE c( frontIsClear c) w( move w) w) m)"),
    ("no_9_prog_len_11_max_s_h_len_8", "DEF run m( move move move putMarker turnRight move move m)"),
]
PROGRAM_13 = ("DEF run m( WHILE c( rightIsClear c) w( move w) REPEAT R=14 r( turnRight r) move move turnRight "
              "turnLeft m)")


def test_first_ids_and_programs_match_the_original(first_programs):
    assert [(p.id, p.code) for p in first_programs[:10]] == REFERENCE_IDS
    assert first_programs[13].code == PROGRAM_13


def test_demo_lengths_of_program_1_match_the_original(first_programs):
    program = first_programs[1]
    assert [d.num_states for d in program.seen] == [9, 10, 9, 8, 9, 8, 8, 9, 10, 9]
    assert [d.num_states for d in program.unseen] == [8, 8, 8, 10, 8]


def test_programs_are_distinct_and_demos_within_bounds(first_programs):
    assert len({p.code for p in first_programs}) == len(first_programs)
    for program in first_programs:
        assert len(program.code.split()) <= 50
        assert len(program.seen) == 10 and len(program.unseen) == 5
        assert all(8 <= d.num_states <= 20 for d in program.seen + program.unseen)


def test_interpreters_reproduce_every_demo_of_2000_programs(first_programs):
    """Replay (perception traces) and execution (evaluation budget) both give the recorded actions."""
    checked = 0
    for generated in first_programs:
        program = parse(generated.code, KAREL)
        for demos in (generated.seen, generated.unseen):
            arrays = demo_arrays(demos)
            for i, demo in enumerate(demos):
                run = execute(program, KarelWorld.from_state(demo.initial), KAREL, Budget.EVALUATION)
                assert run.ok and run.actions == demo.actions, (generated.id, i)
                trace = arrays["per"][i, : demo.num_states]
                assert replay(program, KAREL, trace).actions == demo.actions
                checked += 1
    assert checked == 2000 * 15


def test_statistics_resemble_the_original_run(first_programs):
    """Measured by running the original generator on its first 2,000 programs (docs/datasets.md)."""
    codes = [p.code for p in first_programs]
    share = lambda word: sum(word in c.split() for c in codes) / len(codes)  # noqa: E731
    assert abs(share("WHILE") - 0.319) < 0.005
    assert abs(share("REPEAT") - 0.120) < 0.005
    assert abs(share("putMarker") - 0.463) < 0.005
    seen = [d.num_states for p in first_programs for d in p.seen]
    assert abs(sum(seen) / len(seen) - 9.18) < 0.01
