"""README results from reports (reproduce/readme.py), on the published karel-oracle report."""

import shutil
from pathlib import Path

from plans_py.reproduce.readme import BEGIN, END, update_readme

PUBLISHED = Path(__file__).resolve().parents[1] / "docs" / "results" / "karel-oracle"


def test_readme_section_from_a_run_and_from_an_already_published_one(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n{BEGIN}\nold\n{END}\ntail\n")
    run = tmp_path / "runs" / "karel-oracle"
    shutil.copytree(PUBLISHED, run)
    update_readme(readme, [run])
    published = tmp_path / "docs" / "results" / "karel-oracle"
    assert (published / "report.md").read_text() == (PUBLISHED / "report.md").read_text()
    first = readme.read_text()
    assert "old" not in first and first.endswith(f"{END}\ntail\n")
    assert "(docs/results/karel-oracle/report.md)" in first and "| ours: oracle specs | 10 |" in first
    # Re-publishing the published copy itself must keep it (it is both source and target).
    update_readme(readme, [published])
    assert (published / "report.md").exists() and readme.read_text() == first
