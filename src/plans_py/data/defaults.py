"""Dataset defaults of demo2program's Karel generator (`karel_env/generator.py`), in one place."""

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


SPLIT_SHUFFLE_SEED = 123  # demo2program karel_env/dataset_karel.py's module-level RandomState(123)
SPLITS = ("train", "test", "val")


@dataclass(frozen=True)
class VizdoomDatasetConfig:
    """The arguments of demo2program's vizdoom_env/generator.py (variant 'main') and
    generator_ifelse.py (variant 'ifelse'), with their defaults (in their argparse)."""

    variant: str = "main"  # 'main' or 'ifelse'
    num_train: int = 10000
    num_test: int = 1000
    num_val: int = 100
    seed: int = 123
    max_program_length: int = 32  # tokens; 19 for 'ifelse'
    min_demo_length: int = 2  # frames, the first one included (>= 1 action)
    max_demo_length: int = 8  # frames; 2 for 'ifelse' (every demo is one action)
    num_demo_per_program: int = 40  # seen demonstrations
    num_test_demo_per_program: int = 10  # unseen demonstrations

    @classmethod
    def for_variant(cls, variant: str, **overrides) -> VizdoomDatasetConfig:
        if variant == "ifelse":
            overrides = {"max_program_length": 19, "max_demo_length": 2, **overrides}
        return cls(variant=variant, **overrides)

    @property
    def num_total(self) -> int:
        return self.num_train + self.num_test + self.num_val

    @property
    def num_worlds(self) -> int:
        return self.num_demo_per_program + self.num_test_demo_per_program

    def __post_init__(self) -> None:
        if self.variant not in ("main", "ifelse"):
            raise ValueError(f"variant must be 'main' or 'ifelse', got {self.variant!r}")
        for field in ("num_train", "num_test", "num_val"):
            if getattr(self, field) < 0:
                raise ValueError(f"{field} must be >= 0, got {getattr(self, field)}")
        if self.num_total == 0:
            raise ValueError("the dataset must have at least one program")
        if not 2 <= self.min_demo_length <= self.max_demo_length:
            raise ValueError(
                f"need 2 <= min_demo_length <= max_demo_length, got {self.min_demo_length}, {self.max_demo_length}"
            )
        if self.num_demo_per_program < 1 or self.num_test_demo_per_program < 1:
            raise ValueError("need at least one seen and one unseen demonstration per program")
