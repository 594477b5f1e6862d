"""Reliability of what the commands read: a program too long or too deep for the DSL, specs, solutions,
datasets, results and priors that are not what they claim are refused with one line naming the file and
the field, before any output is written; the interpreter runs a long sequence as a loop."""

from __future__ import annotations

import json
import random
import shutil
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path
from unittest import mock

import h5py
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plans_py.data.dataset import Dataset, DatasetError
from plans_py.dsl import semantics, syntax
from plans_py.dsl.semantics import MAX_FUNC_CALL, Budget, Status, _Compiler, _Context, _Stop, compile_program
from plans_py.dsl.vocab import KAREL, VIZDOOM
from plans_py.formats.solutions import meta_path
from plans_py.formats.specs import Specs, SpecsError
from test_reliability_data import invoke, refused  # refused with one line naming what it should
from test_syntax import programs

# -- the interpreter: a sequence is a loop, with the recursive interpreter's counting -----------------


class _RecursiveCompiler(_Compiler):
    """The right-nested sequence compilation the loop replaced, kept here only as the reference."""

    def block(self, block):
        if len(block) == 1:
            inner = self.inner(block[0])
            if self.generation:

                def single(ctx):
                    if ctx.counter > semantics.MAX_FUNC_CALL:
                        raise _Stop(Status.BUDGET)
                    inner(ctx)
                    ctx.counter += 1

            else:

                def single(ctx):
                    if ctx.counter > semantics.MAX_FUNC_CALL:
                        raise _Stop(Status.BUDGET)
                    ctx.counter += 1
                    inner(ctx)

            return single
        head, tail = self.block(block[:1]), self.block(block[1:])
        if self.generation:

            def sequence(ctx):
                if ctx.counter > semantics.MAX_FUNC_CALL:
                    raise _Stop(Status.BUDGET)
                head(ctx)
                tail(ctx)
                ctx.counter += 2

        else:

            def sequence(ctx):
                for _ in range(2):
                    if ctx.counter > semantics.MAX_FUNC_CALL:
                        raise _Stop(Status.BUDGET)
                    ctx.counter += 1
                head(ctx)
                tail(ctx)

        return sequence


def _reference_run(program, vocab, budget):
    body = _RecursiveCompiler(vocab, budget).block(program.body)
    if budget is Budget.GENERATION:
        return body

    def run(ctx):
        if ctx.counter > semantics.MAX_FUNC_CALL:
            raise _Stop(Status.BUDGET)
        ctx.counter += 1
        body(ctx)

    return run


class _RandomWorld:
    """Every perception read is a fresh seeded coin flip; actions never crash."""

    def __init__(self, seed: int) -> None:
        self.rng = random.Random(seed)

    def act(self, action: int) -> None:
        pass

    def sense(self, percept: int) -> bool:
        return self.rng.random() < 0.5


def _outcome(run, world, max_actions=60):
    """(status, actions, counter) of one run: the counter too, so that budgets are compared exactly."""
    ctx = _Context(world, max_actions)
    try:
        run(ctx)
    except _Stop as stop:
        return stop.status, tuple(ctx.actions), None  # a stopped run's counter is never read
    return Status.OK, tuple(ctx.actions), ctx.counter


@pytest.mark.parametrize("vocab", [KAREL, VIZDOOM], ids=["karel", "vizdoom"])
@settings(max_examples=150, deadline=None)
@given(data=st.data(), seed=st.integers(0, 2**32 - 1), limit=st.sampled_from([3, 10, 30, MAX_FUNC_CALL]))
def test_loop_sequences_count_exactly_as_the_right_nested_ones(vocab, data, seed, limit):
    program = data.draw(programs(vocab))
    with mock.patch.object(semantics, "MAX_FUNC_CALL", limit):
        for budget in Budget:
            new = compile_program(program, vocab, budget)._run
            old = _reference_run(program, vocab, budget)
            assert _outcome(new, _RandomWorld(seed)) == \
                _outcome(old, _RandomWorld(seed)), budget


