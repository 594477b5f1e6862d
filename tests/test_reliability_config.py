"""Issue 11, config and error-message cases: bad configs, flags and files fail at once with one line
naming the file, table or field and key, and a fixed config keeps the stages already finished."""

from __future__ import annotations

import shutil
import sys

import h5py
import numpy as np
import pytest

from plans_py.cli import main
from plans_py.data.dataset import Dataset, DatasetError
from plans_py.formats.specs import Specs, SpecsError
from plans_py.reproduce.config import ConfigError, load_config
from plans_py.reproduce.stages import prepare_run_dir, stages

# An oracle-only experiment: no network, so its stages are generate, infer, solve and evaluate.
ORACLE = """
[experiment]
seeds = []
[dataset]
num_train = 4
num_test = 2
num_val = 2
[infer]
k = [3]
[solve]
backend = "z3"
timeout = 5
"""


def plans(monkeypatch, capsys, *args) -> tuple[int, str]:
    """Run `plans ARGS` as the console script does (its error handler included): exit code, stderr."""
    monkeypatch.setattr(sys, "argv", ["plans", *map(str, args)])
    try:
        main()
        code = 0
    except SystemExit as exit_:
        code = exit_.code or 0
    return code, capsys.readouterr().err


def one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def write(path, text):
    path.write_text(text)
    return path


# -- case 10: the whole config is checked before the first stage (--dry-run included) -----------------


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ("[solve]\nworkers = 0\n", "[solve] workers = 0: expected an integer >= 1"),
        ("[train]\nsteps = 10\nbatch_sise = 4\n", "[train] unknown key 'batch_sise'"),
        ("[dataset]\nnum_train = -5\n", "[dataset] num_train = -5: expected an integer >= 0"),
        ("[infer]\nbatch_size = -1\n", "[infer] batch_size = -1"),
        ("[infer]\nk = [1000]\n", "[infer] k = 1000: expected at most 10"),
        ("[train]\nk = 11\n", "[train] k = 11: expected at most 10"),
    ],
)
def test_dry_run_refuses_what_its_stage_would_refuse(tmp_path, monkeypatch, capsys, change, message):
    base = {"[solve]": "[solve]\nworkers = 2\n", "[train]": "", "[dataset]": "", "[infer]": ""}
    table = change.split("\n")[0]
    base[table] = change
    config = write(tmp_path / "c.toml", "[experiment]\nseeds = [0]\n" + "".join(base.values()))
    code, err = plans(monkeypatch, capsys, "reproduce", "--config", config, "--out", tmp_path / "run", "--dry-run")
    line = one_line(err)
    assert code == 1 and message in line and "c.toml" in line
    assert not (tmp_path / "run").exists()


def test_k_is_checked_against_the_generated_dataset(tmp_path, tiny_dataset):
    run = tmp_path / "run"
    shutil.copytree(tiny_dataset, run / "dataset")
    config = load_config(write(tmp_path / "c.toml", "[experiment]\nseeds = []\n[infer]\nk = [2, 12]\n"))
    from plans_py.reproduce.config import check_demo_counts

    with pytest.raises(ConfigError, match=r"\[infer\] k = 12: expected at most 10 \(.*run/dataset has 10 seen"):
        check_demo_counts(config, run)


def test_vizdoom_k_is_checked_against_the_dataset_table(tmp_path):
    from plans_py.reproduce.config import check_demo_counts

    text = "[experiment]\nenv = 'vizdoom'\nseeds = []\n[dataset]\nnum_demo_per_program = 20\n[infer]\nk = [25]\n"
    config = load_config(write(tmp_path / "c.toml", text))
    with pytest.raises(ConfigError, match=r"\[infer\] k = 25: expected at most 20 \(\[dataset\] makes vizdoom"):
        check_demo_counts(config, tmp_path / "run")


def _prepare(tmp_path, text):
    config = load_config(write(tmp_path / "c.toml", text))
    run = tmp_path / "run"
    stage_list = stages(config, run)
    prepare_run_dir(config, run, stage_list)
    return config, run, stage_list


