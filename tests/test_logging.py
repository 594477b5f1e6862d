"""-v / -q on every command (plans_py/runtime/logs.py), and RUN_DIR/log.txt of `plans reproduce`: each stage's
command, output and time, appended across resumes, and named by a failed stage's error line."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner
from tests.test_reproduce import in_process

import plans_py.reproduce.stages
from plans_py.cli import cli
from plans_py.reproduce.runlog import RunLog
from plans_py.reproduce.stages import Stage, StageFailed, plans_command, run_stages
from plans_py.runtime import logs

# Oracle specs only, one filter: generate, infer, solve, evaluate, report, no network to train.
ORACLE_ONLY = """
[experiment]
name = "tiny-oracle"
env = "karel"
seeds = []

[dataset]
num_train = 12
num_test = 4
num_val = 2
seed = 123

[infer]
k = [10]
oracle = true

[solve]
filters = ["none"]
backend = "z3"
timeout = 20
workers = 1
"""


@pytest.fixture(autouse=True)
def normal_verbosity():
    """Each test starts, and leaves the process, at the default level (in-process commands set it)."""
    logs.set_verbosity(logs.NORMAL)
    yield
    logs.set_verbosity(logs.NORMAL)


def generate(tmp_path: Path, *flags: str):
    args = [*flags[:1], "generate", "karel", str(tmp_path / "data"), "--num-train", "3", "--num-test", "1",
            "--num-val", "1", *flags[1:]]
    result = CliRunner().invoke(cli, [a for a in args if a])
    assert result.exit_code == 0, result.output
    return result


def test_progress_bars_and_info_lines_by_level(tmp_path):
    normal = generate(tmp_path / "normal", "")
    assert "generate karel" in normal.stderr and "5 programs" in normal.stdout and "debug:" not in normal.stderr
    # -q on the group or on the command: the result line only.
    for flags in (("-q",), ("", "-q"), ("", "--quiet")):
        quiet = generate(tmp_path / "-".join(flags), *flags)
        assert quiet.stderr == "" and "5 programs" in quiet.stdout, flags
    verbose = generate(tmp_path / "verbose", "-v")
    assert "debug: plans-py" in verbose.stderr and "generate karel" in verbose.stderr


def test_verbose_and_quiet_exclude_each_other_and_every_command_has_them():
    result = CliRunner().invoke(cli, ["-q", "-v", "compare", "x.json"])
    assert result.exit_code == 2 and "exclude each other" in result.output

    def walk(command):
        yield command
        for sub in getattr(command, "commands", {}).values():
            yield from walk(sub)

    for command in walk(cli):
        names = {name for param in command.params for name in getattr(param, "opts", ())}
        assert {"-v", "--verbose", "-q", "--quiet"} <= names, command.name


def test_warnings_show_under_quiet_and_info_does_not(capsys):
    from plans_py.synth.runner import worker_count

    logs.set_verbosity(logs.QUIET)
    cpus = os.cpu_count() or 1
    worker_count(cpus + 1, cpus + 5)
    logs.log.info("an info line")
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("warning: --workers")


def test_a_user_error_is_one_line_and_verbose_adds_its_traceback(tmp_path):
    import subprocess

    damaged = tmp_path / "results.json"
    damaged.write_text("not json")

    def run(*flags):
        return subprocess.run([sys.executable, "-m", "plans_py", *flags, "compare", str(damaged)],
                              capture_output=True, text=True)

    plain, verbose = run(), run("-v")
    assert plain.returncode == verbose.returncode == 1
    assert plain.stderr.strip().splitlines()[-1].startswith("Error: ") and "Traceback" not in plain.stderr
    assert "Traceback" in verbose.stderr and verbose.stderr.strip().splitlines()[-1] == plain.stderr.strip()


def reproduce(config: Path, out: Path, *extra: str) -> int:
    return in_process((sys.executable, "-m", "plans_py", "reproduce", "--config", str(config), "--out", str(out),
                       *extra))


def test_log_holds_each_stage_command_output_and_time_across_resumes(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(plans_py.reproduce.stages, "run_child", in_process)
    config = tmp_path / "oracle.toml"
    config.write_text(ORACLE_ONLY)
    run = tmp_path / "run"
    assert reproduce(config, run, "--stop-after", "infer") == 0
    first = (run / "log.txt").read_text()
    assert reproduce(config, run) == 0
    capsys.readouterr()
    text = (run / "log.txt").read_text()
    assert text.startswith(first)  # appended, never rewritten
    headers = [line for line in text.splitlines() if line.startswith("== ")]
    assert len(headers) == 2 and "reproduce --config" in headers[0] and "--stop-after infer" in headers[0]
    lines = text.splitlines()
    for name, command in (("generate", "plans generate karel"), ("infer oracle k=10", "plans infer"),
                          ("solve oracle_k10_none", "plans solve"), ("evaluate oracle_k10_none", "plans evaluate")):
        assert any(line.startswith("[") and f"] {name}: {command}" in line for line in lines), name
        ends = [line for line in lines if f"] {name}: started " in line]
        assert len(ends) == 1 and ends[0].endswith(", rc 0") and " s, " in ends[0], name
    # What the stages printed, indented: generate's result line and its progress bar's last state.
    assert f"  | {run / 'dataset' / 'data.hdf5'}: 18 programs" in text
    assert any(line.startswith("  | generate karel: 100%") for line in lines)
    # The second run's part, split at its header line (a header may be a prefix of the first one's).
    second = "\n".join(lines[lines.index(headers[1]) + 1:])
    assert "generate: done already" in second
    assert "report: " in second


def test_a_failed_stage_names_the_log_which_holds_its_output(tmp_path, capsys, monkeypatch):
    def fails(command, output=None):
        output("stderr", "Error: something the stage could not do\n")
        return 3

    monkeypatch.setattr(plans_py.reproduce.stages, "run_child", fails)
    config = tmp_path / "oracle.toml"
    config.write_text(ORACLE_ONLY)
    run = tmp_path / "run"
    assert reproduce(config, run) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == (f"Error: stage 'generate' failed (rc 3); its command and output are in {run / 'log.txt'}; "
                       "fix the cause and re-run the same command to continue from this stage")
    text = (run / "log.txt").read_text()
    assert "[1/4] generate: plans generate karel" in text
    assert "  | Error: something the stage could not do" in text
    assert "[1/4] generate: started " in text and text.splitlines()[-2].endswith(", rc 3")
    assert text.splitlines()[-1].startswith("ended: StageFailed: stage 'generate' failed (rc 3)")


def test_a_real_child_stage_is_shown_and_logged_as_it_runs(tmp_path, capfd):
    """The stage's stdout and stderr reach both the console and log.txt (pipes read by threads)."""
    log = RunLog(tmp_path / "log.txt")
    bad = plans_command("solve", str(tmp_path / "missing.h5"), "--out", str(tmp_path / "solutions.jsonl"))
    stage = Stage("solve x", tmp_path / "solutions.jsonl", bad, lambda: False)
    with pytest.raises(StageFailed, match=r"stage 'solve x' failed \(rc [12]\); its command and output are in"):
        run_stages([stage], lambda line: None, lambda *_: None, log)
    log.close()
    console = capfd.readouterr().err
    text = (tmp_path / "log.txt").read_text()
    assert "missing.h5" in console
    child = [line for line in text.splitlines() if line.startswith("  | ")]
    assert child and any("missing.h5" in line for line in child) and child[-1][4:] in console


def test_every_line_is_in_the_file_before_the_log_is_closed(tmp_path):
    """A crash (nothing closes the file) loses no line written so far."""
    log = RunLog(tmp_path / "log.txt")
    log.header(["reproduce"])
    log.output("stdout", "a bar\r  10%\r 100%\nhalf a line")
    assert (tmp_path / "log.txt").read_text().splitlines()[1:] == ["  |  100%"]
    log.end_output()
    assert (tmp_path / "log.txt").read_text().splitlines()[-1] == "  | half a line"
    log.close()


def test_a_log_that_fails_does_not_block_the_stage(capfd):
    """A child writing more than a pipe holds still finishes when its output can no longer be logged."""
    from plans_py.runtime.processes import run_child

    def broken(stream, text):
        raise OSError("No space left on device")

    command = (sys.executable, "-c", "import sys; sys.stdout.write('x' * 300000); sys.stderr.write('done')")
    assert run_child(command, grace_s=5, output=broken) == 0
    captured = capfd.readouterr()
    assert captured.out.count("x") == 300000 and "warning: this output is no longer logged" in captured.out
    assert captured.err.startswith("done") and "no longer logged" in captured.err
