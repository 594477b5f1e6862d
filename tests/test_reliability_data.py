"""Issue 11, data loss and silent wrong results: no command destroys an input or a foreign file, resumes
refuse foreign state, and inputs that would give wrong results are refused with one line."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import pytest
from click.testing import CliRunner

from plans_py.cli import cli
from plans_py.cli.common import USER_ERRORS
from plans_py.data.dataset import Dataset, DatasetError
from plans_py.data.defaults import KarelDatasetConfig
from plans_py.data.karel_dataset import generate_dataset
from plans_py.formats.specs import Specs, SpecsError
from plans_py.guards import OutputError, check_output, check_run_dir, file_kind
from plans_py.identity import dataset_identity
from plans_py.synth.oracle import oracle_specs
from plans_py.synth.runner import SolveJob, read_done, run_solve


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def refused(result, *words: str) -> None:
    """Refused with an error that `plans` shows as one line ("Error: ..."), naming what it should."""
    assert result.exit_code != 0, result.output
    assert isinstance(result.exception, USER_ERRORS), repr(result.exception)
    message = str(result.exception)
    assert "\n" not in message, message
    for word in words:
        assert word in message, message


@pytest.fixture()
def dataset(tiny_dataset, tmp_path) -> Path:
    """A private copy of the session's tiny dataset: these tests try to damage it."""
    copy = tmp_path / "ds"
    shutil.copytree(tiny_dataset, copy)
    return copy


@pytest.fixture()
def specs(dataset, tmp_path) -> Path:
    out = tmp_path / "specs.h5"
    oracle_specs(dataset, out, k=3)
    return out


def snapshot(directory: Path) -> dict[str, bytes]:
    return {path.name: path.read_bytes() for path in sorted(directory.iterdir()) if path.is_file()}


# -- case 1: solve --out that is not ours is refused untouched ----------------------------------------


def test_solve_refuses_a_dataset_or_its_specs_as_out(dataset, specs):
    before, specs_bytes = snapshot(dataset), specs.read_bytes()
    refused(invoke("solve", specs, "--backend", "z3", "--out", dataset / "data.hdf5"), "data.hdf5", "dataset")
    refused(invoke("solve", specs, "--backend", "z3", "--out", specs), "specs.h5", "input")
    assert snapshot(dataset) == before and specs.read_bytes() == specs_bytes
    assert Dataset(dataset).close() is None  # still opens


def test_solve_refuses_a_text_file_without_cutting_its_last_line(specs, tmp_path):
    notes = tmp_path / "notes.txt"
    notes.write_text("first line\nno newline at the end")
    refused(invoke("solve", specs, "--backend", "z3", "--out", notes), "notes.txt")
    assert notes.read_text() == "first line\nno newline at the end"


def test_read_done_cuts_a_torn_line_only_of_our_own_files(tmp_path):
    out = tmp_path / "solutions.jsonl"
    out.write_text('{"id": "a", "status": "unsat"}\n{"id": "b", "sta')
    assert list(read_done(out)) == ["a"]
    assert out.read_text() == '{"id": "a", "status": "unsat"}\n'
    # A run killed while writing its first line: ours only because its meta file says so.
    first = tmp_path / "first.jsonl"
    first.write_text('{"id": "a", "sta')
    with pytest.raises(ValueError, match="not solutions"):
        read_done(first)
    assert first.read_text() == '{"id": "a", "sta'
    Path(f"{first}.meta.json").write_text(json.dumps({"command": "plans solve"}))
    assert read_done(first) == {} and first.read_text() == ""


# -- case 2: no command overwrites an input or a file of another kind ---------------------------------


def test_infer_refuses_to_write_over_the_dataset(dataset):
    before = snapshot(dataset)
    refused(invoke("infer", dataset, "--oracle", "--out", dataset / "data.hdf5"), "data.hdf5", "input")
    refused(invoke("infer", dataset, "--oracle", "--out", dataset / "id.txt"), "id.txt", "input")
    assert snapshot(dataset) == before


def test_evaluate_refuses_to_write_over_its_solutions_or_specs(dataset, specs, tmp_path):
    solutions = tmp_path / "sol.jsonl"
    program_id = Specs(specs).ids[0]
    solutions.write_text(json.dumps({"id": program_id, "status": "unsat"}) + "\n")
    text = solutions.read_text()
    refused(invoke("evaluate", dataset, solutions, "--out", solutions, "--no-semantic"), "sol.jsonl", "input")
    specs_bytes = specs.read_bytes()
    refused(invoke("evaluate", dataset, solutions, "--out", specs, "--no-semantic"), "specs file")
    assert solutions.read_text() == text and specs.read_bytes() == specs_bytes
    results = tmp_path / "results.json"
    unchecked = ("--no-semantic", "--no-dataset-check")  # hand-written: no meta file of `plans solve`
    assert invoke("evaluate", dataset, solutions, "--out", results, *unchecked).exit_code == 0
    # Overwriting its own kind (a re-run) stays allowed.
    assert invoke("evaluate", dataset, solutions, "--out", results, *unchecked).exit_code == 0


