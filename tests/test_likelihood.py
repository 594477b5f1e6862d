"""The generator's likelihood of the seen worlds (plans_py.synth.likelihood) and `--choose posterior`."""

from __future__ import annotations

import math

import numpy as np
import pytest

from plans_py.data.defaults import KarelDatasetConfig
from plans_py.data.karel_generator import collect_demos
from plans_py.data.karel_states import sample_state
from plans_py.data.numpy_draws import WordStream
from plans_py.dsl import KAREL, VIZDOOM, parse
from plans_py.dsl.syntax import to_string
from plans_py.synth import likelihood
from plans_py.synth.backend import make_demos
from plans_py.synth.choice import choose
from plans_py.synth.likelihood import WORLD_SEED, WORLDS, acceptance_rate, agreement, log_likelihood, sample_worlds
from plans_py.synth.prior import fit


def program(code: str):
    return parse(code, KAREL)


def test_the_worlds_are_the_generators_draws_from_a_fixed_seed():
    worlds = sample_worlds()
    assert len(worlds) == WORLDS and sample_worlds() is worlds
    stream = WordStream(np.random.RandomState(WORLD_SEED))
    assert [sample_state(stream) for _ in range(3)] == list(worlds[:3])


def test_the_acceptance_rate_is_the_generators_rule_on_those_worlds():
    """q counts exactly the worlds on which collect_demos (the generator's own loop) keeps a demo."""
    config = KarelDatasetConfig()
    worlds = sample_worlds(60, seed=7)
    for code in ("DEF run m( move move move turnLeft move move move move m)",
                 "DEF run m( WHILE c( frontIsClear c) w( move w) turnLeft m)",
                 "DEF run m( REPEAT R=9 r( putMarker r) m)"):
        kept = collect_demos(program(code), WordStream(np.random.RandomState(7)), config, 60, 60)
        assert acceptance_rate(program(code), worlds=worlds) == (len(kept) + 0.5) / 61
        for demo in kept:  # the demos the generator keeps are runs on the same worlds
            assert demo.initial in worlds


def test_a_program_the_generator_never_keeps_has_a_small_but_positive_rate():
    # one action: far fewer than the 7 a kept demo needs; nineteen moves: a crash in an 8x8 world
    for code in ("DEF run m( turnLeft m)", "DEF run m( REPEAT R=19 r( move r) m)"):
        q = acceptance_rate(program(code))
        assert q == 0.5 / (WORLDS + 1)
    assert log_likelihood(program("DEF run m( turnLeft m)"), 3) == pytest.approx(3 * math.log(2 * (WORLDS + 1)))


def test_the_likelihood_is_karel_only():
    with pytest.raises(ValueError, match="karel only, not vizdoom"):
        acceptance_rate(parse("DEF run m( ATTACK m)", VIZDOOM), VIZDOOM)


def test_posterior_prefers_the_program_that_explains_the_worlds_better():
    """Seven putMarkers from cells with markers: `REPEAT R=7 putMarker` and `IF markersPresent` around it
    both fit. A prior that has seen mostly the plain REPEAT picks it; but the IF gives a kept demo only
    where the start cell has markers (about one world in ten), so these five worlds are far likelier
    under it, and the posterior picks the IF."""
    plain = program("DEF run m( REPEAT R=7 r( putMarker r) m)")
    guarded = program("DEF run m( IF c( markersPresent c) i( REPEAT R=7 r( putMarker r) i) m)")
    markers = [False, False, False, True, False]
    demos = make_demos([((4,) * 7, [markers] * 8)] * 5)
    prior = fit([plain] * 30 + [guarded], KAREL)
    assert choose([plain, guarded], demos, KAREL, "prior", prior).program == plain
    assert acceptance_rate(guarded) < acceptance_rate(plain) / 4
    picked = choose([plain, guarded], demos, KAREL, "posterior", prior)
    assert picked.program == guarded
    assert picked.log_prob == pytest.approx(prior.log_prob(guarded) + log_likelihood(guarded, 5))
    # A tempered likelihood counts for less: with weight 0 the prior decides alone.
    tempered = choose([plain, guarded], demos, KAREL, "posterior", prior, likelihood_weight=0.5)
    half = max(prior.log_prob(p) + 0.5 * log_likelihood(p, 5) for p in (plain, guarded))
    assert tempered.log_prob == pytest.approx(half)
    assert choose([plain, guarded], demos, KAREL, "posterior", prior, likelihood_weight=0.0).program == plain
    for mode in ("posterior", "bayes"):
        with pytest.raises(ValueError, match=f"{mode} models demo2program's karel generator only"):
            choose([parse("DEF run m( ATTACK m)", VIZDOOM)], (), VIZDOOM, mode, prior)


