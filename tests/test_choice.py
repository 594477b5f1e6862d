"""Program choice (profile plans-py): candidates, `--choose first|prior`, and the paper profiles unchanged."""

from __future__ import annotations

import json

import pytest
from tests.test_answers import ANSWERS

from plans_py.dsl import KAREL, parse
from plans_py.dsl.semantics import consistent
from plans_py.formats.solutions import CHOICE_KEYS, RESULT_KEYS
from plans_py.synth.filtering import FilterConfig
from plans_py.synth.runner import SolveJob, run_solve
from plans_py.synth.search import SearchConfig, solve_program
from plans_py.synth.sketches import PROFILES
from plans_py.synth.z3_backend import Z3Backend


def test_plans_py_first_keeps_the_papers_program_and_counts_candidates():
    """On the reference answers (which tests/test_answers.py ties to the code, both profiles solved from
    the same specs): plans-py's first candidate is the paper profile's answer to the same first query."""
    def reference(name: str) -> list[dict]:
        return [json.loads(line) for line in (ANSWERS / f"{name}.jsonl").read_text().splitlines()]

    by_id = {r["id"]: r for r in reference("paper")}
    records = reference("plans-py_first")
    assert records and all(record["id"] in by_id for record in records)
    more = 0
    for record in records:
        assert list(record) == list(RESULT_KEYS + CHOICE_KEYS)
        assert record["choose"] == "first"
        theirs = by_id[record["id"]]
        assert record["status"] == theirs["status"]
        if record["status"] == "solved":
            assert record["program"] == theirs["program"] and record["sketch"] == theirs["sketch"]
            assert record["candidates"] >= 1
            more += record["candidates"] > 1
    assert more > 0  # some programs have other consistent programs: the enumeration found them


def test_every_candidate_fits_the_kept_demos(karel_oracle_k6):
    from plans_py.formats.specs import Specs

    config = SearchConfig("karel", KAREL, PROFILES["plans-py"], FilterConfig("none"), 30.0)
    backend = Z3Backend()
    with Specs(karel_oracle_k6) as specs:
        for program_id in list(specs.ids)[:10]:
            spec = specs[program_id]
            record = solve_program(spec, backend, config)
            if record["status"] != "solved":
                continue
            program = parse(record["program"], KAREL)
            for demo in spec.demos:
                assert consistent(program, KAREL, demo.actions, demo.perception_lists())


def test_choose_and_prior_need_a_profile_with_candidates(karel_oracle_k6, tmp_path):
    with pytest.raises(ValueError, match="plans-py"):
        run_solve(SolveJob(karel_oracle_k6, tmp_path / "a.jsonl", "z3", "paper", choose="prior"))
    with pytest.raises(ValueError, match="--prior"):
        run_solve(SolveJob(karel_oracle_k6, tmp_path / "b.jsonl", "z3", "plans-py", choose="prior"))
    with pytest.raises(ValueError, match="--choose vote needs --prior"):
        run_solve(SolveJob(karel_oracle_k6, tmp_path / "c.jsonl", "z3", "plans-py", choose="vote"))
    assert not any((tmp_path / name).exists() for name in ("a.jsonl", "b.jsonl", "c.jsonl"))


def _prior_of(codes: list[str]):
    from plans_py.synth.prior import fit

    return fit([parse(code, KAREL) for code in codes], KAREL)


def test_the_prior_picks_the_generators_surface_form():
    """Three moves then a turn: a prior that has seen REPEATs of moves picks the folded form, one that has
    seen only straight lines keeps the unrolled one; both are consistent with the demo."""
    from plans_py.synth.backend import make_demos
    from plans_py.synth.choice import choose

    program = parse("DEF run m( move move move turnLeft m)", KAREL)
    demos = make_demos([((0, 0, 0, 1), [[False] * KAREL.num_perceptions] * 5)])
    folded = _prior_of(["DEF run m( REPEAT R=3 r( move r) turnLeft m)"] * 20 + ["DEF run m( putMarker m)"])
    flat = _prior_of(["DEF run m( move move move turnLeft m)"] * 20 + ["DEF run m( putMarker m)"])
    picked = choose([program], demos, KAREL, "prior", folded)
    assert picked.program == parse("DEF run m( REPEAT R=3 r( move r) turnLeft m)", KAREL)
    assert picked.forms > 1 and picked.log_prob >= picked.runner_up_log_prob
    assert choose([program], demos, KAREL, "prior", flat).program == program
    assert choose([program], demos, KAREL, "first", folded).program == program


