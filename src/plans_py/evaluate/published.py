"""The paper's published numbers, with their sources: the one place reports take them from.

Source: Dang-Nhu, "PLANS: Neuro-Symbolic Program Learning from Videos", NeurIPS 2020
(Tables 1-3 and section 5 of the paper). Percentages; PLANS rows are mean and standard deviation over three
trained models, baselines are the best values reported by prior work.
"""

from __future__ import annotations

from dataclasses import dataclass

PAPER = "Dang-Nhu, NeurIPS 2020"


@dataclass(frozen=True)
class Published:
    """One published row: execution / program / sequence accuracy (%), std where reported."""

    benchmark: str  # "karel", "vizdoom", "vizdoom-ifelse"
    model: str  # "demo2program", "watch-reason-code", "PLANS (none)", ...
    execution: float
    program: float
    sequence: float
    execution_std: float | None = None
    program_std: float | None = None
    sequence_std: float | None = None
    source: str = ""


TABLE_1 = f"{PAPER}, Table 1 (tab_perf)"
TABLE_2 = f"{PAPER}, Table 2 (tab_if_else)"

ACCURACY: tuple[Published, ...] = (
    Published("karel", "demo2program", 72.1, 48.9, 41.0, source=TABLE_1),
    Published("karel", "watch-reason-code", 74.7, 51.2, 43.3, source=TABLE_1),
    Published("karel", "PLANS (none)", 91.6, 53.9, 34.2, 1.3, 1.0, 0.5, source=TABLE_1),
    Published("vizdoom", "demo2program", 78.4, 62.5, 53.2, source=TABLE_1),
    Published("vizdoom", "watch-reason-code", 68.1, 63.4, 55.8, source=TABLE_1),
    Published("vizdoom", "PLANS (none)", 25.8, 21.7, 19.3, 0.9, 0.6, 0.6, source=TABLE_1),
    Published("vizdoom", "PLANS (static)", 77.5, 57.9, 51.2, 1.5, 0.9, 0.8, source=TABLE_1),
    Published("vizdoom", "PLANS (dynamic)", 88.0, 65.5, 58.8, 0.6, 0.6, 0.6, source=TABLE_1),
    Published("vizdoom-ifelse", "demo2program", 89.4, 69.1, 58.8, source=TABLE_2),
    Published("vizdoom-ifelse", "watch-reason-code", 82.1, 67.8, 57.7, source=TABLE_2),
    Published("vizdoom-ifelse", "PLANS (none)", 16.3, 13.8, 10.2, 1.2, 1.0, 0.6, source=TABLE_2),
    Published("vizdoom-ifelse", "PLANS (static)", 77.0, 62.4, 50.2, 0.6, 0.7, 0.7, source=TABLE_2),
    Published("vizdoom-ifelse", "PLANS (dynamic)", 91.4, 74.6, 62.1, 0.7, 0.7, 0.7, source=TABLE_2),
)

# Figure 3: ViZDoom execution accuracy against the number of observed demonstrations k. The values are
# those of the table left commented out in the paper's LaTeX source next to the figure.
FIGURE_3_SOURCE = f"{PAPER}, Figure 3 (fig:k), values from the commented-out table in the LaTeX source"
FIGURE_3_K: tuple[int, ...] = (1, 5, 10, 15, 20, 25, 30, 35, 40)
FIGURE_3: dict[str, tuple[float, ...]] = {
    "demo2program": (14.8, 47.5, 63.4, 70.7, 75.5, 78.4, 80.1, 81.6, 82.3),
    "PLANS (dynamic)": (31.4, 59.0, 74.8, 76.4, 86.3, 88.3, 89.8, 90.2, 90.4),
}

# Table 4 (tab_time): per test program, averaged over the test set; GPU: one GeForce RTX 2080 Ti,
# CPU: 2.00 GHz Intel Xeon E5-2650.
TIMING_SOURCE = f"{PAPER}, appendix table tab_time"
TIMING: dict[str, dict[str, str | float]] = {
    "karel": {"training": "~10 hours", "inference_s": 1.39, "longest_solver_call_s": 12.43},
    "vizdoom": {"training": "~2 days", "inference_s": 3.68, "longest_solver_call_s": 2.28},
}

# Appendix dataset table (tab_datasets).
DATASETS_SOURCE = f"{PAPER}, appendix table tab_datasets"
DATASETS: dict[str, dict[str, int]] = {
    "karel": {"actions": 5, "perceptions": 5, "observed": 10, "unseen": 5, "train": 30000, "test": 5000},
    "vizdoom": {"actions": 11, "perceptions": 6, "observed": 25, "unseen": 5, "train": 80000, "test": 8000},
}


def published(benchmark: str, model: str) -> Published | None:
    for row in ACCURACY:
        if row.benchmark == benchmark and row.model == model:
            return row
    return None


def rows(benchmark: str) -> list[Published]:
    return [row for row in ACCURACY if row.benchmark == benchmark]
