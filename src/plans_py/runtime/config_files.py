"""Config files that compose: `extends = "NAME"` takes another config's tables, `unset` drops some of
its keys, and every table of this file overrides the base's key by key (docs/reproduce.md, "Configs").

    extends = "vizdoom-medium"          # a file beside this one (NAME.toml), else the packaged config NAME
    unset = ["solve.profile"]           # TABLE.KEY of the base that this config does not take

    [solve]
    variants = ["paper", "plans-py:prior"]

A base may extend another; a cycle, a base that cannot be found, or an `unset` key the base does not set
is an error naming the file. What the stages read is the expanded config: `plans reproduce` copies it,
expanded, into RUN_DIR/config.toml (`expanded_text`), so a run directory never depends on files
outside it. Values stay as TOML gives them; plans_py.runtime.config_values checks them afterwards.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

EXTENDS, UNSET = "extends", "unset"


class ConfigFileError(ValueError):
    """A config file that cannot be read or expanded; the message names the file and the key."""


def parse_toml(path: Path) -> dict[str, Any]:
    """The TOML of one file, as written (no expansion)."""
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigFileError(f"{path}: no such config file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise ConfigFileError(f"{path}: cannot read the config ({error})") from None
    except tomllib.TOMLDecodeError as error:
        raise ConfigFileError(f"{path}: not valid TOML ({error})") from None


def base_path(path: Path, name: object) -> Path:
    """Where `extends = name` of the config `path` points: a path relative to that file's folder, or
    NAME(.toml) beside it, or the packaged config NAME."""
    if not isinstance(name, str) or not name.strip():
        raise ConfigFileError(f"{path}: extends = {name!r}: expected a config name or a path")
    candidates = [path.parent / name, path.parent / f"{name}.toml"]
    from importlib import resources

    packaged = Path(str(resources.files("plans_py") / "configs"))
    if Path(name).parent == Path(".") and Path(name).suffix in ("", ".toml"):
        candidates.append(packaged / f"{Path(name).stem}.toml")
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise ConfigFileError(f"{path}: extends = {name!r}: no such config (looked for "
                          f"{', '.join(str(c) for c in candidates)})")


def read_config_file(path: str | Path, _chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    """The config at `path` with its `extends` chain expanded: a dict of tables, without the
    `extends` and `unset` keys."""
    path = Path(path)
    raw = parse_toml(path)
    if EXTENDS not in raw:
        if UNSET in raw:
            raise ConfigFileError(f"{path}: unset without extends: there is no base to drop keys from")
        return raw
    here = path.resolve()
    if here in _chain:
        cycle = " -> ".join(str(p) for p in (*_chain, here))
        raise ConfigFileError(f"{path}: extends makes a cycle ({cycle})")
    base = read_config_file(base_path(path, raw.pop(EXTENDS)), (*_chain, here))
    for item in _unset_keys(path, raw.pop(UNSET, [])):
        table, _, key = item.partition(".")
        if key not in base.get(table, {}):
            raise ConfigFileError(f"{path}: unset {item!r}: its base does not set [{table}] {key}")
        del base[table][key]
    for name, table in raw.items():
        if not isinstance(table, dict):
            raise ConfigFileError(f"{path}: {name} = {table!r}: expected a table ([{name}]), or extends / unset")
        base.setdefault(name, {}).update(table)
    return base


def _unset_keys(path: Path, value: object) -> list[str]:
    if not isinstance(value, list) or not all(isinstance(v, str) and "." in v for v in value):
        raise ConfigFileError(f"{path}: unset = {value!r}: expected a list of \"TABLE.KEY\" strings")
    return value


def copy_text(path: str | Path) -> str:
    """What `plans reproduce` copies into RUN_DIR/config.toml: the file as written (comments kept) when
    it extends nothing, else its expanded form."""
    path = Path(path)
    return expanded_text(path) if EXTENDS in parse_toml(path) else path.read_text()


def expanded_text(path: str | Path) -> str:
    """The expanded config as TOML text, with a first line saying where it came from."""
    tables = read_config_file(path)
    lines = [f"# {path}, with its `extends` chain expanded (plans_py.runtime.config_files)", ""]
    for name, table in tables.items():
        lines.append(f"[{name}]")
        lines += [f"{_key(key)} = {_value(value)}" for key, value in table.items()]
        lines.append("")
    return "\n".join(lines)


def _key(key: str) -> str:
    return key if key.replace("_", "").replace("-", "").isalnum() else _value(key)


def _value(value: object) -> str:
    """A TOML literal of a config value: strings, booleans, integers, finite floats and lists of them."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float) and math.isfinite(value):
        return repr(value)
    if isinstance(value, str):
        escaped = value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n").replace("\t", "\\t")
        return f'"{escaped}"'
    if isinstance(value, list):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    raise ConfigFileError(f"cannot write {value!r} back as a config value (a nested table or a date?)")
