"""plans-py from Python: one typed function per stage, the same ones the `plans` commands call.

    from pathlib import Path
    from plans_py import api

    data = api.generate("karel", Path("tiny"), api.KarelDatasetConfig(num_train=20, num_test=10, num_val=5))
    specs = api.infer_oracle(data, Path("oracle.h5"), k=10)
    solved = api.solve(api.SolveJob(specs.path, Path("solutions.jsonl"), backend="z3"))
    results = api.evaluate(data, solved.path, Path("results.json"))
    print(results.accuracy)                  # {'execution': ..., 'program': ..., 'sequence': ..., ...}

Each function checks its inputs and outputs as the command does (an output that would overwrite an
input or a file of another kind is refused; errors are one line naming the file and field), writes its
files atomically and resumably, and returns what it wrote. Long stages take an optional `progress`
callback (`progress(done)`, or `(done, total)` for the network) instead of drawing a bar. See docs/api.md.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from plans_py.data.defaults import KarelDatasetConfig, VizdoomDatasetConfig
from plans_py.data.exclusion import ExcludedPrograms
from plans_py.evaluate.metrics import SemanticOptions
from plans_py.executors import LOCAL, ExecutorSpec
from plans_py.synth.filtering import FilterConfig
from plans_py.synth.runner import SolveJob

__all__ = ["EvaluateResult", "ExcludedPrograms", "FilterConfig", "KarelDatasetConfig", "PriorResult", "SemanticOptions",
           "SolveJob", "SolveResult", "SpecsResult", "VizdoomDatasetConfig", "evaluate", "generate",
           "infer_network", "infer_oracle", "prior", "solve", "train"]

TRAIN_SPLIT = "train"  # the only split a prior learns from: test and val programs are what it is judged on


@dataclass(frozen=True)
class SpecsResult:
    """A specs file (`plans infer`) and its summary (exact-demo fraction, calibration counts, ...)."""

    path: Path
    summary: dict[str, Any]


@dataclass(frozen=True)
class SolveResult:
    """A solutions file (`plans solve`) and how many programs ended in each status."""

    path: Path
    counts: dict[str, int]


@dataclass(frozen=True)
class PriorResult:
    """A program prior (`plans prior`) and what it was fitted on."""

    path: Path
    kind: str
    env: str
    programs: int
    choices: int


@dataclass(frozen=True)
class EvaluateResult:
    """A results file (`plans evaluate`): the whole record, its summary and accuracies (fractions)."""

    path: Path
    record: dict[str, Any]

    @property
    def summary(self) -> dict[str, Any]:
        return self.record["summary"]

    @property
    def accuracy(self) -> dict[str, float | None]:
        return self.summary["accuracy"]


def generate(env: str, out: Path, config: KarelDatasetConfig | VizdoomDatasetConfig, workers: int = 1,
             progress: Callable[[int], None] | None = None, executor: ExecutorSpec = LOCAL,
             exclude: ExcludedPrograms | None = None) -> Path:
    """`plans generate ENV OUT`: a benchmark dataset (karel, vizdoom or vizdoom-ifelse); returns OUT."""
    from plans_py.guards import check_dataset_dir

    check_dataset_dir(out)
    if env == "karel":
        from plans_py.data.karel_dataset import generate_dataset
    elif env in ("vizdoom", "vizdoom-ifelse"):
        from plans_py.data.vizdoom_dataset import generate_dataset
    else:
        raise ValueError(f"env {env!r}: expected karel, vizdoom or vizdoom-ifelse")
    generate_dataset(out, config, workers=workers, progress=progress, executor=executor, exclude=exclude)
    return Path(out)


def train(dataset: Path, out: Path, config: Any, progress: Callable[[int, int, dict], None] | None = None,
          log: Callable[[str], None] = lambda _: None, rank: Any = None) -> dict:
    """`plans train DATASET --out OUT`: train (or resume) a network with a `neural.train.TrainConfig`; returns
    the last metrics row. One trainer per run directory: a second one fails at once. Under torchrun,
    `rank` is this process's (neural/distributed.py): only the first rank comes here, the others train
    with `neural.train.train` alone."""
    from plans_py.guards import check_run_dir
    from plans_py.neural.train import train as run_training
    from plans_py.runtime.locks import exclusive_lock

    check_run_dir(out, dataset)
    with exclusive_lock(out, "run directory"):
        return run_training(dataset, out, config, progress=progress, log=log, rank=rank)


def infer_oracle(dataset: Path, out: Path, split: str = "test", k: int | None = None, noise: float = 0.0,
                 seed: int = 0, progress: Callable[[int], None] | None = None) -> SpecsResult:
    """`plans infer DATASET --oracle`: the ground truth as specs (confidence 1), optionally corrupted."""
    from plans_py.synth.oracle import oracle_specs

    _check_specs_output(out, dataset, None)
    summary = oracle_specs(dataset, out, split=split, k=k, noise=noise, seed=seed, progress=progress)
    return _with_summary(out, summary)


def infer_network(dataset: Path, network: Path, out: Path, split: str = "test", k: int | None = None,
                  batch_size: int = 32, device: str = "cpu", step: int | None = None, tta: str = "none",
                  calibrate: bool = False, progress: Callable[[int, int], None] | None = None) -> SpecsResult:
    """`plans infer DATASET RUN_DIR`: a trained network's specs (NETWORK: a run directory, or a shipped
    network's, `neural.shipped.resolve_network(NAME)`)."""
    from plans_py.neural.infer import infer_specs

    _check_specs_output(out, dataset, network)
    summary = infer_specs(dataset, network, out, split=split, k=k, batch_size=batch_size, device=device,
                          progress=progress, step=step, tta=tta, calibrate=calibrate)
    return _with_summary(out, summary)


