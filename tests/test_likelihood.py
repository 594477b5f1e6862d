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
from plans_py.synth.backend import make_demos
from plans_py.synth.choice import choose
from plans_py.synth.likelihood import WORLD_SEED, WORLDS, acceptance_rate, log_likelihood, sample_worlds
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
    with pytest.raises(ValueError, match="posterior models demo2program's karel generator only"):
        choose([parse("DEF run m( ATTACK m)", VIZDOOM)], (), VIZDOOM, "posterior", prior)


def test_plans_solve_refuses_posterior_on_vizdoom_specs_before_solving(tmp_path, monkeypatch):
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
    with pytest.raises(ValueError, match="posterior models demo2program's karel generator only.*vizdoom specs"):
        runner.run_solve(tmp_path / "specs.h5", tmp_path / "out.jsonl", "z3", "plans-py", choose="posterior")
    assert not (tmp_path / "out.jsonl").exists()
