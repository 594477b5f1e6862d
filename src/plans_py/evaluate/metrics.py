"""Execution, program and sequence accuracy of synthesized programs, as PLANS counts them.

Per program (docs/evaluation.md; PLANS' `solver.py` test step, demo2program's `karel_env/dsl` canonical
form and accuracies):

* execution-correct: the program reproduces every unseen demonstration. Judged by replay against the
  demonstration's ground-truth action and perception trace (`consistent`, PLANS' criterion) and, for
  Karel, also by running it in the environment from the demonstration's initial state. Both are
  recorded; the headline is the replay, and for a deterministic environment the two must agree.
* program-correct: execution-correct and demo2program's canonical form equals the ground truth's;
* sequence-correct: execution-correct and the token sequence equals the ground truth's;
* semantic-correct: execution-correct and semantically equivalent to the ground truth
  (`plans_py.evaluate.equivalence`, Karel only).

Every accuracy divides by the number of programs in the solutions file, failures included. Each
program is also marked `in_train` when its ground truth's token string is a program of the train split
too (ViZDoom's grammar repeats short programs across splits), and the summary's `overlap` gives the
accuracies of those programs and of the novel ones apart. A locked test split is a dataset of its own
(docs/evaluation.md, "Protocol"): its train split is then the one of the dataset the network and the
prior were made from (`trained_on`). Where no train split is known, `in_train` stays None.
"""

from __future__ import annotations

import statistics
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, replace
from typing import Any

from plans_py.data.dataset import Dataset, DatasetError, ProgramRecord
from plans_py.dsl.ast import Program
from plans_py.dsl.canonical import program_equal
from plans_py.dsl.semantics import Budget, compile_program, consistent, execute
from plans_py.dsl.syntax import ParseError, parse, to_tokens
from plans_py.dsl.vocab import Vocabulary
from plans_py.evaluate.equivalence import DEFAULT_MAX_NODES, MAX_ACTIONS, karel_equivalent
from plans_py.formats.solutions import SETUP_KEYS, STATUSES, Solution, SolutionsFile

# Every program ends in exactly one outcome; "correct" means execution-correct.
OUTCOMES = ("correct", "wrong_program", "unparsable", *STATUSES[1:])


@dataclass(frozen=True)
class SemanticOptions:
    enabled: bool = True
    max_actions: int = MAX_ACTIONS
    max_nodes: int = DEFAULT_MAX_NODES


@dataclass(frozen=True)
class ProgramResult:
    id: str
    outcome: str
    execution: bool  # replay against the ground-truth traces of all unseen demos
    execution_env: bool | None  # run in the environment (None: not available for this environment)
    program: bool  # nested: execution and canonical form
    sequence: bool  # nested: execution and tokens
    semantic: str | None  # equivalence verdict for execution-correct programs, else None
    canonical_equal: bool | None  # canonical form equality, whatever the execution (None: no program)
    unseen_correct: int  # unseen demos reproduced (replay)
    num_unseen: int
    longest_call_s: float
    total_solver_s: float
    message: str | None = None
    semantic_witness: str | None = None  # for "different": an initial state telling them apart (text)
    # Whether the ground truth's token string is also a program of the dataset's train split (None: not
    # known, e.g. for the train split itself): a prior or a vote may recall such a program.
    in_train: bool | None = None


def _replay_correct(program: Program, vocab: Vocabulary, record: ProgramRecord) -> list[bool]:
    compiled = compile_program(program, vocab, Budget.EVALUATION)
    demos = record.unseen
    return [consistent(compiled, vocab, demos.demo_actions(i), demos.demo_perceptions(i)) for i in range(len(demos))]


def _env_correct(program: Program, vocab: Vocabulary, record: ProgramRecord) -> list[bool] | None:
    if vocab.name != "karel":
        return None
    from plans_py.envs.karel import KarelWorld, from_tensor

    compiled = compile_program(program, vocab, Budget.EVALUATION)
    demos = record.unseen
    correct = []
    for i in range(len(demos)):
        world = KarelWorld.from_state(from_tensor(demos.states[i, 0]))
        run = execute(compiled, world, vocab, Budget.EVALUATION)
        correct.append(run.ok and list(run.actions) == demos.demo_actions(i))
    return correct


