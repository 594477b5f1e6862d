"""The stages of `plans reproduce`, each one `plans` command with a file it must leave behind.

A stage is skipped when its output is complete; every command it runs is itself resumable and writes
atomically, so an interrupted run re-run with the same config finishes the same way. The layout of
RUN_DIR is plans_py.formats.run_layout's.
"""

from __future__ import annotations

import json
import shutil
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from plans_py.formats.run_layout import RunLayout
from plans_py.formats.solutions import meta_path
from plans_py.reproduce.config import ConfigError, ExperimentConfig
from plans_py.reproduce.runlog import RunLog
from plans_py.runtime.config_files import copy_text
from plans_py.runtime.files import write_json_atomic, write_text_atomic
from plans_py.runtime.processes import cap_workers, run_child, usable_cpus
from plans_py.synth.choice import NEEDS_PRIOR
from plans_py.synth.sketches import profile as get_profile

GENERATE_COMMANDS = {"karel": "karel", "vizdoom": "vizdoom", "vizdoom-ifelse": "vizdoom-ifelse"}


@dataclass(frozen=True)
class Stage:
    name: str
    output: Path
    command: tuple[str, ...]
    complete: Callable[[], bool]
    # The config values this stage's output depends on ("[table] key" -> value), its inputs' included:
    # once the stage is complete they may not change (prepare_run_dir).
    settings: Mapping[str, object] = field(default_factory=dict)


@dataclass(frozen=True)
class SolveRun:
    """One (specs, filter) combination, i.e. one cell of the paper's tables."""

    specs_name: str  # "oracle_k10", "seed_0_k10", "seed_0_step250_k10", "oracle_noise0.1_k10"
    source: str  # "oracle" or "network" (the main tables); "checkpoint" or "noise" (spec quality)
    seed: int | None
    k: int
    filter: str
    step: int | None = None  # source "checkpoint": the kept training step
    noise: float | None = None  # source "noise": the token corruption probability
    profile: str = "paper"  # the [solve] variant: solver profile and how it chooses among candidates
    choose: str = "first"
    main: bool = True  # the config's first variant, whose runs keep the plain names

    @property
    def variant(self) -> str:
        """"" for the first variant, else "PROFILE_CHOICE" (names and report labels)."""
        return "" if self.main else f"{self.profile}_{self.choose}"

    @property
    def name(self) -> str:
        return f"{self.specs_name}_{self.filter}" + (f"_{self.variant}" if self.variant else "")


def plans_command(*args: str) -> tuple[str, ...]:
    return (sys.executable, "-m", "plans_py", *args)


def torchrun_command(nproc: int, *args: str) -> tuple[str, ...]:
    """`plans ARGS` as `nproc` processes on this machine under torchrun (neural/distributed.py)."""
    return (sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc-per-node={nproc}",
            "-m", "plans_py", *args)


def shown(command: tuple[str, ...]) -> str:
    """A stage's command as a user would type it: `plans ARGS` or `torchrun OPTIONS -m plans_py ARGS`."""
    tool = "torchrun" if command[2] == "torch.distributed.run" else "plans"
    return f"{tool} {' '.join(command[3:])}"


def _solutions_complete(solutions: Path) -> bool:
    """`plans solve` adds the outcome counts to its meta file once every program is done."""
    meta = meta_path(solutions)
    if not solutions.exists() or not meta.exists():
        return False
    try:
        return "counts" in json.loads(meta.read_text())
    except (OSError, json.JSONDecodeError):
        return False


def solve_runs(config: ExperimentConfig) -> list[SolveRun]:
    """The main tables' runs: every variant of [solve] for every (specs, filter), first variant first."""
    runs = []
    for index, (profile, choose) in enumerate(config.variants):
        variant = {"profile": profile, "choose": choose, "main": index == 0}
        for k in config.infer_k:
            if config.oracle:
                # Ground-truth specs are solved with every demo (`none`): all their confidences are 1. This is
                # not a ceiling: a filter that drops demos can make an unsat program solvable, so a network
                # cell may beat it (tests/test_reproduce.py).
                runs.append(SolveRun(f"oracle_k{k}", "oracle", None, k, "none", **variant))
            for seed in config.seeds:
                for filter_mode in config.filters:
                    runs.append(SolveRun(f"seed_{seed}_k{k}", "network", seed, k, filter_mode, **variant))
    return runs