def test_forms_are_checked_lazily_with_the_answer_of_checking_them_all():
    """The likeliest form fails the kept demo (its complement rewrite needs noMarkersPresent to be the
    negation of markersPresent, which these perceptions are not): `choose` runs the demos on the ranked
    forms only until two pass, and must answer as if every form had been checked first."""
    from plans_py.dsl.rewrites import check_forms, surface_forms
    from plans_py.dsl.syntax import to_string
    from plans_py.synth.backend import make_demos
    from plans_py.synth.choice import choose

    program = parse("DEF run m( IFELSE c( markersPresent c) i( pickMarker i) ELSE e( putMarker e) m)", KAREL)
    seen = [False, False, False, True, True]  # markersPresent and noMarkersPresent both true
    demos = make_demos([((KAREL.actions.index("pickMarker"),), [seen, seen])])
    prior = _prior_of(["DEF run m( IFELSE c( noMarkersPresent c) i( putMarker i) ELSE e( pickMarker e) m)"] * 20
                      + [to_string(program)] * 5 + ["DEF run m( putMarker m)"])
    forms = surface_forms(program, KAREL)
    passing = check_forms(forms, KAREL, demos)
    best_of_all = max(forms, key=prior.log_prob)
    assert best_of_all not in passing  # the case this test is about
    ranked = sorted(passing, key=lambda form: -prior.log_prob(form))  # stable: found order among ties
    picked = choose([program], demos, KAREL, "prior", prior)
    assert picked.program == ranked[0]
    assert picked.log_prob == prior.log_prob(ranked[0]) and picked.runner_up_log_prob == prior.log_prob(ranked[1])
    assert picked.forms == len({to_string(form) for form in forms})  # every distinct form was scored


def test_choose_prior_end_to_end_is_deterministic_and_fits_the_demos(karel_oracle_k6, first_programs, tmp_path):
    from plans_py.formats.specs import Specs

    prior = _prior_of([p.code for p in first_programs[:500]])
    backend = Z3Backend()
    config = SearchConfig("karel", KAREL, PROFILES["plans-py"], FilterConfig("none"), 30.0, "prior", prior)
    with Specs(karel_oracle_k6) as specs:
        for program_id in list(specs.ids)[:4]:
            spec = specs[program_id]
            first, again = solve_program(spec, backend, config), solve_program(spec, backend, config)
            assert first["program"] == again["program"]
            if first["status"] != "solved":
                continue
            assert first["log_prob"] is not None and first["candidates"] >= 1
            if first["runner_up_log_prob"] is not None:
                assert first["log_prob"] >= first["runner_up_log_prob"]
            program = parse(first["program"], KAREL)
            for demo in spec.demos:
                assert consistent(program, KAREL, demo.actions, demo.perception_lists())


def test_loop_neighbours_swap_one_if_or_while_anywhere_in_the_tree():
    from plans_py.dsl.syntax import to_string
    from plans_py.synth.choice import loop_neighbours

    program = parse("DEF run m( IF c( frontIsClear c) i( move i) REPEAT R=2 r( WHILE c( leftIsClear c) "
                    "w( turnLeft w) r) m)", KAREL)
    assert [to_string(n) for n in loop_neighbours(program)] == [
        "DEF run m( WHILE c( frontIsClear c) w( move w) REPEAT R=2 r( WHILE c( leftIsClear c) w( turnLeft w) r) m)",
        "DEF run m( IF c( frontIsClear c) i( move i) REPEAT R=2 r( IF c( leftIsClear c) i( turnLeft i) r) m)",
    ]
    assert loop_neighbours(parse("DEF run m( move turnLeft m)", KAREL)) == ()


def _front_demo(clear_steps: int) -> tuple[tuple[int, ...], list[list[bool]]]:
    """`move` while the front is clear, `clear_steps` times, then the front is blocked."""
    front, move = KAREL.perception_index["frontIsClear"], KAREL.action_index["move"]
    rows = [[i == front for i in range(KAREL.num_perceptions)] for _ in range(clear_steps)]
    return (move,) * clear_steps, rows + [[False] * KAREL.num_perceptions]


