"""Compare program-choice settings on candidates enumerated once (plans-py profile, ground-truth specs).

    python benchmarks/choice_sweep.py DATASET SPECS --prior PRIOR.json [--split val | --split test --final]
        [--first N] [--settings "prior;posterior@1;posterior@0.5;bayes@1"] [--workers 2]

SPECS holds ground-truth specs of DATASET's SPLIT (`plans infer DATASET --oracle --split val --k 10
--out SPECS`); the validation split is the default, so that a setting is not chosen on the test split
(`--split test` is refused without `--final`, benchmarks/_split.py).
Each program is solved once, with the Z3 backend, the plans-py profile and filter none, and the
candidates the search hands to `choose` (plans_py.synth.search) are kept. Every SETTING, `MODE`,
`MODE@WEIGHT` (WEIGHT: the likelihood weight, the profile's `likelihood_weight` or
`bayes_likelihood_weight`) or, for bayes, `bayes[@WEIGHT]:METRIC+...` (the profile's `bayes_metrics`),
with weight 1 and all three metrics where not given (not the plans-py profile's own bayes settings),
then chooses among the same
candidates with plans_py.synth.choice.choose, the function `plans solve --choose MODE` calls. With
oracle specs and filter none nothing is dropped and the enumeration does not depend on the mode, so each
column is what a full `plans solve` with that setting would write, at the cost of one solve. The chosen
programs are judged as `plans evaluate --no-semantic` judges them (evaluate_solution). Prints one
markdown table: execution, program and sequence accuracy, and the programs whose (execution, program,
sequence) verdicts differ from the first setting's, all measured in this one run.

The candidates' surface forms, prior scores, outcomes on the likelihood's worlds and demo checks are
memoised within a program: they do not depend on the setting, and computing them once is what makes
several settings cheap. Results do not depend on --workers.
"""

from __future__ import annotations

import argparse
import functools
import multiprocessing
import sys
from pathlib import Path

from _split import add_split_arguments, parse_args  # benchmarks/_split.py, beside this file
from plans_py.data.dataset import Dataset
from plans_py.dsl.syntax import to_string
from plans_py.evaluate.metrics import SemanticOptions, evaluate_solution
from plans_py.formats.solutions import Solution
from plans_py.formats.specs import Specs
from plans_py.synth import choice, likelihood, search
from plans_py.synth.filtering import FilterConfig
from plans_py.synth.prior import ProgramPrior
from plans_py.synth.sketches import PROFILES
from plans_py.synth.z3_backend import Z3Backend

PROFILE = "plans-py"
_STATE: dict = {}


Setting = tuple[str, float, tuple[str, ...]]  # mode, likelihood weight, bayes metrics


def parse_settings(text: str) -> list[Setting]:
    """"prior;posterior@0.5;bayes@0.7:execution+program" -> the (mode, weight, metrics), checked."""
    settings = []
    for item in filter(None, (part.strip() for part in text.split(";"))):
        head, _, metrics = item.partition(":")
        mode, _, weight = head.partition("@")
        if mode not in choice.CHOICES or mode == "first":
            raise SystemExit(f"--settings: unknown mode {mode!r}; expected one of {', '.join(choice.CHOICES[1:])}")
        chosen = tuple(metrics.split("+")) if metrics else choice.METRICS
        if set(chosen) - set(choice.METRICS):
            raise SystemExit(f"--settings {item}: metrics are some of {'+'.join(choice.METRICS)}")
        settings.append((mode, float(weight) if weight else 1.0, chosen))
    return settings


def _name(setting: Setting) -> str:
    mode, weight, metrics = setting
    return (mode + (f"@{weight:g}" if weight != 1.0 else "")
            + (f":{'+'.join(metrics)}" if mode == "bayes" and metrics != choice.METRICS else ""))


def _init(dataset: Path, specs: Path, prior: Path, timeout_s: float) -> None:
    loaded, opened = ProgramPrior.load(prior), Dataset(dataset)
    _STATE.update(dataset=opened, specs=Specs(specs), prior=loaded, backend=Z3Backend(), captured=[],
                  config=search.SearchConfig("karel", opened.vocab, PROFILES[PROFILE], FilterConfig("none"),
                                             timeout_s, "prior", loaded))

    def capture(programs, demos, vocab, mode, prior, dropped=(), *settings):
        """Keep what the search would choose from; the choosing is done later, once per setting."""
        _STATE["captured"].append((list(programs), demos, tuple(dropped)))
        return choice.Choice(programs[0], 1, None, None)

    search.choose = capture


_REAL_CHOOSE = search.choose