def test_keys_of_unfinished_stages_may_change_finished_ones_may_not(tmp_path):
    _, run, _ = _prepare(tmp_path, ORACLE)
    (run / "dataset").mkdir()
    (run / "dataset" / "generation.json").write_text("{}")  # the generate stage is complete
    # The solve stage has not run: a new timeout is taken, and the stages get the new config.
    _prepare(tmp_path, ORACLE.replace("timeout = 5", "timeout = 7"))
    assert "timeout = 7" in (run / "config.toml").read_text()
    # The dataset is made: another size would mix two datasets in one run.
    with pytest.raises(ConfigError) as error:
        _prepare(tmp_path, ORACLE.replace("num_train = 4", "num_train = 5"))
    message = str(error.value)
    assert "[dataset] num_train = 5" in message and "stage 'generate'" in message and "num_train = 4" in message
    assert "timeout = 7" in (run / "config.toml").read_text()  # a refused run changes nothing


def test_a_finished_stage_refuses_a_change_upstream_of_it(tmp_path):
    from plans_py.reproduce.stages import check_run_dir

    config, run, _ = _prepare(tmp_path, ORACLE)
    (run / "dataset").mkdir()
    (run / "dataset" / "generation.json").write_text("{}")
    (run / "specs").mkdir()
    (run / "specs" / "oracle_k3.h5").write_text("")  # infer oracle k=3 is complete
    changed = load_config(write(tmp_path / "c.toml", ORACLE.replace("[infer]", "[infer]\nsplit = 'val'")))
    with pytest.raises(ConfigError, match=r"\[infer\] split = 'val', but stage 'infer oracle k=3'"):
        check_run_dir(changed, run, stages(changed, run))
    # A new k is a new stage: nothing finished depends on it.
    more = load_config(write(tmp_path / "c.toml", ORACLE.replace("k = [3]", "k = [3, 5]")))
    check_run_dir(more, run, stages(more, run))


def test_a_run_dir_without_stage_records_still_refuses_another_config(tmp_path):
    from plans_py.reproduce.stages import check_run_dir

    run = tmp_path / "run"
    run.mkdir()
    (run / "config.toml").write_text(ORACLE)  # made before RUN_DIR/stages.json existed
    config = load_config(write(tmp_path / "c.toml", ORACLE.replace("timeout = 5", "timeout = 7")))
    with pytest.raises(ConfigError, match="made with another config"):
        check_run_dir(config, run, stages(config, run))


# -- case 11 (and `steps = true` of case 6): one line, not a traceback, and nothing created -----------


@pytest.mark.parametrize(("value", "shown"), [('"many"', "'many'"), ("5000.5", "5000.5"), ("true", "True")])
def test_generate_refuses_a_bad_size_before_creating_anything(tmp_path, monkeypatch, capsys, value, shown):
    config = write(tmp_path / "c.toml", f"[dataset]\nnum_train = {value}\n")
    out = tmp_path / "ds"
    code, err = plans(monkeypatch, capsys, "generate", "karel", out, "--config", config)
    line = one_line(err)
    assert code == 1 and f"c.toml: [dataset] num_train = {shown}: expected an integer >= 0" in line
    assert not out.exists() and not list(tmp_path.glob("*partial*"))


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("batch_size", "2.5", "[train] batch_size = 2.5: expected an integer >= 1"),
        ("steps", "true", "[train] steps = True: expected an integer >= 1"),
        ("lr", "nan", "[train] lr = nan: expected a finite number > 0"),
        ("device", '"bogus"', "[train] device = 'bogus': expected cpu, cuda or cuda:N"),
    ],
)
def test_train_config_values_are_typed(tmp_path, monkeypatch, capsys, key, value, message):
    config = write(tmp_path / "c.toml", f"[train]\n{key} = {value}\n")
    code, err = plans(monkeypatch, capsys, "train", tmp_path, "--out", tmp_path / "model", "--config", config)
    assert code == 1 and message in one_line(err) and "c.toml" in err
    assert not (tmp_path / "model").exists()


def test_steps_true_is_refused_by_the_experiment_config_and_the_dataclass(tmp_path):
    from plans_py.neural.train import TrainConfig, TrainConfigError

    with pytest.raises(ConfigError, match=r"\[train\] steps = True: expected an integer"):
        load_config(write(tmp_path / "c.toml", "[train]\nsteps = true\n"))
    with pytest.raises(TrainConfigError, match="steps must be an integer, got True"):
        TrainConfig(steps=True)