def test_a_long_sequence_compiles_and_runs_without_recursion():
    from plans_py.dsl.ast import Action, Program

    program = Program((Action("move"),) * 50_000)
    for budget in Budget:
        run = compile_program(program, KAREL, budget)
        assert _outcome(run._run, _RandomWorld(0), max_actions=None)[0] in (Status.OK, Status.BUDGET)


# -- programs beyond the DSL's limits -------------------------------------------------------------------


def _moves(n: int) -> str:
    return "DEF run m( " + "move " * n + "m)"


def test_parse_refuses_a_program_over_the_token_limit_without_splitting_all_of_it():
    limit = syntax.MAX_PROGRAM_TOKENS
    assert len(syntax.to_tokens(syntax.parse(_moves(limit - 4), KAREL))) == limit
    text = _moves(4_000_000)
    tracemalloc.start()
    try:
        with pytest.raises(syntax.ParseError, match=f"more than {limit} tokens"):
            syntax.parse(text, KAREL)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 2_000_000, peak  # a full split would hold 4 million strings
    with pytest.raises(syntax.ParseError, match=f"more than {limit} tokens"):
        syntax.parse([KAREL.token_index["move"]] * (limit + 1), KAREL)


def _nested(depth: int) -> str:
    """`depth` WHILEs, each in the body of the one before: depth + 1 brackets open at the innermost."""
    return "DEF run m( " + "WHILE c( frontIsClear c) w( " * depth + "move " + "w) " * depth + "m)"


def _negated(depth: int) -> str:
    """One IF whose condition holds `depth` negations: depth + 2 brackets open at the perception."""
    return "DEF run m( IF c( " + "not c( " * depth + "frontIsClear " + "c) " * depth + "c) i( move i) m)"


def _repeats(depth: int) -> str:
    return "DEF run m( " + "REPEAT R=2 r( " * depth + "move " + "r) " * depth + "m)"


def _frames() -> int:
    frame, count = sys._getframe(), 0
    while frame is not None:
        frame, count = frame.f_back, count + 1
    return count


def _deepest(kind: str, extra: int = 0) -> str:
    """The deepest program of a kind within MAX_NESTING, or `extra` levels deeper."""
    depth = syntax.MAX_NESTING + extra
    return {"while": _nested(depth - 1), "not": _negated(depth - 2), "repeat": _repeats(depth - 1)}[kind]


@pytest.mark.parametrize("kind", ["while", "not", "repeat"])
def test_the_deepest_programs_allowed_are_read_far_from_the_recursion_limit(kind):
    from plans_py.dsl.canonical import canonical, program_equal

    text = _deepest(kind)
    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(_frames() + 400)  # every walk below needs fewer frames than this
    try:
        program = syntax.parse(text, KAREL)
        assert syntax.to_string(program) == text
        assert program_equal(program, syntax.parse(text, KAREL), KAREL) and canonical(program, KAREL).length > 0
        for budget in Budget:
            _outcome(compile_program(program, KAREL, budget)._run, _RandomWorld(1))
    finally:
        sys.setrecursionlimit(limit)


@pytest.mark.parametrize("kind", ["while", "not", "repeat", "169 whiles"])
def test_deeper_nesting_is_refused_as_a_parse_error(kind):
    # 169 WHILEs (6 tokens each): as deep as they go in 1024 tokens
    text = _nested(169) if kind == "169 whiles" else _deepest(kind, extra=1)
    assert len(text.split()) <= syntax.MAX_PROGRAM_TOKENS
    with pytest.raises(syntax.ParseError, match=f"nested more than {syntax.MAX_NESTING} deep"):
        syntax.parse(text, KAREL)