def _check_specs_output(out: Path, dataset: Path, network: Path | None) -> None:
    from plans_py.formats.specs import summary_path
    from plans_py.guards import check_output, dataset_files, run_files

    inputs = [*dataset_files(dataset), *(run_files(network) if network is not None else [])]
    check_output(out, "specs", inputs)
    check_output(summary_path(out), "json", inputs, option="--out (its .summary.json)")


def _with_summary(out: Path, summary: dict) -> SpecsResult:
    from plans_py.formats.specs import write_summary

    write_summary(out, summary)  # kept beside the specs, so that reports can quote it
    return SpecsResult(Path(out), summary)


def prior(dataset: Path, out: Path, kind: str | None = None) -> PriorResult:
    """`plans prior DATASET --out OUT`: a prior over programs fitted on the train split only. The same
    dataset and kind give a byte-identical file."""
    from plans_py.data.dataset import Dataset
    from plans_py.dsl.syntax import to_string
    from plans_py.formats.prior import holds_prior, write_prior
    from plans_py.guards import OutputError, check_output, dataset_files
    from plans_py.identity import dataset_identity
    from plans_py.runtime.provenance import provenance
    from plans_py.synth.prior import DEFAULT_KIND, fit, split_programs

    kind = kind or DEFAULT_KIND
    check_output(out, "json", dataset_files(dataset))
    if out.exists() and out.stat().st_size and not holds_prior(out):
        raise OutputError(f"{out}: exists and holds a JSON file that is not a program prior (no field 'format' "
                          "plans-prior/N); refusing to overwrite it (choose another --out)")
    identity = dataset_identity(dataset)
    with Dataset(dataset) as reader:
        env, vocab = reader.env, reader.vocab
        programs = split_programs(reader, TRAIN_SPLIT)
    if not programs:
        raise ValueError(f"{dataset}: the {TRAIN_SPLIT} split is empty; a prior needs training programs")
    model = fit(programs, vocab, kind)
    texts = "".join(f"{to_string(program)}\n" for program in programs)
    training = {"split": TRAIN_SPLIT, "programs": len(programs),
                "programs_sha256": hashlib.sha256(texts.encode()).hexdigest()}
    # No creation time: the same dataset and command give a byte-identical file.
    made = {key: value for key, value in provenance("plans prior", kind=kind).items() if key != "created"}
    write_prior(out, model.to_file(training, {"path": str(dataset), "identity": identity, "env": env}, made))
    choices = sum(count for table in model.tables for _, _, count in table.counts)
    return PriorResult(Path(out), kind, env, len(programs), choices)


