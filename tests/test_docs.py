"""The README and docs/ as a reader meets them: short README, headline table true to results.json, no dead links."""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

from plans_py.evaluate import published
from plans_py.reproduce.readme import BEGIN, END, HEADLINE_BEGIN, HEADLINE_END, headline_table, results_section

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
RESULTS = ROOT / "docs" / "results"
REGENERATE = "regenerate with `make readme-results` (python -m plans_py.reproduce.readme README.md)"
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def _headline_rows() -> list[list[str]]:
    text = README.read_text()
    body = text.split(HEADLINE_BEGIN, 1)[1].split(HEADLINE_END, 1)[0]
    rows = [line for line in body.strip().splitlines() if line.startswith("|")]
    return [[cell.strip() for cell in row.strip("|").split("|")] for row in rows[2:]]


def test_readme_is_short_with_the_headline_table_near_the_top():
    lines = README.read_text().splitlines()
    assert len(lines) <= 120, f"README.md has {len(lines)} lines; at most 120 (move detail into docs/)"
    begin, end = lines.index(HEADLINE_BEGIN), lines.index(HEADLINE_END)
    assert end < 60, f"the headline table ends on line {end + 1}; it must be within the first 60 lines"
    assert len(_headline_rows()) == 4 and begin < end


def test_every_headline_number_is_the_results_json_it_links():
    for benchmark, scale, models, *metrics, report in _headline_rows():
        link = re.fullmatch(r"\[[^\]]+\]\((docs/results/[^/]+)/report\.md\)", report)
        assert link, f"{benchmark}: the report cell {report!r} is not a link to docs/results/NAME/report.md"
        run = ROOT / link.group(1)
        document = json.loads((run / "results.json").read_text())
        config = tomllib.loads((run / "config.toml").read_text())
        network = f"`{config['train']['arch']}`" if config["experiment"].get("seeds") else "no network"
        dataset = config["dataset"]
        assert scale == f"{dataset['num_train']:,} train, {network}, {dataset['num_test']:,} test", (
            f"{benchmark}: README says {scale!r}; {REGENERATE}")
        ours, paper_model = models.split(" vs ")
        name, k = re.fullmatch(r"(.+), k = (\d+)", ours).groups()
        source, filter_ = ("oracle", "none") if name == "oracle specs" else ("network", name[7:-1])
        (cell,) = [c for c in document["cells"] if c["source"] == source and c["filter"] == filter_
                   and c["k"] == int(k) and not c.get("variant")]
        paper = published.published(document["env"], paper_model)
        assert paper is not None, f"{benchmark}: no paper row {paper_model!r}"
        for metric, shown in zip(("execution", "program", "sequence"), metrics, strict=True):
            value, reference = round(cell["mean_percent"][metric], 1), getattr(paper, metric)
            delta = round(value - reference, 1)
            words = re.fullmatch(r"(\S+) \[(\S+), (\S+)\] vs (\S+): (above|below|level with) \(([+-]\d+\.\d)\)", shown)
            assert words, f"{benchmark} {metric}: {shown!r} is not 'OURS [LO, HI] vs PAPER: VERDICT (DIFF)'"
            assert (float(words[1]), float(words[4]), float(words[6])) == (value, reference, delta), (
                f"{benchmark} {metric}: README says {shown!r}, {run.name}/results.json gives {value} vs "
                f"{reference} ({delta:+.1f}); {REGENERATE}")
            lo, hi = float(words[2]), float(words[3])
            assert lo <= value <= hi, f"{benchmark} {metric}: {value} is outside its interval [{lo}, {hi}]"
            # Rule: "above" only where the interval's lower end is above the paper's number.
            expected = "above" if lo > reference else "below" if hi < reference else "level with"
            assert words[5] == expected, (
                f"{benchmark} {metric}: README says {words[5]!r}, [{lo}, {hi}] gives {expected!r}")


def test_the_generated_blocks_are_up_to_date():
    assert f"{HEADLINE_BEGIN}\n{headline_table(RESULTS, ROOT)}\n{HEADLINE_END}" in README.read_text(), REGENERATE
    index = (RESULTS / "README.md").read_text()
    block = index.split(BEGIN, 1)[1].split(END, 1)[0]
    names = re.findall(r"^## (\S+)$", block, flags=re.MULTILINE)
    assert block == "\n" + "\n".join(results_section(RESULTS / name, Path(name)) for name in names), REGENERATE


def _documents() -> list[Path]:
    return [README, *sorted((ROOT / "docs").rglob("*.md"))]


def test_every_relative_link_resolves():
    dead = []
    for document in _documents():
        for target in LINK.findall(document.read_text()):
            if re.match(r"[a-z]+:", target) or target.startswith("#"):
                continue  # a URL or an anchor in the same file
            path = target.split("#", 1)[0]
            if not (document.parent / path).exists():
                dead.append(f"{document.relative_to(ROOT)}: {target}")
    assert not dead, "links to missing files:\n" + "\n".join(dead)