def checkpoint_specs_name(config: ExperimentConfig, seed: int, step: int) -> str:
    """The specs of a kept checkpoint; the last step's are the main run's when they have the same k."""
    if step >= int(config.train.get("steps", 0) or 0) and config.quality_k in config.infer_k:
        return f"seed_{seed}_k{config.quality_k}"
    return f"seed_{seed}_step{step}_k{config.quality_k}"


def quality_runs(config: ExperimentConfig) -> list[SolveRun]:
    """The spec-quality sweep: every kept checkpoint and every noise level, solved with every filter.
    Runs whose specs are the main run's (the last checkpoint) are listed too, but solved only once."""
    k = config.quality_k
    profile, choose = config.variants[0]  # the sweep uses the main variant only
    runs = []
    for seed in config.seeds:
        for step in config.keep_steps:
            for filter_mode in config.filters:
                runs.append(SolveRun(checkpoint_specs_name(config, seed, step), "checkpoint", seed, k, filter_mode,
                                     step=step, profile=profile, choose=choose))
    for p in config.noise:
        for filter_mode in config.filters:
            runs.append(SolveRun(f"oracle_noise{p:g}_k{k}", "noise", None, k, filter_mode, noise=p, profile=profile,
                                 choose=choose))
    return runs


def _all_solve_runs(config: ExperimentConfig) -> list[SolveRun]:
    """Each distinct (specs, filter) once, main runs first."""
    seen: set[str] = set()
    out = []
    for run in solve_runs(config) + quality_runs(config):
        if run.name not in seen:
            seen.add(run.name)
            out.append(run)
    return out


def training_processes(config: ExperimentConfig) -> int:
    """[train] nproc_per_node, on the CPU no more than the CPUs here (each rank is a full training
    process); on GPUs each rank takes its own, which the ranks check themselves."""
    if config.device != "cpu":
        return config.nproc_per_node
    return cap_workers(config.nproc_per_node, cpus=usable_cpus(), asked="[train] nproc_per_node")


def stages(config: ExperimentConfig, run_dir: Path, generate_workers: int = 1) -> list[Stage]:
    """Every stage of the run, in order. `generate_workers` only sets how many engine processes make a
    ViZDoom dataset (the same dataset for any number, so it is not part of the stage's settings); Karel
    generation stays the sequential, bit-exact stream, so it runs in the generate stage's own process
    whatever the [executor] table says. The [executor] table and [train] nproc_per_node say where the
    stages run, not what they make: they are not part of any stage's settings either."""
    plan = _Plan(config, RunLayout(run_dir))
    plan.generate(generate_workers)
    plan.prior()
    plan.train()
    plan.infer()
    plan.solve()
    return plan.out


