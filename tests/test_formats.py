"""Each format module of plans_py.formats round-trips what it writes and refuses a file of another
schema version with one line naming the file and field; no module outside formats/ spells the run
directory's paths."""

from __future__ import annotations

import json
import re
from pathlib import Path

import h5py
import numpy as np
import pytest

from plans_py.formats import dataset, results, run_layout, solutions, specs

SRC = Path(__file__).resolve().parents[1] / "src" / "plans_py"


def _demo(index: int, n: int) -> specs.DemoSpec:
    rng = np.random.default_rng(index)
    return specs.DemoSpec(index, tuple(int(a) for a in rng.integers(0, 5, n)), rng.random(n),
                          rng.random((n + 1, 5)) < 0.5, rng.random((n + 1, 5)))


def test_specs_round_trip_and_refuse_another_version(tmp_path: Path) -> None:
    path = tmp_path / "specs.h5"
    written = specs.ProgramSpec("p0", (_demo(0, 3), _demo(1, 0)), dropped=2)
    with specs.SpecsWriter(path, env="karel", k=4, source="test", num_actions=5, num_perceptions=5,
                           dataset_identity="abc") as writer:
        writer.write(written)
    with specs.Specs(path) as read:
        assert read.ids == ["p0"] and read.dataset_identity == "abc"
        back = read["p0"]
    assert back.dropped == 2 and [d.actions for d in back.demos] == [d.actions for d in written.demos]
    for a, b in zip(back.demos, written.demos, strict=True):
        assert np.array_equal(a.perceptions, b.perceptions)
        assert np.allclose(a.action_conf, b.action_conf) and np.allclose(a.perception_conf, b.perception_conf)
    with h5py.File(path, "a") as file:
        file.attrs["format"] = "plans-specs/2"
    with pytest.raises(specs.SpecsError, match=r"specs\.h5: attribute 'format' is 'plans-specs/2'"):
        specs.Specs(path)


def test_specs_summary_round_trip_and_refuse_another_version(tmp_path: Path) -> None:
    path = tmp_path / "specs.h5"
    summary = {"programs": 3, "seconds_per_program": 0.5, "calibration": {"edges": [0, 1]}}
    assert specs.write_summary(path, summary) == tmp_path / "specs.h5.summary.json"
    assert specs.read_summary(path) == summary
    specs.write_summary(path, {**summary, "format": "plans-specs-summary/2"})
    with pytest.raises(specs.SpecsError, match=r"summary\.json: field 'format' is 'plans-specs-summary/2'"):
        specs.read_summary(path)


def _record(program_id: str, status: str = "solved") -> dict:
    record = {key: None for key in solutions.RESULT_KEYS}
    record.update(id=program_id, status=status, program="DEF run m( move m)" if status == "solved" else None,
                  longest_call_s=1.5, total_solver_s=2.0, backend="z3", profile="paper", filter="none")
    return record


def test_solutions_round_trip_and_refuse_another_version(tmp_path: Path) -> None:
    path = tmp_path / "solutions.jsonl"
    path.write_text(solutions.record_line(_record("a")) + solutions.record_line(_record("b", "unsat")))
    line = json.loads(path.read_text().splitlines()[0])
    assert list(line) == list(solutions.RESULT_KEYS)
    read = solutions.read_solutions(path)
    assert [(s.id, s.status, s.program, s.longest_call_s) for s in read.solutions] == [
        ("a", "solved", "DEF run m( move m)", 1.5), ("b", "unsat", None, 1.5)]
    path.write_text(json.dumps({"provenance": {}, "schema": "plans-solutions/2"}) + "\n"
                    + solutions.record_line(_record("a")))
    with pytest.raises(solutions.SolutionsError, match=r"solutions\.jsonl:1: field 'schema' is 'plans-solutions/2'"):
        solutions.read_solutions(path)


def test_results_round_trip_and_refuse_another_version(tmp_path: Path) -> None:
    path = tmp_path / "results.json"
    record = {"provenance": {"command": "plans evaluate"}, "summary": {"counts": {"correct": 1}}, "programs": [{}]}
    results.write_results(path, record)
    assert results.read_results(path) == record
    with pytest.raises(results.ResultsError, match="lacks field 'programs'"):
        results.write_results(path, {"provenance": {}, "summary": {}})
    path.write_text(json.dumps({**record, "schema": "plans-results/2"}))
    with pytest.raises(results.ResultsError, match=r"results\.json: field 'schema' is 'plans-results/2'"):
        results.read_results(path)


def test_dataset_round_trip_and_refuse_another_version(tmp_path: Path) -> None:
    info = {"max_demo_length": 7, "dsl_type": "prob", "num_train": 3}
    with h5py.File(tmp_path / dataset.DATA_FILE, "w") as file:
        dataset.write_data_info(file, info)
    with h5py.File(tmp_path / dataset.DATA_FILE, "r") as file:
        group = file[dataset.DATA_INFO]
        assert list(group) == sorted(info) and group["max_demo_length"][()] == 7
    dataset.write_ids(tmp_path, ["no_0", "no_1"])
    assert (tmp_path / dataset.ID_FILE).read_text() == "no_0\nno_1\n"
    assert not dataset.is_complete(tmp_path) and dataset.read_generation_info(tmp_path) is None
    dataset.write_generation_info(tmp_path, {"settings": {"seed": 1}})
    assert dataset.is_complete(tmp_path) and dataset.read_generation_info(tmp_path) == {"settings": {"seed": 1}}
    dataset.write_generation_info(tmp_path, {"schema": "plans-dataset/2"})
    with pytest.raises(dataset.DatasetError, match=r"generation\.json: field 'schema' is 'plans-dataset/2'"):
        dataset.read_generation_info(tmp_path)


def test_run_layout_paths() -> None:
    layout = run_layout.RunLayout(Path("run"))
    assert layout.specs_summary("seed_0_k10") == Path("run/specs/seed_0_k10.h5.summary.json")
    assert layout.solutions_meta("oracle_k10_none") == Path("run/solutions/oracle_k10_none.jsonl.meta.json")
    assert layout.results("x") == Path("run/results/x.json") and layout.model(3) == Path("run/models/seed_3")
    assert layout.relative(layout.results("x")) == Path("results/x.json")


# A path join of a run directory's folder: `/ "specs"`, `/ "solutions" /`, `"models" /` and the like.
RUN_PATH = re.compile(r'/\s*"(specs|solutions|results|models)"|"(specs|solutions|results|models)"\s*/'
                      r'|\.h5\.summary\.json|\.jsonl\.meta\.json|"timing\.json"|"stages\.json"')


def test_no_module_outside_formats_spells_the_run_layout() -> None:
    offenders = [f"{path.relative_to(SRC)}:{number}: {line.strip()}"
                 for path in sorted(SRC.rglob("*.py")) if "formats" not in path.relative_to(SRC).parts
                 for number, line in enumerate(path.read_text().splitlines(), 1)
                 if RUN_PATH.search(line) and not line.lstrip().startswith("#")
                 and not line.rstrip().endswith("# not a run directory: docs/results/")]
    assert not offenders, "run-directory paths spelled outside plans_py/formats:\n" + "\n".join(offenders)
