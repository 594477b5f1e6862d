"""A tiny `plans reproduce` run with two seeds: its report's intervals, and its per-program outcomes
published beside the report (plans_py.reproduce.outcomes), from which every cell is recomputed."""

import gzip
import hashlib
import json
import re
import shutil
from pathlib import Path

import pytest
from tests.test_reproduce import TINY, reproduce

from plans_py.reproduce.outcomes import check_outcomes, main, published_outcomes, run_names, write_outcomes
from plans_py.reproduce.readme import publish

METRICS = ("execution", "program", "sequence", "semantic")


@pytest.fixture()
def run(tmp_path, capsys, monkeypatch):
    config = tmp_path / "tiny.toml"
    config.write_text(TINY.replace("seeds = [0]", "seeds = [0, 1]"))
    out = tmp_path / "run"
    reproduce(config, out, capsys=capsys, monkeypatch=monkeypatch)
    return out


def test_intervals_and_published_outcomes_of_a_tiny_run(run, tmp_path, capsys):
    results = json.loads((run / "results.json").read_text())
    assert results["interval"]["replicates"] == 2000 and results["interval"]["confidence"] == 0.95
    network = [c for c in results["cells"] if c["source"] == "network"]
    assert network and all(len(c["files"]) == 2 for c in network)  # both seeds in each network cell
    for cell in results["cells"]:
        for metric in METRICS:
            mean, interval = cell["mean_percent"][metric], cell["interval_percent"][metric]
            assert (mean is None) == (interval is None), (metric, cell)
            if interval is not None:
                assert 0 <= interval[0] <= mean <= interval[1] <= 100
    # Karel's generator drops repeated programs, so every test program is novel, and each cell says so.
    for cell in results["cells"]:
        assert cell["overlap"]["in_train"]["num_programs"] == 0 and cell["overlap"]["novel"]["num_programs"] > 0
        assert cell["overlap"]["in_train"]["mean_percent"]["execution"] is None
    report = (run / "report.md").read_text()
    assert "## Test programs also in the train split, and novel ones (%)" in report
    oracle_row = next(line for line in report.splitlines() if line.startswith("| ours: oracle specs"))
    assert re.search(r"\| \d+\.\d \[\d+\.\d, \d+\.\d\] \|", oracle_row), oracle_row  # one seed: mean [lo, hi]
    network_row = next(line for line in report.splitlines() if line.startswith("| ours: PLANS (none)"))
    assert re.search(r"\| \d+\.\d ± \d+\.\d \[\d+\.\d, \d+\.\d\] \|", network_row), network_row

    docs = tmp_path / "docs"
    target = publish(run, docs)
    written = write_outcomes(run, target)
    runs = [name for cell in results["cells"] for name in run_names(cell)]
    assert len(written) == 2 * len(runs)
    assert check_outcomes(target) == []
    assert main(["check", str(target)]) == 0 and "every cell agrees" in capsys.readouterr().out

    for name in runs:
        # The solutions inside the gzip are the file `plans evaluate` scored, byte for byte.
        inside = gzip.decompress((target / "solutions" / f"{name}.jsonl.gz").read_bytes())
        provenance = json.loads((run / "results" / f"{name}.json").read_text())["provenance"]
        assert hashlib.sha256(inside).hexdigest() == provenance["solutions_sha256"]
    # Written again elsewhere: the same bytes (no time or file name in the gzip headers).
    again = tmp_path / "again"
    again.mkdir()
    shutil.copy(run / "results.json", again / "results.json")
    write_outcomes(run, again)
    for path in written:
        assert (again / path.relative_to(target)).read_bytes() == path.read_bytes()
    size = sum(path.stat().st_size for path in written)
    assert size < 1000 * len(runs)  # a few hundred bytes per 6-program run

    # One program's outcome changed: the check names the cell and what no longer adds up.
    cell = next(c for c in results["cells"] if c["counts"].get("correct"))
    path = published_outcomes(again, run_names(cell)[0])
    rows = [json.loads(line) for line in gzip.decompress(path.read_bytes()).splitlines()]
    flipped = next(row for row in rows if row["execution"])
    flipped.update(execution=False, program=False, sequence=False, semantic=None, outcome="wrong_program")
    path.write_bytes(gzip.compress(b"".join(json.dumps(row).encode() + b"\n" for row in rows)))
    problems = check_outcomes(again)
    assert problems and all(f"cell {cell['source']} k={cell['k']} {cell['filter']}" in p for p in problems)
    assert any("accuracy_percent" in p for p in problems) and any("counts" in p for p in problems)
    path.unlink()
    assert any("is missing" in p for p in check_outcomes(again))
    assert main(["check", str(again)]) == 1


def test_every_published_run_with_outcome_files_is_recomputed_from_them():
    """Runs published since outcomes are written carry them; each must reproduce its results.json."""
    from plans_py.reproduce.outcomes import check_outcomes

    root = Path(__file__).resolve().parents[1] / "docs" / "results"
    for target in sorted(p for p in root.iterdir() if (p / "outcomes").is_dir()):
        assert check_outcomes(target) == [], target
