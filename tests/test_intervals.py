"""Bootstrap intervals of a cell's accuracy and the paired statistics of `plans compare --paired`
(plans_py.evaluate.intervals): properties on random outcomes, and hand-made cases whose answer is known."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plans_py.evaluate.intervals import (
    cell_interval,
    cell_intervals,
    discordant,
    mcnemar_exact,
    paired_difference_interval,
)

FEW = 200  # replicates in the property tests: the properties hold for any number, and these stay fast


def point(outcomes):
    return 100 * sum(sum(seed) / len(seed) for seed in outcomes) / len(outcomes)


seeds_of_programs = st.integers(1, 40).flatmap(
    lambda n: st.lists(st.lists(st.booleans(), min_size=n, max_size=n), min_size=1, max_size=4))


@settings(max_examples=60, deadline=None)
@given(seeds_of_programs, st.booleans())
def test_the_interval_contains_the_point_estimate(outcomes, paired):
    lo, hi = cell_interval(outcomes, paired=paired, replicates=FEW)
    assert 0 <= lo <= point(outcomes) + 1e-9 and point(outcomes) - 1e-9 <= hi <= 100


@settings(max_examples=30, deadline=None)
@given(seeds_of_programs)
def test_the_same_outcomes_give_the_same_interval(outcomes):
    assert cell_interval(outcomes, replicates=FEW) == cell_interval(outcomes, replicates=FEW)


def test_all_right_and_all_wrong_are_degenerate():
    assert cell_interval([[True] * 50]) == (100.0, 100.0)
    assert cell_interval([[True] * 50] * 3) == (100.0, 100.0)
    assert cell_interval([[False] * 7, [False] * 7]) == (0.0, 0.0)


def test_the_interval_narrows_with_more_programs():
    widths = []
    for n in (20, 200, 2000):
        lo, hi = cell_interval([[i % 4 != 0 for i in range(n)]])  # 75 % right
        assert lo < 75 < hi
        widths.append(hi - lo)
    assert widths[0] > widths[1] > widths[2]
    # About the binomial's: 1.96 * sqrt(p (1 - p) / n), in %, within a tenth.
    assert widths[2] == pytest.approx(2 * 196 * math.sqrt(0.75 * 0.25 / 2000), rel=0.1)


def test_seeds_that_disagree_widen_the_interval():
    """Same programs, two seeds: when they agree the seed draw adds nothing; when one seed is much worse
    the seed draw makes the interval reach both seeds' accuracies."""
    same = [[i % 2 == 0 for i in range(400)]] * 2
    apart = [[i % 2 == 0 for i in range(400)], [i % 10 == 0 for i in range(400)]]  # 50 % and 10 %
    lo, hi = cell_interval(same)
    assert hi - lo < 15
    lo, hi = cell_interval(apart)
    assert lo < 15 and hi > 45


def test_one_program_draw_is_shared_by_the_seeds():
    """Two seeds that are right on exactly the same programs: paired, every replicate gives both seeds the
    same accuracy, so the interval is the one-seed interval; drawn apart, the seeds' errors average out."""
    one = [i % 3 == 0 for i in range(300)]
    assert cell_interval([one, one]) == pytest.approx(cell_interval([one]), abs=2.0)
    paired, unpaired = cell_interval([one, one]), cell_interval([one, one], paired=False)
    assert unpaired[1] - unpaired[0] < paired[1] - paired[0]


def rows(correct: list[bool], semantic: bool = False, prefix: str = "p"):
    return [{"id": f"{prefix}{i}", "execution": c, "program": c, "sequence": False,
             "semantic": ("equivalent" if c else None) if semantic else None} for i, c in enumerate(correct)]


def test_cell_intervals_are_per_metric_and_ignore_program_order():
    seed = rows([True, False, True, True] * 10)
    intervals = cell_intervals([seed, list(reversed(seed))])
    assert intervals["execution"] == intervals["program"] and intervals["sequence"] == [0.0, 0.0]
    assert intervals["semantic"] is None  # no verdicts: the cell has no semantic accuracy
    assert intervals == cell_intervals([list(reversed(seed)), seed])
    assert cell_intervals([rows([True] * 5, semantic=True)])["semantic"] == [100.0, 100.0]
    # Seeds with other programs (they should not have) are drawn apart rather than refused.
    assert cell_intervals([seed, rows([True] * 40, prefix="q")])["execution"] is not None


def test_mcnemar_exact_p_values_known_by_hand():
    assert mcnemar_exact(10, 0) == 2 * 0.5**10
    assert mcnemar_exact(0, 10) == 2 * 0.5**10
    assert mcnemar_exact(0, 0) == 1.0
    assert mcnemar_exact(4, 4) == 1.0
    # 1 against 5: 2 * (C(6,0) + C(6,1)) / 2**6 = 14 / 64.
    assert mcnemar_exact(1, 5) == 14 / 64
    assert mcnemar_exact(5, 1) == 14 / 64
    # Large counts stay exact and in [0, 1].
    assert 0 < mcnemar_exact(600, 500) < 0.01


def test_discordant_counts_and_the_paired_difference_interval():
    a = [True] * 10 + [True] * 30 + [False] * 60
    b = [False] * 10 + [True] * 30 + [False] * 60
    assert discordant(a, b) == (10, 0)
    lo, hi = paired_difference_interval(a, b)
    assert 0 < lo <= 10 <= hi  # A is 10 points better on these programs, never worse in any draw
    assert paired_difference_interval(a, a) == (0.0, 0.0)
    assert paired_difference_interval(b, a) == (-hi, -lo)
    with pytest.raises(ValueError):
        discordant(a, b[:-1])
