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
        ("[solve]\nprofile = 'paper'\nvariants = ['paper']\n", "both 'profile' and 'variants'"),
        ("[solve]\nvariants = ['paper:prior']\n", "[solve] variants = ['paper:prior']: expected a list drawn from"),
        ("[solve]\nvariants = ['plans-py', 'plans-py:first']\n", "a variant is listed twice"),
        ("[prior]\nkind = 'unigram'\n", "[prior] kind = 'unigram'"),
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


def test_solve_variants_side_by_side(tmp_path):
    """The first variant keeps the plain run names; the others get theirs, and a prior variant adds the
    prior stage (before any solve) and passes the prior to `plans solve`."""
    text = ('[experiment]\nseeds = []\n[infer]\noracle = true\n[solve]\nfilters = ["none"]\n'
            'variants = ["paper", "plans-py:prior"]\n[prior]\nkind = "pcfg"\n')
    config = load_config(write(tmp_path, text))
    assert config.variants == (("paper", "first"), ("plans-py", "prior")) and config.profile == "paper"
    assert [r.name for r in solve_runs(config)] == ["oracle_k10_none", "oracle_k10_none_plans-py_prior"]
    run_dir = tmp_path / "run"
    names = [s.name for s in stages(config, run_dir)]
    assert names.index("prior") < names.index("solve oracle_k10_none")
    by_name = {s.name: s for s in stages(config, run_dir)}
    command = by_name["solve oracle_k10_none_plans-py_prior"].command
    assert command[command.index("--profile") + 1] == "plans-py"
    assert command[command.index("--choose") + 1] == "prior"
    assert command[command.index("--prior") + 1] == str(run_dir / "prior.json")
    assert "--choose" not in by_name["solve oracle_k10_none"].command
    assert by_name["prior"].command[-2:] == ("--kind", "pcfg")
    # no prior variant, no prior stage
    plain = load_config(write(tmp_path, '[experiment]\nseeds = []\n[solve]\nvariants = ["plans-py"]\n'))
    assert "prior" not in [s.name for s in stages(plain, run_dir)]
    # a vote scores with the prior too
    vote = load_config(write(tmp_path, '[experiment]\nseeds = []\n[infer]\noracle = true\n[solve]\n'
                                       'filters = ["none"]\nvariants = ["plans-py:vote"]\n'))
    by_name = {s.name: s for s in stages(vote, run_dir)}
    assert "prior" in by_name
    command = by_name["solve oracle_k10_none"].command
    assert command[command.index("--choose") + 1] == "vote"
    assert command[command.index("--prior") + 1] == str(run_dir / "prior.json")
    # a posterior and bayes too, on Karel only: the generator's likelihood is modelled for Karel
    for mode in ("posterior", "bayes"):
        text = ('[experiment]\nseeds = []\n{}[infer]\noracle = true\n[solve]\n'
                f'variants = ["plans-py:{mode}"]\n')
        posterior = load_config(write(tmp_path, text.format("")))
        assert "prior" in [s.name for s in stages(posterior, run_dir)]
        with pytest.raises(ConfigError, match=f"{mode}.*needs env karel.*not 'vizdoom'"):
            load_config(write(tmp_path, text.format('env = "vizdoom"\n')))
