"""Cost and verdicts of the semantic equivalence check on a dataset's ground-truth programs.

For each program it checks two variants against the original:

* "swapped": every IFELSE rewritten as IFELSE not(c) with swapped branches and every IF/WHILE
  condition doubly negated: the same behaviour and call-budget accounting, so the expected verdict is
  "equivalent" and the whole tree of perception outcomes must be explored (the expensive case);
* "appended": the last statement repeated once more: usually "different", found early.

    python benchmarks/equivalence_cost.py DATASET_DIR [--first 2000] [--write-solutions PATH]

--write-solutions writes the "swapped" variants as a solutions.jsonl (backend "swapped") for
`plans evaluate DATASET_DIR PATH --split train`: execution-correct, semantically equivalent, and
canonically equal only where no IFELSE was swapped.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections import Counter

from plans_py.data.dataset import Dataset
from plans_py.dsl.ast import Block, If, IfElse, Not, Program, Repeat, While, negate
from plans_py.dsl.syntax import parse, to_string
from plans_py.evaluate.equivalence import karel_equivalent


def swapped(block: Block) -> Block:
    out = []
    for stmt in block:
        if isinstance(stmt, IfElse):
            out.append(IfElse(negate(stmt.cond), swapped(stmt.orelse), swapped(stmt.then)))
        elif isinstance(stmt, If):
            out.append(If(Not(Not(stmt.cond)), swapped(stmt.body)))
        elif isinstance(stmt, While):
            out.append(While(Not(Not(stmt.cond)), swapped(stmt.body)))
        elif isinstance(stmt, Repeat):
            out.append(Repeat(stmt.count, swapped(stmt.body)))
        else:
            out.append(stmt)
    return tuple(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset_dir")
    parser.add_argument("--first", type=int, default=2000)
    parser.add_argument("--write-solutions")
    args = parser.parse_args()
    with Dataset(args.dataset_dir) as dataset:
        ids = dataset.ids[: args.first]
        programs = [parse(dataset.program_tokens(i), dataset.vocab) for i in ids]
    if args.write_solutions:
        with open(args.write_solutions, "w") as out:
            for program_id, program in zip(ids, programs, strict=True):
                line = {"id": program_id, "status": "solved", "program": to_string(Program(swapped(program.body))),
                        "backend": "swapped"}
                out.write(json.dumps(line) + "\n")
    variants = {
        "swapped": lambda p: Program(swapped(p.body)),
        "appended": lambda p: Program((*p.body, p.body[-1])),
    }
    for name, make in variants.items():
        seconds, nodes, verdicts = [], [], Counter()
        for program in programs:
            other = make(program)
            if other == program:
                continue
            start = time.perf_counter()
            result = karel_equivalent(program, other)
            seconds.append(time.perf_counter() - start)
            nodes.append(result.nodes)
            verdicts[result.verdict.value] += 1
        print(f"{name:9s} pairs {len(seconds):5d}  verdicts {dict(verdicts)}  "
              f"time median {1000 * statistics.median(seconds):.2f} ms, max {max(seconds):.2f} s, "
              f"total {sum(seconds):.1f} s  nodes median {statistics.median(nodes):.0f}, max {max(nodes)}")


if __name__ == "__main__":
    main()
