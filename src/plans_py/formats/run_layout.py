"""The paths inside a `plans reproduce` run directory: the one place that spells them.

    config.toml                      copy of the config the last run used (the stages read it)
    stages.json                      per stage, the config values it depends on (reproduce/stages.py)
    timing.json                      wall time per stage, and figures derived from it (reproduce/timing.py)
    log.txt                          every run's stage commands, output, times, exit codes (reproduce/runlog.py)
    dataset/                         plans generate
    locked/                          plans generate         (only with [locked]: the test split the specs are
                                                             read from, none of dataset/'s excluded programs)
    prior.json                       plans prior            (only when a [solve] variant chooses by prior)
    models/seed_S/                   plans train            (one per seed)
    specs/NAME.h5                    plans infer            (NAME: oracle_kK, seed_S_kK, seed_S_stepN_kK,
                                                             oracle_noiseP_kK), with NAME.h5.summary.json
    solutions/RUN.jsonl              plans solve            (RUN: NAME_FILTER, or NAME_FILTER_PROFILE_CHOICE
                                                             for a [solve] variant after the first),
                                                             with RUN.jsonl.meta.json
    results/RUN.json                 plans evaluate
    results.json, report.md, plots/  the report

A published copy (docs/results/NAME, `make readme-results`) holds the report's files and, per run of its
cells, solutions/RUN.jsonl.gz and outcomes/RUN.jsonl.gz (reproduce/outcomes.py), but no results/.

Schema version: LAYOUT, recorded nowhere yet (a run directory is recognised by its stages.json); the
layout is version 1 as long as these paths do not change.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from plans_py.formats.solutions import meta_path
from plans_py.formats.specs import summary_path

LAYOUT = "plans-run/1"
GENERATION_DONE = "generation.json"  # plans generate writes it last: the dataset is complete


@dataclass(frozen=True)
class RunLayout:
    """Every path of one run directory, from its root."""

    root: Path

    @property
    def config(self) -> Path:
        return self.root / "config.toml"

    @property
    def settings(self) -> Path:
        return self.root / "stages.json"

    @property
    def timing(self) -> Path:
        return self.root / "timing.json"

    @property
    def log(self) -> Path:
        return self.root / "log.txt"

    @property
    def dataset(self) -> Path:
        return self.root / "dataset"

    @property
    def dataset_done(self) -> Path:
        return self.dataset / GENERATION_DONE

    @property
    def locked_dataset(self) -> Path:
        return self.root / "locked"

    @property
    def locked_done(self) -> Path:
        return self.locked_dataset / GENERATION_DONE

    @property
    def prior(self) -> Path:
        return self.root / "prior.json"

    def model(self, seed: int) -> Path:
        return self.root / "models" / f"seed_{seed}"

    def specs(self, name: str) -> Path:
        return self.root / "specs" / f"{name}.h5"

    def specs_summary(self, name: str) -> Path:
        return summary_path(self.specs(name))

    def solutions(self, run: str) -> Path:
        return self.root / "solutions" / f"{run}.jsonl"

    def solutions_meta(self, run: str) -> Path:
        return meta_path(self.solutions(run))

    def results(self, run: str) -> Path:
        return self.root / "results" / f"{run}.json"

    @property
    def results_dir(self) -> Path:
        """Present in a run directory, absent from a published copy."""
        return self.root / "results"

    def published_solutions(self, run: str) -> Path:
        return self.root / "solutions" / f"{run}.jsonl.gz"

    def published_outcomes(self, run: str) -> Path:
        return self.root / "outcomes" / f"{run}.jsonl.gz"

    @property
    def published_folders(self) -> tuple[Path, Path]:
        """The folders of a published copy's per-program files."""
        return self.root / "solutions", self.root / "outcomes"

    @property
    def report_results(self) -> Path:
        return self.root / "results.json"

    @property
    def report(self) -> Path:
        return self.root / "report.md"

    @property
    def plots(self) -> Path:
        return self.root / "plots"

    def relative(self, path: Path) -> Path:
        """`path` relative to the run directory, as report.md quotes it."""
        return path.relative_to(self.root)