def test_infer_refuses_to_overwrite_results_but_replaces_specs(dataset, specs, tmp_path):
    results = tmp_path / "results.json"
    results.write_text(json.dumps({"summary": {}, "provenance": {}}))
    refused(invoke("infer", dataset, "--oracle", "--out", results), "results.json", "results file")
    assert json.loads(results.read_text()) == {"summary": {}, "provenance": {}}
    assert invoke("infer", dataset, "--oracle", "--k", 2, "--out", specs).exit_code == 0
    assert Specs(specs).k == 2


def test_train_refuses_the_dataset_or_a_dataset_directory_as_out(dataset, tmp_path):
    before = snapshot(dataset)
    refused(invoke("train", dataset, "--out", dataset, "--steps", 1), "dataset directory")
    other = tmp_path / "other"
    shutil.copytree(dataset, other)
    refused(invoke("train", dataset, "--out", other, "--steps", 1), "data.hdf5")
    assert snapshot(dataset) == before and snapshot(other) == before


def test_generate_refuses_a_foreign_dataset_or_a_run_directory(dataset, tmp_path):
    (dataset / "generation.json").unlink()  # as a published demo2program dataset: no generation.json
    before = snapshot(dataset)
    sizes = ("--num-train", 2, "--num-test", 1, "--num-val", 1)
    refused(invoke("generate", "karel", dataset, *sizes), "generation.json")
    assert snapshot(dataset) == before
    run = tmp_path / "run"
    run.mkdir()
    (run / "checkpoint.pt").write_bytes(b"PK\x03\x04")
    refused(invoke("generate", "karel", run, *sizes), "training run")
    assert sorted(p.name for p in run.iterdir()) == ["checkpoint.pt"]


def test_file_kinds_are_sniffed_from_content(dataset, specs, tmp_path):
    assert file_kind(dataset / "data.hdf5") == "dataset"
    assert file_kind(specs) == "specs"
    one = tmp_path / "one.jsonl"
    one.write_text('{"id": "a", "status": "solved", "program": "DEF run m( move m)"}\n')
    assert file_kind(one) == "solutions"
    with pytest.raises(OutputError, match="solutions file"):
        check_output(one, "specs")
    check_output(tmp_path / "absent.h5", "specs")


# -- case 3: solve resumes only onto results of the same specs ----------------------------------------


def test_solve_refuses_to_resume_from_other_specs(dataset, specs, tmp_path):
    out = tmp_path / "solutions.jsonl"
    first = Specs(specs).ids[:1]
    run_solve(SolveJob(specs, out, "z3", ids=first, timeout_s=30))
    meta = Path(f"{out}.meta.json").read_text()
    assert json.loads(meta)["specs_sha256"]
    oracle_specs(dataset, specs, k=3, noise=0.3, seed=1)  # other specs under the same name
    with pytest.raises(ValueError, match="specs_sha256"):
        run_solve(SolveJob(specs, out, "z3", ids=first, timeout_s=30))
    assert Path(f"{out}.meta.json").read_text() == meta  # not rewritten to claim the new specs


def test_solve_refuses_to_resume_with_a_solver_set_up_otherwise(specs, tmp_path):
    # A file begun by a Rosette worker on z3's default strategy (a meta file without the tactic, as
    # before the preprocessing tactic) is not continued with other answers.
    out = tmp_path / "solutions.jsonl"
    ids = Specs(specs).ids[:2]
    run_solve(SolveJob(specs, out, "z3", ids=ids[:1], timeout_s=30))
    meta_path = Path(f"{out}.meta.json")
    meta = json.loads(meta_path.read_text())
    meta["backend"]["z3_default_tactic"] = "(then smt)"
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="z3_default_tactic"):
        run_solve(SolveJob(specs, out, "z3", ids=ids, timeout_s=30))
    run_solve(SolveJob(specs, out, "z3", ids=ids[:1], timeout_s=30))  # nothing left to add: nothing is mixed
    assert len(read_done(out)) == 1


# -- case 4: train resumes only on the dataset it started on ------------------------------------------


def tiny_train(steps: int):
    from plans_py.neural.train import TrainConfig

    return TrainConfig(arch="aligned", steps=steps, batch_size=4, k=3, checkpoint_every=1, log_every=5,
                       eval_every=10, eval_programs=4, seed=1)


