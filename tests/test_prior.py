"""The program prior (plans_py.synth.prior), its file (plans_py.formats.prior) and `plans prior`."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from plans_py.cli import cli
from plans_py.data.dataset import Dataset
from plans_py.dsl.syntax import parse, to_ids
from plans_py.dsl.vocab import KAREL, VIZDOOM
from plans_py.formats.prior import PriorError, PriorFile, prior_document, read_prior, write_prior
from plans_py.synth.prior import KINDS, ProgramPrior, _Levels, fit, split_programs
from test_reliability_data import refused  # refused with one line naming what it should

# Everything the Karel grammar can say that the few training programs below never do: nested loops,
# IFELSE, double negation, the largest repeat count, every perception.
UNSEEN = [
    "DEF run m( WHILE c( not c( noMarkersPresent c) c) w( IFELSE c( rightIsClear c) i( pickMarker i) "
    "ELSE e( REPEAT R=19 r( putMarker r) e) w) m)",
    "DEF run m( IF c( not c( not c( leftIsClear c) c) c) i( REPEAT R=0 r( WHILE c( markersPresent c) "
    "w( REPEAT R=1 r( turnRight r) w) r) i) m)",
]
FEW = ["DEF run m( move m)", "DEF run m( move move turnLeft m)", "DEF run m( move turnLeft move m)"]


def programs(texts, vocab=KAREL):
    return [parse(text, vocab) for text in texts]


def invoke(*args):
    return CliRunner().invoke(cli, ["prior", *map(str, args)])


def document_bytes(prior: ProgramPrior) -> bytes:
    stored = prior.to_file({}, {}, {})
    return json.dumps(prior_document(stored), indent=2, sort_keys=True).encode()


@pytest.fixture(scope="module")
def train_programs(tiny_dataset):
    with Dataset(tiny_dataset) as dataset:
        return split_programs(dataset, "train")


@pytest.mark.parametrize("kind", KINDS)
def test_fit_is_deterministic_and_order_free(train_programs, kind):
    first = fit(train_programs, KAREL, kind)
    assert document_bytes(first) == document_bytes(fit(train_programs, KAREL, kind))
    # Counts do not depend on the order programs come in.
    assert document_bytes(first) == document_bytes(fit(train_programs[::-1], KAREL, kind))
    assert document_bytes(first) != document_bytes(fit(train_programs[1:], KAREL, kind))


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("vocab", [KAREL, VIZDOOM], ids=lambda v: v.name)
def test_log_prob_is_finite_and_negative_for_unseen_productions(kind, vocab):
    if vocab is KAREL:
        train, unseen = programs(FEW), programs(UNSEEN)
    else:
        train = programs(["DEF run m( ATTACK m)", "DEF run m( MOVE_LEFT ATTACK m)"], VIZDOOM)
        unseen = programs(["DEF run m( WHILE c( not c( INTARGET Revenant c) c) w( SELECT_WEAPON5 w) "
                           "IFELSE c( ISTHERE HellKnight c) i( REPEAT R=6 r( TURN_RIGHT r) i) ELSE e( ATTACK e) m)"],
                          VIZDOOM)
    prior = fit(train, vocab, kind)
    for program in [*train, *unseen]:
        value = prior.log_prob(program)
        assert math.isfinite(value) and value < 0
    # An unseen production costs more than the seen programs it is built around.
    assert max(prior.log_prob(p) for p in unseen) < min(prior.log_prob(p) for p in train)


@pytest.mark.parametrize("kind", KINDS)
def test_a_program_seen_often_scores_higher_than_a_rare_one(kind):
    often, rare = "DEF run m( move turnLeft move m)", "DEF run m( putMarker pickMarker turnRight m)"
    prior = fit(programs([often] * 20 + [rare] + FEW), KAREL, kind)
    assert prior.log_prob(parse(often, KAREL)) > prior.log_prob(parse(rare, KAREL)) + 1.0


@pytest.mark.parametrize("kind", KINDS)
def test_every_choice_is_a_distribution(train_programs, kind):
    """The smoothed estimates of each table sum to 1 over its alphabet, in seen and unseen contexts."""
    prior = fit(train_programs, KAREL, kind)
    for table in prior.tables:
        levels = _Levels.of(table, prior.discount)
        contexts = sorted({context for context, _, _ in table.counts})[:25]
        contexts.append(tuple("never-seen" for _ in table.fields))
        for context in contexts:
            total = sum(levels.probability(context, symbol) for symbol in table.alphabet)
            assert total == pytest.approx(1.0, abs=1e-9), (table.name, context)


def test_log_prob_refuses_a_program_of_another_vocabulary():
    prior = fit(programs(FEW), KAREL, "pcfg")
    with pytest.raises(ValueError, match="ATTACK"):
        prior.log_prob(parse("DEF run m( ATTACK m)", VIZDOOM))


@pytest.mark.parametrize("kind", KINDS)
def test_json_round_trip(tmp_path, train_programs, kind):
    prior = fit(train_programs, KAREL, kind)
    path = tmp_path / "prior.json"
    write_prior(path, prior.to_file({"split": "train"}, {"identity": "abc"}, {"command": "test"}))
    back = ProgramPrior.load(path)
    assert back == prior
    assert [back.log_prob(p) for p in train_programs] == [prior.log_prob(p) for p in train_programs]
    assert read_prior(path).dataset == {"identity": "abc"}
    again = tmp_path / "again.json"
    write_prior(again, back.to_file({"split": "train"}, {"identity": "abc"}, {"command": "test"}))
    assert again.read_bytes() == path.read_bytes()


def _edit(path: Path, change) -> None:
    document = json.loads(path.read_text())
    change(document)
    path.write_text(json.dumps(document))


@pytest.mark.parametrize(("change", "words"), [
    (lambda d: d.pop("format"), ["field 'format' is missing"]),
    (lambda d: d.update(format="plans-prior/2"), ["field 'format' is 'plans-prior/2'"]),
    (lambda d: d.pop("training"), ["field 'training' is missing"]),
    (lambda d: d["model"].pop("tables"), ["field 'model.tables' is missing"]),
    (lambda d: d["model"].update(kind="lstm"), ["field 'model.kind' is 'lstm'"]),
    (lambda d: d["model"].update(env="atari"), ["field 'model.env' is 'atari'"]),
    (lambda d: d["model"].update(discount=1.5), ["field 'model.discount' is 1.5"]),
    (lambda d: d["model"]["tables"][1]["alphabet"].reverse(), ["'model.tables[1].alphabet'", "a pcfg prior"]),
    (lambda d: d["model"]["tables"][3]["counts"].update({"program": {"99": 1}}), ["'99' is not in the table's"]),
    (lambda d: d["model"]["tables"][1]["counts"].update({"program|<s>": {"move": -2}}), ["expected a count in 1.."]),
    (lambda d: d["model"]["tables"][1]["counts"].update({"program": {"move": 1}}), ["the context has 1 values"]),
])
def test_bad_files_are_refused_naming_file_and_field(tmp_path, change, words):
    path = tmp_path / "prior.json"
    write_prior(path, fit(programs(FEW), KAREL, "pcfg").to_file({}, {}, {}))
    _edit(path, change)
    with pytest.raises(PriorError) as error:
        ProgramPrior.load(path)
    message = str(error.value)
    assert message.startswith(f"{path}: ") and "\n" not in message
    for word in words:
        assert word in message


def test_unreadable_files_are_refused(tmp_path):
    path = tmp_path / "prior.json"
    with pytest.raises(PriorError, match="no such prior file"):
        ProgramPrior.load(path)
    path.write_text("DEF run m( move m)")
    with pytest.raises(PriorError, match="not valid JSON"):
        ProgramPrior.load(path)
    path.write_text("[1, 2]")
    with pytest.raises(PriorError, match="expected a JSON object"):
        ProgramPrior.load(path)


def test_a_prior_is_checked_when_made_in_code():
    with pytest.raises(PriorError, match="holds 0 tables"):
        ProgramPrior("pcfg", "karel", 0.75, ())
    with pytest.raises(ValueError, match="unknown prior kind 'lstm'"):
        fit(programs(FEW), KAREL, "lstm")


# -- `plans prior` ------------------------------------------------------------------------------------


def _set_program(dataset_dir: Path, program_id: str, text: str) -> None:
    with h5py.File(dataset_dir / "data.hdf5", "a") as file:
        del file[program_id]["program"]
        file[program_id].create_dataset("program", data=np.array(to_ids(parse(text, KAREL), KAREL), dtype=np.int8))


def test_cli_end_to_end(tiny_dataset, tmp_path, train_programs):
    out = tmp_path / "prior.json"
    result = invoke(tiny_dataset, "--out", out, "--kind", "ngram")
    assert result.exit_code == 0, result.output
    assert "ngram prior of 40 karel train programs" in result.output
    prior = ProgramPrior.load(out)
    assert prior == fit(train_programs, KAREL, "ngram")
    stored = read_prior(out)
    assert stored.training["programs"] == 40 and stored.training["split"] == "train"
    assert stored.dataset["env"] == "karel" and len(stored.dataset["identity"]) == 64
    assert stored.provenance["command"] == "plans prior" and "created" not in stored.provenance
    first = out.read_bytes()
    assert invoke(tiny_dataset, "--out", out, "--kind", "ngram").exit_code == 0
    assert out.read_bytes() == first  # a re-run replaces its own file with the same bytes
    assert invoke(tiny_dataset, "--out", out).exit_code == 0  # the default kind replaces it too
    assert ProgramPrior.load(out).kind == "pcfg"


def test_cli_learns_from_the_train_split_only(tiny_dataset, tmp_path):
    dataset = tmp_path / "ds"
    shutil.copytree(tiny_dataset, dataset)
    with Dataset(dataset) as read:
        train_id, test_id = read.split("train")[0], read.split("test")[0]

    def learn(name: str) -> PriorFile:
        out = tmp_path / name
        assert invoke(dataset, "--out", out).exit_code == 0
        return read_prior(out)

    before = learn("before.json")
    _set_program(dataset, test_id, "DEF run m( REPEAT R=7 r( putMarker r) m)")
    after_test = learn("after_test.json")
    # The dataset's identity changes (it is another dataset), what was learned does not.
    assert after_test.dataset["identity"] != before.dataset["identity"]
    assert (after_test.model, after_test.training) == (before.model, before.training)
    _set_program(dataset, train_id, "DEF run m( REPEAT R=7 r( putMarker r) m)")
    after_train = learn("after_train.json")
    assert after_train.model != before.model
    assert after_train.training["programs_sha256"] != before.training["programs_sha256"]


def test_cli_refuses_foreign_outputs(tiny_dataset, tmp_path):
    results = tmp_path / "results.json"
    results.write_text(json.dumps({"provenance": {}, "summary": {}, "programs": []}))
    refused(invoke(tiny_dataset, "--out", results), "results.json", "results file", "refusing")
    config = tmp_path / "config.json"
    config.write_text(json.dumps({"lr": 0.1}))
    refused(invoke(tiny_dataset, "--out", config), "config.json", "not a program prior")
    notes = tmp_path / "notes.txt"
    notes.write_text("my notes\n")
    refused(invoke(tiny_dataset, "--out", notes), "notes.txt", "refusing")
    refused(invoke(tiny_dataset, "--out", tiny_dataset / "data.hdf5"), "is an input")
    assert config.read_text() == json.dumps({"lr": 0.1}) and notes.read_text() == "my notes\n"