class _CachedPrior:
    """A prior whose log_prob answers from a cache by program text (choose only calls log_prob)."""

    def __init__(self, prior: ProgramPrior) -> None:
        self.prior, self.scores = prior, {}

    def log_prob(self, form) -> float:
        key = to_string(form)
        if key not in self.scores:
            self.scores[key] = self.prior.log_prob(form)
        return self.scores[key]


def _memoised() -> _CachedPrior:
    """Fresh caches for one program, keyed by program text: what `choose` computes that does not depend
    on the setting (the demo checks depend on the program's demos, hence a cache per program)."""
    forms: dict[str, tuple] = {}
    runs: dict[str, likelihood.Outcomes] = {}
    checks: dict[str, bool] = {}

    def surface_forms(program, vocab):
        key = to_string(program)
        if key not in forms:
            forms[key] = tuple(REAL_FORMS(program, vocab))
        return forms[key]

    def outcomes(program, vocab=None):
        key = to_string(program)
        if key not in runs:
            runs[key] = REAL_OUTCOMES(program, vocab)
        return runs[key]

    def check_forms(candidates, vocab, pairs):
        out = []
        for form in candidates:
            key = to_string(form)
            if key not in checks:
                checks[key] = bool(REAL_CHECK((form,), vocab, pairs))
            if checks[key]:
                out.append(form)
        return out

    choice.surface_forms, choice.check_forms, likelihood.outcomes = surface_forms, check_forms, outcomes
    return _CachedPrior(_STATE["prior"])


REAL_FORMS = choice.surface_forms
REAL_OUTCOMES = likelihood.outcomes
REAL_CHECK = choice.check_forms


def _judge(program_id: str, settings: list[Setting]) -> list[tuple[bool, bool, bool]]:
    """Solve one program once, then (execution, program, sequence) of each setting's choice."""
    dataset: Dataset = _STATE["dataset"]
    _STATE["captured"] = []
    line = search.solve_program(_STATE["specs"][program_id], _STATE["backend"], _STATE["config"])
    if line["status"] != "solved" or not _STATE["captured"]:
        return [(False, False, False)] * len(settings)
    programs, demos, dropped = _STATE["captured"][-1]
    prior = _memoised()
    record = dataset.record(program_id)
    out = []
    for mode, weight, metrics in settings:
        chosen = _REAL_CHOOSE(programs, demos, dataset.vocab, mode, prior, dropped, weight, metrics).program
        solution = Solution(program_id, "solved", to_string(chosen), 0.0, 0.0, {}, None, 0)
        result = evaluate_solution(solution, record, dataset.vocab, SemanticOptions(enabled=False))
        out.append((result.execution, result.program, result.sequence))
    return out


def parse_arguments(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dataset", type=Path)
    parser.add_argument("specs", type=Path, help="oracle specs of the split (plans infer --oracle --split SPLIT)")
    parser.add_argument("--prior", type=Path, required=True, help="prior.json of `plans prior` (train split)")
    add_split_arguments(parser)
    parser.add_argument("--first", type=int, default=None, help="only the first N programs of the split")
    parser.add_argument("--settings", default="prior;posterior@1;posterior@0.5;bayes@1")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--timeout", type=float, default=30.0)
    return parse_args(parser, argv)


def main() -> None:
    args = parse_arguments()
    settings = parse_settings(args.settings)
    with Dataset(args.dataset) as dataset, Specs(args.specs) as specs:
        split = set(dataset.split(args.split))
        ids = [i for i in specs.ids if i in split][: args.first]
        if len(ids) != (len(split) if args.first is None else min(args.first, len(split))):
            raise SystemExit(f"{args.specs}: holds {len(ids)} programs of the {args.split} split")
    context = multiprocessing.get_context("fork")
    with context.Pool(args.workers, _init, (args.dataset, args.specs, args.prior, args.timeout)) as pool:
        judged = []
        for done, row in enumerate(pool.imap(functools.partial(_judge, settings=settings), ids, chunksize=8), 1):
            judged.append(row)
            if done % 100 == 0 or done == len(ids):
                print(f"\r{done}/{len(ids)} programs", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    print(f"\n`python {' '.join(sys.argv)}`\n")
    print(f"{len(ids)} programs of the {args.split} split, oracle specs, filter none, z3, one enumeration.\n")
    print("| setting | execution | program | sequence | programs judged differently from the first setting |")
    print("|---|---|---|---|---|")
    for s, setting in enumerate(settings):
        column = [row[s] for row in judged]
        differ = sum(row[s] != row[0] for row in judged)
        print(f"| {_name(setting)} | "
              + " | ".join(f"{100 * sum(c[m] for c in column) / len(ids):.2f}" for m in range(3))
              + f" | {differ} |")


if __name__ == "__main__":
    main()
