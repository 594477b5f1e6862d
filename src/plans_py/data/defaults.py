"""Dataset defaults of demo2program's Karel generator (benchmark.md 2.5), in one place."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class KarelDatasetConfig:
    """The arguments of generator.py / append_demonstration.py, with their defaults."""

    height: int = 8
    width: int = 8
    num_train: int = 25000
    num_test: int = 5000
    num_val: int = 5000
    wall_prob: float = 0.1
    marker_prob: float = 0.1
    seed: int = 123
    max_program_length: int = 50  # tokens, DEF run m( ... m) included
    max_program_stmt_depth: int = 6
    max_program_nesting_depth: int = 4
    min_max_demo_length_for_program: int = 2
    min_demo_length: int = 8  # states, the initial one included
    max_demo_length: int = 20
    num_demo_per_program: int = 10  # seen demonstrations (k)
    num_test_demo_per_program: int = 5  # unseen demonstrations
    max_demo_generation_trial: int = 100

    @property
    def num_total(self) -> int:
        return self.num_train + self.num_test + self.num_val

    def __post_init__(self) -> None:
        for field in ("num_train", "num_test", "num_val"):
            if getattr(self, field) < 0:
                raise ValueError(f"{field} must be >= 0, got {getattr(self, field)}")
        if self.num_total == 0:
            raise ValueError("the dataset must have at least one program")
        if not 1 <= self.min_demo_length <= self.max_demo_length:
            raise ValueError("need 1 <= min_demo_length <= max_demo_length")


SPLIT_SHUFFLE_SEED = 123  # dataset_karel.py's module-level RandomState(123) (benchmark.md 3.4, Q10)
SPLITS = ("train", "test", "val")
