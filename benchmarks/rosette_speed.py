"""The Rosette backend as it was and as it is, side by side on the same specs, with z3 beside them.

    python benchmarks/rosette_speed.py DATASET [--specs specs.h5] [--n 200] [--profile plans-py]
        [--choose prior --prior prior.json] [--filter none]

The setups solve the first n programs in one process, program by program, each program by every
setup in turn (warm workers, one program of warm-up each, outside the measurement), so that a machine
whose speed drifts during the run slows them alike:

* `rosette-before`: z3's own strategy (`$PLANS_ROSETTE_Z3_TACTIC=default`) and candidates asked as
  separate queries, each excluding the fillings found before (`backend.enumerate_candidates`), every
  ladder step asked: the Rosette backend up to 2026-12-20;
* `rosette`: today's default, z3's `tactic.default_tactic` set to the z3 backend's preprocessing and
  candidates in one query with a (limit N) field (docs/synthesizer.md, "Backends"), and the ladder
  steps that plans_py.synth.prune rules out skipped;
* `z3`: the in-process backend;
* `rosette-unpruned`, `z3-unpruned`: the same, asking every ladder step (`SearchConfig.prune` off);
* `rosette-two-queries`: `rosette`, but a ladder step that opens the candidates asks `solve` and then
  `candidates` (the formula built twice), as the search did before `Backend.opening` (2026-12-21);
* with `--worker-rev REV`, `rosette@REV`: `rosette` with the worker.rkt of git revision REV (read with
  `git show`, run from a temporary directory): the worker as it was, beside the worker as it is; and
  `rosette-two-queries@REV`, both as they were.

By default the four setups after `rosette-before` run (--setups picks others; --worker-rev adds its own).

Per setup: mean and max over programs of the longest solver call, mean total solver seconds per
program, wall seconds, statuses; then how many programs each pair of Rosette setups answers with
another program, and how many of those are program-correct in each (with the dataset's ground truth,
the evaluator's canonical equality, `program_equal`). With no --specs, the ground-truth specs (k = 10) of
--split are written first: val by default (test is refused without --final, benchmarks/_split.py), and a
--specs file of another split is refused. Run it alone on the machine: the figures are times.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from _split import add_split_arguments, check_ids, parse_args  # benchmarks/_split.py, beside this file
from plans_py.data.dataset import Dataset
from plans_py.dsl.canonical import program_equal
from plans_py.dsl.syntax import parse
from plans_py.dsl.vocab import vocabulary
from plans_py.formats.specs import Specs
from plans_py.synth.backend import Backend, Candidates, Opening, Outcome, Query, enumerate_candidates, open_with_solve
from plans_py.synth.filtering import FilterConfig
from plans_py.synth.oracle import oracle_specs
from plans_py.synth.prior import ProgramPrior
from plans_py.synth.rosette_backend import TACTIC_VARIABLE, RosetteBackend
from plans_py.synth.search import SearchConfig, solve_program
from plans_py.synth.sketches import profile
from plans_py.synth.z3_backend import Z3Backend
from solver import timing_table  # benchmarks/solver.py, beside this file


@dataclass
class TwoQueries:
    """A backend whose ladder steps with candidates ask `solve`, then `candidates` (two formulas), as
    the search did before `Backend.opening`."""

    inner: Backend

    @property
    def name(self) -> str:
        return self.inner.name

    def solve(self, query: Query, timeout_s: float) -> Outcome:
        return self.inner.solve(query, timeout_s)

    def candidates(self, query: Query, limit: int, timeout_s: float) -> Candidates:
        return self.inner.candidates(query, limit, timeout_s)

    def opening(self, query: Query, limit: int, timeout_s: float) -> Opening:
        return open_with_solve(self, query, limit, timeout_s)

    def describe(self) -> dict:
        return self.inner.describe()

    def close(self) -> None:
        self.inner.close()


class AskAgain(TwoQueries):
    """Two queries per opening, and candidates as separate queries, each excluding the fillings found
    before."""

    def candidates(self, query: Query, limit: int, timeout_s: float) -> Candidates:
        return enumerate_candidates(self.inner, query, limit, timeout_s)


def rosette_with(tactic: str) -> RosetteBackend:
    """A Rosette backend whose worker gets z3's `tactic` setting ("preprocess" or "default")."""
    saved = os.environ.get(TACTIC_VARIABLE)
    os.environ[TACTIC_VARIABLE] = tactic
    try:
        return RosetteBackend()
    finally:
        if saved is None:
            del os.environ[TACTIC_VARIABLE]
        else:
            os.environ[TACTIC_VARIABLE] = saved


def worker_at(rev: str) -> Path:
    """worker.rkt as it was at git revision `rev`, written to a fresh temporary directory."""
    repo = Path(__file__).resolve().parent.parent
    text = subprocess.run(["git", "show", f"{rev}:src/plans_py/rosette/worker.rkt"], cwd=repo, check=True,
                          capture_output=True, text=True).stdout
    path = Path(tempfile.mkdtemp()) / "worker.rkt"
    path.write_text(text)
    return path


def rosette_at(rev: str) -> RosetteBackend:
    """`rosette`, with the worker of revision `rev`."""
    saved = os.environ.get(TACTIC_VARIABLE)
    os.environ[TACTIC_VARIABLE] = "preprocess"
    try:
        return RosetteBackend(script=worker_at(rev))
    finally:
        if saved is None:
            del os.environ[TACTIC_VARIABLE]
        else:
            os.environ[TACTIC_VARIABLE] = saved


