"""The rule-based synthesizer with the in-process Z3 backend (runs everywhere, no Racket needed)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from plans_py.data.dataset import Dataset
from plans_py.dsl import KAREL, parse, to_string
from plans_py.dsl.semantics import consistent
from plans_py.formats.specs import DemoSpec, ProgramSpec, Specs
from plans_py.synth.backend import Query, make_demos
from plans_py.synth.filtering import FilterConfig, filter_steps, keep_count
from plans_py.synth.oracle import oracle_specs
from plans_py.synth.search import RESULT_KEYS, SearchConfig, solve_program
from plans_py.synth.sketches import (
    PROFILES,
    Actions,
    BlockFill,
    FilledSketch,
    IfFill,
    IfSlot,
    Profile,
    Sketch,
    WhileFill,
    WhileSlot,
    in_search_space,
    karel_ladder,
    run_filled,
    to_program,
)
from plans_py.synth.z3_backend import Z3Backend
from strategies import filled_sketches, traces_for

PAPER = PROFILES["paper"]
PLANS2020 = PROFILES["plans2020"]
# A short ladder keeps the noisy-spec tests fast: unsat answers walk the whole ladder.
SHORT = Profile("short", {"karel": karel_ladder(10)[:3]}, max_iterations=None, verify_with_dsl=True)


def demo_spec(index, actions, perceptions, action_conf=1.0, perception_conf=1.0) -> DemoSpec:
    perceptions = np.asarray(perceptions, dtype=bool)
    return DemoSpec(index, tuple(actions), np.full(len(actions), float(action_conf)), perceptions,
                    np.full(perceptions.shape, float(perception_conf)))


@pytest.fixture(scope="module")
def dataset(karel_dataset):
    return karel_dataset(1, 40, 1)


@pytest.fixture(scope="module")
def oracle(dataset, tmp_path_factory):
    path = tmp_path_factory.mktemp("specs") / "oracle.h5"
    oracle_specs(dataset, path, k=6)
    return path


def truth(dataset) -> dict:
    with Dataset(dataset) as ds:
        return {i: parse(ds.program_tokens(i), KAREL) for i in ds.split("test")}


# -- sketches -----------------------------------------------------------------------------------------


def test_ladders_follow_the_paper_heuristics():
    karel = PAPER.ladder("karel")
    assert [s.name for s in karel][:3] == ["0_if_0_while", "0_if_1_while_length_0", "0_if_1_while_length_1"]
    # Karel: every one-while sketch before the if sketch; ViZDoom: if before while.
    names = [s.name for s in karel]
    assert names.index("0_if_1_while_length_20") < names.index("1_if_0_while") < names.index("0_if_2_while")
    vizdoom = [s.name for s in PAPER.ladder("vizdoom")]
    assert vizdoom.index("1_if_0_while") < vizdoom.index("0_if_1_while")
    assert [s.cost for s in karel] == [0] + [1] * 10 + [2]
    assert PLANS2020.max_iterations == 4 and PAPER.max_iterations is None
    with pytest.raises(ValueError, match="no ladder"):
        PAPER.ladder("minecraft")


def test_profiles_bound_bodies_and_branches_as_their_constructs_files():
    """paper: Karel bodies and branches <= 10 (karel_synthax/constructs.rkt), ViZDoom <= 3; plans2020: <= 3
    everywhere (the original included vizdoom_synthax/constructs.rkt for both environments)."""

    def bounds(profile, env):
        return {slot.body_max if isinstance(slot, WhileSlot) else slot.branch_max
                for sketch in profile.ladder(env) for slot in sketch.slots if not isinstance(slot, Actions)}

    assert bounds(PAPER, "karel") == {10} and bounds(PAPER, "vizdoom") == {3}
    assert bounds(PLANS2020, "karel") == bounds(PLANS2020, "vizdoom") == {3}
    # Both kinds of slot occur in each ladder, so each bound above was really read.
    for profile in (PAPER, PLANS2020):
        for env in ("karel", "vizdoom"):
            kinds = {type(slot) for sketch in profile.ladder(env) for slot in sketch.slots}
            assert {WhileSlot, IfSlot} <= kinds


def test_to_program_prints_demo2program_syntax_with_not():
    sketch = Sketch("s", (Actions(2), WhileSlot(2), Actions(2), IfSlot(2), Actions(0)))
    filled = FilledSketch(sketch, (BlockFill((0,)), WhileFill(0, True, (1,)), BlockFill(()),
                                   IfFill(3, (), (3, 4)), BlockFill(())))
    assert to_string(to_program(filled, KAREL)) == (
        "DEF run m( move WHILE c( not c( frontIsClear c) c) w( turnLeft w) "
        "IF c( not c( markersPresent c) c) i( pickMarker putMarker i) m)"
    )
    ifelse = FilledSketch(Sketch("t", (IfSlot(1),)), (IfFill(1, (0,), (2,)),))
    assert to_string(to_program(ifelse, KAREL)) == (
        "DEF run m( IFELSE c( leftIsClear c) i( move i) ELSE e( turnRight e) m)")
    with pytest.raises(ValueError):
        FilledSketch(Sketch("u", (WhileSlot(2),)), (WhileFill(0, False, ()),))  # empty loop body


def test_in_search_space():
    ladder = PAPER.ladder("karel")
    check = lambda text: (s := in_search_space(parse(text, KAREL), ladder, KAREL)) and s.name
    assert check("DEF run m( move turnLeft m)") == "0_if_0_while"
    assert check("DEF run m( move WHILE c( frontIsClear c) w( move w) turnLeft m)") == "0_if_1_while_length_1"
    assert check("DEF run m( REPEAT R=3 r( move r) m)") == "0_if_0_while"
    assert check("DEF run m( IF c( not c( markersPresent c) c) i( putMarker i) move m)") == "1_if_0_while"
    assert check("DEF run m( WHILE c( frontIsClear c) w( IF c( markersPresent c) i( move i) w) m)") is None


# -- the sketch semantics: real loops and the original's bounded ones ------------------------------------


def test_real_loop_never_exits_silently_but_plans2020_does():
    sketch = Sketch("w", (Actions(0), WhileSlot(1), Actions(1)))
    # frontIsClear holds everywhere: a real loop would run forever, the bounded one stops after 4.
    demo = make_demos([((0, 0, 0, 0, 1), [[1, 0, 0, 0, 1]] * 6)])
    real = Z3Backend().solve(Query(sketch, demo, 5, 5, None), 10)
    bounded = Z3Backend().solve(Query(sketch, demo, 5, 5, 4), 10)
    # Every state perceives the same: no condition can be true at 0..3 and false at 4.
    assert real.status == "unsat" and bounded.status == "sat"
    fill = FilledSketch(sketch, (BlockFill(()), WhileFill(0, False, (0,)), BlockFill((1,))))
    assert run_filled(fill, demo[0].perceptions, 4, 10) == demo[0].actions
    assert run_filled(fill, demo[0].perceptions, None, 10) is None


def test_loop_must_end_exactly_at_the_end_of_the_demo():
    sketch = Sketch("w", (Actions(0), WhileSlot(1), Actions(0)))
    # while frontIsClear: move, on a trace where the front is clear after the last move too
    demo = make_demos([((0, 0), [[1, 0, 0, 0, 1], [1, 0, 0, 0, 1], [1, 0, 0, 0, 1]])])
    assert Z3Backend().solve(Query(sketch, demo, 5, 5, None), 10).status == "unsat"
    # with a perception that turns false at the end, it is the ordinary while loop
    ends = make_demos([((0, 0), [[1, 0, 0, 0, 1], [1, 0, 0, 0, 1], [0, 0, 0, 0, 1]])])
    outcome = Z3Backend().solve(Query(sketch, ends, 5, 5, None), 10)
    assert outcome.status == "sat"
    # frontIsClear is the only perception true at 0 and 1 and false at 2
    assert to_string(to_program(outcome.filled, KAREL)) == "DEF run m( WHILE c( frontIsClear c) w( move w) m)"


def test_a_perception_vector_with_nothing_true():
    # Regression: on such a row a while condition is just its negation flag.
    sketch = Sketch("w", (Actions(0), WhileSlot(1), Actions(1)))
    demos = make_demos([((0, 0, 1), [[1, 0, 0, 0, 0], [1, 0, 0, 0, 0], [0, 0, 0, 0, 0], [0, 0, 0, 0, 0]]),
                        ((1,), [[0, 0, 0, 0, 0], [1, 1, 1, 1, 1]])])
    outcome = Z3Backend().solve(Query(sketch, demos, 5, 5, None), 10)
    assert outcome.status == "sat"
    assert to_string(to_program(outcome.filled, KAREL)) == "DEF run m( WHILE c( frontIsClear c) w( move w) turnLeft m)"


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(filled_sketches(), st.integers(0, 2**31), st.sampled_from([None, 4]))
def test_z3_finds_a_filling_that_reproduces_every_demo(filled, seed, bound):
    demos = traces_for(filled, seed, 3, bound)
    assume(demos)  # a sketch that crashes or runs too long on every trace has no demos to fit
    outcome = Z3Backend().solve(Query(filled.sketch, demos, 5, 5, bound), 30)
    assert outcome.status == "sat"
    for demo in demos:
        assert run_filled(outcome.filled, demo.perceptions, bound, 40) == demo.actions
        if bound is None and demo.actions:
            assert consistent(to_program(outcome.filled, KAREL), KAREL, demo.actions, demo.perceptions)


def test_every_z3_query_has_a_timeout():
    rng = np.random.default_rng(0)
    demos = make_demos([((0,) * 15, (rng.random((16, 5)) < 0.5).tolist()) for _ in range(10)])
    outcome = Z3Backend().solve(Query(PAPER.ladder("karel")[-1], demos, 5, 5, None), 0.001)
    assert outcome.status == "timeout" and outcome.filled is None


def test_contradictory_demos_are_unsat():
    same = [[1, 0, 0, 0, 1]] * 3
    demos = make_demos([((0, 0), same), ((1, 1), same)])
    for sketch in PAPER.ladder("karel")[:4]:
        assert Z3Backend().solve(Query(sketch, demos, 5, 5, None), 10).status == "unsat"


# -- filtering --------------------------------------------------------------------------------------


def test_static_and_dynamic_filtering():
    rows = [[1, 0, 0, 0, 1]] * 2
    demos = [demo_spec(0, (0,), rows), demo_spec(1, (0,), rows, action_conf=0.5),
             demo_spec(2, (0,), rows, perception_conf=0.89), demo_spec(3, (0,), rows, perception_conf=0.95),
             demo_spec(4, (0,), rows, action_conf=0.98)]
    assert [s.kept for s in filter_steps(demos, FilterConfig("none"))] == [(0, 1, 2, 3, 4)]
    # paper: keep at >= threshold (demo 4 at exactly 0.98 stays); the original's <= would drop it
    assert [s.kept for s in filter_steps(demos, FilterConfig("static"))] == [(0, 3, 4)]
    original = FilterConfig("static", keep_at_threshold=False)
    assert [s.kept for s in filter_steps(demos, original)] == [(0, 3)]
    steps = list(filter_steps(demos, FilterConfig("dynamic")))
    # 4 demos pass the action filter, ranked 0, 4 (conf 1), 3 (0.95), 2 (0.89)
    assert steps[0].kept == (0, 4, 3, 2) and steps[0].step == 0 and steps[0].value == 1.0
    assert [len(s.kept) for s in steps] == [4, 3, 2, 1]
    assert keep_count(0.7, 10) == 7 and keep_count(0.95, 10) == 10 and keep_count(0.1, 3) == 1


def test_zero_kept_demos_is_no_demos_never_solved():
    rows = [[1, 0, 0, 0, 1]] * 2
    spec = ProgramSpec("p", (demo_spec(0, (0,), rows, action_conf=0.2), demo_spec(1, (0,), rows, action_conf=0.3)))
    for mode in ("static", "dynamic"):
        config = SearchConfig("karel", KAREL, PAPER, FilterConfig(mode), 10)
        result = solve_program(spec, Z3Backend(), config)
        assert result["status"] == "no_demos" and result["program"] is None
        assert result["kept_demos"] == [] and result["filter_kept"] == []
        assert set(result) == set(RESULT_KEYS)


def test_every_outcome_records_what_the_filter_kept():
    # Same perceptions, different actions: no program fits both demos, any one demo alone is easy.
    same = [[1, 0, 0, 0, 1]] * 3
    spec = ProgramSpec("p", (demo_spec(0, (0, 0), same), demo_spec(1, (1, 1), same, perception_conf=0.95)))
    for mode in ("none", "static"):
        result = solve_program(spec, Z3Backend(), SearchConfig("karel", KAREL, SHORT, FilterConfig(mode), 10))
        # Both demos reached the solver, which failed: not "0 kept" as an empty list would say.
        assert result["status"] == "unsat" and result["kept_demos"] == [0, 1]
        assert result["filter_kept"] == [[0, 1]]
    result = solve_program(spec, Z3Backend(), SearchConfig("karel", KAREL, SHORT, FilterConfig("dynamic"), 10))
    # Dynamic walks 2 demos (unsat), then the most confident one alone (solved).
    assert result["status"] == "solved" and result["kept_demos"] == [0]
    assert result["filter_kept"] == [[0, 1], [0]]


# -- the whole search on ground-truth and noisy specs ----------------------------------------------------


def test_oracle_specs_solve_every_program_in_the_search_space(dataset, oracle):
    programs = truth(dataset)
    config = SearchConfig("karel", KAREL, PAPER, FilterConfig("dynamic"), 30)  # Karel + dynamic: no crash
    backend = Z3Backend()
    with Specs(oracle) as specs:
        assert specs.env == "karel" and specs.k == 6
        for spec in list(specs)[:20]:
            result = solve_program(spec, backend, config)
            if in_search_space(programs[spec.id], PAPER.ladder("karel"), KAREL) is not None:
                assert result["status"] == "solved", (spec.id, result)
            if result["status"] == "solved":
                assert result["filter_step"] == 0 and result["kept_demos"] == list(range(6))
                program = parse(result["program"], KAREL)
                for demo in spec.demos:  # independent re-check with the dsl interpreter
                    assert consistent(program, KAREL, demo.actions, demo.perception_lists())


def correct_on_clean_demos(result, clean) -> bool:
    if result["status"] != "solved":
        return False
    program = parse(result["program"], KAREL)
    return all(consistent(program, KAREL, d.actions, d.perception_lists()) for d in clean.demos)


def test_filtering_recovers_programs_that_none_loses(dataset, tmp_path):
    noisy_path = tmp_path / "noisy.h5"
    summary = oracle_specs(dataset, noisy_path, k=8, noise=0.01, seed=3)
    assert summary["corrupted_demos"] > 0
    assert summary["exact_demo_fraction"] == 1 - summary["corrupted_demos"] / summary["demos"] < 1
    clean_path = tmp_path / "clean.h5"
    oracle_specs(dataset, clean_path, k=8)
    programs = truth(dataset)
    backend = Z3Backend()
    wins = {mode: 0 for mode in ("none", "static", "dynamic")}
    with Specs(noisy_path) as noisy, Specs(clean_path) as clean:
        ids = [i for i in noisy.ids if in_search_space(programs[i], SHORT.ladder("karel"), KAREL)][:12]
        for program_id in ids:
            for mode in wins:
                result = solve_program(noisy[program_id], backend, SearchConfig("karel", KAREL, SHORT,
                                                                                FilterConfig(mode), 30))
                wins[mode] += correct_on_clean_demos(result, clean[program_id])
    assert wins["static"] > wins["none"]
    assert wins["dynamic"] > wins["none"]


def test_noise_is_reproducible_and_lowers_confidence(dataset, tmp_path):
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    oracle_specs(dataset, a, k=3, noise=0.05, seed=7)
    oracle_specs(dataset, b, k=3, noise=0.05, seed=7)
    with Specs(a) as sa, Specs(b) as sb, Dataset(dataset) as ds:
        assert sa.source.startswith("oracle+noise")
        for program_id in sa.ids[:10]:
            for da, db in zip(sa[program_id].demos, sb[program_id].demos, strict=True):
                assert da.actions == db.actions and np.array_equal(da.perception_conf, db.perception_conf)
                seen = ds.record(program_id, with_states=False).seen
                wrong = np.array(da.actions) != np.array(seen.demo_actions(da.demo_index))
                assert (da.action_conf[wrong] < 0.98).all() and (da.action_conf[~wrong] >= 0.98).all()


# -- the command line --------------------------------------------------------------------------------


def test_cli_infer_and_solve_are_resumable(dataset, tmp_path):
    from plans_py.cli import cli

    runner = CliRunner()
    specs = tmp_path / "specs.h5"
    result = runner.invoke(cli, ["infer", str(dataset), "--oracle", "--k", "4", "--out", str(specs)])
    assert result.exit_code == 0, result.output
    with Specs(specs) as s:
        first = s.ids[:5]
    out = tmp_path / "solutions.jsonl"
    from plans_py.synth.runner import SolveJob, run_solve

    counts = run_solve(SolveJob(specs, out, "z3", ids=first[:3]))
    assert sum(counts.values()) == 3
    lines = out.read_text().splitlines()
    records = [json.loads(line) for line in lines]
    assert all(list(r) == list(RESULT_KEYS) for r in records)
    # a torn last line (crash mid-write) is dropped and redone
    out.write_text("\n".join(lines[:2]) + "\n" + lines[2][:20])
    result = runner.invoke(cli, ["solve", str(specs), "--backend", "z3", "--out", str(out), "--timeout", "30"])
    assert result.exit_code == 0, result.output
    again = [json.loads(line) for line in out.read_text().splitlines()]
    ids = [r["id"] for r in again]
    assert len(ids) == len(set(ids)) == 40
    assert ids[:2] == [r["id"] for r in records[:2]]
    meta = json.loads((tmp_path / "solutions.jsonl.meta.json").read_text())
    assert meta["backend"]["backend"] == "z3" and meta["profile"] == "paper"
    # re-running solves nothing new
    result = runner.invoke(cli, ["solve", str(specs), "--backend", "z3", "--out", str(out)])
    assert result.exit_code == 0 and len(out.read_text().splitlines()) == 40
    # a different configuration into the same file is refused
    mixed = runner.invoke(cli, ["solve", str(specs), "--backend", "z3", "--filter", "static", "--out", str(out)])
    assert mixed.exit_code != 0 and "choose another --out" in str(mixed.exception)


def test_cli_infer_needs_exactly_one_source(dataset, tmp_path):
    from plans_py.cli import cli

    runner = CliRunner()
    neither = runner.invoke(cli, ["infer", str(dataset), "--out", str(tmp_path / "x.h5")])
    assert neither.exit_code != 0 and "either a trained network (RUN_DIR or --checkpoint)" in neither.output
    both = runner.invoke(cli, ["infer", str(dataset), str(tmp_path), "--oracle", "--out", str(tmp_path / "x.h5")])
    assert both.exit_code != 0


def test_vizdoom_prefers_if_and_accepts_every_filter():
    from plans_py.dsl import VIZDOOM

    # IF ISTHERE Demon: ATTACK, then MOVE_FORWARD  (perception 0 = ISTHERE Demon)
    def demo(index, demon):
        rows = [[demon, 0, 0, 0, 0, 0]] * (3 if demon else 2)
        actions = (6, 0) if demon else (0,)
        return demo_spec(index, actions, rows, perception_conf=0.95)

    spec = ProgramSpec("v", (demo(0, 1), demo(1, 0), demo(2, 1)))
    for mode in ("none", "static", "dynamic"):
        result = solve_program(spec, Z3Backend(), SearchConfig("vizdoom", VIZDOOM, PAPER, FilterConfig(mode), 10))
        assert result["status"] == "solved" and result["sketch"] == "1_if_0_while", result
        assert result["program"] == "DEF run m( IF c( ISTHERE Demon c) i( ATTACK i) MOVE_FORWARD m)"


def test_plans2020_profile_runs_with_the_original_bounds(oracle):
    config = SearchConfig("karel", KAREL, PLANS2020, FilterConfig("none"), 30)
    backend = Z3Backend()
    with Specs(oracle) as specs:
        results = [solve_program(spec, backend, config) for spec in list(specs)[:8]]
    assert all(r["status"] in ("solved", "unsat") and r["profile"] == "plans2020" for r in results)
    assert sum(r["status"] == "solved" for r in results) >= 6


@settings(max_examples=40, deadline=None)
@given(filled_sketches(), st.integers(0, 2**31))
def test_hoisting_a_common_suffix_changes_no_run(filled, seed):
    from plans_py.synth.sketches import hoist_common_suffix

    hoisted = hoist_common_suffix(filled)
    rng = np.random.default_rng(seed)
    for _ in range(5):
        rows = rng.random((30, 5)) < 0.5
        assert run_filled(hoisted, rows, None, 25) == run_filled(filled, rows, None, 25)
