from pathlib import Path

import pytest

from plans_py.reproduce.config import ConfigError, load_config
from plans_py.reproduce.stages import quality_runs, solve_runs, stages


def write(tmp_path, text):
    path = tmp_path / "c.toml"
    path.write_text(text)
    return path


def test_defaults_and_solve_runs(tmp_path):
    config = load_config(write(tmp_path, '[experiment]\nname = "x"\nseeds = [1, 2]\n[infer]\nk = [5, 10]\n'))
    assert config.env == "karel" and config.filters == ("none", "static", "dynamic")
    runs = solve_runs(config)
    # Per k: one oracle run (filter none) and 2 seeds x 3 filters.
    assert len(runs) == 2 * (1 + 2 * 3)
    assert {r.name for r in runs if r.source == "oracle"} == {"oracle_k5_none", "oracle_k10_none"}


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[experment]\n", "unknown table [experment]"),
        ("[solve]\nfilter = ['none']\n", "unknown key 'filter'"),
        ("[solve]\nfilters = ['sometimes']\n", "[solve] filters = ['sometimes']: expected a list drawn from"),
        ("[experiment]\nenv = 'doom'\n", "[experiment] env = 'doom'"),
        ("[infer]\nk = 0\n", "[infer] k = [0]"),
        ("[solve]\ntimeout = -1\n", "a finite number > 0"),
        ("[infer]\nnoise = [0.2, 1.5]\n", "[infer] noise = [0.2, 1.5]: expected a list of token corruption"),
        ("[infer]\nnoise = 0.1\n", "[infer] noise = 0.1"),
        ("[experiment\n", "not valid TOML"),
    ],
)
def test_bad_configs_name_table_and_key(tmp_path, text, message):
    with pytest.raises(ConfigError) as error:
        load_config(write(tmp_path, text))
    assert message in str(error.value) and "c.toml" in str(error.value)


def test_missing_config(tmp_path):
    with pytest.raises(ConfigError, match="no such config file"):
        load_config(tmp_path / "none.toml")


def test_quality_sweep_stages(tmp_path):
    text = ('[experiment]\nseeds = [0]\n[train]\nsteps = 100\nk = 10\nkeep_checkpoints = [0.05, 0.5, 1.0]\n'
            '[infer]\nk = [2, 10]\nnoise = [0.1]\n[solve]\nfilters = ["none", "dynamic"]\n')
    config = load_config(write(tmp_path, text))
    assert config.keep_steps == (5, 50, 100) and config.noise == (0.1,)
    runs = quality_runs(config)
    assert sorted({r.specs_name for r in runs}) == [
        "oracle_noise0.1_k10", "seed_0_k10", "seed_0_step50_k10", "seed_0_step5_k10"]
    names = [s.name for s in stages(config, tmp_path / "run")]
    # The last kept step is the trained network: its k = 10 specs and solves are the main run's, made once.
    assert "infer seed 0 step 5" in names and "infer seed 0 step 50" in names
    assert "infer seed 0 step 100" not in names and names.count("solve seed_0_k10_none") == 1
    assert "infer oracle noise 0.1" in names and "solve oracle_noise0.1_k10_dynamic" in names


@pytest.mark.parametrize(("env", "paper"), [("vizdoom", True), ("vizdoom-ifelse", False), ("karel", False)])
def test_k_curve_puts_the_papers_figure_3_beside_vizdoom_only(tmp_path, env, paper):
    from plans_py.reproduce.report import Cell, k_curves

    config = load_config(write(tmp_path, f'[experiment]\nenv = "{env}"\n[infer]\nk = [1, 5]\n'))
    cells = [Cell("network", k, "dynamic", {"execution": [value]}, {}, ()) for k, value in ((5, 60.0), (1, 30.0))]
    cells.append(Cell("oracle", 1, "none", {"execution": [90.0]}, {}, ()))
    curves = {label: (ks, values) for label, _, ks, values in k_curves(config, cells)}
    assert curves["ours: dynamic"] == ([1, 5], [30.0, 60.0]) and curves["ours: oracle specs"] == ([1], [90.0])
    assert ("paper: PLANS (dynamic)" in curves) == paper
    if paper:
        assert curves["paper: PLANS (dynamic)"][0] == [1, 5, 10, 15, 20, 25, 30, 35, 40]


@pytest.mark.parametrize("path", sorted((Path(__file__).resolve().parents[1] / "configs").glob("*.toml")),
                         ids=lambda p: p.stem)
def test_every_shipped_config_passes_the_whole_check(path):
    """A config in configs/ that the first stage would refuse is a bug of ours, not the user's."""
    config = load_config(path)
    assert config.name == path.stem and config.infer_k