def test_vote_lets_the_dropped_demos_pick_a_loop_over_the_prior():
    """One kept demo with a single move fits `IF front move` and `WHILE front move`; a prior that has
    seen only IFs picks the IF. A dropped demo with two moves fits only the WHILE: `vote` picks it,
    although only the IF was found; without a dropped demo `vote` agrees with `prior`."""
    from plans_py.synth.backend import make_demos
    from plans_py.synth.choice import agreeing, choose

    as_if = parse("DEF run m( IF c( frontIsClear c) i( move i) m)", KAREL)
    as_while = parse("DEF run m( WHILE c( frontIsClear c) w( move w) m)", KAREL)
    kept, dropped = make_demos([_front_demo(1)]), make_demos([_front_demo(2)])
    prior = _prior_of(["DEF run m( IF c( frontIsClear c) i( move i) m)"] * 20
                      + ["DEF run m( WHILE c( leftIsClear c) w( turnLeft w) m)"])
    assert agreeing(as_while, KAREL, dropped) == 1 and agreeing(as_if, KAREL, dropped) == 0
    assert choose([as_if], kept, KAREL, "prior", prior, dropped).program == as_if
    assert choose([as_if], kept, KAREL, "vote", prior, dropped).program == as_while
    assert choose([as_if], kept, KAREL, "vote", prior).program == as_if
    with pytest.raises(ValueError, match="--choose vote needs a prior"):
        choose([as_if], kept, KAREL, "vote", None, dropped)


def test_choose_vote_end_to_end_fits_the_kept_demos(karel_oracle_k6):
    """Through the search with a filter that drops demos: every chosen program fits what was kept."""
    import dataclasses

    from plans_py.formats.specs import Specs

    prior = _prior_of(["DEF run m( move m)", "DEF run m( IF c( frontIsClear c) i( move i) m)"])
    config = SearchConfig("karel", KAREL, PROFILES["plans-py"], FilterConfig("dynamic"), 30.0, "vote", prior)
    backend = Z3Backend()
    with Specs(karel_oracle_k6) as specs:
        for program_id in list(specs.ids)[:4]:
            spec = specs[program_id]
            # the first demo is made wrong (every action shifted) and the least confident, so that the
            # smaller proportions drop it and it votes
            bad = spec.demos[0]
            low = dataclasses.replace(bad, actions=tuple((a + 1) % 5 for a in bad.actions),
                                      perception_conf=bad.perception_conf * 0.5)
            spec = dataclasses.replace(spec, demos=(low, *spec.demos[1:]))
            record, again = solve_program(spec, backend, config), solve_program(spec, backend, config)
            assert record["program"] == again["program"] and record["kept_demos"] == again["kept_demos"]
            if record["status"] != "solved":
                continue
            assert record["choose"] == "vote"
            program = parse(record["program"], KAREL)
            by_index = {d.demo_index: d for d in spec.demos}
            for index in record["kept_demos"]:
                demo = by_index[index]
                assert consistent(program, KAREL, demo.actions, demo.perception_lists())


def test_the_search_gives_each_choice_its_own_likelihood_weight(karel_oracle_k6, first_programs, monkeypatch):
    """`posterior` keeps Bayes' rule (weight 1); `bayes` gets the profile's tempered weight and metrics."""
    import plans_py.synth.search as search
    from plans_py.formats.specs import Specs
    from plans_py.synth.sketches import PLANS_PY_BAYES_LIKELIHOOD_WEIGHT, PLANS_PY_BAYES_METRICS

    seen = []

    def spy(programs, demos, vocab, mode, prior, dropped, weight, metrics):
        seen.append((mode, weight, metrics))
        return search.choose.__wrapped__(programs, demos, vocab, "prior", prior)

    spy.__wrapped__ = search.choose
    monkeypatch.setattr(search, "choose", spy)
    prior = _prior_of([p.code for p in first_programs[:200]])
    with Specs(karel_oracle_k6) as specs:
        spec = next(specs[i] for i in specs.ids)
    for mode in ("posterior", "bayes"):
        config = SearchConfig("karel", KAREL, PROFILES["plans-py"], FilterConfig("none"), 30.0, mode, prior)
        assert solve_program(spec, Z3Backend(), config)["status"] == "solved"
    assert seen == [("posterior", 1.0, PROFILES["plans-py"].bayes_metrics),
                    ("bayes", PLANS_PY_BAYES_LIKELIHOOD_WEIGHT, PLANS_PY_BAYES_METRICS)]
    assert PLANS_PY_BAYES_LIKELIHOOD_WEIGHT != 1.0
