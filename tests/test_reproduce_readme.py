"""README headline and docs/results/README.md from reports (reproduce/readme.py), on published runs."""

import json
import shutil
from pathlib import Path

from plans_py.reproduce.readme import (
    BEGIN,
    END,
    HEADLINE,
    HEADLINE_BEGIN,
    HEADLINE_END,
    difference,
    listed_runs,
    update_readme,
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


def test_level_is_within_the_papers_std():
    assert difference(92.0, 91.4, 0.7) == "level, +0.6"
    assert difference(87.0, 88.0, 0.6) == "-1.0"
    assert difference(62.84, 53.9, None) == "+8.9"


def test_a_variant_row_names_its_profile_and_choice(tmp_path):
    (run,) = _runs(tmp_path, ["karel-oracle"])
    results = run / "results.json"
    document = json.loads(results.read_text())
    variant = {**document["cells"][0], "variant": "plans-py_prior"}
    results.write_text(json.dumps({**document, "cells": [document["cells"][0], variant]}))
    table = summary_table(run)
    assert "| ours: oracle specs | 10 |" in table
    assert "| ours: oracle specs, plans-py profile, prior choice | 10 |" in table
