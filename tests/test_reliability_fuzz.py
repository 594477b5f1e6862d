"""The fuzz harness (tests/fuzz_cli.py, `make fuzz`): a short run in the default suite, the full one as
`-m slow`, and proof that each kind of bad outcome is caught."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fuzz_cli  # noqa: E402

FUZZ = Path(fuzz_cli.__file__)


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Path:
    work = tmp_path_factory.mktemp("fuzz")
    fuzz_cli.make_inputs(work / "inputs")
    return work


def fuzz(work: Path, *args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(FUZZ), "--work", str(work), "--quiet", *args],
                          capture_output=True, text=True, timeout=timeout)


def test_cases_are_a_function_of_seed_and_index():
    assert [fuzz_cli.case_of(0, i) for i in range(50)] == [fuzz_cli.case_of(0, i) for i in range(50)]
    assert [fuzz_cli.case_of(0, i) for i in range(50)] != [fuzz_cli.case_of(1, i) for i in range(50)]
    assert {fuzz_cli.case_of(0, i).target for i in range(200)} == set(fuzz_cli.TARGETS)


def test_a_short_run_finds_nothing_bad(inputs):
    done = fuzz(inputs, "--cases", "16", "--workers", "1")
    assert "fuzz: 16 cases" in done.stdout, done.stdout + done.stderr
    assert done.returncode == 0, done.stdout


@pytest.mark.parametrize("failure,words", [("crash", "crash: the process died"), ("hang", "hang"),
                                           ("memory", "memory: resident peak")])
def test_each_kind_of_bad_outcome_is_reported(inputs, failure, words):
    done = fuzz(inputs, "--cases", "1", "--workers", "1", "--hang-s", "2", "--memory-gb", "0.5",
                "--plant", failure)
    assert done.returncode == 1, done.stdout + done.stderr
    assert "1 bad" in done.stdout and words in done.stdout, done.stdout


def test_a_traceback_or_a_multiline_error_is_bad_and_a_one_line_error_is_not():
    from click.testing import Result

    def result(error: BaseException | None, code: int = 1) -> Result:
        return Result(runner=None, stdout_bytes=b"", stderr_bytes=b"", output_bytes=b"", return_value=None,
                      exit_code=code, exception=error)

    assert fuzz_cli.judge(result(RuntimeError("h5py")), "solve", None)[0] == "bad"
    assert fuzz_cli.judge(result(ValueError("a.h5: field 'k' is -1, expected >= 0")), "solve", None)[0] == "refused"
    assert fuzz_cli.judge(result(ValueError("first\nsecond")), "solve", None)[0] == "bad"
    assert fuzz_cli.judge(result(None, 0), "solve", Path("/nonexistent/out.jsonl"))[0] == "bad"


@pytest.mark.slow
def test_two_thousand_cases_find_nothing_bad(tmp_path):
    done = fuzz(tmp_path, "--cases", "2000", "--workers", "2", timeout=5400)
    assert "fuzz: 2000 cases" in done.stdout, done.stdout + done.stderr
    assert done.returncode == 0, done.stdout
