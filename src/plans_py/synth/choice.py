"""Choosing among the programs consistent with the kept demonstrations (`plans solve --choose`).

The solver can find several distinct programs that fit every kept demonstration (profile `plans-py`,
plans_py.synth.search). They all agree on the demonstrations seen, but not on unseen ones, and most
are not written as demo2program's generator would write them (a REPEAT unrolled, a common suffix
duplicated, a negated condition). The ways to pick:

* `first` - the first program found: the paper's rule (one model of the cheapest satisfiable sketch).
* `prior` - every candidate and every surface form of it (plans_py.dsl.rewrites, each re-checked on
  the kept demonstrations) is scored by a program prior learned from the training programs
  (plans_py.synth.prior); the likeliest wins. Ties go to the earlier candidate and form, so the
  choice is deterministic.
* `vote` - the seen demonstrations that the filter dropped still say something: a wrong perception
  in one token spoils a demo for the solver, yet the rest of it mostly agrees with the right program.
  Every candidate, and every loop neighbour of it (one IF made a WHILE or a WHILE an IF, same condition
  and body, `loop_neighbours`) that fits every kept demonstration, gets one vote per dropped seen
  demonstration it reproduces exactly; the most voted win, and the prior picks among them as with
  `prior`. The neighbours are there because an IF and a WHILE over the same body often both fit the
  kept demos (the loop ran at most once in each) and the solver returns only the cheaper sketch's.
  With no dropped demonstration (oracle specs, filter `none`) every vote ties: the prior decides
  among the candidates and their neighbours. No test demonstration is looked at.
* `posterior` - `vote`, with the prior times the likelihood of the kept demonstrations' worlds under
  demo2program's generator in place of the prior alone (plans_py.synth.likelihood): a program that
  accepts fewer random worlds explains the same demonstrations better. Karel only.
* `bayes` - the form with the highest expected accuracy, summed over the profile's `bayes_metrics`
  (plans-py: execution and program, with the likelihood tempered to `bayes_likelihood_weight` = 0.7),
  reading the posterior's scores as the probability of each listed form being the program that wrote
  the demonstrations (the most voted forms only, normalised over them). Program and sequence accuracy
  ask for that program's canonical form or tokens: their expectation is the mass of the form's
  canonical class, and the form's own. Execution accuracy asks only that the unseen demonstrations be
  reproduced: candidates that do the same on every random world of the likelihood form a group, and a
  form's expected execution accuracy is the sum, over every group, of its mass times the chance that
  the form's group reproduces 5 unseen demos of it (plans_py.synth.likelihood.agreement). Where the
  likeliest form is a specific program and likely programs that disagree with it on some worlds share
  a more general behaviour, `posterior` bets on the one, and `bayes` weighs both bets. Karel only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from plans_py.dsl.ast import Block, If, IfElse, Program, Repeat, Stmt, While
from plans_py.dsl.canonical import canonical_classes
from plans_py.dsl.rewrites import check_forms, surface_forms
from plans_py.dsl.semantics import Budget, compile_program, consistent
from plans_py.dsl.syntax import to_string
from plans_py.dsl.vocab import Vocabulary
from plans_py.synth import likelihood
from plans_py.synth.backend import Demo
from plans_py.synth.prior import ProgramPrior

CHOICES = ("first", "prior", "vote", "posterior", "bayes")
NEEDS_PRIOR = frozenset({"prior", "vote", "posterior", "bayes"})  # the choices that score with a program prior
WITH_NEIGHBOURS = frozenset({"vote", "posterior", "bayes"})  # the choices that add loop neighbours and count votes
NEEDS_LIKELIHOOD = frozenset({"posterior", "bayes"})  # the choices that model the generator (Karel only)
METRICS = ("execution", "program", "sequence")  # the accuracies whose expected sum `bayes` can maximise
NEGLIGIBLE_MASS = 1e-9  # `bayes`: relative to the best form's, below which a form's canonical class is not looked up


@dataclass(frozen=True)
class Choice:
    program: Program
    forms: int  # distinct surface forms scored (1 with `first`); only the best are run on the demonstrations
    log_prob: float | None  # the chosen program's score: its log-probability under the prior (with
    # `posterior`, plus the log-likelihood of the kept demonstrations' worlds), if a prior is given
    runner_up_log_prob: float | None  # the best other form's, with more than one form


def choose(programs: Sequence[Program], demos: Sequence[Demo], vocab: Vocabulary, mode: str,
           prior: ProgramPrior | None, dropped: Sequence[Demo] = (), likelihood_weight: float = 1.0,
           metrics: Sequence[str] = METRICS) -> Choice:
    """Pick one of `programs` (non-empty, in the order found), each consistent with `demos`; `dropped`
    are the seen demonstrations the filter did not keep (used by the choices WITH_NEIGHBOURS);
    `likelihood_weight` multiplies the generator's log-likelihood (NEEDS_LIKELIHOOD); `bayes` maximises
    the sum of the expected `metrics` (some of METRICS)."""
    if mode not in CHOICES:
        raise ValueError(f"unknown choice {mode!r}; expected one of: {', '.join(CHOICES)}")
    if not programs:
        raise ValueError("no candidate program to choose from")
    if mode == "first":
        first = programs[0]
        return Choice(first, 1, None if prior is None else prior.log_prob(first), None)
    if prior is None:
        raise ValueError(f"--choose {mode} needs a prior (plans prior DATASET --out prior.json; --prior prior.json)")
    if mode in NEEDS_LIKELIHOOD and vocab.name not in likelihood.ENVIRONMENTS:
        raise ValueError(f"--choose {mode} models demo2program's {', '.join(likelihood.ENVIRONMENTS)} generator "
                         f"only, not {vocab.name}")
    pairs = [(d.actions, d.perceptions) for d in demos]
    if mode in WITH_NEIGHBOURS:
        programs = _with_neighbours(programs, vocab, pairs)
    votes = [agreeing(p, vocab, dropped) if mode in WITH_NEIGHBOURS else 0 for p in programs]  # 0 with `prior`
    # A surface form behaves as its candidate, so the likelihood (and, for `bayes`, the group) is the
    # candidate's; candidates that do the same on every random world form one group.
    runs = [likelihood.outcomes(p, vocab) if mode in NEEDS_LIKELIHOOD else () for p in programs]
    fit = [-likelihood_weight * len(demos) * math.log(likelihood.rate(r)) if mode in NEEDS_LIKELIHOOD else 0.0
           for r in runs]
    groups = {r: i for i, r in reversed(list(enumerate(runs)))}  # outcomes -> the first candidate with them
    # (votes, score, form, group) of every distinct form: by string, first occurrence kept, so candidate
    # order breaks ties. Whether a form reproduces the kept demonstrations is a property of its text, so
    # the check (check_forms) can wait until the ranking reaches the form: it runs best first until the
    # winner and the runner-up are known, and most forms never need their demonstrations run.
    scored: dict[str, tuple[int, float, Program, int]] = {}
    for program, vote, log_fit, run in zip(programs, votes, fit, runs, strict=True):
        for form in surface_forms(program, vocab):
            key = to_string(form)
            if key not in scored:
                scored[key] = (vote, prior.log_prob(form) + log_fit, form, groups[run])
    # A stable sort on the score alone keeps the found order among equal scores.
    ranked = sorted(scored.values(), key=lambda item: (-item[0], -item[1]))
    if mode == "bayes":
        ranked = _by_expected_accuracy(ranked, runs, vocab, metrics)
    passing: list[tuple[int, float, Program, int]] = []
    for item in ranked:
        if check_forms((item[2],), vocab, pairs):
            passing.append(item)
            if len(passing) == 2:
                break
    if not passing:
        raise ValueError(f"no surface form of the {len(programs)} candidates reproduces the kept demonstrations")
    best_score, best = passing[0][1], passing[0][2]
    runner_up = passing[1][1] if len(passing) > 1 else None
    return Choice(best, len(scored), best_score, runner_up)


def _by_expected_accuracy(ranked: list[tuple[int, float, Program, int]], runs: list[likelihood.Outcomes],
                          vocab: Vocabulary, metrics: Sequence[str]) -> list[tuple[int, float, Program, int]]:
    """The most voted forms by the sum of their expected `metrics` (execution, program, sequence
    accuracy), best first (ties in `ranked` order), then the rest of `ranked`. A form's mass is
    exp(score), relative to the best."""
    unknown = set(metrics) - set(METRICS)
    if unknown or not metrics:
        raise ValueError(f"bayes metrics {list(metrics)}: expected some of {', '.join(METRICS)}")
    top_votes = ranked[0][0]
    tier = [item for item in ranked if item[0] == top_votes]
    mass = [math.exp(item[1] - tier[0][1]) for item in tier]
    group_mass: dict[int, float] = {}
    for item, m in zip(tier, mass, strict=True):
        group_mass[item[3]] = group_mass.get(item[3], 0.0) + m
    kept = {h: likelihood.kept_worlds(runs[h]) for h in group_mass}
    execution = {g: sum(m * likelihood.agreement(runs[g], runs[h], kept[h]) ** likelihood.UNSEEN
                        for h, m in group_mass.items()) for g in group_mass}
    # Canonical forms cost time, and a form a billion times less likely than the best adds nothing to
    # a class's mass that could change the order: those count only their own mass.
    program = list(mass)
    weighty = [i for i, m in enumerate(mass) if m >= NEGLIGIBLE_MASS]
    for members in canonical_classes([tier[i][2] for i in weighty], vocab):
        for i in members:
            program[weighty[i]] = sum(mass[weighty[j]] for j in members)
    expected = [("execution" in metrics) * execution[item[3]] + ("program" in metrics) * program[i]
                + ("sequence" in metrics) * mass[i] for i, item in enumerate(tier)]
    order = sorted(range(len(tier)), key=lambda i: -expected[i])  # stable: ties keep the ranked order
    return [tier[i] for i in order] + ranked[len(tier):]


def agreeing(program: Program, vocab: Vocabulary, demos: Sequence[Demo]) -> int:
    """How many of `demos` the program reproduces exactly (its votes)."""
    compiled = compile_program(program, vocab, Budget.EVALUATION)
    return sum(consistent(compiled, vocab, d.actions, d.perceptions) for d in demos)


def loop_neighbours(program: Program) -> tuple[Program, ...]:
    """The programs that differ from `program` in one statement: an IF made a WHILE, or a WHILE made an
    IF, with the same condition and body (anywhere in the tree), in statement order."""
    return tuple(Program(body) for body in _block_neighbours(program.body))


def _block_neighbours(block: Block) -> list[Block]:
    out: list[Block] = []
    for i, stmt in enumerate(block):
        out.extend(block[:i] + (other,) + block[i + 1:] for other in _stmt_neighbours(stmt))
    return out


def _stmt_neighbours(stmt: Stmt) -> list[Stmt]:
    if isinstance(stmt, If):
        return [While(stmt.cond, stmt.body)] + [If(stmt.cond, b) for b in _block_neighbours(stmt.body)]
    if isinstance(stmt, While):
        return [If(stmt.cond, stmt.body)] + [While(stmt.cond, b) for b in _block_neighbours(stmt.body)]
    if isinstance(stmt, Repeat):
        return [Repeat(stmt.count, b) for b in _block_neighbours(stmt.body)]
    if isinstance(stmt, IfElse):
        return ([IfElse(stmt.cond, b, stmt.orelse) for b in _block_neighbours(stmt.then)]
                + [IfElse(stmt.cond, stmt.then, b) for b in _block_neighbours(stmt.orelse)])
    return []


def _with_neighbours(programs: Sequence[Program], vocab: Vocabulary, pairs: list) -> list[Program]:
    """The candidates, then their loop neighbours that fit every kept demonstration, without duplicates."""
    out = {to_string(p): p for p in programs}
    for program in programs:
        for neighbour in check_forms(loop_neighbours(program), vocab, pairs):
            out.setdefault(to_string(neighbour), neighbour)
    return list(out.values())
