"""Confidence filtering of demonstrations (paper Sec. 4.3, Definition 1, Algorithms 1-2).

actionconf(demo) = min confidence over its predicted actions (the end token excluded);
perconf(demo)    = min confidence over every perception token of every state and primitive.

* `none`    - every demonstration is kept.
* `static`  - keep demos with actionconf >= 0.98 and perconf >= 0.9 (Algorithm 1).
* `dynamic` - keep demos with actionconf >= 0.98, sort them by decreasing perconf, and for each
  proportion 1, 0.95, 0.9, 0.8, ..., 0.1 keep the ceil(prop * k) most confident (Algorithm 2); the
  search walks the whole sketch ladder inside each proportion.

Comparison: the paper keeps a demo whose confidence is >= the threshold; the original code removed it
when its confidence was <= the threshold (`filter_action_threshold` / `filter_perception_threshold` in
PLANS' solver code, `solver.py` / `solver_input_generator.py`), so a demo exactly at 0.98 was lost.
We follow the paper (keep at equality); `FilterConfig.keep_at_threshold=False` gives the original.

The thresholds and proportions are read from their record (plans_py.tunables) and nowhere else;
every environment accepts every mode (the original's `Solver.__init__`, PLANS' `solver.py`, set every
Karel threshold to 0 whatever the mode, and Karel + dynamic asked `np.argpartition` for an out-of-range
index and crashed).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

from plans_py.formats.specs import DemoSpec
from plans_py.tunables import value

FILTER_MODES = ("none", "static", "dynamic")

# The paper's values, recorded with the other tunables (plans_py.tunables).
ACTION_THRESHOLD = value("filter.action_threshold")  # epsilon_a, paper Algorithms 1 and 2
PERCEPTION_THRESHOLD = value("filter.perception_threshold")  # epsilon_p, paper Algorithm 1
PROPORTIONS = value("filter.proportions")  # paper Algorithm 2


@dataclass(frozen=True)
class FilterConfig:
    mode: str = "none"
    action_threshold: float = ACTION_THRESHOLD
    perception_threshold: float = PERCEPTION_THRESHOLD
    proportions: tuple[float, ...] = PROPORTIONS
    keep_at_threshold: bool = value("filter.keep_at_threshold")

    def __post_init__(self) -> None:
        if self.mode not in FILTER_MODES:
            raise ValueError(f"unknown filter {self.mode!r}; expected one of: {', '.join(FILTER_MODES)}")
        if not self.proportions or any(not 0 < p <= 1 for p in self.proportions):
            raise ValueError(f"filter proportions must lie in (0, 1], got {self.proportions}")


@dataclass(frozen=True)
class FilterStep:
    """One set of kept demonstrations to try the whole ladder on."""

    step: int | None  # index into the threshold (static: 0) / proportion (dynamic) list; None for `none`
    value: float | None  # the perception threshold (static) or proportion (dynamic)
    kept: tuple[int, ...]  # positions into the program's demo list, most confident first for dynamic


def _passes(confidence: float, threshold: float, keep_at_threshold: bool) -> bool:
    return confidence >= threshold if keep_at_threshold else confidence > threshold


def keep_count(proportion: float, k: int) -> int:
    """ceil(proportion * k), robust to float error (0.7 * 10 is 7.000000000000001, not 8 demos)."""
    return min(k, math.ceil(round(proportion * k, 9)))


def filter_steps(demos: Sequence[DemoSpec], config: FilterConfig) -> Iterator[FilterStep]:
    """The kept-demo sets to try, in order. A step whose set equals the previous one is skipped:
    the same query would get the same answer."""
    every = tuple(range(len(demos)))
    if config.mode == "none":
        yield FilterStep(None, None, every)
        return
    by_action = [i for i in every if _passes(demos[i].actionconf, config.action_threshold, config.keep_at_threshold)]
    if config.mode == "static":
        kept = tuple(
            i for i in by_action
            if _passes(demos[i].perconf, config.perception_threshold, config.keep_at_threshold)
        )
        yield FilterStep(0, config.perception_threshold, kept)
        return
    # Stable sort: equal confidences keep the demonstration order (the original broke ties arbitrarily).
    ranked = sorted(by_action, key=lambda i: -demos[i].perconf)
    previous: tuple[int, ...] | None = None
    for step, proportion in enumerate(config.proportions):
        kept = tuple(ranked[: keep_count(proportion, len(ranked))])
        if kept == previous:
            continue
        previous = kept
        yield FilterStep(step, proportion, kept)
