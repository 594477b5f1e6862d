"""Program strings a new dataset must not contain: how a locked test split is kept disjoint from the
splits that were used before (`plans generate ... --exclude-programs DATASET`, docs/evaluation.md
"Protocol").

A locked split is drawn from its own seed and evaluated once with frozen settings. Every program whose
token string is in the excluded splits of the reference dataset (for instance its val and test splits,
which settings were chosen on) is rejected while generating, as a repeat is: the generators treat the
excluded strings as already drawn. The exclusion is part of the generation's settings, so a resume with
another reference, or the same path holding other data, is refused.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from plans_py.data.defaults import SPLITS


class ExclusionError(ValueError):
    """A reference dataset that cannot be read, or splits it does not have; the message names it."""


@dataclass(frozen=True)
class ExcludedPrograms:
    """The program strings (space-separated tokens, as the generators draw them) of some splits of a
    reference dataset, with where they came from."""

    dataset: str  # the reference dataset's directory, as given
    identity: str  # its content identity (plans_py.identity), so that a resume checks the same data
    splits: tuple[str, ...]
    codes: frozenset[str]

    def settings(self) -> dict:
        """What a resume must find unchanged: the reference's content, not its path (a moved copy of the
        same dataset excludes the same programs)."""
        return {"identity": self.identity, "splits": list(self.splits), "programs": len(self.codes)}

    def record(self) -> dict:
        """What generation.json keeps of it: the settings and the reference's path."""
        return {"dataset": self.dataset, **self.settings()}

    def __contains__(self, code: object) -> bool:
        return code in self.codes


def parse_splits(text: str) -> tuple[str, ...]:
    """"val,test" as ("test", "val"): known split names, each once, in the dataset's order."""
    names = [name.strip() for name in text.split(",") if name.strip()]
    unknown = [name for name in names if name not in SPLITS]
    if not names or unknown:
        raise ExclusionError(f"--exclude-splits {text!r}: expected a comma-separated list of {', '.join(SPLITS)}")
    return tuple(name for name in SPLITS if name in names)


def excluded_programs(dataset_dir: str | Path, splits: tuple[str, ...], env: str, identity: str) -> ExcludedPrograms:
    """The program strings of `splits` of the `env` dataset at `dataset_dir`, whose content identity
    (plans_py.identity.dataset_identity, computed by the caller) is `identity`."""
    from plans_py.data.dataset import Dataset
    from plans_py.formats.dataset import DatasetError

    try:
        with Dataset(dataset_dir) as dataset:
            if dataset.env != env.partition("-")[0]:
                raise ExclusionError(f"--exclude-programs {dataset_dir}: a {dataset.env} dataset; expected a "
                                     f"{env.partition('-')[0]} one (the programs this generates)")
            tokens = dataset.vocab.tokens
            codes = frozenset(" ".join(tokens[i] for i in dataset.program_tokens(program_id))
                              for split in splits for program_id in dataset.split(split))
    except DatasetError as error:
        raise ExclusionError(f"--exclude-programs: {error}") from None
    return ExcludedPrograms(str(dataset_dir), identity, splits, codes)