def evaluate_solution(
    solution: Solution, record: ProgramRecord, vocab: Vocabulary, semantic: SemanticOptions = SemanticOptions()
) -> ProgramResult:
    num_unseen = len(record.unseen)
    base = dict(id=solution.id, num_unseen=num_unseen, longest_call_s=solution.longest_call_s,
                total_solver_s=solution.total_solver_s)
    failed = dict(execution=False, execution_env=None, program=False, sequence=False, semantic=None,
                  canonical_equal=None, unseen_correct=0)
    if solution.status != "solved":
        return ProgramResult(outcome=solution.status, message=solution.message, **base, **failed)
    try:
        if solution.program is None:
            raise ParseError(0, "a program", None)
        predicted = parse(solution.program, vocab)
    except ParseError as error:
        return ProgramResult(outcome="unparsable", message=f"program does not parse: {error}", **base, **failed)
    truth = parse(record.program.tolist(), vocab)
    replayed = _replay_correct(predicted, vocab, record)
    in_env = _env_correct(predicted, vocab, record)
    execution = all(replayed)
    canonical_equal = program_equal(predicted, truth, vocab)
    sequence = to_tokens(predicted) == to_tokens(truth)
    verdict = witness = None
    if execution and semantic.enabled and vocab.name == "karel":
        verdict = "equivalent"
        if not sequence:
            from plans_py.envs.karel import render_text

            check = karel_equivalent(predicted, truth, max_actions=semantic.max_actions, max_nodes=semantic.max_nodes)
            verdict = check.verdict.value
            witness = None if check.witness is None else render_text(check.witness)
    return ProgramResult(
        outcome="correct" if execution else "wrong_program",
        execution=execution,
        execution_env=None if in_env is None else all(in_env),
        program=execution and canonical_equal,
        sequence=execution and sequence,
        semantic=verdict,
        canonical_equal=canonical_equal,
        unseen_correct=sum(replayed),
        message=solution.message,
        semantic_witness=witness,
        **base,
    )


def check_ids(dataset: Dataset, solutions: SolutionsFile, split: str) -> None:
    """Fail, naming the line, on the first solution whose id is not in `split`."""
    split_ids = set(dataset.split(split))
    for solution in solutions.solutions:
        if solution.id not in split_ids:
            raise DatasetError(
                f"{solutions.path}:{solution.line}: id {solution.id!r} is not in the {split!r} split of "
                f"{dataset.directory}"
            )


def evaluate_solutions(
    dataset: Dataset,
    solutions: SolutionsFile,
    split: str,
    semantic: SemanticOptions = SemanticOptions(),
    progress: Callable[[int], None] | None = None,
    trained_on: Dataset | None = None,
) -> list[ProgramResult]:
    """Evaluate every solution against `split`; an id that is not in the split is an error. `in_train`
    is judged against the train split of `trained_on` (default: `dataset` itself, unless `split` is its
    train split)."""
    check_ids(dataset, solutions, split)
    if trained_on is not None and trained_on.env != dataset.env:
        raise DatasetError(f"{trained_on.directory}: a {trained_on.env} dataset, but {dataset.directory} is "
                           f"{dataset.env}: the train split to compare with must be of the same environment")
    reference = trained_on if trained_on is not None else (dataset if split != "train" else None)
    trained = train_programs(reference) if reference is not None and reference.split("train") else None
    results = []
    for done, solution in enumerate(solutions.solutions, start=1):
        try:
            result = evaluate_solution(solution, dataset.record(solution.id), dataset.vocab, semantic)
        except ParseError as error:  # the solution's own program is an outcome: this is the ground truth's
            raise DatasetError(f"{dataset.path}: group {solution.id!r}: field 'program' does not parse: {error}"
                               ) from None
        if trained is not None:
            result = replace(result, in_train=tuple(dataset.program_tokens(solution.id)) in trained)
        results.append(result)
        if progress:
            progress(done)
    return results


def train_programs(dataset: Dataset) -> frozenset[tuple[int, ...]]:
    """The token strings of the train split's programs."""
    return frozenset(tuple(dataset.program_tokens(program_id)) for program_id in dataset.split("train"))


OVERLAP_METRICS = ("execution", "program", "sequence")


