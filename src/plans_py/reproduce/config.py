"""Experiment configs (configs/*.toml): what `plans reproduce` runs.

One TOML file holds every stage's settings in its own table; `plans train --config` reads the same
file's [train] table. Unknown keys are errors (a typo must not silently fall back to a default).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from plans_py.data.dataset_config import dataset_config, num_seen_demos
from plans_py.envs import benchmark_environment
from plans_py.executors import KINDS as EXECUTORS
from plans_py.executors import LOCAL, ExecutorError, ExecutorSpec
from plans_py.formats.dataset import DATA_FILE, GENERATION_INFO
from plans_py.formats.run_layout import RunLayout
from plans_py.runtime.config_values import (
    ConfigValueError,
    Table,
    expect_bool,
    expect_choice,
    expect_choice_list,
    expect_device,
    expect_float,
    expect_int,
    expect_int_list,
    expect_str,
    read_toml,
    table_of,
)
from plans_py.synth import likelihood
from plans_py.synth.choice import CHOICES, NEEDS_LIKELIHOOD
from plans_py.synth.filtering import FILTER_MODES
from plans_py.synth.prior import KINDS as PRIOR_KINDS
from plans_py.synth.runner import BACKENDS as SOLVER_BACKENDS
from plans_py.synth.sketches import PROFILES as SOLVER_PROFILES

ENVS = ("karel", "vizdoom", "vizdoom-ifelse")
# The solver's own names, so that a mode or profile added there is accepted here; "auto" is the
# reproduce-only choice of `plans solve`'s default (Rosette where installed, else Z3).
FILTERS = FILTER_MODES
BACKENDS = ("auto", *SOLVER_BACKENDS)
PROFILES = tuple(SOLVER_PROFILES)
# [solve] variants: a bare profile solves as `plans solve --profile P` does (its first model); a profile
# with candidates (plans-py) may name how it chooses, "plans-py:prior" (plans_py.synth.choice).
VARIANTS = tuple(PROFILES) + tuple(
    f"{name}:{choice}" for name, p in SOLVER_PROFILES.items() if p.candidates > 1 for choice in CHOICES
)


# A config file that cannot be run; the message names the file, table and key.
ConfigError = ConfigValueError


@dataclass(frozen=True)
class LockedSplit:
    """[locked]: a test split of its own (docs/evaluation.md, "Protocol"), generated from `seed` into
    RUN_DIR/locked with none of the program strings of `exclude` (splits of RUN_DIR/dataset). The
    network, the prior and the in-train marks still come from RUN_DIR/dataset; every specs file is read
    from the locked split, once, with settings frozen before it was made."""

    seed: int
    num_test: int
    exclude: tuple[str, ...] = ("train", "test", "val")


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
    infer_tta: str = "none"  # test-time augmentation of the network's inference (neural/tta.py)
    infer_calibrate: bool = False  # temperatures fitted on val (neural/calibrate.py)
    oracle: bool = True
    noise: tuple[float, ...] = ()  # --oracle --noise p specs, solved with every filter (docs/specs.md)
    filters: tuple[str, ...] = FILTERS
    backend: str = "auto"
    profile: str = "paper"  # the first variant's profile: the main tables, k-sweep and quality sweep use it
    # (profile, choice) pairs, the first the main one; each is solved for every (specs, filter) of the
    # main tables, side by side in the report.
    variants: tuple[tuple[str, str], ...] = (("paper", "first"),)
    prior_kind: str | None = None  # [prior] kind; None: `plans prior`'s default
    timeout: float = 30.0
    solve_workers: int = 2
    device: str = "cpu"
    # Where the generate and solve stages run their workers ([executor] table; docs/scaleout.md). Not part
    # of any stage's settings: the outputs are the same for every executor.
    executor: ExecutorSpec = LOCAL
    nproc_per_node: int = 1  # [train] nproc_per_node: training processes under torchrun (1: no torchrun)
    locked: LockedSplit | None = None  # [locked]: test on a locked split of its own, not on [dataset]'s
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
    "experiment": ("name", "env", "seeds", "device"),
    "dataset": None,  # keys depend on the env: plans_py.data.dataset_config
    "train": None,  # plans_py.neural.train.train_table_values
    "infer": ("split", "k", "batch_size", "oracle", "noise", "tta", "calibrate"),
    "solve": ("filters", "backend", "profile", "variants", "timeout", "workers"),
    "prior": ("kind",),
    "executor": ("kind", "address", "cpus_per_task"),
    "locked": ("seed", "num_test", "exclude"),
}
SPLITS = ("train", "test", "val")


def expect_probability_list(table: Table, key: str) -> list[float]:
    """`table[key]`: a list of probabilities strictly between 0 and 1 (empty when absent)."""
    values = table.values.get(key, [])
    if not isinstance(values, list) or not all(
        isinstance(p, int | float) and not isinstance(p, bool) and 0 < p < 1 for p in values
    ):
        raise ConfigError(f"{table.where(key)} = {values!r}: expected a list of token corruption probabilities "
                          "in (0, 1)")
    return [float(p) for p in values]


def packaged_configs() -> dict[str, Path]:
    """The named configs shipped in the package (plans_py/configs, the repository's configs/), by name."""
    from importlib import resources

    # Installed as files (never zipped), so the resource is a real path.
    folder = Path(str(resources.files("plans_py") / "configs"))
    return {p.stem: p for p in sorted(folder.glob("*.toml"))} if folder.is_dir() else {}


def resolve_config(path: str | Path) -> Path:
    """`path` itself where it exists; otherwise a bare name (`karel-quick`, `karel-quick.toml`) is the
    packaged config of that name, so `--config karel-quick` works after a plain `pip install`."""
    path = Path(path)
    if path.exists():
        return path
    names = packaged_configs()
    if path.parent == Path(".") and path.suffix in ("", ".toml"):
        if path.stem in names:
            return names[path.stem]
        raise ConfigError(f"{path}: no such config file, and no packaged config of that name; "
                          f"expected one of: {', '.join(names)}")
    raise ConfigError(f"{path}: no such config file (see configs/ for examples; packaged names: {', '.join(names)})")


def load_config(path: str | Path) -> ExperimentConfig:
    """The whole config, every table's keys, types and ranges checked, so that `--dry-run` and the first
    stage refuse what would otherwise fail hours later at its own stage."""
    path = resolve_config(path)
    raw = read_toml(path)
    for name in raw:
        if name not in _TABLES:
            raise ConfigError(f"{path}: unknown table [{name}]; expected {', '.join(f'[{t}]' for t in _TABLES)}")
    tables = {name: table_of(path, raw, name, allowed) for name, allowed in _TABLES.items()}
    experiment, infer, solve = tables["experiment"], tables["infer"], tables["solve"]
    variants = _variants(path, solve)
    env = expect_choice(experiment, "env", ENVS, "karel")
    modelled = likelihood.ENVIRONMENTS
    if any(choose in NEEDS_LIKELIHOOD for _, choose in variants) and benchmark_environment(env) not in modelled:
        raise ConfigError(f"{solve.where('variants')}: a ':posterior' or ':bayes' variant needs env "
                          f"{' or '.join(modelled)} (the generator's likelihood is modelled for it only), not {env!r}")
    # An empty list trains no network: an oracle-only experiment (the ceiling of the pipeline).
    seeds = expect_int_list(experiment, "seeds", [0], minimum=0)
    oracle = expect_bool(infer, "oracle", True)
    if not seeds and not oracle:
        raise ConfigError(f"{path}: [experiment] seeds = [] trains no network, so [infer] oracle must be true")
    dataset_config(tables["dataset"], env)  # the generate stage's checks, now rather than at that stage
    from plans_py.neural.train import train_table_values  # imports torch: only once the cheap checks passed

    train_values = train_table_values(tables["train"])
    tta, calibrate = _network_reading(infer, env, train_values.get("arch") or "plans", bool(seeds))
    locked = _locked(tables["locked"], infer, calibrate)
    return ExperimentConfig(
        path=path,
        name=expect_str(experiment, "name", path.stem),
        env=env,
        seeds=tuple(seeds),
        dataset=dict(tables["dataset"].values),
        train=dict(train_values),
        infer_split=expect_choice(infer, "split", SPLITS, "test"),
        infer_k=tuple(expect_int_list(infer, "k", [10], minimum=1, scalar_ok=True, empty_ok=False)),
        infer_batch_size=expect_int(infer, "batch_size", 32, minimum=1),
        infer_tta=tta,
        infer_calibrate=calibrate,
        oracle=oracle,
        noise=tuple(expect_probability_list(infer, "noise")),
        filters=tuple(expect_choice_list(solve, "filters", FILTERS, list(FILTERS))),
        backend=expect_choice(solve, "backend", BACKENDS, "auto"),
        profile=variants[0][0],
        variants=variants,
        prior_kind=expect_choice(tables["prior"], "kind", PRIOR_KINDS, None),
        timeout=expect_float(solve, "timeout", 30.0, minimum=0, min_open=True),
        solve_workers=expect_int(solve, "workers", 2, minimum=1),
        device=expect_device(experiment, "device", "cpu"),
        executor=_executor(path, tables["executor"]),
        nproc_per_node=expect_int(tables["train"], "nproc_per_node", 1, minimum=1),
        locked=locked,
        raw=raw,
    )


def _network_reading(infer: Table, env: str, arch: str, trains: bool) -> tuple[str, bool]:
    """[infer] tta and calibrate, checked against the network that reads the demos (when one is trained)."""
    from plans_py.neural.tta import TTA_MODES, check_tta

    tta = expect_choice(infer, "tta", TTA_MODES, "none")
    try:
        if trains:
            check_tta(tta, benchmark_environment(env), arch)
    except ValueError as error:
        raise ConfigError(f"{infer.where('tta')}: {error}") from None
    calibrate = expect_bool(infer, "calibrate", False)
    if calibrate and trains and arch not in ("aligned", "paired"):
        raise ConfigError(f"{infer.where('calibrate')}: temperatures are fitted for a frame-aligned network "
                          f"(aligned or paired), not [train] arch {arch!r}")
    return tta, calibrate


def _executor(path: Path, executor: Table) -> ExecutorSpec:
    try:
        return ExecutorSpec(expect_choice(executor, "kind", EXECUTORS, "local"), expect_str(executor, "address", None),
                            expect_float(executor, "cpus_per_task", 1.0, minimum=0, min_open=True))
    except ExecutorError as error:
        raise ConfigError(f"{path}: [executor] {error}") from None


def _locked(table: Table, infer: Table, calibrate: bool) -> LockedSplit | None:
    """The [locked] table, or None when the config has none."""
    if not table.values:
        return None
    for key in ("seed", "num_test"):
        if key not in table.values:
            raise ConfigError(f"{table.where(key)}: missing; a locked split needs its own seed and size")
    if expect_choice(infer, "split", SPLITS, "test") != "test":
        raise ConfigError(f"{infer.where('split')}: expected 'test' (or nothing) with [locked]: the locked "
                          "dataset holds a test split only")
    if calibrate:
        raise ConfigError(f"{infer.where('calibrate')}: temperatures are fitted on the val split, which a "
                          "[locked] dataset does not have")
    exclude = expect_choice_list(table, "exclude", SPLITS, list(SPLITS))
    return LockedSplit(expect_int(table, "seed", None, minimum=0), expect_int(table, "num_test", None, minimum=1),
                       tuple(name for name in SPLITS if name in exclude))


def _variants(path: Path, solve: Table) -> tuple[tuple[str, str], ...]:
    """[solve] variants (or the one [solve] profile) as (profile, choice) pairs, no pair twice."""
    if "variants" in solve.values and "profile" in solve.values:
        raise ConfigError(f"{path}: [solve] has both 'profile' and 'variants'; give one (the first variant is "
                          "the main profile)")
    names = expect_choice_list(solve, "variants", VARIANTS, [expect_choice(solve, "profile", PROFILES, "paper")])
    pairs = tuple((name.partition(":")[0], name.partition(":")[2] or "first") for name in names)
    if len(set(pairs)) != len(pairs):
        raise ConfigError(f"{solve.where('variants')} = {names!r}: a variant is listed twice")
    return pairs


def check_demo_counts(config: ExperimentConfig, run_dir: Path) -> None:
    """[infer] k and [train] k ask for at most as many seen demonstrations as the dataset has: the
    generated dataset's own count where RUN_DIR/dataset exists, else what [dataset] will make."""
    from plans_py.data.dataset import Dataset

    dataset_dir = RunLayout(run_dir).dataset
    if (dataset_dir / GENERATION_INFO).exists() and (dataset_dir / DATA_FILE).exists():
        with Dataset(dataset_dir) as dataset:
            available, source = dataset.num_seen, f"{dataset_dir} has"
    else:
        table = table_of(config.path, config.raw, "dataset", None)
        available, source = num_seen_demos(table, config.env), f"[dataset] makes {config.env} programs with"
    from plans_py.neural.train import TrainConfig

    train_k = config.train.get("k", TrainConfig().k)
    for table, key, values in (("infer", "k", config.infer_k), ("train", "k", (train_k,))):
        if table == "train" and not config.seeds:
            continue  # no network is trained
        too_many = [k for k in values if k > available]
        if too_many:
            raise ConfigError(
                f"{config.path}: [{table}] {key} = {too_many[0]}: expected at most {available} "
                f"({source} {available} seen demonstrations per program)"
            )
