"""`plans generate karel` and `plans show` as a user runs them."""

import subprocess
import sys

from click.testing import CliRunner
from PIL import Image

from plans_py.cli import cli


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def test_generate_then_show(tmp_path):
    out = tmp_path / "karel"
    result = invoke("generate", "karel", out, "--num-train", 6, "--num-test", 2, "--num-val", 2)
    assert result.exit_code == 0, result.output
    assert "10 programs" in result.output
    assert (out / "id.txt").read_text().splitlines()[0] == "no_0_prog_len_12_max_s_h_len_9"
    shown = invoke("show", out, 1, "--demo", 1)
    assert shown.exit_code == 0
    assert "DEF run m( move move move move turnLeft WHILE c( frontIsClear c) w( move w) m)" in shown.output
    assert "seen demo 1: 9 actions" in shown.output
    png = tmp_path / "strip.png"
    assert invoke("show", out, "no_1_prog_len_16_max_s_h_len_10", "--out", png).exit_code == 0
    strip = Image.open(png)
    assert strip.width > 8 * strip.height  # seen demo 0 has 9 states, side by side
    gif = tmp_path / "demo.gif"
    assert invoke("show", out, 1, "--unseen", "--demo", 3, "--out", gif).exit_code == 0
    assert Image.open(gif).n_frames == 10


def test_errors_are_one_line_without_traceback(tmp_path):
    run = lambda *a: subprocess.run([sys.executable, "-c", "from plans_py.cli import main; main()", *map(str, a)],  # noqa: E731
                                    capture_output=True, text=True)
    result = run("show", tmp_path, "3")
    assert result.returncode == 1
    assert "data.hdf5: missing" in result.stderr and "Traceback" not in result.stderr
    assert run("generate", "karel", tmp_path / "x", "--num-train", "-1").returncode == 2