@dataclass
class _Plan:
    """The stage list as it is built, with the settings each later stage inherits from its inputs'."""

    config: ExperimentConfig
    layout: RunLayout
    out: list[Stage] = field(default_factory=list)
    generated: dict[str, object] = field(default_factory=dict)  # the dataset's settings
    # The specs are read from, and evaluated on, the locked split where the config has one; the network,
    # the prior and the in-train marks still come from the dataset.
    tested: Path | None = None
    tested_with: dict[str, object] = field(default_factory=dict)
    prior_settings: dict[str, object] = field(default_factory=dict)
    trained: dict[int, dict[str, object]] = field(default_factory=dict)
    inferred: dict[str, dict[str, object]] = field(default_factory=dict)

    def add(self, name: str, output: Path, command: tuple[str, ...], complete: Callable[[], bool],
            settings: Mapping[str, object]) -> None:
        self.out.append(Stage(name, output, command, complete, settings))

    def generate(self, workers: int) -> None:
        config, layout, dataset = self.config, self.layout, self.layout.dataset
        generate = ["generate", GENERATE_COMMANDS[config.env], str(dataset), "--config", str(layout.config)]
        if config.env != "karel":
            generate += config.executor.options()
        if config.env != "karel" and workers > 1:
            generate += ["--workers", str(workers)]
        self.generated = {"[experiment] env": config.env, **_table(config, "dataset")}
        self.add("generate", dataset, plans_command(*generate), layout.dataset_done.exists, self.generated)
        self.tested, self.tested_with = dataset, self.generated
        if config.locked is None:
            return
        self.tested, self.tested_with = layout.locked_dataset, {**self.generated, **_table(config, "locked")}
        locked = [*generate[:2], str(self.tested), "--config", str(layout.config), "--num-train", "0",
                  "--num-val", "0", "--num-test", str(config.locked.num_test), "--seed", str(config.locked.seed),
                  "--exclude-programs", str(dataset), "--exclude-splits", ",".join(config.locked.exclude),
                  *generate[5:]]
        self.add("generate locked", self.tested, plans_command(*locked), layout.locked_done.exists, self.tested_with)

    def prior(self) -> None:
        config, layout = self.config, self.layout
        if not any(choose in NEEDS_PRIOR for _, choose in config.variants):
            return
        kind = [] if config.prior_kind is None else ["--kind", config.prior_kind]
        self.prior_settings = {**self.generated, "[prior] kind": config.prior_kind}
        self.add("prior", layout.prior, plans_command("prior", str(layout.dataset), "--out", str(layout.prior), *kind),
                 layout.prior.exists, self.prior_settings)

    def train(self) -> None:
        config, layout = self.config, self.layout
        table = {key: value for key, value in _table(config, "train").items() if key != "[train] nproc_per_node"}
        self.trained = {seed: {**self.generated, **table, "[experiment] device": config.device, "seed": seed}
                        for seed in config.seeds}
        for seed in config.seeds:
            model = layout.model(seed)
            command = ["train", str(layout.dataset), "--out", str(model), "--config", str(layout.config),
                       "--seed", str(seed), "--device", config.device]
            steps = int(config.train.get("steps", 0)) or None
            nproc = training_processes(config)
            launch = plans_command(*command) if nproc == 1 else torchrun_command(nproc, *command)
            self.add(f"train seed {seed}", model, launch, _train_complete(model, steps), self.trained[seed])

    def infer(self) -> None:
        config, layout, tested = self.config, self.layout, str(self.tested)
        # Test-time augmentation is a setting of the network's specs only when used, so that runs made
        # before it existed keep their recorded settings.
        tta = [] if config.infer_tta == "none" else ["--tta", config.infer_tta]
        tta_setting = {} if config.infer_tta == "none" else {"[infer] tta": config.infer_tta}
        if config.infer_calibrate:  # likewise
            tta, tta_setting = [*tta, "--calibrate"], {**tta_setting, "[infer] calibrate": True}
        network = {"[infer] split": config.infer_split, "[infer] batch_size": config.infer_batch_size}
        options = ["--batch-size", str(config.infer_batch_size), "--device", config.device, *tta]
        for k in config.infer_k:
            common = ["--split", config.infer_split, "--k", str(k)]
            if config.oracle:
                self._infer(f"oracle_k{k}", f"infer oracle k={k}", ["infer", tested, "--oracle", *common],
                            {**self.tested_with, "[infer] split": config.infer_split, "k": k})
            for seed in config.seeds:
                self._infer(f"seed_{seed}_k{k}", f"infer seed {seed} k={k}",
                            ["infer", tested, str(layout.model(seed)), *common, *options],
                            {**self.trained[seed], **self.tested_with, **network, "k": k, **tta_setting})
        common = ["--split", config.infer_split, "--k", str(config.quality_k)]
        for seed in config.seeds:
            for step in config.keep_steps:
                name = checkpoint_specs_name(config, seed, step)
                if name == f"seed_{seed}_k{config.quality_k}":
                    continue  # the last checkpoint: the main run's specs
                self._infer(name, f"infer seed {seed} step {step}",
                            ["infer", tested, str(layout.model(seed)), "--step", str(step), *common, *options],
                            {**self.trained[seed], **self.tested_with, **network, "k": config.quality_k,
                             "step": step, **tta_setting})
        for p in config.noise:
            self._infer(f"oracle_noise{p:g}_k{config.quality_k}", f"infer oracle noise {p:g}",
                        ["infer", tested, "--oracle", "--noise", str(p), "--seed", "0", *common],
                        {**self.tested_with, "[infer] split": config.infer_split, "k": config.quality_k, "noise": p})

    def _infer(self, name: str, stage: str, command: list[str], settings: dict[str, object]) -> None:
        specs = self.layout.specs(name)
        self.inferred[name] = settings
        self.add(stage, specs, plans_command(*command, "--out", str(specs)), specs.exists, settings)

    def solve(self) -> None:
        config, layout = self.config, self.layout
        # "auto" leaves the choice to `plans solve`: Rosette where installed, else Z3 (printed and recorded).
        backend = [] if config.backend == "auto" else ["--backend", config.backend]
        for run in _all_solve_runs(config):
            specs, solutions = layout.specs(run.specs_name), layout.solutions(run.name)
            command = ["solve", str(specs), "--filter", run.filter, *backend, "--profile", run.profile,
                       "--workers", str(config.solve_workers), "--timeout", str(config.timeout),
                       "--out", str(solutions), *config.executor.options()]
            # [solve] workers is left out: how many programs run at once does not change the programs.
            solved = {**self.inferred[run.specs_name], "[solve] backend": config.backend,
                      "[solve] profile": run.profile, "[solve] timeout": config.timeout, "filter": run.filter}
            if get_profile(run.profile).candidates > 1:
                command += ["--choose", run.choose]
                solved["choose"] = run.choose
                if run.choose in NEEDS_PRIOR:
                    command += ["--prior", str(layout.prior)]
                    solved.update(self.prior_settings)
            self.add(f"solve {run.name}", solutions, plans_command(*command),
                     lambda s=solutions: _solutions_complete(s), solved)
            results = layout.results(run.name)
            command = ["evaluate", str(self.tested), str(solutions), "--split", config.infer_split,
                       "--out", str(results)]
            if config.locked is not None:
                command += ["--train-from", str(layout.dataset)]
            self.add(f"evaluate {run.name}", results, plans_command(*command), results.exists, solved)


