"""Count demo2program canonical classes among a dataset's first N ground-truth programs.

demo2program's canonicaliser (`karel_env/dsl/dsl_enum_program.py`), run on the first 2,000 programs of the
default seed-123 stream, gives 1,969 classes (docs/datasets.md, "Reference values"; docs/evaluation.md).

    python benchmarks/canonical_classes.py DATASET_DIR [--first 2000]

Make the dataset with `plans generate` or, in Python,
`generate_dataset(DIR, KarelDatasetConfig(num_train=2000, num_test=0, num_val=0))`.
"""

from __future__ import annotations

import argparse
import time
from collections import Counter

from plans_py.data.dataset import Dataset
from plans_py.dsl.canonical import canonical_classes, canonical_form
from plans_py.dsl.syntax import parse, to_string


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset_dir")
    parser.add_argument("--first", type=int, default=2000)
    args = parser.parse_args()
    with Dataset(args.dataset_dir) as dataset:
        programs = [parse(dataset.program_tokens(i), dataset.vocab) for i in dataset.ids[: args.first]]
        vocab = dataset.vocab
    start = time.perf_counter()
    classes = canonical_classes(programs, vocab)
    elapsed = time.perf_counter() - start
    start = time.perf_counter()
    flat_classes = len({canonical_form(p, vocab) for p in programs})
    flat_elapsed = time.perf_counter() - start
    strings = {to_string(p) for p in programs}
    shared = [c for c in classes if len({to_string(programs[i]) for i in c}) >= 2]
    print(f"programs: {len(programs)}  distinct strings: {len(strings)}  canonical classes: {len(classes)}  "
          f"classes with >= 2 distinct strings: {len(shared)}")
    print(f"compressed forms: {elapsed:.2f} s;  flat lists (the original's method): {flat_classes} classes, "
          f"{flat_elapsed:.2f} s")
    if vocab.name == "karel":
        from plans_py.evaluate.equivalence import karel_equivalent

        verdicts = Counter(karel_equivalent(programs[c[0]], programs[i]).verdict.value for c in shared for i in c[1:])
        print(f"semantic verdicts within the shared classes (first member vs each other): {dict(verdicts)}")
    for members in shared[:5]:
        print("  " + "  ==  ".join(sorted({to_string(programs[i])[11:-3] for i in members})))


if __name__ == "__main__":
    main()