@pytest.mark.parametrize("mode", ["posterior", "bayes"])
def test_plans_solve_refuses_posterior_on_vizdoom_specs_before_solving(tmp_path, monkeypatch, mode):
    import plans_py.synth.runner as runner

    class FakeSpecs:
        env, ids, provenance, dataset_identity = "vizdoom", [], {}, None

        def __init__(self, path) -> None:
            pass

        def __enter__(self):
            return self

        def __exit__(self, *exc) -> None:
            pass

    monkeypatch.setattr(runner, "Specs", FakeSpecs)
    monkeypatch.setattr(runner, "_prior", lambda choose, path, profile: (None, None))
    with pytest.raises(ValueError, match=f"{mode} models demo2program's karel generator only.*vizdoom specs"):
        runner.run_solve(runner.SolveJob(tmp_path / "specs.h5", tmp_path / "out.jsonl", "z3", "plans-py", choose=mode))
    assert not (tmp_path / "out.jsonl").exists()


@pytest.mark.parametrize(("differing_worlds", "expected"), [(0, "leftIsClear"), (1, "leftIsClear"),
                                                           (20, "frontIsClear")])
def test_bayes_bets_on_the_behaviour_most_likely_programs_share(monkeypatch, differing_worlds, expected):
    """Three candidates fit the demos, alike but for the IF's condition. The prior likes frontIsClear
    best, leftIsClear and rightIsClear a little less. On the random worlds (stood in for here by 20
    made-up runs, all kept, so that the likelihood is the same for all three) frontIsClear does
    something else, while rightIsClear does what leftIsClear does on all but `differing_worlds` of
    them. `posterior` always takes frontIsClear; `bayes` takes leftIsClear while the two agree on
    enough worlds that together they are likelier to reproduce 5 unseen demos, and frontIsClear once
    they disagree everywhere."""
    names = ("frontIsClear", "leftIsClear", "rightIsClear")
    candidates = [program(f"DEF run m( move IF c( {name} c) i( turnLeft i) m)") for name in names]
    runs = {"frontIsClear": tuple((1,) * 7 if w < 10 else (0,) * 7 for w in range(20)),
            "leftIsClear": ((2,) * 7,) * 20,
            "rightIsClear": ((3,) * 7,) * differing_worlds + ((2,) * 7,) * (20 - differing_worlds)}

    def made_up_outcomes(candidate, vocab=KAREL, worlds=None):
        return runs[next(name for name in names if name in to_string(candidate))]

    monkeypatch.setattr(likelihood, "outcomes", made_up_outcomes)
    demos = make_demos([((0, 1), [[True, True, True, False, True]] * 3)] * 2)
    prior = fit([candidates[0]] * 9 + [candidates[1]] * 8 + [candidates[2]] * 8, KAREL)
    assert prior.log_prob(candidates[0]) > prior.log_prob(candidates[1]) == prior.log_prob(candidates[2])
    assert choose(candidates, demos, KAREL, "posterior", prior).program == candidates[0]
    picked = choose(candidates, demos, KAREL, "bayes", prior).program
    assert picked == candidates[names.index(expected)]
    # Program accuracy alone is the posterior's bet; an unknown metric is refused.
    assert choose(candidates, demos, KAREL, "bayes", prior, metrics=("program",)).program == candidates[0]
    with pytest.raises(ValueError, match="bayes metrics.*expected some of execution, program, sequence"):
        choose(candidates, demos, KAREL, "bayes", prior, metrics=("speed",))


def test_agreement_is_the_smoothed_share_of_the_truths_kept_worlds_reproduced():
    kept, short = (0,) * 7, (0,) * 3  # a run of 3 actions is not a demo the generator keeps
    truth = (kept, kept, kept, short)
    assert agreement(truth, truth) == 1.0
    assert agreement((kept, kept, (1,) * 7, short), truth) == pytest.approx(2.5 / 4)
    assert agreement((kept, kept, kept, None), truth) == pytest.approx(3.5 / 4)  # not on a world not kept
    assert agreement((None, None, None, None), truth) == pytest.approx(0.5 / 4)
