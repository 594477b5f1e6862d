"""`plans reproduce` end to end on a tiny config, interrupted and resumed."""

import json
import subprocess
import sys

import pytest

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


def reproduce(config, out, *extra):
    result = subprocess.run([sys.executable, "-m", "plans_py", "reproduce", "--config", str(config), "--out", str(out),
                             *extra], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    return result.stdout


@pytest.fixture(scope="module")
def config(tmp_path_factory):
    path = tmp_path_factory.mktemp("cfg") / "tiny.toml"
    path.write_text(TINY)
    return path


def test_interrupted_run_resumes_to_the_same_results(config, tmp_path):
    whole = tmp_path / "whole"
    output = reproduce(config, whole)
    assert "paper: PLANS (none)" in output and "ours: oracle specs" in output
    report = (whole / "report.md").read_text()
    assert "91.6 ± 1.3" in report  # the paper's Karel execution accuracy beside ours
    for plot in ("execution_vs_k.png", "longest_call.png", "kept_demos.png"):
        assert (whole / "plots" / plot).stat().st_size > 1000
    results = json.loads((whole / "results.json").read_text())
    oracle = next(c for c in results["cells"] if c["source"] == "oracle")
    # Ground-truth specs: every program the synthesizer returns reproduces its unseen demos or not, but
    # the ceiling is computed, and it is a percentage.
    assert 0 <= oracle["mean_percent"]["execution"] <= 100
    assert sum(oracle["counts"].values()) == 6

    resumed = tmp_path / "resumed"
    stopped = reproduce(config, resumed, "--stop-after", "train")
    assert "stopped after 'train seed 0'" in stopped and not (resumed / "results.json").exists()
    second = reproduce(config, resumed)
    assert "generate: done already" in second and "train seed 0: done already" in second
    assert json.loads((resumed / "results.json").read_text()) == results


def test_a_change_to_a_finished_stage_is_refused_others_are_taken(config, tmp_path):
    out = tmp_path / "run"
    reproduce(config, out, "--stop-after", "generate")
    other = tmp_path / "other.toml"
    other.write_text(TINY.replace("num_train = 30", "num_train = 31"))
    result = subprocess.run([sys.executable, "-m", "plans_py", "reproduce", "--config", str(other), "--out", str(out)],
                            capture_output=True, text=True)
    assert result.returncode == 1 and "stage 'generate'" in result.stderr and "[dataset] num_train" in result.stderr
    # Another seed only adds stages: the dataset made above is kept.
    other.write_text(TINY.replace("seeds = [0]", "seeds = [1]"))
    planned = reproduce(other, out, "--dry-run")
    assert "done  generate" in planned and "todo  train seed 1" in planned