def solve(job: SolveJob, progress: Callable[[int], None] | None = None,
          on_start: Callable[[int, int], None] | None = None) -> SolveResult:
    """`plans solve SPECS --out OUT`: one program per specs entry, resumable (synth.runner)."""
    from plans_py.formats.specs import check_specs
    from plans_py.synth.prior import check_applies
    from plans_py.synth.runner import run_solve

    check_specs(job.specs)  # every program read once, so a bad file is refused before anything is written
    if job.prior is not None:
        check_applies(job.prior, job.specs)  # before --out and its meta file exist
    return SolveResult(Path(job.out), run_solve(job, progress=progress, on_start=on_start))


def evaluate(dataset: Path, solutions: Path, out: Path, split: str = "test", train_from: Path | None = None,
             label: str | None = None, semantic: SemanticOptions | None = None, dataset_check: bool = True,
             progress: Callable[[int], None] | None = None, warn: Callable[[str], None] = lambda _: None,
             on_start: Callable[[int], None] | None = None) -> EvaluateResult:
    """`plans evaluate DATASET SOLUTIONS --out OUT`: execution, program and sequence accuracy against the
    ground truth of `split`. SOLUTIONS.meta.json must say they were solved from specs of DATASET (a
    mismatch is given to `warn`), unless `dataset_check` is off; `on_start(programs)` is called once the
    solutions are read and their ids checked, `progress(done)` after each. `train_from` marks each program in_train
    against that dataset's train split (a locked split's, docs/evaluation.md "Protocol")."""
    from plans_py.data.dataset import Dataset
    from plans_py.evaluate.metrics import check_ids, evaluate_solutions, result_rows, summarize
    from plans_py.formats.results import write_results
    from plans_py.formats.solutions import check_dataset_identity, read_solutions
    from plans_py.guards import check_output, dataset_files
    from plans_py.identity import dataset_identity

    semantic = SemanticOptions() if semantic is None else semantic
    reference_files = [] if train_from is None else dataset_files(train_from)
    check_output(out, "results", [*dataset_files(dataset), *reference_files, solutions, f"{solutions}.meta.json"])
    parsed = read_solutions(solutions)
    identity = dataset_identity(dataset)
    if dataset_check and (warning := check_dataset_identity(solutions, dataset, identity)) is not None:
        warn(warning)
    with Dataset(dataset) as reader, contextlib.ExitStack() as stack:
        trained_on = None if train_from is None else stack.enter_context(Dataset(train_from))
        num_split = len(reader.split(split))
        check_ids(reader, parsed, split)  # before any progress, so an error is one clean line
        if on_start is not None:
            on_start(len(parsed.solutions))
        results = evaluate_solutions(reader, parsed, split, semantic, progress, trained_on=trained_on)
        env = reader.env
    record = {
        "provenance": _evaluate_provenance(dataset, identity, env, split, train_from, solutions, parsed, label,
                                           semantic, dataset_check),
        "summary": summarize(results, parsed, num_split),
        "programs": result_rows(results),
    }
    write_results(out, record)
    return EvaluateResult(Path(out), record)


def _evaluate_provenance(dataset, identity, env, split, train_from, solutions, parsed, label, semantic,
                         dataset_check) -> dict:
    from plans_py.identity import dataset_identity
    from plans_py.runtime.provenance import provenance

    return provenance(
        "plans evaluate", dataset=str(dataset), dataset_identity=identity, env=env, split=split,
        **({} if train_from is None else {"train_from": str(train_from),
                                         "train_from_identity": dataset_identity(train_from)}),
        solutions=str(solutions), solutions_sha256=hashlib.sha256(Path(solutions).read_bytes()).hexdigest(),
        solutions_provenance=parsed.provenance, label=label,
        semantic={"enabled": semantic.enabled, "max_actions": semantic.max_actions, "max_nodes": semantic.max_nodes},
        # Only a skipped check is recorded, so that the provenance of a checked run is what it was.
        **({} if dataset_check else {"dataset_check": "skipped (--no-dataset-check)"}),
    )


def semantic_options(enabled: bool = True, max_actions: int | None = None, max_nodes: int | None = None
                     ) -> SemanticOptions:
    """The equivalence check's options, defaults where None (`plans evaluate --semantic-max-*`)."""
    options = SemanticOptions(enabled=enabled)
    if max_actions is not None:
        options = dataclasses.replace(options, max_actions=max_actions)
    if max_nodes is not None:
        options = dataclasses.replace(options, max_nodes=max_nodes)
    return options
