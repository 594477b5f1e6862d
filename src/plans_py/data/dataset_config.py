"""The [dataset] table of a config: which keys each `plans generate` command reads, type-checked.

Checked before anything is created, so a bad value (`num_train = 5000.5`) fails with one line and
leaves no half-made output directory behind; `plans reproduce` runs the same check before its first stage.
"""

from __future__ import annotations

from typing import Any

from plans_py.data.defaults import KarelDatasetConfig, VizdoomDatasetConfig
from plans_py.runtime.config_values import ConfigValueError, Table, expect_choice, expect_int

KAREL_KEYS = ("env", "num_train", "num_test", "num_val", "seed")
VIZDOOM_KEYS = ("env", "variant", "num_k", "num_train", "num_test", "num_val", "seed", "max_demo_length",
                "min_demo_length", "max_program_length", "num_demo_per_program", "num_test_demo_per_program")
# Keys that the dataset configs take, and the smallest value each may have.
_MINIMUM = {"num_train": 0, "num_test": 0, "num_val": 0, "seed": 0, "max_demo_length": 2, "min_demo_length": 2,
            "max_program_length": 1, "num_demo_per_program": 1, "num_test_demo_per_program": 1}
ENV_KEYS = {"karel": KAREL_KEYS, "vizdoom": VIZDOOM_KEYS, "vizdoom-ifelse": VIZDOOM_KEYS}


def dataset_overrides(table: Table, env: str) -> dict[str, int]:
    """The [dataset] values that override `env`'s dataset defaults (keys, types and ranges checked)."""
    allowed = ENV_KEYS[env]
    unknown = sorted(set(table.values) - set(allowed))
    if unknown:
        raise ConfigValueError(
            f"{table.path}: [dataset] unknown key {unknown[0]!r} for env {env!r}; expected one of {', '.join(allowed)}"
        )
    table_env = expect_choice(table, "env", tuple(ENV_KEYS), env)
    if table_env != env:
        raise ConfigValueError(f"{table.where('env')} = {table_env!r}: expected {env!r} (the dataset this makes)")
    expect_choice(table, "variant", ("main", "ifelse"), "main")
    expect_int(table, "num_k", 1, minimum=1)  # read by demo2program's tools, not by our generator
    return {key: expect_int(table, key, minimum=_MINIMUM[key]) for key in table.values if key in _MINIMUM}


def dataset_config(table: Table, env: str, flags: dict[str, Any] | None = None):
    """The dataset config of `env` from [dataset] and command-line flags (which win)."""
    values: dict[str, Any] = dataset_overrides(table, env)
    values.update({key: value for key, value in (flags or {}).items() if value is not None})
    try:
        if env == "karel":
            return KarelDatasetConfig(**values)
        return VizdoomDatasetConfig.for_variant("main" if env == "vizdoom" else "ifelse", **values)
    except ValueError as error:
        # Without a config file the values are the flags' and the defaults': the message stands alone.
        where = f"{table.path}: [dataset]: " if table.values else ""
        raise ConfigValueError(f"{where}{error}") from None


def num_seen_demos(table: Table, env: str) -> int:
    """Seen demonstrations per program that a dataset made from this table has (the largest usable k)."""
    return dataset_config(table, env).num_demo_per_program
