"""`plans reproduce` end to end on a tiny config, interrupted and resumed; the k-sweep, kept checkpoints
and noisy-oracle sweep on another tiny config; `make reproduce`'s choice of configs.

The end-to-end runs call the command and its stages in this process (`in_process`): they are about
which stages run and what they produce, and a fresh interpreter importing torch for each of some 25
stages was most of their time. That each stage is a child process, tied to its parent, is tested by
test_a_change_to_a_finished_stage_is_refused_others_are_taken (real processes, one short stage) and by
tests/test_reliability_processes.py."""

import contextlib
import json
import shutil
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import click
import numpy as np
import pytest

import plans_py.reproduce.stages
from plans_py.data.dataset import Dataset
from plans_py.dsl import KAREL, parse
from plans_py.dsl.semantics import consistent
from plans_py.envs.karel import rollout_tensors
from plans_py.formats.specs import DemoSpec, ProgramSpec

TINY = """
[experiment]
name = "tiny"
env = "karel"
seeds = [0]

[dataset]
num_train = 30
num_test = 6
num_val = 4
seed = 123

[train]
arch = "aligned"
steps = 6
batch_size = 4
k = 10
checkpoint_every = 3
log_every = 3
eval_every = 6
eval_programs = 4

[infer]
k = [10]

[solve]
filters = ["none", "dynamic"]
backend = "z3"
timeout = 20
workers = 1
"""


class _Teed:
    """A text stream that also gives what is written to `output(name, text)`, as run_child's pipes do."""

    def __init__(self, stream, name: str, output) -> None:
        self.stream, self.name, self.output = stream, name, output

    def write(self, text: str) -> int:
        self.output(self.name, text)
        return self.stream.write(text)

    def __getattr__(self, attribute: str):
        return getattr(self.stream, attribute)


def in_process(command: Sequence[str], output=None) -> int:
    """Run `python -m plans_py ARGS...` (a stage's command) in this process, with the exit code `plans`
    itself would give (plans_py.cli.common.run_cli without its signal handlers); with `output`, what it
    prints is also given to `output("stdout" | "stderr", text)`, as run_child does."""
    from plans_py.cli import cli
    from plans_py.cli.common import USER_ERRORS

    if output is not None:
        with (contextlib.redirect_stdout(_Teed(sys.stdout, "stdout", output)),
              contextlib.redirect_stderr(_Teed(sys.stderr, "stderr", output))):
            return in_process(command)
    assert list(command[:3]) == [sys.executable, "-m", "plans_py"], command
    try:
        cli.main(list(command[3:]), prog_name="plans", standalone_mode=False)
    except click.ClickException as error:
        error.show()
        return error.exit_code
    except SystemExit as error:
        return int(error.code or 0)
    except USER_ERRORS as error:
        click.echo(f"Error: {error}", err=True)
        return 1
    return 0


def reproduce(config, out, *extra, capsys, monkeypatch):
    """`plans reproduce` with every stage in this process; returns what it printed."""
    monkeypatch.setattr(plans_py.reproduce.stages, "run_child", in_process)
    capsys.readouterr()
    code = in_process((sys.executable, "-m", "plans_py", "reproduce", "--config", str(config), "--out", str(out),
                       *extra))
    output = capsys.readouterr()
    assert code == 0, output.out + output.err
    return output.out


def recomputed_execution(run: Path, solutions: str) -> float:
    """Execution accuracy (%) of one solutions file, recomputed from the dataset with the DSL interpreter
    alone: a solved program counts when it reproduces every unseen demonstration of its program."""
    lines = [json.loads(line) for line in (run / "solutions" / f"{solutions}.jsonl").read_text().splitlines()]
    correct = 0
    with Dataset(run / "dataset") as dataset:
        for line in lines:
            if line["status"] != "solved":
                continue
            program, unseen = parse(line["program"], KAREL), dataset.record(line["id"]).unseen
            correct += all(consistent(program, KAREL, unseen.demo_actions(i), unseen.demo_perceptions(i))
                           for i in range(len(unseen.lengths)))
    return 100 * correct / len(lines)


def solutions_name(cell: dict) -> str:
    source = "oracle" if cell["source"] == "oracle" else "seed_0"
    return f"{source}_k{cell['k']}_{cell['filter']}"