def _widest(slot):
    """The fill of a slot with every block, branch and body full, loops negated, the largest count."""
    from plans_py.synth import sketches as sk

    if isinstance(slot, sk.Actions):
        return sk.BlockFill((0,) * slot.max_len)
    if isinstance(slot, sk.IfSlot):
        return sk.IfFill(0, (0,) * slot.branch_max, (1,) * slot.branch_max)
    if isinstance(slot, sk.WhileSlot):
        return sk.WhileFill(0, True, (0,) * slot.body_max)
    if isinstance(slot, sk.NestedWhileSlot):
        return sk.NestedWhileFill(0, True, tuple(map(_widest, slot.body)))
    if isinstance(slot, sk.NestedIfSlot):
        return sk.NestedIfFill(0, tuple(map(_widest, slot.then)), tuple(map(_widest, slot.orelse)))
    return sk.RepeatFill(max(slot.counts), tuple(map(_widest, slot.body)))


def test_every_program_the_synthesizer_can_write_is_within_the_limits():
    """The facts MAX_PROGRAM_TOKENS rests on: the widest filling of every sketch of every profile, and
    every surface form `--choose` may pick among (plans_py.synth.choice lists them so), parse."""
    from plans_py.dsl.rewrites import surface_forms
    from plans_py.synth.sketches import PROFILES, FilledSketch, to_program

    longest = {}
    for profile in PROFILES.values():
        for env, vocab in (("karel", KAREL), ("vizdoom", VIZDOOM)):
            for sketch in profile.ladder(env):
                program = to_program(FilledSketch(sketch, tuple(map(_widest, sketch.slots))), vocab)
                for form in surface_forms(program, vocab):
                    text = syntax.to_string(form)
                    assert syntax.to_string(syntax.parse(text, vocab)) == text
                    longest[env] = max(longest.get(env, 0), len(text.split()))
    assert max(longest.values()) * 2 <= syntax.MAX_PROGRAM_TOKENS, longest


# -- plans evaluate of such programs ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def solved(karel_dataset, tmp_path_factory):
    """A 3/2/1 dataset, its oracle specs and their solutions (with the meta file of `plans solve`)."""
    from plans_py.synth.oracle import oracle_specs
    from plans_py.synth.runner import SolveJob, run_solve

    root = tmp_path_factory.mktemp("inputs")
    dataset = root / "ds"
    shutil.copytree(karel_dataset(3, 2, 1), dataset)
    specs = root / "specs.h5"
    oracle_specs(dataset, specs, k=3)
    solutions = root / "sol.jsonl"
    run_solve(SolveJob(specs, solutions, "z3", timeout_s=30))
    return dataset, specs, solutions


def _with_program(solutions: Path, out: Path, program: str) -> str:
    """A copy of `solutions` (and its meta file) whose first line holds `program`; returns its id."""
    records = [json.loads(line) for line in solutions.read_text().splitlines()]
    records[0].update(status="solved", program=program)
    out.write_text("".join(json.dumps(record) + "\n" for record in records))
    shutil.copy(meta_path(solutions), meta_path(out))
    return records[0]["id"]


def test_evaluate_counts_a_program_over_the_limit_as_unparsable(solved, tmp_path):
    dataset, _, solutions = solved
    long = tmp_path / "long.jsonl"
    program_id = _with_program(solutions, long, _moves(20_000))
    results = tmp_path / "results.json"
    result = invoke("evaluate", dataset, long, "--out", results, "--no-semantic")
    assert result.exit_code == 0, result.output
    row = next(r for r in json.loads(results.read_text())["programs"] if r["id"] == program_id)
    assert row["outcome"] == "unparsable" and f"more than {syntax.MAX_PROGRAM_TOKENS} tokens" in row["message"]


