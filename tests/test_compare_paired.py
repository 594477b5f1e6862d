"""`plans compare --paired A.json B.json`: hand-made results files whose answer is known, files of other
programs refused in one line, and two files written by `plans evaluate`."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from plans_py.cli import cli
from plans_py.cli.common import USER_ERRORS
from plans_py.evaluate.paired import matched_rows, paired_metrics


def results(outcomes: dict[str, bool], semantic: bool = False) -> dict:
    """A results document as `plans evaluate` writes it, as far as the paired comparison reads it."""
    rows = [{"id": i, "outcome": "correct" if c else "unsat", "execution": c, "program": c, "sequence": c,
             "semantic": ("equivalent" if c else None) if semantic else None} for i, c in outcomes.items()]
    n = len(rows)
    accuracy = {"execution": sum(outcomes.values()) / n}
    return {"provenance": {"command": "plans evaluate"}, "summary": {"accuracy": accuracy, "setup": {}},
            "programs": rows}


def write(path, document) -> str:
    path.write_text(json.dumps(document))
    return str(path)


def compare(*args: str):
    return CliRunner().invoke(cli, ["compare", "--paired", *args])


def refused(result) -> str:
    """The error `plans` shows as one line ("Error: ..."); its text."""
    assert result.exit_code != 0, result.output
    assert isinstance(result.exception, USER_ERRORS), repr(result.exception)
    message = str(result.exception)
    assert "\n" not in message, message
    return message


def test_ten_discordant_programs_all_one_way(tmp_path):
    ids = [f"p{i}" for i in range(30)]
    # A right on all 30, B on the last 20: 10 discordant programs, all A's.
    a = write(tmp_path / "a.json", results({i: True for i in ids}))
    b = write(tmp_path / "b.json", results({i: n >= 10 for n, i in enumerate(ids)}))
    result = compare(a, b)
    assert result.exit_code == 0, result.output
    execution = next(line for line in result.output.splitlines() if line.startswith("execution"))
    cells = execution.split()
    assert cells[1:7] == ["100.00", "%", "66.67", "%", "10", "0"]
    assert cells[7] == f"{2 * 0.5**10:.3g}" == "0.00195"
    assert "+33.33 [" in execution
    [metric] = [m for m in paired_metrics(*matched_rows(json.loads((tmp_path / "a.json").read_text()),
                                                         json.loads((tmp_path / "b.json").read_text()), a, b))
                if m.metric == "execution"]
    assert metric.p_value == 2 * 0.5**10 and metric.only_a == 10 and metric.only_b == 0
    assert 0 < metric.interval[0] <= 33.34 <= metric.interval[1]


def test_programs_are_matched_by_id_not_by_position(tmp_path):
    a = write(tmp_path / "a.json", results({"x": True, "y": False, "z": True}))
    b = write(tmp_path / "b.json", results({"z": True, "x": True, "y": False}))
    result = compare(a, b)
    assert result.exit_code == 0, result.output
    execution = next(line for line in result.output.splitlines() if line.startswith("execution")).split()
    assert execution[5:8] == ["0", "0", "1"] and "+0.00 [+0.00, +0.00]" in result.output
    assert "not compared: semantic" in result.output


def test_semantic_is_compared_when_both_files_have_it(tmp_path):
    a = write(tmp_path / "a.json", results({"x": True, "y": True}, semantic=True))
    b = write(tmp_path / "b.json", results({"x": True, "y": False}, semantic=True))
    result = compare(a, b)
    assert result.exit_code == 0 and any(line.startswith("semantic") for line in result.output.splitlines())


@pytest.mark.parametrize("other", [{"x": True, "y": True}, {"x": True, "y": True, "z": True, "w": False}])
def test_other_programs_are_refused_in_one_line_naming_both_files(tmp_path, other):
    a = write(tmp_path / "a.json", results({"x": True, "y": False, "z": True}))
    b = write(tmp_path / "b.json", results(other))
    message = refused(compare(a, b))
    assert a in message and b in message


def test_damaged_rows_are_refused_in_one_line(tmp_path):
    good = write(tmp_path / "good.json", results({"x": True}))
    damaged = {"missing": {"id": "x"},
               "text": {"id": "x", "execution": "yes", "program": False, "sequence": False},
               "number": {"id": 3, "execution": True, "program": True, "sequence": True}}
    for name, row in damaged.items():
        bad = write(tmp_path / f"{name}.json", {**results({"x": True}), "programs": [row]})
        assert bad in refused(compare(good, bad))
    twice = write(tmp_path / "twice.json", {**results({"x": True}), "programs": results({"x": True})["programs"] * 2})
    assert "appears twice" in refused(compare(twice, good))


def test_paired_needs_exactly_two_files(tmp_path):
    a = write(tmp_path / "a.json", results({"x": True}))
    assert "two results files" in refused(compare(a))


@pytest.fixture(scope="module")
def dataset_dir(karel_dataset):
    return karel_dataset(5, 12, 3)


def test_results_of_plans_evaluate(dataset_dir, tmp_path):
    from plans_py.data.dataset import Dataset
    from plans_py.dsl.syntax import parse, to_string
    from plans_py.dsl.vocab import KAREL

    with Dataset(dataset_dir) as dataset:
        truth = {i: to_string(parse(dataset.program_tokens(i), KAREL)) for i in dataset.split("test")}
    outs = []
    for name, wrong in (("good", 0), ("worse", 5)):
        path = tmp_path / f"{name}.jsonl"
        lines = [{"id": i, "status": "solved", "program": "DEF run m( move m)" if n < wrong else p,
                  "longest_call_s": 1.0, "total_solver_s": 1.0, "backend": name}
                 for n, (i, p) in enumerate(sorted(truth.items()))]
        path.write_text("".join(json.dumps(line) + "\n" for line in lines))
        out = tmp_path / f"{name}.json"
        result = CliRunner().invoke(cli, ["evaluate", str(dataset_dir), str(path), "--out", str(out),
                                          "--no-dataset-check"])
        assert result.exit_code == 0, result.output
        outs.append(str(out))
    result = compare(*outs)
    assert result.exit_code == 0, result.output
    assert "backend=good" in result.output and f"{len(truth)} programs, matched by id" in result.output
    # The 5 wrong programs are the only discordant ones (unless "move" happens to be right for one).
    execution = next(line for line in result.output.splitlines() if line.startswith("execution")).split()
    assert int(execution[6]) == 0 and 0 < int(execution[5]) <= 5
    assert any(line.startswith("semantic") for line in result.output.splitlines())