@pytest.mark.parametrize(
    "args",
    [
        ("infer", "DS", "RUN", "--out", "s.h5", "--device", "bogus"),
        ("train", ".", "--out", "model", "--device", "gpu0"),
        ("solve", "s.h5", "--out", "o.jsonl", "--timeout", "inf"),
        ("solve", "s.h5", "--out", "o.jsonl", "--timeout", "nan"),
        ("solve", "s.h5", "--out", "o.jsonl", "--timeout", "-inf"),
    ],
)
def test_bad_flags_name_the_option(tmp_path, monkeypatch, capsys, args):
    monkeypatch.chdir(tmp_path)
    code, err = plans(monkeypatch, capsys, *args)
    option = args[-2]
    assert code == 2 and f"'{option}'" in err and "Traceback" not in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == []


# -- case 12: file errors name the file, the program id and the field ---------------------------------


def _broken_copy(tmp_path, tiny_dataset, edit):
    copy = tmp_path / "ds"
    shutil.copytree(tiny_dataset, copy)
    ids = (copy / "id.txt").read_text().split()
    edit(copy, ids)
    return copy, ids


def _replace(copy, program_id, name, value):
    with h5py.File(copy / "data.hdf5", "a") as file:
        del file[program_id][name]
        file[program_id][name] = value


def test_zero_length_seen_demo_names_file_program_and_field(tmp_path, tiny_dataset):
    def edit(copy, ids):
        with h5py.File(copy / "data.hdf5", "r") as file:
            lengths = file[ids[0]]["s_h_len"][()]
        lengths[2] = 0
        _replace(copy, ids[0], "s_h_len", lengths)

    copy, ids = _broken_copy(tmp_path, tiny_dataset, edit)
    with Dataset(copy) as dataset, pytest.raises(DatasetError) as error:
        dataset.record(ids[0])
    assert f"ds/data.hdf5: group {ids[0]!r}: field 's_h_len' is 0 for demo 2; expected >= 1" in str(error.value)


def test_string_program_names_file_program_and_field(tmp_path, tiny_dataset):
    copy, ids = _broken_copy(tmp_path, tiny_dataset, lambda c, ids: _replace(c, ids[1], "program", "DEF run m( m)"))
    with Dataset(copy) as dataset, pytest.raises(DatasetError) as error:
        dataset.record(ids[1])
    assert f"data.hdf5: group {ids[1]!r}: field 'program' holds" in str(error.value)
    assert "expected integer ids" in str(error.value)


def test_four_row_test_s_h_names_file_program_and_field(tmp_path, tiny_dataset):
    def edit(copy, ids):
        with h5py.File(copy / "data.hdf5", "r") as file:
            states = file[ids[0]]["test_s_h"][()]
        _replace(copy, ids[0], "test_s_h", states[:4])

    copy, ids = _broken_copy(tmp_path, tiny_dataset, edit)
    with Dataset(copy) as dataset, pytest.raises(DatasetError, match=rf"group '{ids[0]}': field 'test_s_h' has shape"):
        dataset.record(ids[0])


def test_duplicate_id_names_id_txt_and_the_id(tmp_path, tiny_dataset):
    def edit(copy, ids):
        (copy / "id.txt").write_text("\n".join([ids[0], ids[0], *ids[2:]]) + "\n")

    copy, ids = _broken_copy(tmp_path, tiny_dataset, edit)
    with pytest.raises(DatasetError, match=rf"ds/id.txt: id '{ids[0]}' is listed twice \(lines 1 and 2\)"):
        Dataset(copy)


def test_wrong_shape_action_conf_names_specs_file_program_and_field(tmp_path, tiny_dataset):
    from plans_py.synth.oracle import oracle_specs

    specs = tmp_path / "specs.h5"
    oracle_specs(tiny_dataset, specs, split="test", k=2)
    with Specs(specs) as read:
        program_id = read.ids[0]
    with h5py.File(specs, "a") as file:
        conf = file[program_id]["action_conf"][()]
        del file[program_id]["action_conf"]
        file[program_id]["action_conf"] = np.concatenate([conf, conf])
    with Specs(specs) as read, pytest.raises(SpecsError) as error:
        read[program_id]
    assert f"specs.h5: group {program_id!r}: field 'action_conf' has shape [{2 * len(conf)}]" in str(error.value)


def test_show_of_an_unknown_id_does_not_claim_it_is_listed(tiny_dataset, monkeypatch, capsys):
    code, err = plans(monkeypatch, capsys, "show", tiny_dataset, "no_such_id")
    line = one_line(err)
    assert code == 1 and "id.txt: no id 'no_such_id'" in line and "listed in" not in line