def _train_complete(model: Path, steps: int | None) -> Callable[[], bool]:
    """Training is complete when the checkpoint has reached the config's number of steps."""

    def complete() -> bool:
        from plans_py.neural.checkpoint import checkpoint_step

        step = checkpoint_step(model)
        return step is not None and steps is not None and step >= steps

    return complete


def _table(config: ExperimentConfig, table: str) -> dict[str, object]:
    """Every key of one config table as written (absent keys take the command's defaults)."""
    return {f"[{table}] {key}": value for key, value in config.raw.get(table, {}).items()}


UNSET = "(not set)"  # the value of a key that a stage's record lacks


def read_settings(path: Path, hint: str = "") -> dict[str, dict[str, object]] | None:
    """The per-stage records of a stages.json, or None when there is none; refused when unreadable."""
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())["stages"]
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise ConfigError(f"{path}: unreadable ({error}){hint}") from None


def changed_setting(before: Mapping[str, object], after: Mapping[str, object],
                    may_grow: frozenset[str] = frozenset()) -> tuple[str, object, object] | None:
    """The first key (in sorted order) whose value differs between two records of a stage, with its old
    and new value (UNSET where absent). A key of `may_grow` may hold, before, a list containing the
    values it holds after (or nothing after): more of something that only adds files."""
    for key in sorted(set(before) | set(after)):
        old, new = before.get(key, UNSET), after.get(key, UNSET)
        if old == new:
            continue
        if key in may_grow and (new is UNSET or (isinstance(old, list) and isinstance(new, list)
                                                 and set(new) <= set(old))):
            continue
        return key, old, new
    return None


def check_run_dir(config: ExperimentConfig, run_dir: Path, stage_list: list[Stage]) -> None:
    """Refuse RUN_DIR when a completed stage was made with other values of the keys it depends on.

    Keys of stages that have not completed may change (a config fixed after a stage failed keeps the
    stages already done); an interrupted stage's own command checks the state it resumes from.
    """
    copy, recorded = RunLayout(run_dir).config, RunLayout(run_dir).settings
    stored = read_settings(recorded, hint="; use a new --out directory")
    if stored is None:
        # A RUN_DIR from before per-stage records (or one never run): only the identical config is known safe.
        if copy.exists() and copy.read_text() != copy_text(config.path):
            raise ConfigError(
                f"{run_dir} was made with another config ({copy} differs from {config.path}) and has no "
                f"{recorded.name} to tell which stages it concerns; use a new --out directory, or delete the old one"
            )
        return
    for stage in stage_list:
        before = stored.get(stage.name)
        if before is None or not stage.complete():
            continue
        if (changed := changed_setting(before, stage.settings)) is not None:
            key, old, new = changed
            raise ConfigError(
                f"{config.path}: {key} = {new!r}, but stage '{stage.name}' in {run_dir} is complete and was "
                f"made with {key} = {old!r}; restore it, or use a new --out directory"
            )


