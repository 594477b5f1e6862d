"""docs/api.md's example runs as written: generate a tiny Karel set, oracle specs, solve, evaluate."""

from __future__ import annotations

import contextlib
import io
import json
import re
from pathlib import Path

import pytest

from plans_py import api

DOC = Path(__file__).resolve().parents[1] / "docs" / "api.md"


def example() -> str:
    """The first python block of docs/api.md."""
    return re.search(r"```python\n(.*?)```", DOC.read_text(), re.S).group(1)


def test_the_documented_example_runs_and_prints_what_the_doc_says(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(compile(example(), str(DOC), "exec"), {})  # noqa: S102 (the doc's own code)
    lines = printed.getvalue().splitlines()
    assert lines[0] == "{'solved': 10}"
    record = json.loads((tmp_path / "results.json").read_text())
    assert record["summary"]["num_programs"] == 10
    shown = eval(lines[1])  # noqa: S307 (a dict literal the example printed)
    assert shown == {name: record["summary"]["accuracy"][name] for name in ("execution", "program", "sequence")}
    assert len(example().strip().splitlines()) <= 15


def test_the_functions_check_their_outputs_as_the_commands_do(tmp_path, karel_dataset):
    dataset = karel_dataset(8, 6, 1)
    specs = api.infer_oracle(dataset, tmp_path / "specs.h5", k=4)
    assert specs.summary["programs"] == 6 and (tmp_path / "specs.h5.summary.json").exists()
    with pytest.raises(ValueError, match="data.hdf5"):
        api.infer_oracle(dataset, Path(dataset) / "data.hdf5", k=4)  # an input is never overwritten
    with pytest.raises(ValueError, match="env 'doom'"):
        api.generate("doom", tmp_path / "x", api.KarelDatasetConfig(num_train=1, num_test=1, num_val=1))
    solved = api.solve(api.SolveJob(specs.path, tmp_path / "s.jsonl", backend="z3"))
    prior = api.prior(dataset, tmp_path / "prior.json")
    assert prior.programs == 8 and prior.env == "karel"
    warnings: list[str] = []
    results = api.evaluate(dataset, solved.path, tmp_path / "r.json", warn=warnings.append)
    assert results.summary["num_programs"] == 6 and not warnings
    assert results.record == json.loads((tmp_path / "r.json").read_text())
