"""What a held-out program's result may depend on: its seen demonstrations, and nothing of its answer.

A dataset and a copy of it whose unseen demonstrations (every `test_*` field) and ground-truth
programs (`program`) are overwritten with garbage of the same shapes and dtypes, within the ranges the
reader checks, so that it opens both alike. The whole pipeline runs on each: `plans train` (a network
of a few steps), `plans infer` (oracle, noisy oracle and that network) and `plans solve` with every
profile, every `--choose`, every `--filter`, z3 (and Rosette where installed; the quick run has each
profile and choice once, the whole product is marked slow). The specs' tokens and
confidences and the solution records must be byte-identical: the oracle reads the seen demonstrations'
ground truth, which is what oracle specs are, and nothing reads what the evaluation alone may read.
The program prior learns from the train split's programs (`plans prior`, legitimately): it is made from
the original dataset and given to both runs.

What is compared leaves out what records paths or time: the specs' provenance and dataset identity,
the solutions' provenance header and timing fields. The last tests show that the comparison helpers
see a leak: a solver patched to read an unseen demonstration, or an oracle patched to read the unseen
demonstrations, makes them report differences.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from plans_py.cli import cli
from plans_py.data.dataset import Dataset, DatasetError
from plans_py.formats.specs import FIELDS, Specs
from plans_py.synth.choice import CHOICES
from plans_py.synth.sketches import PROFILES

HIDDEN_PREFIX = "test_"  # the unseen demonstrations' fields: only `plans evaluate` may read them
PROGRAM = "program"
SPECS_ATTRS = ("format", "env", "k", "source", "num_actions", "num_perceptions")  # not provenance, identity
TIMING_KEYS = ("longest_call_s", "total_solver_s")
NOISE = "0.02"  # about 2 in 3 demos get a corrupted token: the filters drop some, `vote` has dropped demos
TRAIN = ("--steps", "3", "--batch-size", "4", "--arch", "aligned", "--seed", "0")
FILTERS = ("none", "static", "dynamic")


def invoke(*args) -> str:
    result = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result.output


# -- the copy with garbage -----------------------------------------------------------------------------


def garbage_like(name: str, fields: dict[str, np.ndarray], info: h5py.Group, rng: np.random.Generator) -> np.ndarray:
    """Random values of the shape and dtype of `fields[name]` (one program's fields) that the dataset
    reader accepts: ids in range, lengths between 1 and the padded width."""
    value = fields[name]
    if name == PROGRAM:
        high = int(info["num_program_tokens"][()])
    elif name.endswith("s_h_len"):
        width = fields[name.replace("s_h_len", "s_h")].shape[1]
        return rng.integers(1, width + 1, size=value.shape).astype(value.dtype)
    elif name.endswith("a_h"):
        high = int(info["num_action_tokens"][()])
    elif value.dtype == np.bool_:
        return rng.random(value.shape) < 0.5
    else:
        high = max(2, int(value.max()) + 1)
    return rng.integers(0, high, size=value.shape).astype(value.dtype)


def hidden_fields(group: h5py.Group) -> list[str]:
    return [name for name in group if name.startswith(HIDDEN_PREFIX) or name == PROGRAM]


def garbled_copy(source: Path, target: Path, delete: tuple[str, ...] = ()) -> Path:
    """`source` copied to `target` with every hidden field of every program overwritten with garbage,
    or removed for the field names in `delete`."""
    shutil.copytree(source, target)
    rng = np.random.default_rng(2024)
    with h5py.File(target / "data.hdf5", "r+") as file:
        for program_id in file:
            if program_id == "data_info":
                continue
            group = file[program_id]
            fields = {name: group[name][()] for name in group}
            for name in hidden_fields(group):
                garbage = garbage_like(name, fields, file["data_info"], rng)
                assert garbage.shape == fields[name].shape and garbage.dtype == fields[name].dtype
                del group[name]
                if name not in delete:
                    group.create_dataset(name, data=garbage)
    return target


# -- the comparisons -----------------------------------------------------------------------------------


def specs_differences(a: Path, b: Path) -> list[str]:
    """Where two specs files differ in what the solver reads (tokens, confidences, dropped counts, the
    root attributes but provenance and dataset identity), compared as bytes; [] when they agree."""
    out = []
    with h5py.File(a, "r") as first, h5py.File(b, "r") as second:
        for attr in SPECS_ATTRS:
            if first.attrs.get(attr) != second.attrs.get(attr):
                out.append(f"attribute {attr}: {first.attrs.get(attr)!r} != {second.attrs.get(attr)!r}")
        if list(first) != list(second):
            return [*out, f"program ids: {list(first)} != {list(second)}"]
        for program_id in first:
            if first[program_id].attrs.get("dropped") != second[program_id].attrs.get("dropped"):
                out.append(f"{program_id}: attribute dropped")
            for field in FIELDS:
                x, y = first[program_id][field][()], second[program_id][field][()]
                if x.dtype != y.dtype or x.shape != y.shape or x.tobytes() != y.tobytes():
                    out.append(f"{program_id}: field {field}")
    return out


def solution_records(path: Path) -> list[dict]:
    """The solution records of a solutions file, in file order, without the provenance header and the
    timing fields."""
    records = []
    for line in path.read_text().splitlines():
        record = json.loads(line)
        if "id" not in record:
            continue
        records.append({key: value for key, value in record.items() if key not in TIMING_KEYS})
    return records


def solutions_differences(a: Path, b: Path) -> list[str]:
    first, second = solution_records(a), solution_records(b)
    if [r["id"] for r in first] != [r["id"] for r in second]:
        return [f"program ids: {[r['id'] for r in first]} != {[r['id'] for r in second]}"]
    out = []
    for x, y in zip(first, second, strict=True):
        out += [f"{x['id']}: {key}: {x.get(key)!r} != {y.get(key)!r}" for key in sorted(set(x) | set(y))
                if x.get(key) != y.get(key)]
    return out


# -- the two pipelines ---------------------------------------------------------------------------------


SOURCES = ("oracle", "noisy", "network")


@pytest.fixture(scope="module")
def runs(karel_dataset, tmp_path_factory):
    """{"original" | "garbled": {"dataset", "specs": {source: path}}}, and the prior of the original."""
    root = tmp_path_factory.mktemp("leakage")
    original = karel_dataset(20, 3, 2)
    garbled = garbled_copy(original, root / "garbled")
    with h5py.File(original / "data.hdf5", "r") as clean, h5py.File(garbled / "data.hdf5", "r") as dirty:
        for program_id in clean:
            if program_id != "data_info":
                changed = [n for n in hidden_fields(clean[program_id])
                           if not np.array_equal(clean[program_id][n][()], dirty[program_id][n][()])]
                assert changed == hidden_fields(clean[program_id]), f"{program_id}: garbage equals the data"
    prior = root / "prior.json"
    invoke("prior", original, "--out", prior)
    out = {}
    for name, dataset in (("original", original), ("garbled", garbled)):
        where = root / name
        run = where / "run"
        invoke("train", dataset, "--out", run, *TRAIN)
        specs = {source: where / f"{source}.h5" for source in SOURCES}
        invoke("infer", dataset, "--oracle", "--split", "test", "--out", specs["oracle"])
        invoke("infer", dataset, "--oracle", "--split", "test", "--noise", NOISE, "--out", specs["noisy"])
        invoke("infer", dataset, run, "--split", "test", "--out", specs["network"])
        out[name] = {"dataset": dataset, "specs": specs, "dir": where}
    out["prior"] = prior
    return out


def solve(specs: Path, out: Path, profile: str, choose: str, filter_mode: str, prior: Path,
          backend: str = "z3") -> Path:
    choice = ["--choose", choose] if PROFILES[profile].candidates > 1 else []
    if choose != "first":
        choice += ["--prior", prior]
    invoke("solve", specs, "--backend", backend, "--profile", profile, *choice, "--filter", filter_mode,
           "--timeout", "120", "--out", out)
    return out


def solved_both(runs, source: str, profile: str, choose: str, filter_mode: str, backend: str = "z3"):
    name = f"{source}_{profile}_{choose}_{filter_mode}_{backend}.jsonl"
    return [solve(runs[side]["specs"][source], runs[side]["dir"] / name, profile, choose, filter_mode,
                  runs["prior"], backend) for side in ("original", "garbled")]


# Every profile and every --choose, each once in the quick run: on the noisy oracle's specs with dynamic
# filtering, where demos are dropped (what `vote` counts); the rest of the product is `slow`.
SETUPS = [(profile, "first") for profile in PROFILES if PROFILES[profile].candidates <= 1] + [
    (profile, choose) for profile in PROFILES if PROFILES[profile].candidates > 1 for choose in CHOICES]
QUICK = {("noisy", profile, choose, "dynamic") for profile, choose in SETUPS} | {
    ("oracle", "paper", "first", "none"), ("network", "paper", "first", "none")}
MATRIX = [pytest.param(*cell, marks=() if cell in QUICK else pytest.mark.slow, id="-".join(cell))
          for cell in ((source, profile, choose, filter_mode) for source in SOURCES for profile, choose in SETUPS
                       for filter_mode in FILTERS)]


def test_every_profile_and_choice_is_in_the_quick_run():
    assert {p for _, p, _, _ in QUICK} == set(PROFILES) and {c for _, _, c, _ in QUICK} == set(CHOICES)


@pytest.mark.parametrize("source", SOURCES)
def test_specs_do_not_depend_on_unseen_demos_or_programs(runs, source):
    assert specs_differences(runs["original"]["specs"][source], runs["garbled"]["specs"][source]) == []


def test_the_noisy_specs_give_the_filters_something_to_drop(runs):
    with Specs(runs["original"]["specs"]["noisy"]) as specs:
        confidences = [min(d.actionconf, d.perconf) for spec in specs for d in spec.demos]
    assert min(confidences) < 0.9 < max(confidences)


@pytest.mark.parametrize("source,profile,choose,filter_mode", MATRIX)
def test_solutions_do_not_depend_on_unseen_demos_or_programs(runs, source, profile, choose, filter_mode):
    first, second = solved_both(runs, source, profile, choose, filter_mode)
    assert solution_records(first), "no programs solved: nothing was compared"
    assert solutions_differences(first, second) == []


@pytest.mark.rosette
@pytest.mark.parametrize("profile,choose", [("paper", "first"),
                                            pytest.param("plans-py", "vote", marks=pytest.mark.slow)])
def test_solutions_do_not_depend_on_unseen_demos_or_programs_with_rosette(runs, profile, choose):
    first, second = solved_both(runs, "noisy", profile, choose, "dynamic", backend="rosette")
    assert solutions_differences(first, second) == []


def test_deleted_unseen_frames_change_no_oracle_specs(karel_dataset, tmp_path):
    """The oracle does not open the unseen frames (`test_s_h`): without them it writes the same specs."""
    original = karel_dataset(20, 3, 2)
    without = garbled_copy(original, tmp_path / "without", delete=("test_s_h",))
    for dataset, name in ((original, "a.h5"), (without, "b.h5")):
        invoke("infer", dataset, "--oracle", "--split", "test", "--out", tmp_path / name)
    assert specs_differences(tmp_path / "a.h5", tmp_path / "b.h5") == []


@pytest.mark.parametrize("field", ["test_a_h", "test_s_h_len", "test_per", PROGRAM])
def test_the_reader_refuses_a_dataset_without_unseen_demos_or_programs(karel_dataset, tmp_path, field):
    """Every record read checks the unseen demos' and program's fields, so a dataset without them is
    refused rather than read: garbage of valid shape, above, is how the pipeline is shown not to use them."""
    without = garbled_copy(karel_dataset(20, 3, 2), tmp_path / "without", delete=(field,))
    with Dataset(without) as dataset, pytest.raises(DatasetError, match=f"field '{field}' is missing"):
        dataset.record(dataset.split("test")[0], with_states=False)


# -- the comparisons can fail --------------------------------------------------------------------------


def test_a_solver_that_reads_an_unseen_demo_is_caught(runs, monkeypatch, tmp_path):
    """Specs patched to hand the solver the dataset's first unseen demonstration in place of the first seen
    one (found through the specs' provenance, as a leaking solver could): the two runs then differ."""
    from plans_py.formats.specs import exact_demo_spec

    read = Specs.__getitem__

    def leaking(self, program_id):
        spec = read(self, program_id)
        with Dataset(self.provenance["dataset"]) as dataset:
            unseen = dataset.record(program_id, with_states=False).unseen
        leaked = exact_demo_spec(0, unseen.demo_actions(0), np.asarray(unseen.demo_perceptions(0)))
        return type(spec)(spec.id, (leaked, *spec.demos[1:]), spec.dropped)

    monkeypatch.setattr(Specs, "__getitem__", leaking)
    first, second = (solve(runs[side]["specs"]["oracle"], tmp_path / f"{side}.jsonl", "paper", "first", "none",
                           runs["prior"]) for side in ("original", "garbled"))
    assert solutions_differences(first, second) != []


def test_an_oracle_that_reads_the_unseen_demos_is_caught(runs, monkeypatch, tmp_path):
    """The dataset reader patched to give the unseen demonstrations as the seen ones: the oracle's specs
    of the two datasets then differ."""
    import dataclasses

    record = Dataset.record
    monkeypatch.setattr(Dataset, "record", lambda self, program_id, with_states=True: dataclasses.replace(
        record(self, program_id, with_states), seen=record(self, program_id, with_states).unseen))
    for side in ("original", "garbled"):
        invoke("infer", runs[side]["dataset"], "--oracle", "--split", "test", "--k", "5",
               "--out", tmp_path / f"{side}.h5")
    assert specs_differences(tmp_path / "original.h5", tmp_path / "garbled.h5") != []