def prepare_run_dir(config: ExperimentConfig, run_dir: Path, stage_list: list[Stage]) -> None:
    """Create RUN_DIR with a copy of the config and each stage's settings, after check_run_dir."""
    check_run_dir(config, run_dir, stage_list)
    run_dir.mkdir(parents=True, exist_ok=True)
    layout = RunLayout(run_dir)
    recorded = layout.settings
    stored = json.loads(recorded.read_text())["stages"] if recorded.exists() else {}
    # Stages no longer in the config (a seed or k removed) keep their record, in case they come back.
    stored.update({stage.name: dict(stage.settings) for stage in stage_list})
    write_json_atomic(recorded, {"stages": stored})
    write_text_atomic(layout.config, copy_text(config.path))  # expanded where it extends another config


def with_flags(command: tuple[str, ...], flags: tuple[str, ...]) -> tuple[str, ...]:
    """`command` (a `plans` or torchrun stage) with `plans` options `flags` before its subcommand."""
    if not flags:
        return command
    at = command.index("plans_py") + 1
    return (*command[:at], *flags, *command[at:])


def run_stages(
    stage_list: list[Stage], echo: Callable[[str], None], record: Callable[[str, float, bool], None],
    log: RunLog | None = None,
) -> None:
    """Run every stage that is not complete yet; `record(name, seconds, fresh)` gets each run's wall
    time, `fresh` where the stage had no output to resume when it started (so time recorded for it
    before went to an output that is gone: this run's time replaces it). With `log` (RUN_DIR/log.txt),
    each stage's command, output, start, seconds and exit code are appended to it as they come."""
    from plans_py.runtime import logs

    def say(line: str) -> None:
        echo(line)
        if log is not None:
            log.line(line)

    for number, stage in enumerate(stage_list, 1):
        prefix = f"[{number}/{len(stage_list)}] {stage.name}"
        if stage.complete():
            say(f"{prefix}: done already ({stage.output})")
            continue
        # The stage says as much as this run was asked to (-q, -v).
        command = with_flags(stage.command, logs.child_flags())
        say(f"{prefix}: {shown(command)}")
        logs.log.debug(f"{stage.name}: runs {' '.join(command)}")
        fresh = not stage.output.exists()
        started, start = time.strftime("%Y-%m-%d %H:%M:%S"), time.perf_counter()
        returncode: int | None = None
        # The stage dies with this process (even on SIGKILL); interrupted or terminated, it is sent
        # SIGTERM so that it stops its own workers in order (plans_py/runtime/processes.py).
        try:
            returncode = run_child(command) if log is None else run_child(command, output=log.output)
        finally:
            seconds = time.perf_counter() - start
            # An interrupted stage's time counts too: the next run resumes it and adds its own, so a
            # training cut in two reports the whole time it took, not the last part only.
            record(stage.name, seconds, fresh)
            if log is not None:
                log.end_output()
                ended = "interrupted" if returncode is None else f"rc {returncode}"
                log.line(f"{prefix}: started {started}, {seconds:.1f} s, {ended}")
        if returncode != 0:
            where = "its output is above" if log is None else f"its command and output are in {log.path}"
            raise StageFailed(f"stage '{stage.name}' failed (rc {returncode}); {where}; fix the cause and "
                              "re-run the same command to continue from this stage")


class StageFailed(ValueError):
    """A stage's command failed; its output (on screen, and in RUN_DIR/log.txt) says why. Shown as one
    line by the CLI."""


def clean_incomplete(run_dir: Path) -> None:
    """Remove leftovers that only a crash leaves (temporary files of atomic writes)."""
    for tmp in run_dir.rglob(".*.tmp"):
        if tmp.is_dir():
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            tmp.unlink(missing_ok=True)
