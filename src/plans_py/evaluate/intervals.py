"""Bootstrap intervals and paired tests on per-program boolean outcomes (docs/evaluation.md, "Intervals
and paired comparisons").

Pure functions: outcomes in, numbers out; the only randomness is a generator made here from a fixed
seed, so the same outcomes always give the same interval.

* `cell_interval`: a 95 % percentile interval of a cell's accuracy (mean over seeds of the share of
  correct programs). Two-level bootstrap, paired across seeds: each replicate draws the programs with
  replacement once and uses that same draw in every seed (the seeds solved the same test programs, so
  a hard program is hard for all of them), then draws the seeds with replacement and averages the
  chosen seeds' accuracies on the drawn programs. With one seed it is the ordinary bootstrap over
  programs. When the seeds' program sets differ (they should not), each seed's programs are drawn on
  their own, since there is no pairing to keep.
* `mcnemar_exact`: the exact McNemar test, two-sided: binomial(n, 1/2) on the discordant programs.
* `paired_difference_interval`: a 95 % percentile interval of accuracy(A) - accuracy(B), drawing the
  programs with replacement and keeping each program's pair of outcomes together.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

REPLICATES = 2000
CONFIDENCE = 0.95
RNG_SEED = 20240601  # fixed: an interval is a function of the outcomes alone
METHOD = ("percentile bootstrap: programs drawn with replacement (one draw shared by all seeds of a "
          "replicate), then seeds drawn with replacement")


def _percentile_interval(replicates: np.ndarray, confidence: float) -> tuple[float, float]:
    tail = (1.0 - confidence) / 2.0
    lo, hi = np.quantile(replicates, [tail, 1.0 - tail])
    return float(lo), float(hi)


def _draw_programs(rng: np.random.Generator, matrix: np.ndarray, replicates: int) -> np.ndarray:
    """Accuracy (fraction) per (replicate, row) of `matrix` (rows x programs of 0/1) when each replicate
    draws the programs (columns) with replacement, one draw for all rows. Drawing n programs with
    replacement is drawing how many of them have each distinct column of outcomes: a multinomial over
    the distinct columns (at most 2**rows of them), the same distribution as drawing indices and much
    faster than it for thousands of programs."""
    n = matrix.shape[1]
    patterns, counts = np.unique(matrix, axis=1, return_counts=True)
    drawn = rng.multinomial(n, counts / n, size=replicates)  # replicates x patterns
    return drawn @ patterns.T / n


def _as_matrix(outcomes: Sequence[Sequence[bool]]) -> np.ndarray:
    return np.asarray([[bool(v) for v in seed] for seed in outcomes], dtype=np.float64)


def cell_interval(
    outcomes: Sequence[Sequence[bool]],
    paired: bool = True,
    replicates: int = REPLICATES,
    confidence: float = CONFIDENCE,
    seed: int = RNG_SEED,
) -> tuple[float, float]:
    """The interval (in %) of the mean over seeds of each seed's accuracy; `outcomes[s][i]` is whether
    program i is right in seed s. `paired`: program i is the same program in every seed (all seeds then
    have the same number of programs), so one program draw serves all seeds of a replicate."""
    if not outcomes or any(len(seed) == 0 for seed in outcomes):
        raise ValueError("an interval needs at least one seed and one program per seed")
    rng = np.random.default_rng(seed)
    num_seeds = len(outcomes)
    if paired:
        if len({len(seed_outcomes) for seed_outcomes in outcomes}) != 1:
            raise ValueError("paired outcomes need the same number of programs in every seed")
        per_seed = _draw_programs(rng, _as_matrix(outcomes), replicates)  # replicates x seeds
    else:
        per_seed = np.concatenate(
            [_draw_programs(rng, _as_matrix([seed_outcomes]), replicates) for seed_outcomes in outcomes], axis=1)
    if num_seeds > 1:
        chosen = rng.integers(0, num_seeds, size=(replicates, num_seeds))
        per_replicate = np.take_along_axis(per_seed, chosen, axis=1).mean(axis=1)
    else:
        per_replicate = per_seed[:, 0]
    lo, hi = _percentile_interval(100.0 * per_replicate, confidence)
    return _tidy(lo), _tidy(hi)


def _tidy(value: float) -> float:
    """Rounded to 1e-9 %: float noise of the summation order must not show in a results file."""
    return round(value, 9) + 0.0


METRICS = ("execution", "program", "sequence", "semantic")


def row_outcome(row: dict[str, Any], metric: str) -> bool | None:
    """Whether one program row of a `plans evaluate` results file counts for `metric`; for "semantic",
    None when the program got no verdict (not execution-correct, or the check was off), which counts as
    not correct, as in the summary."""
    if metric == "semantic":
        verdict = row.get("semantic")
        return None if verdict is None else bool(row.get("execution")) and verdict == "equivalent"
    return bool(row[metric])


def has_metric(rows: Sequence[dict[str, Any]], metric: str) -> bool:
    """Every metric but "semantic" always; "semantic" when some program has a verdict (the summary's
    semantic accuracy is null otherwise)."""
    return metric != "semantic" or any(row.get("semantic") is not None for row in rows)


def outcome_vector(rows: Sequence[dict[str, Any]], metric: str) -> list[bool]:
    return [bool(row_outcome(row, metric)) for row in rows]


def cell_intervals(
    per_seed_rows: Sequence[Sequence[dict[str, Any]]], replicates: int = REPLICATES, seed: int = RNG_SEED
) -> dict[str, list[float] | None]:
    """`[lo, hi]` (in %) per metric of a cell, from each seed's program rows (the "programs" of its
    results file); None for a metric the cell lacks. Rows are matched across seeds by id, in id order,
    so that the order in which programs finished does not change the interval."""
    ordered = [sorted(rows, key=lambda row: str(row["id"])) for rows in per_seed_rows]
    out: dict[str, list[float] | None] = {}
    for metric in METRICS:
        # The seeds whose summary has this metric (those the cell's mean is over); a seed without
        # programs has no interval to give.
        seeds = [rows for rows in ordered if rows and has_metric(rows, metric)]
        if not seeds or len(seeds) < sum(1 for rows in ordered if has_metric(rows, metric)):
            out[metric] = None
            continue
        ids = [[str(row["id"]) for row in rows] for rows in seeds]
        paired = all(seed_ids == ids[0] for seed_ids in ids)
        vectors = [outcome_vector(rows, metric) for rows in seeds]
        out[metric] = list(cell_interval(vectors, paired=paired, replicates=replicates, seed=seed))
    return out


def discordant(a: Sequence[bool], b: Sequence[bool]) -> tuple[int, int]:
    """(programs only A gets right, programs only B gets right), the outcomes matched by position."""
    if len(a) != len(b):
        raise ValueError("paired outcomes need the same programs on both sides")
    only_a = sum(1 for x, y in zip(a, b, strict=True) if x and not y)
    only_b = sum(1 for x, y in zip(a, b, strict=True) if y and not x)
    return only_a, only_b


def mcnemar_exact(only_a: int, only_b: int) -> float:
    """Two-sided p-value of the exact McNemar test: under "A and B are equally good" each discordant
    program is A's with probability 1/2, so the smaller count is binomial(n, 1/2); the p-value is twice
    its lower tail, at most 1. No discordant program gives 1."""
    n = only_a + only_b
    if n == 0:
        return 1.0
    smaller = min(only_a, only_b)
    tail = sum(math.comb(n, i) for i in range(smaller + 1))
    # Exact in integers, one division at the end: 2 * tail / 2**n.
    return min(1.0, (2 * tail) / (2**n))


def paired_difference_interval(
    a: Sequence[bool],
    b: Sequence[bool],
    replicates: int = REPLICATES,
    confidence: float = CONFIDENCE,
    seed: int = RNG_SEED,
) -> tuple[float, float]:
    """The interval (in percentage points) of accuracy(A) - accuracy(B) over the same programs."""
    if len(a) != len(b) or not a:
        raise ValueError("a paired difference needs the same, non-empty, programs on both sides")
    difference = np.asarray([[float(bool(x)) - float(bool(y)) for x, y in zip(a, b, strict=True)]])
    rng = np.random.default_rng(seed)
    drawn = _draw_programs(rng, difference, replicates)[:, 0]
    lo, hi = _percentile_interval(100.0 * drawn, confidence)
    return _tidy(lo), _tidy(hi)
