"""README headline and docs/results/README.md from reports (reproduce/readme.py), on published runs."""

import json
import shutil
from pathlib import Path

import pytest

from plans_py.evaluate import intervals
from plans_py.reproduce.readme import (
    BEGIN,
    END,
    HEADLINE,
    HEADLINE_BEGIN,
    HEADLINE_END,
    difference,
    headline_interval,
    listed_runs,
    update_readme,
    verdict,
)
from plans_py.reproduce.report import summary_table

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results"


def _runs(tmp_path: Path, names: list[str]) -> list[Path]:
    runs = []
    for name in names:
        run = tmp_path / "runs" / name
        shutil.copytree(RESULTS / name, run)
        runs.append(run)
    return runs


def test_both_blocks_from_runs_and_from_already_published_ones(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n{HEADLINE_BEGIN}\nold\n{HEADLINE_END}\ntail\n")
    update_readme(readme, _runs(tmp_path, [row.run for row in HEADLINE]))
    index = tmp_path / "docs" / "results" / "README.md"
    for row in HEADLINE:
        assert (index.parent / row.run / "report.md").read_text() == (RESULTS / row.run / "report.md").read_text()
    first, first_index = readme.read_text(), index.read_text()
    assert "old" not in first and first.endswith(f"{HEADLINE_END}\ntail\n")
    assert first.count("| Karel, full split |") == 1 and "(docs/results/karel-oracle/report.md)" in first
    # The full block is in docs/results/README.md, its links relative to that file, with the legend.
    assert BEGIN in first_index and END in first_index and "**program (semantic)**" in first_index
    assert "(karel-oracle/report.md)" in first_index and "| ours: oracle specs | 10 |" in first_index
    assert listed_runs(first_index) == [row.run for row in HEADLINE]
    # Re-publishing the published copies keeps them (each is both source and target), and the text.
    update_readme(readme, [index.parent / row.run for row in HEADLINE])
    assert readme.read_text() == first and index.read_text() == first_index


def test_the_full_block_keeps_its_runs_and_appends_new_ones(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text(f"{HEADLINE_BEGIN}\n{HEADLINE_END}\n")
    update_readme(readme, _runs(tmp_path, ["vizdoom-medium"]))
    update_readme(readme, _runs(tmp_path, ["karel-oracle"]))
    index = tmp_path / "docs" / "results" / "README.md"
    assert listed_runs(index.read_text()) == ["vizdoom-medium", "karel-oracle"]
    # Unpublished headline runs are said to be so, not left out or invented.
    assert "| Karel, full split | - | not yet published |" in readme.read_text()


def test_republishing_a_run_keeps_its_notes_and_drops_stale_plots(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text(f"{HEADLINE_BEGIN}\n{HEADLINE_END}\n")
    (run,) = _runs(tmp_path, ["karel-oracle"])
    published = tmp_path / "docs" / "results" / "karel-oracle"
    (published / "plots").mkdir(parents=True)
    (published / "plots" / "stale.png").write_bytes(b"")
    (published / "NOTES.md").write_text("notes\n")
    update_readme(readme, [run])
    assert (published / "NOTES.md").read_text() == "notes\n" and not (published / "plots" / "stale.png").exists()
    assert (published / "report.md").exists()


def test_above_and_below_only_where_the_interval_leaves_out_the_papers_number():
    assert verdict((88.7, 95.0), 91.4) == "level with"
    assert verdict((91.5, 95.0), 91.4) == "above" and verdict((86.0, 91.3), 91.4) == "below"
    assert verdict((91.4, 95.0), 91.4) == "level with"  # the lower end on the paper's number: not above
    assert difference(62.84, 53.9) == "+8.9" and difference(87.0, 88.0) == "-1.0"


def test_a_one_seed_cell_without_intervals_gets_the_bootstrap_of_its_program_rows():
    rows = [{"id": f"p{i}", "execution": i < 270, "program": i < 200, "sequence": i < 150} for i in range(300)]
    from_rows = intervals.cell_intervals([rows])
    cell = {"source": "network", "filter": "dynamic", "accuracy_percent": {"execution": [90.0], "program": [200 / 3],
                                                                         "sequence": [50.0]},
            "counts": {"correct": 270, "unsat": 30}}
    for metric in ("execution", "program", "sequence"):
        assert list(headline_interval(cell, metric, "run")) == from_rows[metric]
    given = {**cell, "interval_percent": {"execution": [1.0, 2.0]}}
    assert headline_interval(given, "execution", "run") == (1.0, 2.0)


def test_a_cell_of_several_seeds_needs_its_interval_and_counts_must_fit():
    cell = {"source": "network", "filter": "none", "accuracy_percent": {"execution": [90.0, 91.0]},
            "counts": {"correct": 540, "unsat": 60}}
    with pytest.raises(ValueError, match=r"run: .* 2 seeds but no interval_percent\.execution"):
        headline_interval(cell, "execution", "run")
    odd = {**cell, "accuracy_percent": {"execution": [90.05]}}
    with pytest.raises(ValueError, match="is no count of its 600 programs"):
        headline_interval(odd, "execution", "run")


def test_a_variant_row_names_its_profile_and_choice(tmp_path):
    (run,) = _runs(tmp_path, ["karel-oracle"])
    results = run / "results.json"
    document = json.loads(results.read_text())
    variant = {**document["cells"][0], "variant": "plans-py_prior"}
    results.write_text(json.dumps({**document, "cells": [document["cells"][0], variant]}))
    table = summary_table(run)
    assert "| ours: oracle specs | 10 |" in table
    assert "| ours: oracle specs, plans-py profile, prior choice | 10 |" in table
