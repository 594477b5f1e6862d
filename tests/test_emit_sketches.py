"""`plans solve --emit-sketches DIR`: every query of the search as a self-contained Racket file."""

from __future__ import annotations

import hashlib
import os
import subprocess

import numpy as np
import pytest
from click.testing import CliRunner

from plans_py.cli import cli
from plans_py.formats.specs import DemoSpec, ProgramSpec, Specs, SpecsWriter, exact_demo_spec
from plans_py.synth.emit import program_queries
from plans_py.synth.filtering import FilterConfig
from plans_py.synth.rosette_backend import WORKER, RosetteBackend, encode_query, find_z3, rosette_available
from plans_py.synth.sketches import PROFILES

LADDER = PROFILES["paper"].ladder("karel")


def loop_demo(index: int, steps: int) -> DemoSpec:
    """`move` while frontIsClear (percept 0), then turnLeft: `steps` moves."""
    rows = np.zeros((steps + 2, 5), dtype=bool)
    rows[:steps, 0] = True
    rows[:, 3] = index % 2  # an irrelevant percept that differs between demos
    return exact_demo_spec(index, (0,) * steps + (1,), rows)


@pytest.fixture()
def specs(tmp_path):
    path = tmp_path / "specs.h5"
    writer = SpecsWriter(path, "karel", 3, "test", 5, 5)
    writer.write(ProgramSpec("p:0", tuple(loop_demo(i, s) for i, s in enumerate((0, 2, 3)))))
    writer.write(ProgramSpec("p1", (loop_demo(0, 1),)))
    writer.close()
    return path


def emit(specs, out, *extra):
    return CliRunner().invoke(cli, ["solve", str(specs), "--emit-sketches", str(out), *extra])


def test_every_ladder_step_of_every_program_is_written_and_the_specs_are_untouched(specs, tmp_path):
    before = hashlib.sha256(specs.read_bytes()).hexdigest()
    result = emit(specs, tmp_path / "q")
    assert result.exit_code == 0, result.output
    files = sorted(p.relative_to(tmp_path / "q").as_posix() for p in (tmp_path / "q").rglob("*.rkt"))
    assert len(files) == 2 * len(LADDER) and f"{len(files)} query files" in result.output
    # `:` of the id becomes `_`; filter `none` has no filter step in the name
    assert files[0] == "p1/l00_0_if_0_while.rkt" and "p_0/l11_0_if_2_while.rkt" in files
    text = (tmp_path / "q" / "p_0" / "l01_0_if_1_while_length_0.rkt").read_text()
    assert text.startswith("#lang racket/base\n") and f'(require (file "{WORKER}"))' in text
    assert "(query (actions 5) (percepts 5) (loop real) (sketch (block 0) (while 10) (block 20))" in text
    assert hashlib.sha256(specs.read_bytes()).hexdigest() == before


def test_dynamic_filter_writes_one_set_per_filter_step(specs):
    with Specs(specs) as s:
        spec = s["p:0"]
    queries = list(program_queries(spec, "karel", 5, 5, PROFILES["plans2020"], FilterConfig("dynamic")))
    # 3 demos: proportions 1 (3 kept), 0.6 (2 kept), 0.3 (1 kept); the other proportions repeat a set
    assert [q.filter_step for q in queries[:: len(LADDER)]] == [0, 5, 8]
    assert {len(q.query.demos) for q in queries} == {1, 2, 3}
    assert queries[-1].file_name == "p_0/f8_l11_0_if_2_while.rkt" and queries[0].query.max_iterations == 4


def test_out_and_emit_sketches_are_exclusive(specs, tmp_path):
    both = CliRunner().invoke(cli, ["solve", str(specs), "--emit-sketches", str(tmp_path / "q"),
                                    "--out", str(tmp_path / "s.jsonl")])
    neither = CliRunner().invoke(cli, ["solve", str(specs)])
    assert both.exit_code == 2 and "not both" in both.output
    assert neither.exit_code == 2 and "--emit-sketches DIR" in neither.output
    assert not (tmp_path / "q").exists() and not (tmp_path / "s.jsonl").exists()


def test_emit_into_a_file_is_refused(specs, tmp_path):
    target = tmp_path / "file"
    target.write_text("mine")
    result = emit(specs, target)
    assert result.exit_code != 0 and target.read_text() == "mine"


@pytest.mark.rosette
@pytest.mark.skipif(not rosette_available()[0], reason=rosette_available()[1])
def test_racket_file_answers_as_the_worker_does(specs, tmp_path):
    assert emit(specs, tmp_path / "q").exit_code == 0
    with Specs(specs) as s:
        queries = {q.file_name: q.query for q in program_queries(s["p:0"], "karel", 5, 5, PROFILES["paper"],
                                                                  FilterConfig())}
    backend = RosetteBackend()
    env = {**os.environ, "PLANS_Z3": find_z3() or ""}  # the z3 the backend gives its worker
    try:
        answers = set()
        for name in ("p_0/l00_0_if_0_while.rkt", "p_0/l01_0_if_1_while_length_0.rkt"):
            ran = subprocess.run(["racket", str(tmp_path / "q" / name)], capture_output=True, text=True, env=env,
                                 timeout=300)
            assert ran.returncode == 0, ran.stderr
            # the file sets z3 up as the worker does (the tactic changes which model is answered)
            assert backend.tactic is None or f'#:tactic "{backend.tactic}"' in (tmp_path / "q" / name).read_text()
            expected = backend._worker().ask(encode_query(queries[name]), 120)
            assert ran.stdout == expected + "\n"
            answers.add(expected.split()[0])
    finally:
        backend.close()
    assert answers == {"(unsat)", "(sat"}