# name -> (the backend, whether the search skips the steps plans_py.synth.prune rules out)
SETUPS = {
    "rosette-before": (lambda: AskAgain(rosette_with("default")), False),
    "rosette-unpruned": (lambda: rosette_with("preprocess"), False),
    "rosette": (lambda: rosette_with("preprocess"), True),
    "rosette-two-queries": (lambda: TwoQueries(rosette_with("preprocess")), True),
    "z3-unpruned": (Z3Backend, False),
    "z3": (Z3Backend, True),
}
DEFAULT_SETUPS = "rosette-unpruned,rosette,z3-unpruned,z3"


def parse_arguments(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dataset", type=Path, help="dataset directory (ground truth; oracle specs without --specs)")
    parser.add_argument("--specs", type=Path, help="specs.h5 (default: oracle specs of --split, k = 10)")
    add_split_arguments(parser, ("train", "val", "test"))
    parser.add_argument("--n", type=int, default=200, help="programs (the first n of the specs)")
    parser.add_argument("--profile", default="plans-py")
    parser.add_argument("--choose", default="first")
    parser.add_argument("--prior", type=Path, help="prior.json (for --choose prior or vote)")
    parser.add_argument("--filter", default="none")
    parser.add_argument("--timeout", type=float, default=30.0)
    parser.add_argument("--setups", default=DEFAULT_SETUPS, help=f"comma-separated, of {', '.join(SETUPS)}")
    parser.add_argument("--worker-rev", help="also run `rosette` with the worker.rkt of this git revision, first "
                        "(unless --setups names rosette@REV or rosette-two-queries@REV, the same with two queries)")
    return parse_args(parser, argv)


def main() -> None:
    args = parse_arguments()
    if args.worker_rev:
        rev = args.worker_rev
        SETUPS[f"rosette@{rev}"] = (lambda: rosette_at(rev), True)
        SETUPS[f"rosette-two-queries@{rev}"] = (lambda: TwoQueries(rosette_at(rev)), True)
        if f"@{rev}" not in args.setups:
            args.setups = f"rosette@{rev},{args.setups}"
    if args.specs is None:
        args.specs = Path(tempfile.mkdtemp()) / "oracle.h5"
        oracle_specs(args.dataset, args.specs, split=args.split)
    with Specs(args.specs) as specs, Dataset(args.dataset) as dataset:
        check_ids(dataset, specs.ids, args.split, args.specs)
        env = specs.env
        program_specs = [specs[i] for i in specs.ids[: args.n]]
    vocab = vocabulary(env)
    prior = ProgramPrior.load(args.prior) if args.prior else None
    config = SearchConfig(env, vocab, profile(args.profile), FilterConfig(args.filter), args.timeout,
                          choose=args.choose, prior=prior)
    with Dataset(args.dataset) as dataset:
        truth = {s.id: parse(dataset.program_tokens(s.id), vocab) for s in program_specs}

    names = args.setups.split(",")
    results: dict[str, list[dict]] = {name: [] for name in names}
    walls = dict.fromkeys(names, 0.0)
    setups = {}
    for name in names:
        make, prune = SETUPS[name]
        setups[name] = (make(), dataclasses.replace(config, prune=prune))
        solve_program(program_specs[0], *setups[name])  # warm-up: the worker's start, z3's load
    # Program by program, every setup in turn: a machine whose speed drifts during the run (a shared
    # host) slows every setup alike, so the ratios hold where the absolute seconds do not.
    for i, spec in enumerate(program_specs):
        for name in names:
            start = time.perf_counter()
            results[name].append(solve_program(spec, *setups[name]))
            walls[name] += time.perf_counter() - start
        if (i + 1) % 20 == 0:
            print(f"{i + 1} programs: " + ", ".join(f"{name} {walls[name]:.1f} s" for name in names), file=sys.stderr)
    for backend, _ in setups.values():
        backend.close()

    print(f"{len(program_specs)} programs of {args.specs}, profile {args.profile}, choose {args.choose}, "
          f"filter {args.filter}")
    print("\n".join(timing_table(results, walls)))
    for before, after in (("rosette-before", "rosette"), ("rosette-unpruned", "rosette"), ("z3-unpruned", "z3"),
                          (f"rosette@{args.worker_rev}", "rosette"), ("rosette-two-queries", "rosette"),
                          (f"rosette-two-queries@{args.worker_rev}", "rosette")):
        if before in walls and after in walls:
            print(f"{before} / {after} wall time: {walls[before] / walls[after]:.2f}x")

    def correct(r: dict) -> bool:
        return r.get("program") is not None and program_equal(parse(r["program"], vocab), truth[r["id"]], vocab)

    for i, a in enumerate(names):
        for b in names[i + 1:]:
            pairs = [(x, y) for x, y in zip(results[a], results[b], strict=True)
                     if x.get("program") != y.get("program")]
            print(f"{a} vs {b}: {len(pairs)} programs answered otherwise; program-correct among them: "
                  f"{a} {sum(correct(x) for x, _ in pairs)}, {b} {sum(correct(y) for _, y in pairs)}")


if __name__ == "__main__":
    main()
