"""Typed, validating reads of TOML config keys (configs/*.toml), shared by every command that reads one.

TOML gives Python values of any type, so `num_train = "many"`, `batch_size = 2.5` or `steps = true`
would otherwise travel to the stage that uses them and fail there, hours later or with a traceback.
Every reader here checks the type and range at once and fails with one line naming the file, the table,
the key, the value and what was expected. `bool` is a subclass of `int` in Python: it is refused where
an integer or a number is expected.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from plans_py.runtime.config_files import ConfigFileError, read_config_file

_MISSING: Any = object()


class ConfigValueError(ValueError):
    """A config key with a wrong type or value, or an unknown key; the message names file, table and key."""


@dataclass(frozen=True)
class Table:
    """One table of a config file, with where it came from (for error messages)."""

    path: Path
    name: str
    values: Mapping[str, Any] = field(default_factory=dict)

    def where(self, key: str) -> str:
        return f"{self.path}: [{self.name}] {key}"


def read_toml(path: str | Path) -> dict[str, Any]:
    """The config at `path`, its `extends` chain expanded (plans_py.runtime.config_files)."""
    try:
        return read_config_file(path)
    except ConfigFileError as error:
        raise ConfigValueError(str(error)) from None


def table_of(path: str | Path, raw: Mapping[str, Any], name: str, allowed: Collection[str] | None) -> Table:
    """Table `name` of the parsed file `raw` ({} when absent); keys outside `allowed` are errors."""
    values = raw.get(name, {})
    if not isinstance(values, dict):
        raise ConfigValueError(f"{path}: [{name}] must be a table, got {values!r}")
    table = Table(Path(path), name, values)
    if allowed is not None:
        check_keys(table, allowed)
    return table


def read_table(path: str | Path, name: str, allowed: Collection[str] | None) -> Table:
    """Table `name` of the TOML file `path`, its keys checked against `allowed`."""
    return table_of(path, read_toml(path), name, allowed)


def check_keys(table: Table, allowed: Collection[str]) -> None:
    unknown = sorted(set(table.values) - set(allowed))
    if unknown:
        raise ConfigValueError(
            f"{table.path}: [{table.name}] unknown key {unknown[0]!r}; expected one of {', '.join(sorted(allowed))}"
        )


def _fail(table: Table, key: str, value: Any, expected: str) -> ConfigValueError:
    return ConfigValueError(f"{table.where(key)} = {value!r}: expected {expected}")


def _range(minimum: float | None, maximum: float | None) -> str:
    if minimum is not None and maximum is not None:
        return f" in {minimum}..{maximum}"
    if minimum is not None:
        return f" >= {minimum}"
    if maximum is not None:
        return f" <= {maximum}"
    return ""


def is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def check_int(table: Table, key: str, value: Any, minimum: int | None = None, maximum: int | None = None) -> int:
    expected = f"an integer{_range(minimum, maximum)}"
    if not is_int(value) or (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
        raise _fail(table, key, value, expected)
    return value


def expect_int(table: Table, key: str, default: Any = _MISSING, *, minimum: int | None = None,
               maximum: int | None = None) -> int:
    """`table[key]` as an integer within [minimum, maximum] (`default` when absent)."""
    if key not in table.values:
        return _default(table, key, default)
    return check_int(table, key, table.values[key], minimum, maximum)


def expect_float(table: Table, key: str, default: Any = _MISSING, *, minimum: float | None = None,
                 maximum: float | None = None, min_open: bool = False) -> float:
    """`table[key]` as a finite number (an integer is fine) within the range; inf and nan are refused."""
    if key not in table.values:
        return _default(table, key, default)
    value = table.values[key]
    low = "" if minimum is None else (f" > {minimum}" if min_open else f" >= {minimum}")
    high = "" if maximum is None else f" <= {maximum}"
    expected = f"a finite number{low}{' and' if low and high else ''}{high}"
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if ok and minimum is not None:
        ok = value > minimum if min_open else value >= minimum
    if ok and maximum is not None:
        ok = value <= maximum
    if not ok:
        raise _fail(table, key, value, expected)
    return float(value)


def expect_bool(table: Table, key: str, default: Any = _MISSING) -> bool:
    if key not in table.values:
        return _default(table, key, default)
    value = table.values[key]
    if not isinstance(value, bool):
        raise _fail(table, key, value, "true or false")
    return value


def expect_str(table: Table, key: str, default: Any = _MISSING) -> str:
    if key not in table.values:
        return _default(table, key, default)
    value = table.values[key]
    if not isinstance(value, str) or not value:
        raise _fail(table, key, value, "a non-empty string")
    return value


def expect_choice(table: Table, key: str, choices: Collection[str], default: Any = _MISSING) -> str:
    if key not in table.values:
        return _default(table, key, default)
    value = table.values[key]
    if not isinstance(value, str) or value not in choices:
        raise _fail(table, key, value, f"one of {', '.join(choices)}")
    return value


def expect_int_list(table: Table, key: str, default: Any = _MISSING, *, minimum: int | None = None,
                    scalar_ok: bool = False, empty_ok: bool = True) -> list[int]:
    """A list of integers (or, with `scalar_ok`, one integer standing for a list of one)."""
    if key not in table.values:
        return _default(table, key, default)
    value = table.values[key]
    values = [value] if scalar_ok and is_int(value) else value
    expected = f"a list of integers{_range(minimum, None)}" + (" (or one integer)" if scalar_ok else "")
    ok = isinstance(values, list) and (empty_ok or values) and all(is_int(v) for v in values)
    if not ok or (minimum is not None and any(v < minimum for v in values)):
        raise _fail(table, key, values, expected)
    return values


def expect_choice_list(table: Table, key: str, choices: Collection[str], default: Any = _MISSING) -> list[str]:
    if key not in table.values:
        return _default(table, key, default)
    value = table.values[key]
    ok = isinstance(value, list) and value and all(isinstance(v, str) and v in choices for v in value)
    if not ok:
        raise _fail(table, key, value, f"a list drawn from {', '.join(choices)} (at least one)")
    return value


def check_device(name: Any) -> str | None:
    """None when `name` is a torch device we run on (cpu, cuda, cuda:N), else what was expected."""
    if isinstance(name, str) and (name in ("cpu", "cuda") or (name.startswith("cuda:") and name[5:].isdigit())):
        return None
    return "cpu, cuda or cuda:N"


def expect_device(table: Table, key: str, default: Any = _MISSING) -> str:
    if key not in table.values:
        return _default(table, key, default)
    value = table.values[key]
    expected = check_device(value)
    if expected is not None:
        raise _fail(table, key, value, expected)
    return value


def _default(table: Table, key: str, default: Any) -> Any:
    if default is _MISSING:
        raise ConfigValueError(f"{table.where(key)} is missing")
    return default