@pytest.fixture(scope="module")
def config(tmp_path_factory):
    path = tmp_path_factory.mktemp("cfg") / "tiny.toml"
    path.write_text(TINY)
    return path


def test_interrupted_run_resumes_to_the_same_results(config, tmp_path, capsys, monkeypatch):
    whole = tmp_path / "whole"
    output = reproduce(config, whole, capsys=capsys, monkeypatch=monkeypatch)
    assert "paper: PLANS (none)" in output and "ours: oracle specs" in output
    report = (whole / "report.md").read_text()
    assert "91.6 ± 1.3" in report  # the paper's Karel execution accuracy beside ours
    for plot in ("execution_vs_k.png", "longest_call.png", "kept_demos.png"):
        assert (whole / "plots" / plot).stat().st_size > 1000
    results = json.loads((whole / "results.json").read_text())
    oracle = next(c for c in results["cells"] if c["source"] == "oracle")
    execution = oracle["mean_percent"]["execution"]
    # The accuracy is the share of execution-correct programs among the 6, and some are solved. The oracle's
    # cell bounds no filtered network cell (test_a_network_cell_may_beat_the_oracle_because_filtering_drops_demos);
    # what holds is test_exact_specs_solve_as_the_oracle_with_filter_none_whatever_their_confidence.
    assert sum(oracle["counts"].values()) == 6
    assert execution == pytest.approx(100 * oracle["counts"].get("correct", 0) / 6) and execution > 0
    # Every unsat network program records the demos the solver was shown (all 10 with `none`).
    assert all(n == 10 for n in results["kept_demos"]["none"].get("unsat", []))
    # Each cell's accuracy is its solutions' execution accuracy, recomputed here from the dataset alone.
    assert len(results["cells"]) == 3  # oracle, and the network with each of the two filters
    for cell in results["cells"]:
        assert cell["mean_percent"]["execution"] == pytest.approx(recomputed_execution(whole, solutions_name(cell)))

    resumed = tmp_path / "resumed"
    stopped = reproduce(config, resumed, "--stop-after", "train", capsys=capsys, monkeypatch=monkeypatch)
    assert "stopped after 'train seed 0'" in stopped and not (resumed / "results.json").exists()
    second = reproduce(config, resumed, capsys=capsys, monkeypatch=monkeypatch)
    assert "generate: done already" in second and "train seed 0: done already" in second
    assert json.loads((resumed / "results.json").read_text()) == results


def exact_specs(program, confidence=lambda shape: np.ones(shape)) -> ProgramSpec:
    """The ground truth of a generated program's seen demos as specs, with `confidence(shape)` per token."""
    demos = []
    for j, demo in enumerate(program.seen):
        perceptions = rollout_tensors(demo.initial, demo.actions)[1].astype(bool)
        demos.append(DemoSpec(j, tuple(demo.actions), confidence(len(demo.actions)), perceptions,
                              confidence(perceptions.shape)))
    return ProgramSpec(f"p{program.index}", tuple(demos))


def executes(line: dict, unseen) -> bool:
    """Does a solution line's program reproduce every unseen demo (execution accuracy's test)?"""
    if line["status"] != "solved":
        return False
    program = parse(line["program"], KAREL)
    return all(consistent(program, KAREL, list(demo.actions),
                          rollout_tensors(demo.initial, demo.actions)[1].astype(bool).tolist()) for demo in unseen)


def paper_solve(spec: ProgramSpec, filter_mode: str) -> dict:
    from plans_py.synth.filtering import FilterConfig
    from plans_py.synth.search import SearchConfig, solve_program
    from plans_py.synth.sketches import PROFILES
    from plans_py.synth.z3_backend import Z3Backend

    config = SearchConfig("karel", KAREL, PROFILES["paper"], FilterConfig(filter_mode), 60.0)
    line = solve_program(spec, Z3Backend(), config)
    return {key: value for key, value in line.items() if key not in ("longest_call_s", "total_solver_s")}


def test_exact_specs_solve_as_the_oracle_with_filter_none_whatever_their_confidence(stream_prefix):
    """What the oracle's cell does guarantee: `none` reads no confidence, so a network whose tokens are all
    right gets, program by program, the oracle's solution at filter `none`, however unsure it was."""
    rng = np.random.default_rng(0)
    solved = 0
    for program in stream_prefix(8):
        unsure = exact_specs(program, lambda shape: rng.uniform(0.3, 1.0, shape))
        line = paper_solve(exact_specs(program), "none")
        assert paper_solve(unsure, "none") == line
        solved += line["status"] == "solved"
    assert solved