def test_evaluate_of_a_2_million_token_program_stays_small_and_quick(solved, tmp_path):
    dataset, _, solutions = solved
    long = tmp_path / "long.jsonl"
    _with_program(solutions, long, _moves(2_000_000))
    results = tmp_path / "results.json"
    limit = 4 << 30
    code = (f"import resource; resource.setrlimit(resource.RLIMIT_AS, ({limit}, {limit})); "
            "from plans_py.cli import main; main()")
    start = time.monotonic()
    run = subprocess.run([sys.executable, "-c", code, "evaluate", str(dataset), str(long), "--out", str(results),
                          "--no-semantic"], capture_output=True, text=True, timeout=300)
    assert time.monotonic() - start < 120
    assert "Traceback" not in run.stderr and run.returncode in (0, 1), run.stderr[-2000:]
    if run.returncode == 0:
        assert json.loads(results.read_text())["summary"]["counts"]["unparsable"] == 1
    else:
        assert run.stderr.strip().splitlines()[-1].startswith("Error: ")


# -- specs, solutions and datasets that are not what they claim -------------------------------------------


def _specs_copy(specs: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "specs.h5"
    shutil.copy(specs, copy)
    return copy


def _solve(specs: Path, tmp_path: Path, *extra):
    out = tmp_path / "out.jsonl"
    return invoke("solve", specs, "--backend", "z3", "--out", out, *extra), out


@pytest.mark.parametrize(("field", "value", "words"), [
    ("action_conf", np.nan, ("'action_conf'", "nan", "finite", "[0, 1]")),
    ("perception_conf", np.nan, ("'perception_conf'", "nan", "[0, 1]")),
    ("action_conf", 1.5, ("'action_conf'", "1.5", "[0, 1]")),
    ("perception_conf", -0.25, ("'perception_conf'", "-0.25", "[0, 1]")),
    ("demo_index", 7, ("'demo_index'", "7", "0..2", "'k'")),
], ids=["nan-action", "nan-perception", "above-1", "below-0", "demo-index"])
def test_solve_refuses_specs_with_values_out_of_range(solved, tmp_path, field, value, words):
    specs = _specs_copy(solved[1], tmp_path)
    with h5py.File(specs, "r+") as file:
        program_id = sorted(file.keys())[0]
        file[program_id][field][-1] = value
    result, out = _solve(specs, tmp_path)
    refused(result, "specs.h5", program_id, *words)
    assert not out.exists() and not meta_path(out).exists()


def test_specs_refuse_a_repeated_demo_index_and_a_k_below_1(solved, tmp_path):
    specs = _specs_copy(solved[1], tmp_path)
    with h5py.File(specs, "r+") as file:
        program_id = sorted(file.keys())[0]
        file[program_id]["demo_index"][1] = file[program_id]["demo_index"][0]
    with Specs(specs) as read, pytest.raises(SpecsError, match=f"{program_id}.*'demo_index' holds 0 twice"):
        read[program_id]
    for k in (-1, 0):
        with h5py.File(specs, "r+") as file:
            file.attrs["k"] = k
        refused(_solve(specs, tmp_path)[0], "specs.h5", "attribute 'k'", str(k), ">= 1")


def test_solve_names_the_specs_file_and_attribute_of_an_unknown_environment(solved, tmp_path):
    specs = _specs_copy(solved[1], tmp_path)
    with h5py.File(specs, "r+") as file:
        file.attrs["env"] = "doom3"
    result, out = _solve(specs, tmp_path)
    refused(result, "specs.h5", "attribute 'env'", "'doom3'", "karel, vizdoom")
    assert not out.exists() and not meta_path(out).exists()


def test_evaluate_without_the_meta_file_needs_no_dataset_check(solved, tmp_path):
    dataset, _, solutions = solved
    bare = tmp_path / "bare.jsonl"
    shutil.copy(solutions, bare)
    results = tmp_path / "results.json"
    refused(invoke("evaluate", dataset, bare, "--out", results, "--no-semantic"),
            "bare.jsonl.meta.json", "missing", "--no-dataset-check")
    assert not results.exists()
    result = invoke("evaluate", dataset, bare, "--out", results, "--no-semantic", "--no-dataset-check")
    assert result.exit_code == 0, result.output
    assert json.loads(results.read_text())["provenance"]["dataset_check"].startswith("skipped")
    # A meta file that records no identity (specs from before it was recorded): evaluated, with a warning.
    meta = json.loads(meta_path(solutions).read_text())
    meta_path(bare).write_text(json.dumps({**meta, "dataset_identity": None}))
    result = invoke("evaluate", dataset, bare, "--out", results, "--no-semantic")
    assert result.exit_code == 0, result.output
    assert "warning:" in result.stderr and "dataset_identity" in result.stderr


@pytest.mark.parametrize(("change", "words"), [
    ({"kept_demos": [0, 0]}, ("'kept_demos'", "distinct")),
    ({"kept_demos": [-1]}, ("'kept_demos'", ">= 0")),
    ({"kept_demos": [0, 1, 2, 3], "num_demos": 3}, ("'kept_demos'", "4", "'num_demos' (3)")),
    ({"num_demos": -2}, ("'num_demos'", "-2", ">= 0")),
    ({"filter_kept": [[0], "x"]}, ("'filter_kept[1]'",)),
    ({"ladder_step": 1.5}, ("'ladder_step'", "1.5")),
    ({"longest_call_s": float("nan")}, ("'longest_call_s'", "nan", "finite")),
    ({"total_solver_s": -1}, ("'total_solver_s'", "-1", ">= 0")),
], ids=["repeated", "negative", "more-than-num-demos", "num-demos", "filter-kept", "ladder-step", "nan", "negative-s"])
def test_evaluate_refuses_solutions_whose_bookkeeping_is_not_sane(solved, tmp_path, change, words):
    dataset, _, solutions = solved
    broken = tmp_path / "broken.jsonl"
    records = [json.loads(line) for line in solutions.read_text().splitlines()]
    records[-1].update(change)
    broken.write_text("".join(json.dumps(record) + "\n" for record in records))
    shutil.copy(meta_path(solutions), meta_path(broken))
    refused(invoke("evaluate", dataset, broken, "--out", tmp_path / "r.json", "--no-semantic"),
            f"broken.jsonl:{len(records)}", *words)


@pytest.mark.parametrize(("field", "value"), [("a_h_len", 32767), ("test_a_h_len", -1)])
def test_a_length_field_beyond_its_array_is_refused(solved, tmp_path, field, value):
    dataset = tmp_path / "ds"
    shutil.copytree(solved[0], dataset)
    with Dataset(dataset) as data:
        program_id = data.split("test")[0]
    with h5py.File(dataset / "data.hdf5", "r+") as file:
        width = file[program_id][field.replace("_len", "")].shape[1]
        file[program_id][field][0] = value
    with Dataset(dataset) as data, pytest.raises(DatasetError) as error:
        data.record(program_id)
    for word in ("data.hdf5", program_id, f"field {field!r} is {value} for demo 0", f"expected 0..{width}"):
        assert word in str(error.value), str(error.value)


# -- results and priors -----------------------------------------------------------------------------------


def test_compare_names_a_file_that_is_not_a_results_json(solved, tmp_path):
    refused(invoke("compare", solved[1]), "specs.h5", "results.json", "plans evaluate")


def test_solve_refuses_a_prior_of_another_environment_before_writing_anything(solved, tmp_path):
    from plans_py.formats.prior import write_prior
    from plans_py.synth.prior import fit

    train = [syntax.parse(text, VIZDOOM) for text in ("DEF run m( ATTACK m)", "DEF run m( MOVE_LEFT ATTACK m)")]
    prior = tmp_path / "vizdoom-prior.json"
    write_prior(prior, fit(train, VIZDOOM).to_file({}, {"env": "vizdoom"}, {}))
    result, out = _solve(solved[1], tmp_path, "--profile", "plans-py", "--choose", "prior", "--prior", prior)
    refused(result, "vizdoom-prior.json", "'vizdoom'", "specs.h5", "karel")
    assert not out.exists() and not meta_path(out).exists()