def overlap_summary(results: list[ProgramResult]) -> dict[str, Any] | None:
    """How many programs are `in_train` and how many novel, with each group's accuracies (fractions of
    the group); None when the membership is not known."""
    if not results or any(r.in_train is None for r in results):
        return None
    groups = {"in_train": [r for r in results if r.in_train], "novel": [r for r in results if not r.in_train]}
    return {
        name: {"num_programs": len(group),
               "accuracy": {m: _fraction(sum(getattr(r, m) for r in group), len(group)) if group else None
                            for m in OVERLAP_METRICS}}
        for name, group in groups.items()
    }


def _fraction(count: int, total: int) -> float:
    return count / total if total else 0.0


def _distinct(values: Iterable[Any]) -> list[Any]:
    return sorted({v for v in values if v is not None}, key=str)


def overlap_cell(per_run: list[list[dict[str, Any]]]) -> dict[str, Any] | None:
    """A report cell's `overlap` from its runs' program rows (results files' `programs`, or published
    outcomes): per group (in_train, novel) the programs of the first run and each metric's mean over the
    runs of the group's accuracy, in %; None where a row does not say whether it is in_train."""
    if not per_run or any(row.get("in_train") is None for rows in per_run for row in rows):
        return None
    cell: dict[str, Any] = {}
    for name, wanted in (("in_train", True), ("novel", False)):
        groups = [[row for row in rows if bool(row["in_train"]) is wanted] for rows in per_run]
        means = {}
        for metric in OVERLAP_METRICS:
            values = [100.0 * sum(bool(row[metric]) for row in group) / len(group) for group in groups if group]
            means[metric] = statistics.fmean(values) if values else None
        cell[name] = {"num_programs": len(groups[0]), "mean_percent": means}
    return cell


def summarize(results: list[ProgramResult], solutions: SolutionsFile, num_split: int) -> dict[str, Any]:
    """The summary block of results.json (docs/evaluation.md lists the fields)."""
    n = len(results)
    has_env = any(r.execution_env is not None for r in results)
    outcomes = Counter(r.outcome for r in results)
    semantic = Counter(r.semantic for r in results if r.execution)
    disagreements = [r.id for r in results if r.execution_env is not None and r.execution_env != r.execution]
    semantic_checked = any(r.semantic is not None for r in results)
    longest = [r.longest_call_s for r in results]
    total = [r.total_solver_s for r in results]
    hist = Counter(r.unseen_correct for r in results)
    max_unseen = max((r.num_unseen for r in results), default=0)
    return {
        "num_programs": n,
        "num_split_programs": num_split,
        "num_missing": num_split - n,
        "accuracy": {
            "execution": _fraction(sum(r.execution for r in results), n),
            "execution_env": _fraction(sum(bool(r.execution_env) for r in results), n) if has_env else None,
            "program": _fraction(sum(r.program for r in results), n),
            "sequence": _fraction(sum(r.sequence for r in results), n),
            "semantic": _fraction(semantic["equivalent"], n) if semantic_checked else None,
        },
        "counts": {outcome: outcomes.get(outcome, 0) for outcome in OUTCOMES},
        "execution_disagreements": disagreements,
        "semantic_verdicts": (
            {v: semantic.get(v, 0) for v in ("equivalent", "different", "unknown")} if semantic_checked else None
        ),
        "canonical_vs_semantic": {
            "canonical_yes_semantic_different": sum(r.program and r.semantic == "different" for r in results),
            "canonical_no_semantic_equivalent": sum(
                r.execution and not r.program and r.semantic == "equivalent" for r in results
            ),
        },
        "unseen_correct_hist": [hist.get(k, 0) for k in range(max_unseen + 1)],
        "overlap": overlap_summary(results),
        "timing": {
            "mean_longest_call_s": statistics.fmean(longest) if n else 0.0,
            "max_longest_call_s": max(longest, default=0.0),
            "mean_total_solver_s": statistics.fmean(total) if n else 0.0,
            "max_total_solver_s": max(total, default=0.0),
            "sum_total_solver_s": sum(total),
        },
        "setup": {key: _distinct(s.setup[key] for s in solutions.solutions) for key in SETUP_KEYS},
    }


def result_rows(results: list[ProgramResult]) -> list[dict[str, Any]]:
    return [asdict(r) for r in results]