def test_a_network_cell_may_beat_the_oracle_because_filtering_drops_demos():
    """The oracle's cell is exact specs at filter `none`: where no sketch of the ladder fits all the seen
    demos, it is unsat. Dynamic filtering, given the same exact tokens, goes on with fewer demos, and the
    program that fits those can reproduce every unseen demo: a program the oracle's cell counts wrong and a
    filtered network cell right (karel-quick, docs/results: oracle 97.5 %, 4 unsat; dynamic 98.5 %)."""
    from plans_py.data.defaults import KarelDatasetConfig
    from plans_py.data.karel_generator import GeneratedProgram, GeneratorStreams, demos_for
    from plans_py.data.numpy_draws import WordStream

    # A REPEAT holding an IF is outside the paper ladder; these demos (seeds 7, 15) rule out every program
    # of the ladder, while the first 4 are fitted by one that also does what the 5 unseen demos do.
    code = "DEF run m( REPEAT R=3 r( IF c( markersPresent c) i( pickMarker i) move turnLeft r) m)"
    streams = GeneratorStreams(*(WordStream(np.random.RandomState([7, 15, s])) for s in range(3)))
    seen, unseen = demos_for(code, streams, KarelDatasetConfig())
    spec = exact_specs(GeneratedProgram(0, code, tuple(seen), tuple(unseen)))
    oracle, filtered = paper_solve(spec, "none"), paper_solve(spec, "dynamic")
    assert oracle["status"] == "unsat"
    assert filtered["status"] == "solved" and len(filtered["kept_demos"]) < len(seen)
    assert executes(filtered, unseen)


