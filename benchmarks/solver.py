"""Both solver backends side by side on the same specs: longest call per program, total time, agreement.

    python benchmarks/solver.py --dataset /tmp/synth-ds [--specs specs.h5] [--n 500] [--profile paper]

With --dataset and no --specs, ground-truth specs (k = 10) of --split are written first: val by default
(test is refused without --final, benchmarks/_split.py), and a --specs file of another split is refused.
Per backend it prints the mean and max over programs of the longest solver call (the paper's figure:
12.43 s Karel, 2.28 s ViZDoom), the mean total solver time per program and the wall time; then how
often the backends agree on the status and the ladder step; with --dataset also how many programs
whose ground truth lies in the search space each backend solved, and an independent re-check of every
returned program against every kept demonstration with the dsl interpreter.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

from _split import add_split_arguments, check_ids, parse_args  # benchmarks/_split.py, beside this file
from plans_py.data.dataset import Dataset
from plans_py.dsl.semantics import consistent
from plans_py.dsl.syntax import parse
from plans_py.dsl.vocab import vocabulary
from plans_py.formats.specs import Specs
from plans_py.synth.filtering import FilterConfig
from plans_py.synth.oracle import oracle_specs
from plans_py.synth.runner import make_backend
from plans_py.synth.search import SearchConfig, solve_program
from plans_py.synth.sketches import in_search_space, profile


def timing_table(results: dict[str, list[dict]], walls: dict[str, float]) -> list[str]:
    """Lines of a table: per setup (solutions lines of the same programs, wall seconds) the mean and max
    longest call, the mean total solver time per program, the wall time and the statuses."""
    lines = [f"{'setup':<16}{'mean longest call s':>21}{'max longest call s':>20}{'mean total s':>14}"
             f"{'wall s':>9}{'s/program':>11}  statuses"]
    for name, rows in results.items():
        longest = [r["longest_call_s"] for r in rows]
        total = [r["total_solver_s"] for r in rows]
        statuses: dict[str, int] = {}
        for r in rows:
            statuses[r["status"]] = statuses.get(r["status"], 0) + 1
        lines.append(f"{name:<16}{statistics.mean(longest):>21.4f}{max(longest):>20.4f}{statistics.mean(total):>14.4f}"
                     f"{walls[name]:>9.1f}{walls[name] / len(rows):>11.4f}  {statuses}")
    return lines


def parse_arguments(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", type=Path, help="dataset directory (for oracle specs and ground truth)")
    parser.add_argument("--specs", type=Path, help="specs.h5 (default: oracle specs of --dataset)")
    parser.add_argument("--n", type=int, default=500, help="programs (the first n of the specs)")
    parser.add_argument("--k", type=int, default=None)
    parser.add_argument("--profile", default="paper")
    parser.add_argument("--filter", default="none")
    parser.add_argument("--timeout", type=float, default=60.0)
    parser.add_argument("--backends", default="rosette,z3")
    add_split_arguments(parser, ("train", "val", "test"))
    args = parse_args(parser, argv)
    if args.specs is None and args.dataset is None:
        parser.error("give --specs or --dataset")
    return args


def main() -> None:
    args = parse_arguments()
    if args.specs is None:
        args.specs = Path(tempfile.mkdtemp()) / "oracle.h5"
        oracle_specs(args.dataset, args.specs, split=args.split, k=args.k)
    with Specs(args.specs) as specs:
        if args.dataset is not None:
            with Dataset(args.dataset) as dataset:
                check_ids(dataset, specs.ids, args.split, args.specs)
        elif specs.provenance.get("split") not in (None, args.split):
            raise SystemExit(f"{args.specs}: specs of the {specs.provenance['split']} split, not {args.split}")
        env = specs.env
        ids = specs.ids[: args.n]
        program_specs = [specs[i] for i in ids]
    vocab = vocabulary(env)
    prof = profile(args.profile)
    config = SearchConfig(env, vocab, prof, FilterConfig(args.filter), args.timeout)
    truth = {}
    if args.dataset is not None:
        with Dataset(args.dataset) as dataset:
            truth = {i: parse(dataset.program_tokens(i), vocab) for i in ids}
    names = args.backends.split(",")
    results: dict[str, list[dict]] = {}
    walls: dict[str, float] = {}
    for name in names:
        backend = make_backend(name)
        # Warm-up outside the measurement: start the worker (Rosette) and load z3.
        solve_program(program_specs[0], backend, config)
        start = time.perf_counter()
        results[name] = [solve_program(spec, backend, config) for spec in program_specs]
        walls[name] = time.perf_counter() - start
        backend.close()
        print(f"[{name}] done in {walls[name]:.1f} s", file=sys.stderr)

    print(f"{len(ids)} programs, env {env}, profile {args.profile}, filter {args.filter}, specs {args.specs}")
    print("\n".join(timing_table(results, walls)))
    print("paper (Table 3): mean longest call 12.43 s Karel, 2.28 s ViZDoom")
    if len(names) == 2:
        a, b = (results[n] for n in names)
        same = sum(x["status"] == y["status"] and x["ladder_step"] == y["ladder_step"]
                   for x, y in zip(a, b, strict=True))
        print(f"agreement on status and ladder step: {same}/{len(ids)} = {100 * same / len(ids):.1f} %")
    if truth:
        ladder = prof.ladder(env)
        inside = [i for i in ids if in_search_space(truth[i], ladder, vocab) is not None]
        note = "" if prof.max_iterations is None else " (syntactically; bounded loops may cut a long loop short)"
        print(f"ground truth in the search space{note}: {len(inside)}/{len(ids)}")
        by_id = {name: {r["id"]: r for r in results[name]} for name in names}
        for name in names:
            solved = sum(by_id[name][i]["status"] == "solved" for i in inside)
            print(f"[{name}] solved {solved}/{len(inside)} of those")
    # Independent check: every returned program reproduces every kept demo under the dsl interpreter.
    spec_by_id = {s.id: s for s in program_specs}
    for name in names:
        checked = failures = 0
        for r in results[name]:
            if r["status"] != "solved":
                continue
            program = parse(r["program"], vocab)
            demos = {d.demo_index: d for d in spec_by_id[r["id"]].demos}
            for index in r["kept_demos"]:
                demo = demos[index]
                checked += 1
                failures += not consistent(program, vocab, demo.actions, demo.perception_lists())
        print(f"[{name}] dsl re-check: {checked - failures}/{checked} kept demonstrations reproduced")


if __name__ == "__main__":
    main()
