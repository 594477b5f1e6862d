"""Experiment configs (configs/*.toml): what `plans reproduce` runs.

One TOML file holds every stage's settings in its own table; `plans train --config` reads the same
file's [train] table. Unknown keys are errors (a typo must not silently fall back to a default).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ENVS = ("karel", "vizdoom", "vizdoom-ifelse")
FILTERS = ("none", "static", "dynamic")
BACKENDS = ("auto", "rosette", "z3")
PROFILES = ("paper", "plans2020")


class ConfigError(ValueError):
    """A config file that cannot be run; the message names the file, table and key."""


@dataclass(frozen=True)
class ExperimentConfig:
    path: Path
    name: str
    env: str
    seeds: tuple[int, ...]
    dataset: dict[str, Any]
    train: dict[str, Any]
    infer_split: str = "test"
    infer_k: tuple[int, ...] = (10,)
    infer_batch_size: int = 32
    oracle: bool = True
    noise: tuple[float, ...] = ()  # --oracle --noise p specs, solved with every filter (docs/specs.md)
    filters: tuple[str, ...] = FILTERS
    backend: str = "auto"
    profile: str = "paper"
    timeout: float = 30.0
    solve_workers: int = 2
    device: str = "cpu"
    raw: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def quality_k(self) -> int:
        """k of the spec-quality runs (kept checkpoints, noisy oracle): the k the network trains with."""
        return int(self.train.get("k", 10))

    @property
    def keep_steps(self) -> tuple[int, ...]:
        from plans_py.neural.keep import keep_steps

        return keep_steps(self.train.get("keep_checkpoints", []), int(self.train.get("steps", 10000)))


_TABLES = {
    "experiment": {"name", "env", "seeds", "device"},
    "dataset": None,  # passed to `plans generate`; checked there
    "train": None,  # read by `plans train --config`; checked there
    "infer": {"split", "k", "batch_size", "oracle", "noise"},
    "solve": {"filters", "backend", "profile", "timeout", "workers"},
}


def _expect(path: Path, table: str, key: str, value: Any, ok: bool, expected: str) -> None:
    if not ok:
        raise ConfigError(f"{path}: [{table}] {key} = {value!r}: expected {expected}")


def load_config(path: str | Path) -> ExperimentConfig:
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"{path}: no such config file (see configs/ for examples)")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(f"{path}: not valid TOML ({error})") from None
    for table, value in raw.items():
        if table not in _TABLES:
            raise ConfigError(f"{path}: unknown table [{table}]; expected {', '.join(f'[{t}]' for t in _TABLES)}")
        allowed = _TABLES[table]
        if allowed is not None:
            for key in value:
                if key not in allowed:
                    raise ConfigError(f"{path}: [{table}] unknown key {key!r}; expected one of {sorted(allowed)}")
    experiment = raw.get("experiment", {})
    infer = raw.get("infer", {})
    solve = raw.get("solve", {})
    env = experiment.get("env", "karel")
    _expect(path, "experiment", "env", env, env in ENVS, f"one of {ENVS}")
    seeds = experiment.get("seeds", [0])
    # An empty list trains no network: an oracle-only experiment (the ceiling of the pipeline).
    _expect(path, "experiment", "seeds", seeds,
            isinstance(seeds, list) and all(isinstance(s, int) for s in seeds), "a list of integers")
    if not seeds and not infer.get("oracle", True):
        raise ConfigError(f"{path}: [experiment] seeds = [] trains no network, so [infer] oracle must be true")
    ks = infer.get("k", [10])
    ks = [ks] if isinstance(ks, int) else ks
    _expect(path, "infer", "k", ks, isinstance(ks, list) and ks and all(isinstance(k, int) and k > 0 for k in ks),
            "a positive integer or a list of them")
    noise = infer.get("noise", [])
    _expect(path, "infer", "noise", noise,
            isinstance(noise, list) and all(isinstance(p, int | float) and not isinstance(p, bool) and 0 < p < 1
                                            for p in noise), "a list of token corruption probabilities in (0, 1)")
    filters = solve.get("filters", list(FILTERS))
    _expect(path, "solve", "filters", filters, isinstance(filters, list) and filters and set(filters) <= set(FILTERS),
            f"a list drawn from {FILTERS}")
    backend = solve.get("backend", "auto")
    _expect(path, "solve", "backend", backend, backend in BACKENDS, f"one of {BACKENDS}")
    profile = solve.get("profile", "paper")
    _expect(path, "solve", "profile", profile, profile in PROFILES, f"one of {PROFILES}")
    timeout = solve.get("timeout", 30)
    _expect(path, "solve", "timeout", timeout, isinstance(timeout, int | float) and timeout > 0, "a positive number")
    return ExperimentConfig(
        path=path,
        name=experiment.get("name", path.stem),
        env=env,
        seeds=tuple(seeds),
        dataset=dict(raw.get("dataset", {})),
        train=dict(raw.get("train", {})),
        infer_split=infer.get("split", "test"),
        infer_k=tuple(ks),
        infer_batch_size=int(infer.get("batch_size", 32)),
        oracle=bool(infer.get("oracle", True)),
        noise=tuple(float(p) for p in noise),
        filters=tuple(filters),
        backend=backend,
        profile=profile,
        timeout=float(timeout),
        solve_workers=int(solve.get("workers", 2)),
        device=experiment.get("device", "cpu"),
        raw=raw,
    )