def plans_reproduce(config, out, *extra) -> str:
    """`plans reproduce` as a user runs it: a child process, whose stages are its own children."""
    result = subprocess.run([sys.executable, "-m", "plans_py", "reproduce", "--config", str(config), "--out", str(out),
                             *extra], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    return result.stdout


def test_a_change_to_a_finished_stage_is_refused_others_are_taken(config, tmp_path):
    out = tmp_path / "run"
    plans_reproduce(config, out, "--stop-after", "generate")
    other = tmp_path / "other.toml"
    other.write_text(TINY.replace("num_train = 30", "num_train = 31"))
    result = subprocess.run([sys.executable, "-m", "plans_py", "reproduce", "--config", str(other), "--out", str(out)],
                            capture_output=True, text=True)
    assert result.returncode == 1 and "stage 'generate'" in result.stderr and "[dataset] num_train" in result.stderr
    # Another seed only adds stages: the dataset made above is kept.
    other.write_text(TINY.replace("seeds = [0]", "seeds = [1]"))
    planned = plans_reproduce(other, out, "--dry-run")
    assert "done  generate" in planned and "todo  train seed 1" in planned


SWEEP = TINY.replace("eval_programs = 4", "eval_programs = 4\nkeep_checkpoints = [0.5, 1.0]").replace(
    "k = [10]", "k = [2, 10]\nnoise = [0.01]\noracle = false")


def test_k_sweep_kept_checkpoints_and_noise_give_their_plots(tmp_path, capsys, monkeypatch):
    config = tmp_path / "sweep.toml"
    config.write_text(SWEEP)
    run = tmp_path / "run"
    reproduce(config, run, capsys=capsys, monkeypatch=monkeypatch)
    # Step 3 of 6 kept and inferred; the last step's specs are the main run's (k = 10), not inferred twice.
    assert (run / "models" / "seed_0" / "checkpoints" / "step_3.pt").exists()
    assert sorted(p.name for p in (run / "specs").glob("*.h5")) == [
        "oracle_noise0.01_k10.h5", "seed_0_k10.h5", "seed_0_k2.h5", "seed_0_step3_k10.h5"]
    for plot in ("execution_vs_k.png", "execution_vs_quality.png", "calibration.png", "kept_demos.png"):
        assert (run / "plots" / plot).stat().st_size > 1000
    results = json.loads((run / "results.json").read_text())
    assert sorted({(c["source"], c["k"]) for c in results["cells"]}) == [("network", 2), ("network", 10)]
    # Kept demos are counted at one k (the training k, 10): `none` gives the solver all 10, whatever the outcome.
    assert {n for counts in results["kept_demos"]["none"].values() for n in counts} == {10}
    quality = results["spec_quality"]
    assert sorted({(q["source"], q["level"], q["filter"]) for q in quality}) == [
        ("checkpoint", 3.0, "dynamic"), ("checkpoint", 3.0, "none"), ("checkpoint", 6.0, "dynamic"),
        ("checkpoint", 6.0, "none"), ("noise", 0.01, "dynamic"), ("noise", 0.01, "none")]
    noisy = next(q for q in quality if q["source"] == "noise")
    # Each of a demo's tens of tokens is corrupted with p = 0.01: some demos, not all.
    assert 0 < noisy["quality"] < 100
    calibration = results["calibration"]
    assert sorted(calibration) == ["seed_0_k10", "seed_0_step3_k10"]
    assert calibration["seed_0_step3_k10"]["checkpoint_step"] == 3
    report = (run / "report.md").read_text()
    assert "## Filtering against spec quality" in report and "noise p = 0.01" in report
    # Karel's k-curve is ours alone: the paper's Figure 3 is ViZDoom's.
    assert "ours only: the paper's k-curve" in report


def make_reproduce(*assignments: str) -> str:
    root = Path(__file__).resolve().parents[1]
    venv = Path(sys.executable).parent.parent
    result = subprocess.run(["make", "-n", "-C", str(root), "reproduce", f"VENV={venv}", *assignments],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    return result.stdout


@pytest.mark.skipif(shutil.which("make") is None, reason="needs make")
def test_make_reproduce_runs_karel_full_without_a_gpu():
    import torch

    cpu = make_reproduce("GPU=0")
    assert "no CUDA GPU: running karel-full" in cpu and "configs/$name.toml" in cpu
    assert "for name in karel-full;" in cpu and "vizdoom-paper" not in cpu
    gpu = make_reproduce("GPU=1")
    assert "for name in karel-paper vizdoom-paper vizdoom-ifelse-paper;" in gpu and "karel-full" not in gpu
    # Left to itself, make asks torch.
    detected = make_reproduce()
    assert ("karel-full" in detected) != torch.cuda.is_available()


def test_an_interrupted_stage_still_records_its_time(tmp_path, monkeypatch):
    """A training cut by `kill` and resumed reports both parts' time: the cut part is recorded too."""
    from plans_py.reproduce.stages import Stage, run_stages
    from plans_py.runtime.processes import Terminated

    def cut(command):
        raise Terminated

    monkeypatch.setattr(plans_py.reproduce.stages, "run_child", cut)
    recorded: list[tuple[str, float, bool]] = []
    stage = Stage("train seed 0", tmp_path / "model", plans_py.reproduce.stages.plans_command("train"), lambda: False)
    with pytest.raises(Terminated):
        run_stages([stage], lambda line: None, lambda name, seconds, fresh: recorded.append((name, seconds, fresh)))
    assert [name for name, _, _ in recorded] == ["train seed 0"] and recorded[0][1] >= 0
    assert recorded[0][2]  # nothing there to resume: a fresh start
    (tmp_path / "model").mkdir()
    with pytest.raises(Terminated):
        run_stages([stage], lambda line: None, lambda name, seconds, fresh: recorded.append((name, seconds, fresh)))
    assert not recorded[1][2]  # a partial output: resumed, its time adds up


def test_a_stage_restarted_from_nothing_replaces_its_recorded_time(tmp_path):
    """A stage whose output was removed starts afresh: the seconds recorded for the removed output
    are not added to the new run's (timing.json would report both)."""
    from plans_py.formats.run_layout import RunLayout
    from plans_py.reproduce.timing import load_timing, record_stage

    layout = RunLayout(tmp_path)
    timing = load_timing(layout)
    record_stage(layout, timing, "solve x", 100.0)
    record_stage(layout, timing, "solve x", 20.0)
    assert load_timing(layout)["stages_s"]["solve x"] == 120.0
    record_stage(layout, timing, "solve x", 30.0, fresh=True)
    assert load_timing(layout)["stages_s"]["solve x"] == 30.0
