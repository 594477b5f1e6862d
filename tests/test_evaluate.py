"""`plans evaluate` / `plans compare`: metrics on hand-made solutions, nested counting, bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from plans_py.cli import cli
from plans_py.data.dataset import Dataset, DatasetError, DemoSet, ProgramRecord
from plans_py.dsl.ast import Program, Repeat
from plans_py.dsl.semantics import Budget, execute
from plans_py.dsl.syntax import parse, to_ids, to_string
from plans_py.dsl.vocab import KAREL
from plans_py.envs.karel import KarelState, KarelWorld, perceive, rollout
from plans_py.evaluate.metrics import SemanticOptions, evaluate_solution, evaluate_solutions, summarize
from plans_py.formats.solutions import Solution, SolutionsError, SolutionsFile, read_solutions


@pytest.fixture(scope="module")
def dataset_dir(karel_dataset):
    return karel_dataset(5, 12, 3)


def ground_truth(dataset_dir) -> dict[str, str]:
    with Dataset(dataset_dir) as dataset:
        return {i: to_string(parse(dataset.program_tokens(i), KAREL)) for i in dataset.split("test")}


def write_jsonl(path, records) -> None:
    path.write_text("".join(json.dumps(r) + "\n" for r in records))


def solved(program_id: str, program: str | None, **extra) -> dict:
    return {"id": program_id, "status": "solved", "program": program, "longest_call_s": 1.0, "total_solver_s": 2.0,
            "backend": "z3", "profile": "fast", "filter": "none", **extra}


# -- whole files against a generated dataset -----------------------------------------------------------


def test_ground_truth_scores_everything(dataset_dir, tmp_path):
    truth = ground_truth(dataset_dir)
    path = tmp_path / "solutions.jsonl"
    write_jsonl(path, [solved(i, p) for i, p in truth.items()])
    out = tmp_path / "results.json"
    result = CliRunner().invoke(cli, ["evaluate", str(dataset_dir), str(path), "--out", str(out), "--no-dataset-check"])
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    assert data["summary"]["accuracy"] == {
        "execution": 1.0, "execution_env": 1.0, "program": 1.0, "sequence": 1.0, "semantic": 1.0,
    }
    assert data["summary"]["counts"]["correct"] == len(truth)
    assert data["summary"]["unseen_correct_hist"][-1] == len(truth)
    assert data["provenance"]["command"] == "plans evaluate"
    assert data["provenance"]["split"] == "test"
    assert "Execution accuracy (replay)" in result.output


def test_failures_count_in_the_denominator(dataset_dir, tmp_path):
    truth = ground_truth(dataset_dir)
    ids = list(truth)
    records = [solved(ids[0], truth[ids[0]]), solved(ids[1], truth[ids[1]])]
    # REPEAT R=1 around the body: same canonical form, other tokens.
    wrapped = Program((Repeat(1, parse(truth[ids[2]], KAREL).body),))
    records.append(solved(ids[2], to_string(wrapped)))
    records.append(solved(ids[3], "DEF run m( putMarker putMarker pickMarker m)"))  # wrong
    records.append(solved(ids[4], "DEF run m( move"))  # does not parse
    records.append({"id": ids[5], "status": "timeout", "program": None, "longest_call_s": 30.0})
    records.append({"id": ids[6], "status": "unsat"})
    records.append({"id": ids[7], "status": "input_problem", "message": "no demos kept"})
    path = tmp_path / "solutions.jsonl"
    write_jsonl(path, records)
    with Dataset(dataset_dir) as dataset:
        solutions = read_solutions(path)
        results = evaluate_solutions(dataset, solutions, "test")
        summary = summarize(results, solutions, len(dataset.split("test")))
    by_id = {r.id: r for r in results}
    assert by_id[ids[3]].outcome == "wrong_program" and by_id[ids[3]].canonical_equal is False
    assert by_id[ids[4]].outcome == "unparsable" and "does not parse" in by_id[ids[4]].message
    n = len(records)
    wrapped_ok = by_id[ids[2]].execution  # budget accounting of REPEAT may differ; count what it is
    assert by_id[ids[2]].canonical_equal is True
    assert not by_id[ids[2]].sequence
    assert summary["accuracy"]["execution"] == pytest.approx((2 + wrapped_ok) / n)
    assert summary["accuracy"]["program"] == pytest.approx((2 + wrapped_ok) / n)
    assert summary["accuracy"]["sequence"] == pytest.approx(2 / n)
    assert summary["accuracy"]["execution_env"] == summary["accuracy"]["execution"]
    assert summary["counts"] == {"correct": 2 + wrapped_ok, "wrong_program": 2 - wrapped_ok, "unparsable": 1,
                                 "unsat": 1, "timeout": 1, "error": 0, "no_demos": 0, "input_problem": 1}
    assert summary["num_missing"] == len(truth) - n
    assert summary["timing"]["max_longest_call_s"] == 30.0
    assert summary["timing"]["mean_longest_call_s"] == pytest.approx((5 * 1.0 + 30.0) / n)
    assert summary["setup"] == {"backend": ["z3"], "profile": ["fast"], "filter": ["none"]}


def test_replay_and_environment_agree_on_wrong_programs(dataset_dir, tmp_path):
    truth = ground_truth(dataset_dir)
    candidates = ["DEF run m( WHILE c( frontIsClear c) w( move w) m)", "DEF run m( turnLeft move move m)",
                  "DEF run m( REPEAT R=4 r( IF c( markersPresent c) i( pickMarker i) move r) m)"]
    path = tmp_path / "solutions.jsonl"
    write_jsonl(path, [solved(i, candidates[k % 3]) for k, i in enumerate(truth)])
    with Dataset(dataset_dir) as dataset:
        results = evaluate_solutions(dataset, read_solutions(path), "test", SemanticOptions(enabled=False))
    assert all(r.execution_env == r.execution for r in results)
    assert all(r.semantic is None for r in results)


# -- hand-made records: the metrics' corner cases ----------------------------------------------------------


def open_state(row: int, col: int, facing: int, walls=(), markers=()) -> KarelState:
    grid_walls = [r in (0, 7) or c in (0, 7) or (r, c) in walls for r in range(8) for c in range(8)]
    counts = [1 if (r, c) in markers else 0 for r in range(8) for c in range(8)]
    return KarelState(8, 8, tuple(grid_walls), tuple(counts), row, col, facing)


def demo_set(program: Program, states: list[KarelState]) -> DemoSet:
    runs = [execute(program, KarelWorld.from_state(s), KAREL, Budget.EVALUATION).actions for s in states]
    longest = max(len(a) for a in runs) + 1
    tensors = np.zeros((len(states), longest, 8, 8, 16), dtype=bool)
    actions = np.zeros((len(states), longest - 1), dtype=np.int64)
    perceptions = np.zeros((len(states), longest, 5), dtype=bool)
    for i, (state, acts) in enumerate(zip(states, runs, strict=True)):
        visited = rollout(state, acts)
        for t, s in enumerate(visited):
            tensors[i, t] = s.to_tensor()
            perceptions[i, t] = perceive(s)
        actions[i, : len(acts)] = acts
    lengths = np.array([len(a) + 1 for a in runs])
    return DemoSet(tensors, lengths, actions, perceptions)


def record_of(truth: str, unseen_states: list[KarelState]) -> ProgramRecord:
    program = parse(truth, KAREL)
    demos = demo_set(program, unseen_states)
    return ProgramRecord("p", np.array(to_ids(program, KAREL)), demos, demos, {})


def solution(program: str) -> Solution:
    return Solution("p", "solved", program, 0.0, 0.0, {}, None, 1)


STATES = [open_state(3, 3, 1), open_state(6, 6, 0), open_state(1, 1, 2, walls={(2, 1)}),
          open_state(4, 2, 1, walls={(4, 3)})]


def test_negated_swap_counts_for_semantic_not_canonical():
    truth = "DEF run m( IFELSE c( frontIsClear c) i( move i) ELSE e( turnLeft e) move m)"
    swapped = "DEF run m( IFELSE c( not c( frontIsClear c) c) i( turnLeft i) ELSE e( move e) move m)"
    result = evaluate_solution(solution(swapped), record_of(truth, STATES), KAREL)
    assert result.execution and result.execution_env
    assert not result.program and not result.sequence
    assert result.semantic == "equivalent"


def test_canonical_false_positive_is_caught_by_semantics():
    # No unseen demo has a wall in front, so both reproduce them all; canonical form calls them equal.
    truth = "DEF run m( IF c( frontIsClear c) i( move turnLeft i) m)"
    predicted = "DEF run m( IF c( frontIsClear c) i( move i) turnLeft m)"
    record = record_of(truth, STATES[:2])
    result = evaluate_solution(solution(predicted), record, KAREL)
    assert result.execution and result.program and not result.sequence
    assert result.semantic == "different"
    assert result.semantic_witness.count("\n") == 7 and "#" in result.semantic_witness


def test_replay_and_environment_judge_each_demo():
    truth = "DEF run m( WHILE c( frontIsClear c) w( move w) m)"
    # Three moves east to the border, five moves north, three moves east to a wall.
    states = [open_state(3, 3, 1), open_state(6, 6, 0), open_state(4, 1, 1, walls={(4, 5)})]
    record = record_of(truth, states)
    result = evaluate_solution(solution("DEF run m( move move move m)"), record, KAREL)
    assert not result.execution and result.execution_env is False
    assert result.unseen_correct == 2
    assert evaluate_solution(solution(truth), record, KAREL).unseen_correct == 3


def test_vizdoom_uses_replay_and_its_canonical_form():
    from plans_py.dsl.vocab import VIZDOOM

    truth = parse("DEF run m( WHILE c( ISTHERE Demon c) w( ATTACK w) m)", VIZDOOM)
    attack = VIZDOOM.action_index["ATTACK"]
    perceptions = np.zeros((1, 3, 6), dtype=bool)
    perceptions[0, :2, 0] = True  # a Demon in view for two steps
    demos = DemoSet(np.zeros((1, 3, 2, 2, 3)), np.array([3]), np.array([[attack, attack]]), perceptions)
    record = ProgramRecord("p", np.array(to_ids(truth, VIZDOOM)), demos, demos, {})
    result = evaluate_solution(solution("DEF run m( REPEAT R=2 r( ATTACK r) m)"), record, VIZDOOM)
    assert result.execution and result.execution_env is None and result.semantic is None
    assert not result.program and not result.sequence
    assert evaluate_solution(solution(to_string(truth)), record, VIZDOOM).program


# -- bad input ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("{not json", ":2: not valid JSON"),
        ('["a list"]', ":2: expected a JSON object"),
        ('{"id": "x"}', ":2: field 'status' is missing"),
        ('{"id": "x", "status": "done"}', ":2: field 'status' is 'done'; expected one of solved, unsat"),
        ('{"id": "x", "status": "solved", "program": 3}', ":2: field 'program' must be"),
        ('{"id": "x", "status": "unsat", "total_solver_s": "1"}', ":2: field 'total_solver_s' must be a number"),
        ('{"id": "a", "status": "unsat"}', ":2: id 'a' already appeared on line 1"),
    ],
)
def test_malformed_lines_name_the_line(tmp_path, line, message):
    path = tmp_path / "s.jsonl"
    path.write_text('{"id": "a", "status": "unsat"}\n' + line + "\n")
    with pytest.raises(SolutionsError, match=message.replace("(", r"\(")):
        read_solutions(path)


def test_unknown_id_is_an_error(dataset_dir, tmp_path):
    path = tmp_path / "s.jsonl"
    write_jsonl(path, [{"id": "no_such_program", "status": "unsat"}])
    with Dataset(dataset_dir) as dataset, pytest.raises(DatasetError, match=r"s.jsonl:1: id 'no_such_program'"):
        evaluate_solutions(dataset, read_solutions(path), "test")


def test_cli_shows_one_line_errors(dataset_dir, tmp_path):
    path = tmp_path / "s.jsonl"
    path.write_text("{broken\n")
    run = subprocess.run([sys.executable, "-c", "from plans_py.cli import main; main()", "evaluate",
                          str(dataset_dir), str(path), "--out", str(tmp_path / "r.json")],
                         capture_output=True, text=True)
    assert run.returncode == 1
    assert run.stderr.strip().count("\n") == 0 and "s.jsonl:1: not valid JSON" in run.stderr


def test_provenance_header_is_kept(tmp_path):
    path = tmp_path / "s.jsonl"
    path.write_text('{"provenance": {"command": "plans solve"}}\n{"id": "a", "status": "unsat"}\n')
    parsed = read_solutions(path)
    assert parsed.provenance == {"command": "plans solve"}
    assert isinstance(parsed, SolutionsFile) and len(parsed.solutions) == 1


# -- compare ----------------------------------------------------------------------------------------------


def test_compare_puts_results_side_by_side(dataset_dir, tmp_path):
    truth = ground_truth(dataset_dir)
    runner = CliRunner()
    outs = []
    for name, wrong in (("good", False), ("bad", True)):
        path = tmp_path / f"{name}.jsonl"
        write_jsonl(path, [solved(i, "DEF run m( move m)" if wrong else p, backend=name) for i, p in truth.items()])
        out = tmp_path / f"{name}.json"
        result = runner.invoke(cli, ["evaluate", str(dataset_dir), str(path), "--out", str(out), "--no-semantic",
                                     "--no-dataset-check"])
        assert result.exit_code == 0, result.output
        outs.append(str(out))
    result = runner.invoke(cli, ["compare", *outs])
    assert result.exit_code == 0, result.output
    header = result.output.splitlines()[0]
    assert "backend=good" in header and "backend=bad" in header
    execution = next(line for line in result.output.splitlines() if line.startswith("Execution accuracy (replay)"))
    assert "100.00 %" in execution and "0.00 %" in execution.replace("100.00 %", "")