@pytest.fixture()
def other_dataset(tmp_path) -> Path:
    out = tmp_path / "other"
    generate_dataset(out, KarelDatasetConfig(num_train=40, num_test=10, num_val=10, seed=7))
    return out


def test_train_refuses_to_resume_on_another_dataset(dataset, other_dataset, tmp_path):
    from plans_py.neural.checkpoint import CheckpointError, load_checkpoint
    from plans_py.neural.train import train

    run = tmp_path / "run"
    train(dataset, run, tiny_train(1))
    check_run_dir(run, dataset)  # our own run directory passes the guard of `plans train --out`
    with pytest.raises(CheckpointError, match="dataset_identity"):
        train(other_dataset, run, tiny_train(2))
    state = load_checkpoint(run)
    assert state["step"] == 1 and state["dataset"] == str(dataset)
    # A copy of the same dataset elsewhere is the same dataset; the recorded path stays the first one.
    moved = tmp_path / "moved"
    shutil.copytree(dataset, moved)
    train(moved, run, tiny_train(2))
    state = load_checkpoint(run)
    assert state["step"] == 2 and state["dataset"] == str(dataset)
    assert state["dataset_identity"] == dataset_identity(dataset)


def test_train_resumes_an_old_checkpoint_only_on_its_recorded_path(dataset, tmp_path):
    from plans_py.neural.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
    from plans_py.neural.train import train

    run = tmp_path / "run"
    train(dataset, run, tiny_train(1))
    old = {key: value for key, value in load_checkpoint(run).items() if key not in ("format", "dataset_identity")}
    save_checkpoint(run, old)  # as written before checkpoints recorded the dataset's identity
    moved = tmp_path / "moved"
    shutil.copytree(dataset, moved)
    with pytest.raises(CheckpointError, match="no 'dataset_identity'"):
        train(moved, run, tiny_train(2))
    messages: list[str] = []
    train(dataset, run, tiny_train(2), log=messages.append)
    assert any("no dataset identity" in message for message in messages)
    assert load_checkpoint(run)["step"] == 2


# -- case 6: inputs that would give silently wrong results --------------------------------------------


def test_dataset_refuses_a_zero_test_demo_length(dataset):
    with Dataset(dataset) as data:
        program_id = data.split("test")[0]
    with h5py.File(dataset / "data.hdf5", "r+") as file:
        lengths = file[program_id]["test_s_h_len"][()]
        lengths[2] = 0
        file[program_id]["test_s_h_len"][...] = lengths
    with Dataset(dataset) as data, pytest.raises(DatasetError, match=f"{program_id}.*'test_s_h_len' is 0 for demo 2"):
        data.record(program_id)


def test_specs_refuse_an_action_id_out_of_range(specs):
    with h5py.File(specs, "r+") as file:
        program_id = next(iter(file.keys()))
        actions = file[program_id]["actions"][()]
        actions[0] = 9  # Karel has 5 actions
        file[program_id]["actions"][...] = actions
    with Specs(specs) as read, pytest.raises(SpecsError, match=f"{program_id}.*'actions' holds action id 9"):
        read[program_id]


def test_specs_and_solve_record_the_dataset_identity(dataset, specs, tmp_path):
    assert Specs(specs).dataset_identity == dataset_identity(dataset)
    out = tmp_path / "solutions.jsonl"
    run_solve(SolveJob(specs, out, "z3", ids=Specs(specs).ids[:1], timeout_s=30))
    assert json.loads(Path(f"{out}.meta.json").read_text())["dataset_identity"] == dataset_identity(dataset)


def test_evaluate_refuses_solutions_solved_from_another_dataset(dataset, specs, tmp_path):
    # Another dataset with the same ids: the copy's first test program gets another program.
    other = tmp_path / "other"
    shutil.copytree(dataset, other)
    with Dataset(other) as data:
        program_id, donor = data.split("test")[:2]
    with h5py.File(other / "data.hdf5", "r+") as file:
        tokens = file[donor]["program"][()]
        del file[program_id]["program"]
        file[program_id]["program"] = tokens
    assert dataset_identity(other) != dataset_identity(dataset)
    other_specs = tmp_path / "other.h5"
    oracle_specs(other, other_specs, k=3)
    out = tmp_path / "solutions.jsonl"
    run_solve(SolveJob(other_specs, out, "z3", ids=[program_id], timeout_s=30))
    refused(invoke("evaluate", dataset, out, "--out", tmp_path / "r.json", "--no-semantic"),
            "dataset_identity", "another dataset")
    assert invoke("evaluate", other, out, "--out", tmp_path / "r.json", "--no-semantic").exit_code == 0
