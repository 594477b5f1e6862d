"""Answers are a function of the query: stored reference solutions that every backend must give.

tests/data/answers/NAME.jsonl holds the solutions (timings and backend name aside) of a small reference
run: oracle specs (k = 6) of the first test programs of the default Karel stream, solved with each
profile. Both backends must give these very lines (the answer is the least filling in the canonical
order, plans_py.synth.backend), and a change that alters any answer fails here: the published results
in docs/results were made with the old answers and must be re-run. After re-running them, rewrite the
reference with

    PLANS_WRITE_ANSWERS=1 .venv/bin/python -m pytest tests/test_answers.py -k z3
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from plans_py.formats.solutions import RESULT_KEYS
from plans_py.synth.rosette_backend import rosette_available
from plans_py.synth.runner import SolveJob, run_solve

ANSWERS = Path(__file__).parent / "data" / "answers"
USABLE, REASON = rosette_available()
# (reference name, profile, --choose, programs): plans-py asks for 8 candidates per step, so it gets
# fewer programs to keep the suite quick.
RUNS = (("paper", "paper", "first", 40), ("plans2020", "plans2020", "first", 40),
        ("plans-py_first", "plans-py", "first", 8))
REWRITE = ("the answers changed: the published results (docs/results) were made with the old ones and must be "
           "re-run, then the reference rewritten (PLANS_WRITE_ANSWERS=1, see this file's docstring)")


def _answers(path: Path) -> list[dict]:
    """The solutions without what a run or a backend adds: timings and the backend's name."""
    records = [json.loads(line) for line in path.read_text().splitlines()]
    for record in records:
        record["longest_call_s"] = record["total_solver_s"] = record["backend"] = None
    return sorted(records, key=lambda r: r["id"])


def _solve(specs_path: Path, out: Path, backend: str, profile: str, choose: str, programs: int) -> list[dict]:
    from plans_py.formats.specs import Specs

    with Specs(specs_path) as specs:
        ids = sorted(specs.ids)[:programs]
    run_solve(SolveJob(specs_path, out, backend, profile, choose=choose, ids=ids))
    return _answers(out)


def _check(answers: list[dict], name: str) -> None:
    reference = ANSWERS / f"{name}.jsonl"
    if os.environ.get("PLANS_WRITE_ANSWERS") == "1":
        reference.parent.mkdir(parents=True, exist_ok=True)
        reference.write_text("".join(json.dumps(record) + "\n" for record in answers))
    expected = [json.loads(line) for line in reference.read_text().splitlines()]
    assert [r["id"] for r in answers] == [r["id"] for r in expected], REWRITE
    for mine, theirs in zip(answers, expected, strict=True):
        assert mine == theirs, f"{name}, {mine['id']}: {REWRITE}"


@pytest.mark.parametrize(("name", "profile", "choose", "programs"), RUNS, ids=[run[0] for run in RUNS])
def test_z3_gives_the_reference_answers(karel_oracle_k6, tmp_path, name, profile, choose, programs):
    answers = _solve(karel_oracle_k6, tmp_path / "solutions.jsonl", "z3", profile, choose, programs)
    _check(answers, name)
    if profile != "plans-py":  # the paper profiles write no choice keys
        assert all(list(record) == list(RESULT_KEYS) for record in answers)


@pytest.mark.rosette
@pytest.mark.skipif(not USABLE, reason=REASON)
@pytest.mark.parametrize(("name", "profile", "choose", "programs"), RUNS, ids=[run[0] for run in RUNS])
def test_rosette_gives_the_same_answers(karel_oracle_k6, tmp_path, name, profile, choose, programs):
    if os.environ.get("PLANS_WRITE_ANSWERS") == "1":
        pytest.skip("the reference is written from the z3 backend only")
    _check(_solve(karel_oracle_k6, tmp_path / "solutions.jsonl", "rosette", profile, choose, programs), name)


def test_the_reference_is_not_trivial():
    """Every reference holds solved programs of more than the straight-line sketch, so the check sees
    the loops and conditionals whose fillings the canonical order decides."""
    for name, *_ in RUNS:
        records = [json.loads(line) for line in (ANSWERS / f"{name}.jsonl").read_text().splitlines()]
        solved = [r for r in records if r["status"] == "solved"]
        assert len(solved) >= 0.8 * len(records), name
        assert any(r["ladder_step"] > 0 for r in solved), name
